"""Capture rigs: plans for the rig the user has (docs/design.md, section Rigs).

- ``sphere`` (the default, the paper's): free cameras on the viewing sphere, searched by the
  engines; with ``radius_min``/``radius_max`` the sphere becomes a band of ``shells`` radii and
  the plan picks M poses of grid directions x shells (``subset``);
- ``turntable``: the object turns, the camera stands still. K rings (elevations chosen within
  the band, or fixed by ``ring_elevations``), each with S_k exactly evenly spaced stops from a
  start angle; core/turntable.py searches the rings' elevations, start angles and (without
  ``stops``) how the shots are shared among them, on this module's pose tables;
- ``candidates``: the user's own poses (a JSON file or, in Blender, a collection), used where
  they are and as they look; the plan picks M of them (``subset``), by the exact stage's HiGHS
  program when highspy is there.

Every rig is planned on a table of its own poses (``pose_table``: the same observations, terms
and criterion as the visibility database, at the poses themselves, so nothing is snapped), for
the valid targets of the viewing sphere (the report's coverage is over the same targets on
every rig, so plans of different rigs compare). The search ranks networks by the targets they
reconstruct, then by the project's graded global fitness (the exact stage's order, without the
spec). This module imports no Blender.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import camera as cam
from . import covariance as cov
from . import exact
from . import feasibility as feas
from . import visibility as vis
from .fitness import NetworkEvaluator
from .network_cameras import PlanError

RIGS = ("sphere", "turntable", "candidates")
MIN_STOPS = 2           # stops a turntable ring needs at least (one stop triangulates nothing)


def has_band(s):
    """True when the settings ask for a band of shells (``radius_min``/``radius_max``)."""
    return s.radius_min is not None or s.radius_max is not None


def uses_rig(s):
    """True when the plan is a rig's (``plan_steps``), not the engines' one sphere."""
    return s.rig != "sphere" or has_band(s)


def ring_count(s):
    """K, the turntable's rings: the fixed elevations' count, else ``rings``."""
    return len(s.ring_elevations) if s.ring_elevations else int(s.rings)


def band_elevations(s):
    """The elevations (degrees) a turntable ring may take: the grid's within the band."""
    grid = vis.DirectionGrid(s.grid_step, s.elevation_min, s.elevation_max)
    return grid.angles()[1][::grid.n_azimuth]


def turntable_shots(s):
    """The turntable's shot count: rings x ``stops``, else ``cameras``."""
    return ring_count(s) * s.stops if s.stops else int(s.cameras)


def validate_rig(s):
    """Raise ValueError for rig settings that cannot be planned (``PlanSettings.validate``)."""
    if s.ring_elevations is not None:
        els = [float(e) for e in s.ring_elevations]
        if not els or any(not (-90.0 <= e <= 90.0) for e in els):
            raise ValueError("ring elevations must be 1 or more angles in [-90, 90] degrees")
        if len(set(round(e, 6) for e in els)) != len(els):
            raise ValueError("ring elevations must differ (two rings at one height are one ring)")
    if has_band(s):
        if s.radius_min is None or s.radius_max is None:
            raise ValueError("a distance band needs both --radius-min and --radius-max")
        if s.radius_min > s.radius_max:
            raise ValueError(f"radius min {s.radius_min:g} is above radius max {s.radius_max:g}")
        if s.rig != "sphere":
            raise ValueError(f"a distance band (--radius-min/--radius-max) is for the sphere rig, "
                             f"not {s.rig}")
        if s.radius is not None:
            raise ValueError("give either --radius or a band (--radius-min/--radius-max)")
    if s.rig == "turntable":
        K = ring_count(s)
        shots = turntable_shots(s)
        if shots < MIN_STOPS * K:
            raise ValueError(f"more rings ({K}) than {shots} shots can fill: a ring needs at "
                             f"least {MIN_STOPS} stops (lower --rings or raise --cameras)")
        if not s.ring_elevations and K > len(band_elevations(s)):
            raise ValueError(f"{K} rings do not fit the elevation band "
                             f"{s.elevation_min:g}-{s.elevation_max:g} at the grid step "
                             f"{s.grid_step:g} (one elevation per ring)")
    if s.rig == "candidates" and not str(s.candidates).strip():
        raise ValueError("the candidates rig needs the user's poses: --candidates FILE.json (in "
                         "Blender: a collection of cameras or empties)")


# ---------------------------------------------------------------- the user's poses

