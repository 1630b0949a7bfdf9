"""The plan report: one builder for the command line, Plan and Evaluate in the UI
(docs/design.md, "Reports"), and its lines for people.

``build_report`` decides every observation, incidence angle and covariance exactly at the final
cameras (fresh ray casts, ``evaluate_cameras``); ``summary`` holds the headline figures in
millimetres (``mm_per_unit``: the scene's unit scale) and ``summary.precision`` the statistics of
``precision.precision_summary``.
"""
from __future__ import annotations

import math

import numpy as np

from . import bundle
from . import camera as cam
from . import covariance as cov
from . import feasibility as feas
from . import headline
from . import optics as opt
from . import visibility as vis
from .precision import add_precision_summary, precision_lines

FORMAT = "parisian-camera-plan"


FEW_TARGETS = 50    # below this many targets the summary warns
UNIT_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}


def unit_name(mm_per_unit):
    """The scene unit in words: "mm", "cm", "m", "in", or "<x> mm" for other scales."""
    for name, mm in UNIT_MM.items():
        if abs(mm_per_unit - mm) <= 1e-9 * mm:
            return name
    return f"{mm_per_unit:g} mm"


def evaluate_cameras(problem, cameras):
    """Exact observations and covariances of every target for cameras (fresh ray casts):
    ``covariances`` (T, 3, 3), NaN where a target is not reconstructable."""
    s = problem.settings
    intr = problem.intrinsics
    K = intr.K()
    Mw = np.stack([c["matrix_world"] for c in cameras])
    P = np.stack([cam.projection_matrix(K, m) for m in Mw])
    C = Mw[:, :3, 3]
    mask, incidence, rays = vis.observe(P, C, problem.X, problem.n, intr.width, intr.height,
                                        s.max_incidence, problem.mesh.blocked, problem.offset,
                                        problem.target_faces, problem.two_sided,
                                        free=problem.free_sides, enclosure=problem.enclosure)
    lens = None
    if problem.optics is not None and problem.optics.active:
        lens = opt.apply(problem.optics, P, problem.X, problem.n, mask, K[0, 0])
        mask = lens.mask
    sigma = cov.sigma_incidence(np.where(mask, incidence, 0.0), scale=s.sigma_scale, **s.noise())
    counts = mask.sum(axis=1)
    out = {"P": P, "K": K, "mask": mask, "incidence": incidence, "sigma": sigma,
           "counts": counts, "rays": rays, "lens": lens}
    if s.covariance == bundle.BUNDLE:
        # the whole network at once: target covariances in the inner-constraint datum
        Q, used = bundle.bundle_adjustment(P, problem.X, mask, sigma, K, s.self_calibration)
        out["cameras_left_out"] = [int(j) for j in np.nonzero(~used)[0]]
        ok = ~np.isnan(Q[:, 0, 0])
        out["covariances"] = Q
        out["f1"] = np.where(ok, np.nan_to_num(np.diagonal(Q, axis1=1, axis2=2)).max(axis=1),
                             np.inf)
        return out
    G, w = cov.observation_terms(P, problem.X)
    terms = cov.model_terms(G, w, sigma, s.covariance)
    terms = np.where(mask[..., None], terms, 0.0)
    sums = out["sums"] = terms.sum(axis=1)
    out["f1"] = cov.criterion(sums, counts, s.covariance)
    out["covariances"] = cov.covariance_matrices(sums, counts, s.covariance)
    return out


def region_fitness(problem, f1):
    """Per-region capture and f1, and the global fitness, from exact per-target f1 (the rule of
    ``fitness.NetworkEvaluator``, with the capture fraction)."""
    R = problem.n_regions
    valid = ~problem.excluded
    fraction = problem.settings.capture_fraction
    regions = []
    for r in range(R):
        m = valid & (problem.target_region == r)
        nt = int(m.sum())
        ok = m & np.isfinite(f1)
        n_ok = int(ok.sum())
        captured = bool(nt and n_ok >= max(1, int(np.ceil(fraction * nt - 1e-9))))
        regions.append({"index": r, "n_targets": nt, "captured": captured,
                        "n_reconstructable": n_ok,
                        "f1": float(f1[ok].max()) if captured else None})
    required = [g for g in regions if g["n_targets"] > 0]
    captured = [g for g in required if g["captured"]]
    if required and len(captured) == len(required):
        glob = sum(g["n_reconstructable"] for g in captured) / max(g["f1"] for g in captured)
    else:
        glob = 1.0
    return regions, float(glob)


