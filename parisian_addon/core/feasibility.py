"""What a plan can achieve before it is optimised (docs/design.md, "Feasibility").

From the visibility database alone: why a target can never be reconstructed (fewer than two
allowed directions observe it, or no two of them as far apart as the minimum camera spacing),
whether each region can be captured by one N-camera subnetwork and by the whole M-camera network
(alone, and together with the others by the greedy M-camera network),
how many cameras a greedy network needs to reconstruct every target that can be reconstructed,
an upper bound on how many of them M cameras can reconstruct, and the settings that would help.

The capture tests are greedy constructions, so "capturable" is certain (a network was built) and
"not capturable" means "no network found": the greedy count is an upper bound on the fewest
cameras needed, not the minimum. The greedy step adds the grid direction that raises
sum_t min(count_t, 2) the most (a target seen once scores 1, reconstructable 2), never two
directions closer than ``min_separation_deg``.
"""
from __future__ import annotations

import math

import numpy as np

from . import optics as opt
from .visibility import candidate_pairs

from .engines import too_close

BOUND_ITERATIONS = 150   # subgradient steps of ``coverage_bound``

REASONS = {
    "occluded": "blocked by the mesh or other objects from every allowed direction but one",
    "grazing": "seen only at grazing angles beyond the incidence limit",
    "below_band": "facing below the allowed elevation band",
    "above_band": "facing above the allowed elevation band",
    "out_of_view": "outside the image from the allowed directions",
    "narrow": "seen only from directions closer together than the minimum camera spacing",
    "blurred": "outside the depth of field of every shot that sees it (f-number, focus, blur "
               "limit)",
    "coarse": "seen only at a coarser image scale than the GSD limit",
}


def direction_vectors(grid):
    """Unit vectors (D, 3) of the grid directions."""
    az, el = np.radians(grid.angles())
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)


def spread_enough(visible, directions, min_separation_deg):
    """(T,) bool: some two of the directions that observe a target are at least
    ``min_separation_deg`` apart (two cameras of a network that keeps that spacing can observe
    it). visible (D, T) bool, directions (D, 3) unit vectors."""
    V = np.asarray(visible, bool)
    if min_separation_deg <= 0:
        return V.sum(axis=0) >= 2
    first = np.argmax(V, axis=0)                                   # one observing direction
    far = (V & ~too_close(directions @ directions[first].T, min_separation_deg)).any(axis=0)
    out = far.copy()
    # the rest lie within the spacing of that direction: look at their pairs
    for t in np.nonzero(~far & (V.sum(axis=0) >= 2))[0]:
        d = directions[V[:, t]]
        out[t] = bool((~too_close(d @ d.T, min_separation_deg)).any())
    return out


def greedy_network(visible, limit, directions, needed=None, min_separation_deg=2.5):
    """Greedy cameras (grid direction indices) for targets ``visible`` (D, T): add the direction
    that raises sum_t min(count_t, 2) the most until ``needed`` targets (default all) are seen
    twice or ``limit`` cameras are placed. Returns (directions chosen, targets seen twice)."""
    vis = np.asarray(visible, bool)
    D, T = vis.shape
    needed = T if needed is None else needed
    counts = np.zeros(T, np.int64)
    allowed = np.ones(D, bool)
    chosen = []
    visf = vis.astype(np.float32)
    while len(chosen) < limit and int((counts >= 2).sum()) < needed and allowed.any():
        gain = visf @ (counts < 2).astype(np.float32)
        gain[~allowed] = -1.0
        d = int(np.argmax(gain))
        if gain[d] <= 0:
            break
        chosen.append(d)
        counts += vis[d]
        allowed &= ~too_close(directions @ directions[d], min_separation_deg)
    return chosen, int((counts >= 2).sum())


def padded(chosen, directions, cameras, min_separation_deg):
    """``chosen`` direction indices completed to ``cameras`` of them where the spacing allows:
    each added direction is the one farthest from those already chosen (a greedy network that
    stopped early, every target it can still gain seen twice, gets the rest of its cameras
    where they crowd nothing)."""
    out = list(chosen)
    if not out:
        return out
    nearest = (directions @ directions[out].T).max(axis=1)    # cosine to the closest chosen
    while len(out) < cameras:
        d = int(np.argmin(nearest))
        if too_close(nearest[d], min_separation_deg):
            break
        out.append(d)
        nearest = np.maximum(nearest, directions @ directions[d])
    return out