def read_candidates(path):
    """The pose entries of a candidates file: a JSON list, or an object with ``candidates`` (or
    a plan's ``cameras``) list. Raises ``PlanError`` with one line."""
    from .export import read_json
    try:
        data = read_json(path, "candidates")
    except (OSError, ValueError) as exc:
        raise PlanError(str(exc)) from None
    entries = data
    if isinstance(data, dict):
        entries = data.get("candidates", data.get("cameras"))
    if not isinstance(entries, list) or not entries:
        raise PlanError(f"{path} holds no candidate poses (a list, or a 'candidates' list)")
    return entries


def pose_matrix(entry, center, default_distance, index=0):
    """The camera-to-world matrix of a pose entry: ``matrix_world``, or ``location`` (looking at
    the centre, or at ``look_at``), or ``azimuth_deg``/``elevation_deg`` (at ``distance``,
    default ``default_distance``, looking at the centre)."""
    center = np.asarray(center, float)
    if "matrix_world" in entry:
        Mw = np.asarray(entry["matrix_world"], float)
        if Mw.shape != (4, 4) or not np.all(np.isfinite(Mw)):
            raise PlanError(f"pose {index}: matrix_world must be 4 rows of 4 numbers")
        return Mw
    if "location" in entry:
        loc = np.asarray(entry["location"], float)
        aim = np.asarray(entry.get("look_at", center), float)
        if loc.shape != (3,) or aim.shape != (3,) or np.linalg.norm(loc - aim) < 1e-12:
            raise PlanError(f"pose {index}: location must be 3 numbers away from where it looks")
        return cam.matrix_world(loc, *cam.look_at_rotation(loc, aim))
    if "azimuth_deg" in entry and "elevation_deg" in entry:
        r = float(entry.get("distance", default_distance))
        az, el = float(entry["azimuth_deg"]), float(entry["elevation_deg"])
        loc = cam.sphere_positions(az, el, center, r)
        right, up, forward = cam.look_at_axes(az, el)
        return cam.matrix_world(loc, right, up, forward)
    raise PlanError(f"pose {index} needs matrix_world, location or azimuth_deg/elevation_deg")


def inside_object(problem, points):
    """(n,) bool: points inside the object's material: at least five of the six axis rays
    leaving the point meet the mesh (a mesh open at the bottom lets one escape) and the point
    lies behind the face whose centroid is nearest (its outward normal faces away)."""
    P = np.asarray(points, float).reshape(-1, 3)
    mesh = problem.mesh
    V = mesh.vertices[np.isfinite(mesh.vertices).all(axis=1)]
    far = 4.0 * float(np.linalg.norm(V.max(0) - V.min(0))) + 1.0
    hits = np.zeros(len(P), np.int64)
    for d in np.vstack([np.eye(3), -np.eye(3)]):
        dirs = np.broadcast_to(d, P.shape).copy()
        hits += np.asarray(mesh.blocked(P, dirs, np.full(len(P), far), None), bool)
    normals = -mesh.normals if problem.check.flipped else mesh.normals
    ok = np.isfinite(mesh.centroids).all(axis=1)
    cen, nor = mesh.centroids[ok], normals[ok]
    near = np.argmin(((P[:, None, :] - cen[None]) ** 2).sum(axis=2), axis=1)
    behind = ((P - cen[near]) * nor[near]).sum(axis=1) < 0
    return (hits >= 5) & behind


def candidate_poses(problem, entries):
    """(names, matrix_world (D, 4, 4)) of the candidates rig; ``PlanError`` for a pose that is
    malformed or inside the object."""
    if not entries:
        raise PlanError("the candidates rig got no poses")
    names, mats = [], []
    for i, e in enumerate(entries):
        if not isinstance(e, dict):
            raise PlanError(f"pose {i} is not an object with a name and a pose")
        names.append(str(e.get("name", f"Candidate_{i:03d}")))
        mats.append(pose_matrix(e, problem.sphere.center, problem.sphere.radius, i))
    Mw = np.stack(mats)
    inside = inside_object(problem, Mw[:, :3, 3])
    if inside.any():
        i = int(np.argmax(inside))
        raise PlanError(f"candidate {names[i]!r} is inside the object")
    return names, Mw


# ---------------------------------------------------------------- the rig's pose table