def build_report(problem, cameras, history=(), timing=None, mm_per_unit=1000.0):
    """The report JSON (docs/design.md, "Reports"; the fields of DESIGN.md section 4) of cameras
    for a ``planner.Problem``, with exact observations and the precision summary. ``cameras``:
    dicts with name, subnetwork, azimuth_deg, elevation_deg, matrix_world; ``mm_per_unit``:
    millimetres per scene unit (the scene's unit scale)."""
    s = problem.settings
    ev = evaluate_cameras(problem, cameras)
    intr = problem.intrinsics
    lens = ev["lens"]
    cams = []
    for i, c in enumerate(cameras):
        cams.append({"name": c["name"], "subnetwork": int(c["subnetwork"]),
                     "azimuth_deg": float(c["azimuth_deg"]), "elevation_deg": float(c["elevation_deg"]),
                     "location": [float(v) for v in c["matrix_world"][:3, 3]],
                     "matrix_world": np.asarray(c["matrix_world"]).tolist(),
                     "K": ev["K"].tolist(), "width": intr.width, "height": intr.height,
                     "P": ev["P"][i].tolist()})
        if c.get("distance") is not None:   # a rig with more than one radius (core/rigs.py)
            cams[-1]["distance"] = float(c["distance"])
        if lens is not None and problem.optics.has_depth_of_field:   # the shot's lens
            cams[-1].update(f_number=float(problem.optics.f_number),
                            focus_distance=float(lens.focus[i]))
    targets = []
    sig_total = []
    reasons = problem.exclusion_reasons
    Q = ev["covariances"]
    known = ~np.isnan(Q[:, 0, 0]) & ~problem.excluded
    semi_axes = np.zeros((len(Q), 3))
    semi_axes[known] = cov.ellipsoid_semi_axes(Q[known])
    sigma_total = np.sqrt(np.trace(np.where(known[:, None, None], Q, 0.0), axis1=1, axis2=2))
    for t in range(len(problem.X)):
        obs_idx = np.nonzero(ev["mask"][t])[0]
        covm = Q[t] if known[t] else None
        entry = {"face": int(problem.target_faces[t]),
                 "position": problem.X[t].tolist(), "normal": problem.n[t].tolist(),
                 "region": int(problem.target_region[t]), "excluded": bool(problem.excluded[t]),
                 "exclusion_reason": reasons[t],
                 "observations": [{"camera": int(j), "incidence_deg": float(ev["incidence"][t, j]),
                                   "sigma_px": float(ev["sigma"][t, j]),
                                   **({} if lens is None else
                                      {"blur_px": float(lens.blur_px[t, j]),
                                       "gsd_mm": float(lens.gsd_mm[t, j])})}
                                  for j in obs_idx],
                 "covariance": None if covm is None else covm.tolist()}
        if covm is not None:
            entry["sigma_total"] = float(sigma_total[t])
            entry["semi_axes"] = semi_axes[t].tolist()
            sig_total.append(entry["sigma_total"])
        targets.append(entry)
    f1_exact = np.where(problem.excluded, np.inf, ev["f1"])
    regions, glob = region_fitness(problem, f1_exact)
    valid = ~problem.excluded
    n_recon = int(np.sum(np.isfinite(f1_exact) & valid))
    size = float(np.linalg.norm(problem.mesh.vertices.max(0) - problem.mesh.vertices.min(0)))
    # headline figures over the reconstructed targets, with the coverage beside them; None (null)
    # where there is nothing to measure, never inf
    st = np.array(sig_total)
    worst = float(st.max()) if len(st) else None
    rms = float(np.sqrt(np.mean(st ** 2))) if len(st) else None
    to_mm = (lambda v: None if v is None else v * mm_per_unit)
    n_valid = int(valid.sum())
    spec = s.sigma_max if s.sigma_max > 0 else None
    n_within = int(np.sum(known & (sigma_total * mm_per_unit <= spec))) if spec else None
    summary = {"sigma_max_mm": spec, "n_within_spec": n_within,
               "coverage_at_spec": n_within / max(n_valid, 1) if spec else None,
               "n_reconstructable": n_recon, "n_valid_targets": n_valid,
               "coverage": n_recon / max(n_valid, 1),
               "all_reconstructed": bool(n_valid and n_recon == n_valid),
               "all_regions_captured": all(g["captured"] for g in regions if g["n_targets"]),
               "regions_captured": sum(1 for g in regions if g["captured"]),
               "regions_required": sum(1 for g in regions if g["n_targets"]),
               "worst_sigma_total": worst, "rms_sigma_total": rms,
               "worst_sigma_total_mm": to_mm(worst), "rms_sigma_total_mm": to_mm(rms),
               "worst_sigma_reconstructed_mm": to_mm(worst),
               "mm_per_unit": mm_per_unit,
               "worst_f1": float(np.max(f1_exact[valid & np.isfinite(f1_exact)]))
               if n_recon else None,
               "relative_precision": float(size / worst) if worst else None,
               "mean_rays_per_target": float(ev["counts"][valid].mean()) if valid.any() else 0.0,
               "rays_cast_for_report": int(ev["rays"])}
    mesh = problem.mesh
    report = {
        "format": FORMAT, "version": 1,
        "settings": s.to_dict(),
        "object": {"name": mesh.name, "center": list(problem.sphere.center),
                   "sphere_radius": problem.sphere.radius, "n_faces": len(mesh.polygons),
                   "n_targets": int(len(problem.X)), "n_excluded": int(problem.excluded.sum()),
                   "n_regions": problem.n_regions, "regions_source": problem.regions_source,
                   # regions from the attribute that automatic tagging wrote (Tag Regions)
                   "regions_tagged": bool(problem.regions_source == "attribute"
                                          and problem.mesh.regions_tagged),
                   "occluders": list(mesh.occluders), "unit": unit_name(mm_per_unit),
                   "mesh_check": problem.check.to_dict(),
                   # an open mesh: each side of a face is its own target (docs/design.md)
                   "sides_split": bool(problem.sides_split),
                   "sides_dropped": int(problem.sides_dropped),
                   "modifiers": list(mesh.modifiers),
                   "modifier_evaluation": "viewport settings (what the 3D View shows)",
                   "size": size},
        "cameras": cams,
        "targets": targets,
        "regions": regions,
        "fitness": {"global": glob, "criterion": "max_diagonal_covariance",
                    "covariance_model": s.covariance,
                    # what the engine and the refinement searched on (planner.search_problem);
                    # ``history`` is in its units
                    "search_covariance_model": cov.ML if problem.searches_surrogate
                    else s.covariance,
                    "datum": bundle.DATUM if s.covariance == bundle.BUNDLE else
                    "fixed cameras (each target triangulated with known poses)"},
        "summary": summary,
        "visibility": {"grid_step_deg": s.grid_step, "directions": int(problem.database.visible.shape[0]),
                       "rays": int(problem.database.rays), "build_s": problem.database.build_s},
        "feasibility": problem.feasibility,
        "history": list(history),
        "timing": dict(timing or {}),
    }
    if lens is not None:
        report["lens"] = lens_section(problem, lens, ev["K"][0, 0])
    if "cameras_left_out" in ev:
        # bundle: cameras whose pose the others do not determine (docs/design.md, "Who takes part")
        report["fitness"]["cameras_left_out"] = ev["cameras_left_out"]
    add_precision_summary(report)
    # the one headline (issue 26): the share of all the object's targets, then why not
    report["summary"].update(headline.summary_fields(report))
    return report