def network_spacing(settings, grid):
    """The spacing (degrees) of the feasibility step's greedy networks: the networks' minimum
    camera spacing, at least half a grid step."""
    return max(0.5 * grid.step_deg, settings.min_camera_spacing_deg)


def greedy_sequence(visible, settings, grid):
    """The feasibility step's greedy network (direction indices) over the reconstructable
    targets' ``visible`` (D, T), keeping ``network_spacing``: until every target is seen twice
    or 6 M + 12 cameras. Its first M directions are the greedy M-camera network (the same
    steps), which automatic tagging, ``analyse`` and the greedy start share."""
    chosen, _ = greedy_network(visible, 6 * settings.cameras + 12, direction_vectors(grid),
                               np.shape(visible)[1], network_spacing(settings, grid))
    return chosen


def coverage_bound(visible, cameras, lower=0.0, iterations=BOUND_ITERATIONS):
    """An upper bound on the targets that any network of ``cameras`` grid directions observes at
    least twice (so on the targets it can reconstruct), from ``visible`` (D, T).

    Lagrangian relaxation of: maximise sum_t y_t subject to 2 y_t <= sum_d V_dt x_d, y_t in
    [0, 1], x in {0, 1}^D, sum_d x_d = cameras. For any lambda >= 0 the relaxed value
    sum_t max(0, 1 - 2 lambda_t) + (sum of the ``cameras`` largest c_d = sum_t V_dt lambda_t)
    bounds it (weak duality); lambda is improved by projected subgradient steps (Polyak's step
    towards ``lower``, a value some network reaches, e.g. the greedy one) and the smallest value
    met is returned. The minimum spacing and the non-parallel-rays test only lower the true
    maximum, so the bound holds for them too."""
    V = np.asarray(visible, np.float32)
    D, T = V.shape
    if T == 0:
        return 0.0
    k = min(int(cameras), D)
    lam = np.full(T, 0.25, np.float32)
    best, theta, stall = np.inf, 1.0, 0
    for _ in range(iterations):
        c = V @ lam
        top = np.argpartition(-c, k - 1)[:k]
        value = float(np.maximum(0.0, 1.0 - 2.0 * lam).sum() + c[top].sum())
        if value < best - 1e-6:
            best, stall = value, 0
        else:
            stall += 1
            if stall >= 10:
                theta, stall = theta / 2.0, 0
        g = V[top].sum(axis=0) - np.float32(2.0) * (lam < 0.5).astype(np.float32)
        norm = float(g @ g)
        if norm == 0.0 or best - lower < 1e-3:
            break
        step = np.float32(theta * max(value - lower, 1e-3) / norm)
        lam = np.clip(lam - step * g, np.float32(0.0), np.float32(0.5))
    return min(best, float(T))


def exclusion_reasons(problem):
    """A reason key (``REASONS``) for every excluded target, None for the others (T,)."""
    db, s = problem.database, problem.settings
    n_vis = db.visible.sum(axis=0)
    out = np.full(len(problem.X), None, object)
    normal_el = np.degrees(np.arcsin(np.clip(problem.n[:, 2], -1.0, 1.0)))
    slack = s.max_incidence
    out[problem.excluded & (n_vis >= 2)] = "narrow"
    lens_counts = None    # (directions observing before the lens tests, ... of them fine enough)
    if getattr(db, "n_pinhole", None) is not None:
        lens_counts = db.n_pinhole, db.n_fine
    for t in np.nonzero(n_vis < 2)[0]:
        if lens_counts is not None and lens_counts[0][t] >= 2:   # the lens took them away
            out[t] = "coarse" if lens_counts[1][t] < 2 else "blurred"
        elif db.n_unoccluded[t] >= 2:
            out[t] = "occluded"
        elif normal_el[t] + slack < s.elevation_min:
            out[t] = "below_band"
        elif normal_el[t] - slack > s.elevation_max:
            out[t] = "above_band"
        elif db.n_in_view[t] >= 2:
            out[t] = "grazing"
        else:
            out[t] = "out_of_view"
    return out