@dataclass
class PoseTable:
    """Observations of every target from every pose of a rig (as ``VisibilityDatabase``, one
    row per pose): visible (D, T) bool, terms (D, T, k) float32 / ``term_scale``, and per target
    the poses passing the view and incidence tests before occlusion and those seeing it in the
    image, for the rig's feasibility."""

    matrix_world: np.ndarray
    visible: np.ndarray
    terms: np.ndarray
    term_scale: float
    model: str
    n_geometric: np.ndarray
    n_in_view: np.ndarray
    rays: int

    @property
    def centres(self):
        return self.matrix_world[:, :3, 3]


def pose_table_steps(problem, matrix_world, pairs_per_step=25000):
    """Build the ``PoseTable`` of poses ``matrix_world`` (D, 4, 4) a few poses at a time (yields
    the fraction done), with the visibility database's tests and criterion terms."""
    s = problem.settings
    intr = problem.intrinsics
    K = intr.K()
    Mw = np.asarray(matrix_world, float)
    P = np.stack([cam.projection_matrix(K, m) for m in Mw])
    C = Mw[:, :3, 3]
    X, n = problem.X, problem.n
    D, T = len(Mw), len(X)
    model = problem.database.model
    scale = float(problem.database.term_scale)
    k = 12 if model == cov.LINEAR else 6
    visible = np.zeros((D, T), bool)
    terms = np.zeros((D, T, k), np.float32)
    n_geo = np.zeros(T, np.int64)
    n_view = np.zeros(T, np.int64)
    rays = 0
    chunk = max(1, pairs_per_step // max(T, 1))
    for a in range(0, D, chunk):
        sl = slice(a, min(D, a + chunk))
        in_image, inc = vis.view_geometry(P[sl], C[sl], X, n, intr.width, intr.height,
                                          problem.two_sided)
        geometric = in_image & (inc < s.max_incidence)
        mask, inc, nr = vis.observe(P[sl], C[sl], X, n, intr.width, intr.height, s.max_incidence,
                                    problem.mesh.blocked, problem.offset, problem.target_faces,
                                    problem.two_sided, (geometric, inc), problem.free_sides,
                                    problem.enclosure)
        optics = getattr(problem, "optics", None)   # the lens (depth of field, GSD), if on
        if optics is not None and optics.active:
            from . import optics as opt
            mask = opt.apply(optics, P[sl], X, n, mask, K[0, 0]).mask
        n_geo += geometric.sum(axis=1)
        n_view += in_image.sum(axis=1)
        rays += nr
        visible[sl] = mask.T
        G, w = cov.observation_terms(P[sl], X)
        sigma = cov.sigma_incidence(np.where(mask, inc, 0.0), scale=s.sigma_scale, **s.noise())
        t = cov.model_terms(G / scale, w, sigma, model)
        t[~mask] = 0.0
        terms[sl] = np.transpose(t, (1, 0, 2))
        yield sl.stop / D
    return PoseTable(Mw, visible, terms, scale, model, n_geo, n_view, rays)


def evaluator(problem, table, spec=None):
    """The criterion on a pose table: a ``NetworkEvaluator`` over the problem's valid targets
    (a network is a list of pose indices); ``spec``: the precision spec in scene units (sigma
    total), or None."""
    keep = ~problem.excluded
    ev = NetworkEvaluator(table.terms, table.visible, problem.target_region[keep],
                          problem.settings.regions, table.model, table.term_scale,
                          problem.settings.capture_fraction, columns=np.nonzero(keep)[0])
    ev.spec = spec
    return ev


def keys_from_sums(ev, acc, cnt):
    """(targets within the spec (B,), reconstructed (B,), graded global fitness (B,)) of
    networks from their summed terms: the order of the exact stage's ``choice_key`` (targets
    within the spec, then coverage, then the criterion; without a spec the first two are the
    same count)."""
    f1 = ev.f1_from_sums(acc, cnt)
    e = ev.evaluate_f1(f1, cnt, penalise_incomplete=True, graded=True)
    recon = np.isfinite(f1).sum(axis=1)
    within = recon
    if ev.spec:
        diag = cov.covariance_diagonal(acc, cnt, ev.model, axis=1)
        with np.errstate(invalid="ignore", over="ignore"):
            sig2 = np.asarray(diag, float).sum(axis=-1) / ev.term_scale
        within = (np.isfinite(f1) & (sig2 <= ev.spec ** 2)).sum(axis=1)
    return within, recon, np.asarray(e.fitness, float)


def best_of(within, recon, fit):
    """Index of the best network by ``keys_from_sums`` (first of equals)."""
    order = np.lexsort((-np.arange(len(recon)), fit, recon, within))
    return int(order[-1])


def spec_units(problem, mm_per_unit):
    """The precision spec in scene units, or None."""
    s = problem.settings
    return s.sigma_max / float(mm_per_unit) if s.sigma_max > 0 else None


def directions_of(centres, center):
    """Unit vectors (D, 3) from the centre to the poses (for the spacing)."""
    d = np.asarray(centres, float) - np.asarray(center, float)
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)