def lens_section(problem, lens, f_px):
    """The report's ``lens``: the settings in their units, the hyperfocal distance and what the
    lens took away at these cameras (observations the pinhole would have had)."""
    o = problem.optics
    pinhole = lens.observed
    return {"f_number": o.f_number or None, "coc_px": o.coc_px if o.has_depth_of_field else None,
            "focus": o.focus if o.has_depth_of_field else None,
            "focus_distance": o.focus_distance if o.focus == "distance" else None,
            "gsd_max_mm": o.gsd_max_mm or None,
            "aperture_mm": o.lens_mm / o.f_number if o.has_depth_of_field else None,
            "hyperfocal": float(opt.hyperfocal(f_px, o.aperture, o.coc_px))
            if o.has_depth_of_field else None,
            "observations_pinhole": int(pinhole.sum()),
            "observations_kept": int(lens.mask.sum()),
            "dropped_blurred": int((pinhole & ~lens.sharp).sum()),
            "dropped_coarse": int((pinhole & lens.sharp & ~lens.fine).sum()),
            "note": "an observation counts when its target is within the shot's depth of field "
                    "(blur_px <= coc_px) and its pixel footprint is at most gsd_max_mm; "
                    "focus_distance of each camera along its optical axis, scene units"}


def summary_lines(report):
    """The printed summary of a report: object, method, coverage, sigma, regions, timing."""
    s, o, f = report["summary"], report["object"], report["fitness"]
    mm = lambda v: "n/a" if v is None or not math.isfinite(v) else f"{v:.4f} mm"
    rel = s["relative_precision"]
    islands = report["settings"].get("islands_in_use")
    lines = spec_lines(report) + [
        f"object {o['name']}: {o['n_faces']} faces, {o['n_targets']} targets "
        f"({o['n_excluded']} excluded: no two allowed views), {o['n_regions']} regions "
        f"({o['regions_source']}), sphere radius {o['sphere_radius']:.4g} {o.get('unit', '')}"
        .rstrip(),
        (f"rig {report['rig']['rig']} ({report['rig']['selection']})" if report.get("rig")
         else f"method {report['settings']['method']}")   # a rig's plan (core/rigs.py)
        + f"{f' ({islands} islands)' if islands and islands > 1 else ''}: "
        f"{len(report['cameras'])} cameras, "
        f"global fitness {f['global']:.6g} ({f['covariance_model']})",
        f"coverage {s['coverage'] * 100:.1f}% of targets reconstructable "
        f"({s['n_reconstructable']} of {s['n_valid_targets']}), regions captured "
        f"{s['regions_captured']}/{s['regions_required']}"
        + (" (automatic regions: ranked after coverage)"
           if (o.get("regions_source") == "automatic" or o.get("regions_tagged"))
           and s.get("optimality") else ""),
        f"target sigma (sqrt trace) over the reconstructed targets: worst "
        f"{mm(s['worst_sigma_total_mm'])}, RMS {mm(s['rms_sigma_total_mm'])}, relative "
        f"precision {'n/a' if rel is None else f'1:{rel:.0f}'}",
    ]
    per_region = {g["index"]: g for g in s["precision"]["regions"]}
    for r in report["regions"]:
        g = per_region[r["index"]]
        state = "captured" if r["captured"] else "NOT captured"
        lines.append(f"  region {r['index']}: {r['n_targets']} targets, {state}, "
                     f"{g['n_reconstructed']} reconstructed, sigma worst "
                     f"{mm(g['worst_sigma_mm'])} RMS {mm(g['rms_sigma_mm'])}")
    lines.extend(precision_lines(report))
    lines.extend(lens_lines(report))
    left_out = f.get("cameras_left_out")
    if left_out:
        names = ", ".join(report["cameras"][j]["name"] for j in left_out)
        lines.append(f"bundle adjustment: left out {names} (pose not determined by the rest of "
                     f"the network)")
    lines.extend(feas.warning_lines(report["feasibility"]))
    if report.get("rig"):   # what the rig can never see, its bound (core/rigs.py)
        from .rigs import feasibility_lines
        lines.extend(feasibility_lines(report["rig"]))
    lines.extend(f"note: {n}" for n in report.get("notes", []))
    if o["n_targets"] < FEW_TARGETS:
        lines.append(f"warning: only {o['n_targets']} targets: too few for the figures to mean "
                     f"much (raise --min-targets)")
    lines.extend(optimality_lines(report))
    lines.extend(pareto_lines(report))
    if s.get("headline"):
        lines.append(f"result: {s['headline']}")
    t = report["timing"]
    lines.append(f"time: visibility {t['visibility_s']:.2f} s, optimise {t['optimise_s']:.2f} s, "
                 f"refine {t.get('refine_s', 0.0):.2f} s, total {t['total_s']:.2f} s")
    return lines