def analyse(problem):
    """The feasibility section of the report (plain values): per-region capture by one
    subnetwork and by the network, greedy camera counts, reasons and suggested fixes."""
    s = problem.settings
    db = problem.database
    dirs = direction_vectors(db.grid)
    sep = network_spacing(s, db.grid)
    reasons = problem.exclusion_reasons
    valid = ~problem.excluded
    all_vis = db.visible[:, valid]
    n_valid = int(valid.sum())
    every = problem.greedy_directions            # ``greedy_sequence``
    got = int((all_vis[every].sum(axis=0) >= 2).sum())
    greedy_all = len(every) if got >= n_valid else None
    twice = db.visible[every[:s.cameras]].sum(axis=0) >= 2        # (T,) the M-camera network
    got_m = int(twice[valid].sum())
    regions = []
    for r in range(s.regions):
        in_r = problem.target_region == r
        m = in_r & valid
        counts = {k: int(np.sum(in_r & (reasons == k))) for k in REASONS}
        entry = {"index": r, "n_targets": int(in_r.sum()), "n_excluded": int((in_r & ~valid).sum()),
                 "excluded_by_reason": {k: v for k, v in counts.items() if v}}
        if m.any():
            need = max(1, int(math.ceil(s.capture_fraction * m.sum() - 1e-9)))
            vis = db.visible[:, m]
            _, got_sub = greedy_network(vis, s.subnet_size, dirs, need, sep)
            full, got_full = greedy_network(vis, 4 * s.cameras + 8, dirs, need, sep)
            # its first M directions are the greedy M-camera network for this region alone;
            # one captured together with the others (``twice``) is capturable too
            together = bool(twice[m].sum() >= need)
            alone = int((vis[full[:s.cameras]].sum(axis=0) >= 2).sum()) >= need
            entry.update(capturable_by_subnetwork=got_sub >= need,
                         capturable_by_network=alone or together,
                         greedy_cameras=len(full) if got_full >= need else None,
                         captured_by_greedy_network=together)
        else:
            entry.update(capturable_by_subnetwork=False, capturable_by_network=False,
                         greedy_cameras=None, captured_by_greedy_network=False)
        regions.append(entry)
    # the leftover region: the only region that network misses, whose reconstructable targets
    # are exactly the ones it misses
    missed = valid & ~twice
    regions_missed = [g["index"] for g in regions if g["n_targets"] - g["n_excluded"] > 0
                      and not g["captured_by_greedy_network"]]
    leftover = regions_missed[0] if len(regions_missed) == 1 and missed.any() and np.array_equal(
        valid & (problem.target_region == regions_missed[0]), missed) else None
    for g in regions:
        g["leftover"] = g["index"] == leftover
    bound = coverage_bound(all_vis, s.cameras, lower=got_m)
    gaz, gel = db.grid.angles()
    total = {k: int(np.sum(reasons == k)) for k in REASONS}
    return {"regions": regions,
            "greedy_cameras_for_all_targets": greedy_all,
            "regions_captured_by_greedy_network": sum(g["captured_by_greedy_network"]
                                                      for g in regions),
            "greedy_network": {"azimuth_deg": [float(a) for a in gaz[every[:s.cameras]]],
                               "elevation_deg": [float(e) for e in gel[every[:s.cameras]]]},
            "leftover_region": leftover,
            "coverage_bound": {
                "cameras": s.cameras, "targets": int(math.floor(bound + 1e-6)),
                "share": (math.floor(bound + 1e-6) / n_valid) if n_valid else None,
                "greedy_targets": got_m,
                "note": f"no network of {s.cameras} cameras reconstructs more of the "
                        f"{n_valid} reconstructable targets (a Lagrangian bound); the greedy "
                        f"network reconstructs greedy_targets"},
            "excluded_by_reason": {k: v for k, v in total.items() if v},
            "suggestions": suggestions(problem, reasons, regions, greedy_all,
                                       bound / n_valid if n_valid else 1.0,
                                       stalled=None if greedy_all else (len(every), n_valid - got)),
            "note": "capture tests are greedy: 'capturable' is certain, a failure means no "
                    "network was found; greedy camera counts are upper bounds; "
                    "captured_by_greedy_network: captured together by the greedy network of "
                    "M cameras (greedy_network, degrees, completed to M by farthest points "
                    "when it stops early, is a start of the refinement)" + (f"; region {leftover} holds every target that "
                                             f"network leaves out" if leftover is not None
                                             else "")}