# ---------------------------------------------------------------- picking M poses

SWAP_NEAREST = 400      # a swap tries the poses nearest the one it replaces, at most this many


def swap_search(ev, chosen, allowed_pair, sweeps=2, chunk=256, directions=None):
    """Local search on a subset: replace one pose by another (keeping ``allowed_pair``, a
    (D, D) bool of poses that may stand together) while the (reconstructed, fitness) key rises;
    with ``directions`` (D, 3) and more than ``SWAP_NEAREST`` poses, only the nearest that many
    to the replaced one are tried. Returns (chosen, key)."""
    chosen = list(chosen)
    D = ev.terms.shape[0]
    acc, cnt = ev.sums(np.asarray([chosen]))
    key = tuple(v[0] for v in keys_from_sums(ev, acc, cnt))
    for _ in range(sweeps):
        improved = False
        for i in range(len(chosen)):
            rest = chosen[:i] + chosen[i + 1:]
            ok = np.ones(D, bool) if not rest else allowed_pair[rest].all(axis=0)
            ok[chosen] = False
            if directions is not None and D > SWAP_NEAREST:
                near = np.argsort(-(directions @ directions[chosen[i]]))[:SWAP_NEAREST]
                mask = np.zeros(D, bool)
                mask[near] = True
                ok &= mask
            cand = np.nonzero(ok)[0]
            if not len(cand):
                continue
            r_acc, r_cnt = ev.sums(np.asarray([rest])) if rest else (None, None)
            best = (key, None)
            for a in range(0, len(cand), chunk):
                c = cand[a:a + chunk]
                acc = ev.terms[c].astype(np.float32)
                cnt = ev.counts[c].astype(np.uint8)
                if rest:
                    acc += r_acc
                    cnt += r_cnt
                within, recon, fit = keys_from_sums(ev, acc, cnt)
                j = best_of(within, recon, fit)
                if (within[j], recon[j], fit[j]) > best[0]:
                    best = ((int(within[j]), int(recon[j]), float(fit[j])), int(c[j]))
            if best[1] is not None:
                chosen[i] = best[1]
                key = best[0]
                improved = True
        if not improved:
            break
    return sorted(chosen), key


def subset_steps(problem, table, cameras, use_exact=True, spec=None):
    """Pick ``cameras`` poses of a pose table (docs/design.md, section Rigs): the greedy network
    of the feasibility step on the table (padded), the exact stage's program (max coverage over
    the poses, warm-started from it) when highspy is there, each improved by ``swap_search``;
    keeps the better by (reconstructed, fitness). A generator returning (chosen, info)."""
    s = problem.settings
    keep = ~problem.excluded
    V = table.visible[:, keep]
    dirs = directions_of(table.centres, problem.sphere.center)
    spacing = s.min_camera_spacing_deg
    D = len(V)
    if cameras > D:
        raise PlanError(f"{cameras} cameras asked for, but the rig has only {D} poses")
    allowed_pair = ~exact.too_close(dirs @ dirs.T, spacing) if spacing > 0 else np.ones((D, D),
                                                                                        bool)
    np.fill_diagonal(allowed_pair, True)
    greedy, _ = feas.greedy_network(V, cameras, dirs, None, spacing)
    greedy = feas.padded(greedy, dirs, cameras, spacing) if greedy else []
    if len(greedy) < cameras:
        raise PlanError(f"no {cameras} of the rig's {D} poses keep the minimum spacing of "
                        f"{spacing:g} degrees: lower --min-spacing or use fewer cameras")
    ev = evaluator(problem, table, spec)
    yield 0.5
    options = [("greedy", *swap_search(ev, greedy, allowed_pair, directions=dirs))]
    solve = None
    # no spaced subset reconstructs a target fewer than two spaced poses see: when the greedy
    # network has them all, that count is the bound and there is nothing to solve
    reach = int(feas.spread_enough(V, dirs, spacing).sum())
    if options[0][2][1] >= reach and not spec:
        use_exact = False
    if use_exact and s.exact and exact.available():
        solve = yield from exact.max_coverage_steps(V, cameras, dirs, spacing,
                                                    s.exact_time_limit_s, start=greedy)
        if solve.feasible and len(solve.directions) == cameras:
            options.append(("milp", *swap_search(ev, solve.directions, allowed_pair,
                                                 directions=dirs)))
    name, chosen, key = max(options, key=lambda o: o[2])
    bound = reach if solve is None or not solve.feasible else min(reach, int(solve.bound))
    info = {"selection": name, "poses": D, "reconstructed_on_table": int(key[1]),
            "solver": None if solve is None else solve.to_dict(), "upper_bound": bound}
    return chosen, info