def lens_lines(report):
    """What the lens kept: the f-number and focus, and the observations it took away."""
    g = report.get("lens")
    if not g:
        return []
    parts = []
    if g["f_number"]:
        focus = (f"focus {g['focus']}" if g["focus"] != "distance"
                 else f"focus at {g['focus_distance']:g}")
        parts.append(f"f/{g['f_number']:g}, {focus}, blur limit {g['coc_px']:g} px "
                     f"(hyperfocal {g['hyperfocal']:.4g}): {g['dropped_blurred']} observations "
                     f"out of focus")
    if g["gsd_max_mm"]:
        parts.append(f"GSD limit {g['gsd_max_mm']:g} mm: {g['dropped_coarse']} observations "
                     f"too coarse")
    return [f"lens: {'; '.join(parts)}; {g['observations_kept']} of "
            f"{g['observations_pinhole']} pinhole observations kept"]


def spec_lines(report):
    """The headline with a precision spec: the share of the valid targets measured within it."""
    s = report["summary"]
    if not s.get("sigma_max_mm"):
        return []
    return [f"within the spec sigma <= {s['sigma_max_mm']:g} mm: "
            f"{100 * s['coverage_at_spec']:.1f}% of the valid targets ({s['n_within_spec']} of "
            f"{s['n_valid_targets']})"]