def suggestions(problem, reasons, regions, greedy_all, bound_share=1.0, stalled=None):
    """Settings that would let more targets or regions be captured: dicts with a ``text`` and,
    where it is one setting, ``setting`` and ``value``. ``bound_share``: ``coverage_bound`` as a
    share of the reconstructable targets; ``stalled``: (cameras, targets left) of a greedy
    network that stopped before reaching every target (no allowed direction adds one, or its
    camera limit)."""
    s = problem.settings
    out = []
    below = reasons == "below_band"
    if below.any():
        normal_el = np.degrees(np.arcsin(np.clip(problem.n[below, 2], -1.0, 1.0)))
        want = max(-90.0, 10.0 * math.floor((float(normal_el.min()) + s.max_incidence - 15) / 10))
        want = min(want, s.elevation_min - 10.0)
        out.append({"text": f"lower the elevation limit to {want:g} degrees: {int(below.sum())} "
                            f"targets face below the band", "setting": "elevation_min",
                    "value": want})
    above = reasons == "above_band"
    if above.any():
        want = min(90.0, s.elevation_max + 10.0)
        out.append({"text": f"raise the elevation limit to {want:g} degrees: {int(above.sum())} "
                            f"targets face above the band", "setting": "elevation_max",
                    "value": want})
    grazing = reasons == "grazing"
    if grazing.any() and s.max_incidence < 80:
        want = min(85.0, s.max_incidence + 10.0)
        out.append({"text": f"raise the incidence limit to {want:g} degrees: {int(grazing.sum())} "
                            f"targets are seen only at grazing angles", "setting": "max_incidence",
                    "value": want})
    narrow = reasons == "narrow"
    if narrow.any():
        want = math.floor(s.min_camera_spacing_deg / 2.0)
        out.append({"text": f"lower the minimum camera spacing to {want:g} degrees: "
                            f"{int(narrow.sum())} targets are seen only from directions closer "
                            f"together than {s.min_camera_spacing_deg:g} degrees",
                    "setting": "min_camera_spacing_deg", "value": want})
    out += lens_suggestions(problem, reasons)
    if (reasons == "occluded").any():
        out.append({"text": f"{int((reasons == 'occluded').sum())} targets are occluded from "
                            f"every allowed direction but one: they cannot be reconstructed "
                            f"from this sphere (a smaller radius, another centre, or removing "
                            f"occluders may help)"})
    need = [g for g in regions if g["n_targets"] and not g["capturable_by_network"]
            and g["greedy_cameras"]]
    if need or (greedy_all and greedy_all > s.cameras):
        k = max([g["greedy_cameras"] for g in need] + [greedy_all or 0])
        k = int(math.ceil(k / s.subnet_size) * s.subnet_size)
        if k > s.cameras:
            limit = (f"; no network of {s.cameras} reconstructs more than "
                     f"{100 * bound_share:.1f}% of the targets" if bound_share < 1 else "")
            out.append({"text": f"use more cameras: a greedy network of {k} reconstructs every "
                                f"region ({s.cameras} now{limit})", "setting": "cameras",
                        "value": k})
    elif stalled and stalled[0] > s.cameras:
        k = int(math.ceil(stalled[0] / s.subnet_size) * s.subnet_size)
        limit = (f"; no network of {s.cameras} reconstructs more than {100 * bound_share:.1f}% "
                 f"of the targets" if bound_share < 1 else "")
        out.append({"text": f"use more cameras: a greedy network of {k} reconstructs all but "
                            f"{stalled[1]} of the targets ({s.cameras} now{limit})",
                    "setting": "cameras", "value": k})
    split = [g["index"] for g in regions if g["n_targets"] and g["capturable_by_network"]
             and not g["capturable_by_subnetwork"]]
    if split:
        out.append({"text": f"regions {', '.join(map(str, split))} need more than one "
                            f"subnetwork of {s.subnet_size}: use more regions (R) or larger "
                            f"subnetworks (N)", "setting": "regions",
                    "value": s.regions + len(split)})
    return out