def count_steps(problem, table):
    """--cameras auto on a pose table: the fewest poses (spaced) reconstructing ``coverage_min``
    of the targets the rig can reconstruct, by the exact program (a generator returning
    (cameras, ExactResult)); falls back to the greedy count without highspy."""
    s = problem.settings
    keep = ~problem.excluded
    dirs = directions_of(table.centres, problem.sphere.center)
    V = table.visible[:, keep]
    reach = feas.spread_enough(V, dirs, s.min_camera_spacing_deg)
    V = V[:, reach]
    greedy, _ = feas.greedy_network(V, len(V), dirs, None, s.min_camera_spacing_deg)
    if not exact.available():
        return max(2, len(greedy)), None
    result = yield from exact.min_cameras_steps(V, dirs, s.min_camera_spacing_deg,
                                                s.coverage_min, s.exact_time_limit_s,
                                                start=greedy)
    if not result.feasible or not result.directions:
        return max(2, len(greedy)), result
    return max(2, len(result.directions)), result


# ---------------------------------------------------------------- feasibility of a rig

def rig_feasibility(problem, table, cameras, what):
    """What the rig can never see and why, and the coverage bound: of the valid targets, those
    no two poses of ``table`` observe (reasons: occluded, grazing, facing below the lowest /
    above the highest pose, out of view), and the Lagrangian bound on the targets any
    ``cameras`` of its poses reconstruct. ``what``: the poses in words."""
    s = problem.settings
    keep = ~problem.excluded
    V = table.visible[:, keep]
    seen2 = V.sum(axis=0) >= 2
    geo = table.n_geometric[keep]
    view = table.n_in_view[keep]
    normal_el = np.degrees(np.arcsin(np.clip(problem.n[keep][:, 2], -1, 1)))
    _, pose_el, _ = zip(*[cam.angles_from_location(c, problem.sphere.center)
                          for c in table.centres])
    lo, hi = min(pose_el), max(pose_el)
    reasons = {}
    for t in np.nonzero(~seen2)[0]:
        if geo[t] >= 2:
            why = "occluded"
        elif normal_el[t] < lo - s.max_incidence:
            why = "facing below the lowest pose"
        elif normal_el[t] > hi + s.max_incidence:
            why = "facing above the highest pose"
        elif view[t] >= 2:
            why = "only grazing views"
        else:
            why = "out of view"
        reasons[why] = reasons.get(why, 0) + 1
    greedy, got = feas.greedy_network(V, cameras, directions_of(table.centres,
                                                                problem.sphere.center), None,
                                      0.0)
    bound = feas.coverage_bound(V, cameras, lower=float(got))
    n_valid = int(keep.sum())
    return {"poses": what, "n_poses": int(len(V)), "n_valid_targets": n_valid,
            "n_never_seen_twice": int((~seen2).sum()), "reasons": reasons,
            "coverage_bound": {"cameras": int(cameras), "targets": int(math.floor(bound + 1e-6)),
                               "share": (math.floor(bound + 1e-6) / n_valid) if n_valid else 0.0}}


def feasibility_lines(rig):
    """Printed lines of a report's ``rig`` section."""
    if not rig:
        return []
    f = rig.get("feasibility") or {}
    lines = [f"rig {rig['rig']}: {rig['description']}"]
    if f.get("n_never_seen_twice"):
        why = ", ".join(f"{n} {w}" for w, n in sorted(f["reasons"].items(), key=lambda x: -x[1]))
        lines.append(f"  {f['n_never_seen_twice']} of the {f['n_valid_targets']} valid targets "
                     f"are never seen twice from {f['poses']} ({why})")
    b = f.get("coverage_bound")
    if b:
        lines.append(f"  no {b['cameras']} of its poses reconstruct more than {b['targets']} "
                     f"targets ({100 * b['share']:.1f}%, Lagrangian bound)")
    if rig.get("upper_bound") is not None:
        how = "the solver's bound" if rig.get("solver") else "seen by two spaced poses"
        lines.append(f"  at most {rig['upper_bound']} targets for any {rig.get('cameras', 'M')} "
                     f"of its poses ({how})")
    return lines