def optimality_lines(report):
    """How close the plan is to the best network of its size on the grid (``optimality``), and
    the camera count of --cameras auto."""
    s = report["summary"]
    o = s.get("optimality")
    lines = []
    if o:
        how = ("proven optimal" if o["proven_optimal"] else
               f"gap {o['gap_targets']} targets ({100 * o['gap']:.1f}% of the valid targets)")
        lines.append(f"optimality: {o['reconstructed']} targets reconstructed; no network of "
                     f"{o['cameras']} {'of the rig' + chr(39) + 's poses' if report.get('rig') else 'grid cameras'}"
                     f" reconstructs more than {o['upper_bound']} "
                     f"({'solver' if o['bound_source'] == 'milp' else 'Lagrangian'} bound): {how}")
    if o and o.get("painted_regions"):
        lines.append(f"painted regions: {o['painted_regions']['text']}")
    if s.get("cameras_lower_bound") is not None:
        lines.append(f"cameras: {len(report['cameras'])} planned, at least "
                     f"{s['cameras_lower_bound']} needed for the same targets (proven)")
    return lines


def pareto_lines(report):
    """The printed table of ``pareto`` (more than one network)."""
    rows = report.get("pareto") or []
    if len(rows) < 2:
        return []
    n_valid = report["summary"]["n_valid_targets"] or 1
    mm = lambda v: "n/a" if v is None else f"{v:.4f}"
    spec = report["summary"].get("sigma_max_mm")
    lines = ["non-dominated networks of the run (coverage against p95 sigma; cameras in "
             "the report's pareto):",
             f"  {'network':<16} {'coverage':>9} {'p95 mm':>9} {'worst mm':>9}"
             + (f" {'in spec':>8}" if spec else "")]
    for r in rows:
        lines.append(f"  {r['name'] + (' *' if r['kept'] else ''):<16} "
                     f"{100 * r['reconstructed'] / n_valid:8.1f}% {mm(r['p95_sigma_mm']):>9} "
                     f"{mm(r['worst_sigma_mm']):>9}"
                     + (f" {100 * r['within_spec'] / n_valid:7.1f}%" if spec else ""))
    return lines


def summary_text(report):
    """One line of headline figures (the status bar, ``--quiet``): the share within the spec
    first when there is one, then the share of all the object's targets reconstructed and why
    the rest are not (``core.headline.status_text``, the words the sidebar uses)."""
    return headline.status_text(report)


def estimated_worst_sigma(problem, network):
    """Grid estimate of the worst target sigma (sqrt trace, scene units) of a network, from the
    visibility database (nearest grid direction of each camera), for progress displays; inf when
    a target that is not excluded is not reconstructable."""
    db = problem.database
    dirs = db.grid.nearest(np.asarray(network.azimuth_deg), np.asarray(network.elevation_deg))
    keep = ~np.asarray(problem.excluded, bool)
    sums = db.terms[dirs][:, keep].astype(np.float64).sum(axis=0)        # (T, k)
    counts = db.visible[dirs][:, keep].astype(np.int64).sum(axis=0)      # (T,)
    if sums.shape[0] == 0:
        return float("inf")
    diag = np.asarray(cov.covariance_diagonal(sums, counts, db.model)) / db.term_scale
    with np.errstate(invalid="ignore", over="ignore"):
        st = np.sqrt(diag.sum(axis=-1))
    return float(np.max(st))