def lens_suggestions(problem, reasons):
    """Fixes for targets the lens takes away (``optics``): for "blurred" ones the f-number, the
    sphere radius and the blur limit at which every point within the object's bounding ball is
    sharp in every shot looking at the centre (its depths lie in [R - b, R + b]; with auto
    focus at the harmonic mean 1/s = (1/(R - b) + 1/(R + b)) / 2 each is within
    (1/(R - b) - 1/(R + b)) / 2 = b / (R^2 - b^2) of 1/s, sharp when that is at most
    coc_px / (f_px aperture)); for "coarse" ones the GSD limit their two finest allowed views
    need."""
    s, o = problem.settings, getattr(problem, "optics", None)
    out = []
    blurred = reasons == "blurred"
    if blurred.any() and o is not None and o.has_depth_of_field:
        R = problem.sphere.radius
        V = problem.mesh.vertices
        b = float(np.max(np.linalg.norm(V[np.isfinite(V).all(axis=1)]
                                        - np.asarray(problem.sphere.center), axis=1)))
        f_px = problem.intrinsics.K()[0, 0]
        spread = b / (R * R - b * b)                    # half-width needed, in 1/depth
        lens_units = o.lens_mm / o.mm_per_unit
        f_number = math.ceil(10 * f_px * lens_units * spread / o.coc_px) / 10
        radius = math.sqrt(b * f_px * o.aperture / o.coc_px + b * b)
        coc = math.ceil(100 * f_px * o.aperture * spread) / 100
        n = int(blurred.sum())
        what = (f"{n} targets are outside the depth of field of every shot that sees them "
                f"(f/{o.f_number:g}, blur limit {o.coc_px:g} px)")
        if o.focus == "auto":
            out.append({"text": f"stop down to f/{f_number:g}: {what}; at f/{f_number:g} the "
                                f"whole object is sharp in every shot", "setting": "f_number",
                        "value": f_number})
            out.append({"text": f"move back to a sphere radius of {radius:.4g}: at that "
                                f"distance f/{o.f_number:g} keeps the whole object sharp",
                        "setting": "radius", "value": radius})
            out.append({"text": f"accept a blur of {coc:g} px (blur limit): {what}",
                        "setting": "coc_px", "value": coc})
        else:
            out.append({"text": f"focus each shot automatically: {what}", "setting": "focus",
                        "value": "auto"})
    coarse = reasons == "coarse"
    if coarse.any() and o is not None and o.gsd_max_mm > 0:
        az, el = problem.database.grid.angles()
        _, P = problem.sphere.cameras(az, el, problem.intrinsics.K())
        idx = np.nonzero(coarse)[0]
        C = problem.sphere.positions(az, el)
        seen, _ = candidate_pairs(P, C, problem.X[idx], problem.n[idx], problem.intrinsics.width,
                                  problem.intrinsics.height, s.max_incidence, problem.two_sided)
        gsd = np.where(seen, opt.pixel_footprint(P, problem.X[idx], problem.n[idx]), np.inf)
        gsd = gsd * o.mm_per_unit
        second = np.sort(gsd, axis=1)[:, 1]              # the two finest views of each
        want = math.ceil(1e4 * float(second.max())) / 1e4
        out.append({"text": f"raise the GSD limit to at least {want:g} mm (or use a longer lens "
                            f"or a closer sphere): {int(coarse.sum())} targets are seen only at "
                            f"a coarser image scale than {o.gsd_max_mm:g} mm per pixel",
                    "setting": "gsd_max", "value": want})
    return out


def warning_lines(feasibility):
    """Lines for people about regions that cannot be captured, and the suggested fixes."""
    lines = []
    for g in feasibility["regions"]:
        if g.get("leftover"):
            lines.append(f"warning: region {g['index']} holds the "
                         f"{g['n_targets'] - g['n_excluded']} targets that the greedy network of "
                         f"this many cameras leaves out (automatic tagging keeps them apart so "
                         f"that the other regions can be captured together)")
            continue
        if not g["n_targets"] or g["capturable_by_network"]:
            continue
        why = "; ".join(f"{n} {REASONS[k]}" for k, n in g["excluded_by_reason"].items())
        lines.append(f"warning: region {g['index']} ({g['n_targets']} targets) cannot be "
                     f"captured by this network" + (f": {why}" if why else ""))
    for sug in feasibility["suggestions"]:
        lines.append(f"  fix: {sug['text']}")
    return lines