# ---------------------------------------------------------------- one generator per plan

def drive(gen, lo, hi):
    """Run a sub-generator, mapping its fractions into [lo, hi]; returns its value."""
    while True:
        try:
            f = next(gen)
        except StopIteration as stop:
            return stop.value
        yield lo + (hi - lo) * float(f)


def with_distance(problem, cameras, distance=True):
    """Angles seen from the centre for every camera, and its ``distance`` (rigs with more than
    one radius: the report then gives it)."""
    for c in cameras:
        az, el, r = cam.angles_from_location(np.asarray(c["matrix_world"])[:3, 3],
                                             problem.sphere.center)
        c["azimuth_deg"], c["elevation_deg"] = az, el
        if distance:
            c["distance"] = r
    return cameras


def plan_steps(problem, candidates=None, evaluate=None, mm_per_unit=1000.0):
    """The plan of the candidates rig or of a band of shells (the turntable's:
    ``turntable.plan_steps``): a generator yielding fractions and returning (camera dicts, rig
    section of the report). ``candidates``: pose entries of the candidates rig; ``evaluate``:
    camera entries to evaluate (method none), else the rig's routine (every candidate, every
    pose of the band); ``mm_per_unit``: the scene's unit, for the precision spec."""
    s = problem.settings
    c0 = np.asarray(problem.sphere.center, float)
    if s.rig == "candidates":
        names, Mw = candidate_poses(problem, candidates)
        what = f"the {len(names)} candidate poses"
        make = lambda idx: [{"name": names[i], "subnetwork": -1, "matrix_world": Mw[i],
                             "candidate": names[i]} for i in idx]
        desc = f"{{m}} of {len(names)} candidate poses, used as they are"
    else:   # the band of shells
        radii = np.linspace(s.radius_min, s.radius_max, s.shells)
        bound = float(np.max(np.linalg.norm(problem.mesh.vertices[
            np.isfinite(problem.mesh.vertices).all(axis=1)] - c0, axis=1)))
        if radii[0] <= bound:
            raise PlanError(f"radius min {radii[0]:g} is inside the object (it reaches "
                            f"{bound:g} from the centre)")
        az, el = problem.database.grid.angles()
        Mw = np.concatenate([cam.ViewingSphere(tuple(c0), float(r), -90, 90).cameras(
            az, el, problem.intrinsics.K())[0] for r in radii])
        names = [f"Cam_{i:03d}" for i in range(len(Mw))]
        what = f"the grid directions at {s.shells} distances"
        make = lambda idx: [{"name": f"Cam_{j:02d}", "subnetwork": -1, "matrix_world": Mw[i]}
                            for j, i in enumerate(idx)]
        desc = (f"{{m}} poses of grid directions x {s.shells} shells from {radii[0]:.4g} to "
                f"{radii[-1]:.4g}")
    if evaluate is not None or s.method == "none":
        from .network_cameras import cameras_from_entries
        cameras = (cameras_from_entries(problem, evaluate) if evaluate is not None
                   else make(range(len(Mw))))
        cameras = with_distance(problem, cameras)
        return cameras, {"rig": s.rig if s.rig != "sphere" else "sphere band",
                         "description": desc.format(m=len(cameras)) + " (evaluated)",
                         "selection": "none"}
    table = yield from drive(pose_table_steps(problem, Mw), 0.0, 0.4)
    M = int(s.cameras)
    count = None
    if s.cameras_auto:
        M, count = yield from drive(count_steps(problem, table), 0.4, 0.6)
    chosen, info = yield from drive(subset_steps(problem, table, M,
                                                          spec=spec_units(problem, mm_per_unit)),
                                             0.6, 1.0)
    cameras = with_distance(problem, make(chosen))
    info.update({"rig": s.rig if s.rig != "sphere" else "sphere band", "cameras": M,
                 "description": desc.format(m=M),
                 "feasibility": rig_feasibility(problem, table, M, what)})
    if count is not None:
        info["cameras_auto"] = {"coverage_min": s.coverage_min, **count.to_dict()}
    return cameras, info
