"""The turntable rig: the object turns, the camera stands still (docs/design.md, section Rigs).

K rings (elevations chosen within the band, or fixed by ``ring_elevations``), each with S_k
exactly evenly spaced stops from a start angle; ``turntable_steps`` searches the rings'
elevations, start angles and (without ``stops``) how the shots are shared among them, on a
``RingTable`` of every elevation option x start angle (the poses' own observations:
``rigs.pose_table_steps``). Networks rank as on every rig (``rigs.keys_from_sums``). This module
imports no Blender.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import camera as cam
from . import rigs
from .fitness import NetworkEvaluator

SWEEPS = 4              # coordinate-descent sweeps of the turntable search, at most


@dataclass
class RingTable:
    """The poses of a turntable at S stops per ring: every elevation option x S n_phase
    azimuths, azimuth step 360 / (S n_phase); option (e, p) is the ring at elevation e whose
    stops are p, p + n_phase, ... (start angle p x step)."""

    stops: int
    n_phase: int
    elevations: np.ndarray
    table: rigs.PoseTable
    ev: NetworkEvaluator = None
    option_acc: np.ndarray = None   # (E n_phase, k, T) summed terms of each ring option
    option_cnt: np.ndarray = None

    @property
    def step_deg(self):
        return 360.0 / (self.stops * self.n_phase)

    def indices(self, e, p):
        n_az = self.stops * self.n_phase
        return e * n_az + p + self.n_phase * np.arange(self.stops)

    def azimuths(self, p):
        return (p + self.n_phase * np.arange(self.stops)) * self.step_deg


def n_phase(stops, grid_step):
    """Start angles tried per ring: the azimuths of a ring's table about one grid step apart."""
    return max(1, int(round(360.0 / (stops * grid_step))))


def ring_poses(problem, elevations, azimuths_by_ring, radius=None):
    """matrix_world (n, 4, 4) of turntable shots (cameras looking at the centre, +Z up): for
    each ring its elevation and azimuths."""
    r = problem.sphere.radius if radius is None else radius
    sphere = cam.ViewingSphere(problem.sphere.center, r, -90.0, 90.0)
    az = np.concatenate([np.asarray(a, float) for a in azimuths_by_ring])
    el = np.concatenate([np.full(len(a), e) for e, a in zip(elevations, azimuths_by_ring)])
    return sphere.cameras(az, el, problem.intrinsics.K())[0]


def ring_table_steps(problem, stops, elevations, spec=None):
    """A ``RingTable`` (its pose table built a few poses at a time)."""
    s = problem.settings
    npz = n_phase(stops, s.grid_step)
    step = 360.0 / (stops * npz)
    az = np.arange(stops * npz) * step
    Mw = ring_poses(problem, elevations, [az] * len(elevations))
    table = yield from rigs.pose_table_steps(problem, Mw)
    rt = RingTable(stops, npz, np.asarray(elevations, float), table)
    rt.ev = rigs.evaluator(problem, table, spec)
    opts = [rt.indices(e, p) for e in range(len(elevations)) for p in range(npz)]
    rt.option_acc, rt.option_cnt = rt.ev.sums(np.asarray(opts))
    return rt


def stop_splits(shots, rings):
    """How ``shots`` are shared among ``rings`` when the plan chooses: the even split (the
    remainder to the first rings) and, for more than one ring, one ring with half as many stops
    again as the others' share (when each ring keeps ``MIN_STOPS``)."""
    base, extra = divmod(shots, rings)
    out = [tuple(base + (i < extra) for i in range(rings))]
    if rings > 1:
        big = int(round(1.5 * shots / rings))
        rest, r2 = divmod(shots - big, rings - 1)
        if rest >= rigs.MIN_STOPS and big != base:
            out.append(tuple([big] + [rest + (i < r2) for i in range(rings - 1)]))
    return out


def _ring_key(problem, rings, tables, skip=None):
    """Summed terms of the chosen rings (table key, option index) but ``skip``."""
    acc = cnt = None
    for i, (S, o) in enumerate(rings):
        if i == skip:
            continue
        t = tables[S]
        a, c = t.option_acc[o][None].copy(), t.option_cnt[o][None].copy()
        acc = a if acc is None else acc + a
        cnt = c if cnt is None else cnt + c
    return acc, cnt


def _search_rings(problem, split, tables, fixed):
    """Coordinate descent of the rings of one stop split: each ring in turn moves to the option
    (elevation, start) that makes the network best with the others kept; greedy start. Rings
    keep distinct elevations; with ``fixed`` ring i stays at elevation i. Returns (rings,
    key) with rings a list of (stops, option)."""
    ev = tables[split[0]].ev
    rings = []

    def best_option(i, current):
        S = split[i]
        t = tables[S]
        used_el = {float(tables[S2].elevations[o // tables[S2].n_phase])
                   for j, (S2, o) in enumerate(current) if j != i}
        n_el = len(t.elevations)
        allowed = np.array([(e == i if fixed else float(t.elevations[e]) not in used_el)
                            for e in range(n_el) for _ in range(t.n_phase)])
        acc, cnt = _ring_key(problem, current, tables, skip=i)
        a = t.option_acc if acc is None else t.option_acc + acc
        c = t.option_cnt if cnt is None else t.option_cnt + cnt
        within, recon, fit = rigs.keys_from_sums(ev, a, c)
        within, recon = np.where(allowed, within, -1), np.where(allowed, recon, -1)
        j = rigs.best_of(within, recon, fit)
        return j, (int(within[j]), int(recon[j]), float(fit[j]))

    for i in range(len(split)):
        rings.append((split[i], 0))
        o, key = best_option(i, rings)
        rings[i] = (split[i], o)
    for _ in range(SWEEPS):
        moved = False
        for i in range(len(split)):
            o, k2 = best_option(i, rings)
            if k2 > key and o != rings[i][1]:
                rings[i], key, moved = (split[i], o), k2, True
        if not moved:
            break
    return rings, key


def turntable_steps(problem, spec=None):
    """The turntable plan: returns (rings, key, tables) where rings are (stops, option) with
    option indexing a ``RingTable`` of that stop count. A generator (yields fractions)."""
    s = problem.settings
    K = rigs.ring_count(s)
    fixed = bool(s.ring_elevations)
    els = np.asarray(s.ring_elevations if fixed else rigs.band_elevations(s), float)
    splits = [(s.stops,) * K] if s.stops else stop_splits(int(s.cameras), K)
    stop_counts = sorted({S for sp in splits for S in sp})
    tables = {}
    for i, S in enumerate(stop_counts):
        steps = ring_table_steps(problem, S, els, spec)
        while True:
            try:
                f = next(steps)
            except StopIteration as stop:
                tables[S] = stop.value
                break
            yield (i + f) / (len(stop_counts) + 1)
    best = None
    for split in splits:
        rings, key = _search_rings(problem, split, tables, fixed)
        if best is None or key > best[1]:
            best = (rings, key)
        yield 1.0
    return best[0], best[1], tables


def turntable_cameras(problem, rings_spec):
    """Camera dicts of turntable rings ``rings_spec``: a list of (elevation_deg, stops,
    start_deg); names R<ring>_S<stop>, subnetwork the ring, with ring, stop and turntable_deg
    (the table's angle, clockwise seen from above, for a camera standing at azimuth 0)."""
    out = []
    for k, (el, S, start) in enumerate(rings_spec):
        az = (float(start) + 360.0 * np.arange(S) / S) % 360.0
        Mw = ring_poses(problem, [el], [az])
        for i in range(S):
            out.append({"name": f"R{k + 1}_S{i + 1:02d}", "subnetwork": k,
                        "azimuth_deg": float(az[i]), "elevation_deg": float(el),
                        "matrix_world": Mw[i], "ring": k, "stop": i,
                        "turntable_deg": float(az[i])})
    return out


def ring_spec_of(rings, tables):
    """(elevation, stops, start) per ring of a search result."""
    out = []
    for S, o in rings:
        t = tables[S]
        e, p = divmod(int(o), t.n_phase)
        out.append((float(t.elevations[e]), int(S), float(p * t.step_deg)))
    return sorted(out)


def plan_steps(problem, evaluate=None, mm_per_unit=1000.0):
    """The turntable's plan (``rigs.plan_steps`` for the others): a generator yielding fractions
    and returning (camera dicts, rig section of the report); ``evaluate``: camera entries to
    evaluate (method none), else with method none the routine (the rings at their elevations,
    start 0)."""
    spec = rigs.spec_units(problem, mm_per_unit)
    s = problem.settings
    if evaluate is not None:
        from .network_cameras import cameras_from_entries
        cameras = rigs.with_distance(problem, cameras_from_entries(problem, evaluate))
        return cameras, {"rig": "turntable", "selection": "none",
                         "description": f"{len(cameras)} given shots (evaluated)"}
    if s.method == "none":   # the routine: the rings as given, every ring from 0
        els = list(s.ring_elevations) if s.ring_elevations else list(
            np.linspace(s.elevation_min, s.elevation_max, rigs.ring_count(s)))
        split = (s.stops,) * len(els) if s.stops else stop_splits(int(s.cameras), len(els))[0]
        spec = [(float(e), int(S), 0.0) for e, S in zip(els, split)]
        cameras = rigs.with_distance(problem, turntable_cameras(problem, spec), False)
        return cameras, {"rig": "turntable", "selection": "none", "rings": _rings_out(
            problem, spec), "description": _ring_text(spec) + " (evaluated)"}
    if s.cameras_auto:
        return (yield from _auto_steps(problem, spec))
    rings, key, tables = yield from turntable_steps(problem, spec)
    spec = ring_spec_of(rings, tables)
    cameras = rigs.with_distance(problem, turntable_cameras(problem, spec), False)
    allposes = np.concatenate([t.table.matrix_world for t in tables.values()])
    merged = merged_table(tables)
    info = {"rig": "turntable", "selection": "coordinate descent", "rings": _rings_out(
        problem, spec), "description": _ring_text(spec),
        "feasibility": rigs.rig_feasibility(problem, merged, len(cameras),
                                       f"the rings' {len(allposes)} possible stops")}
    return cameras, info


def _auto_steps(problem, spec=None):
    """--cameras auto on a turntable: the fewest stops per ring (even) whose plan reconstructs
    ``coverage_min`` of what the densest turntable tried reconstructs (not proven)."""
    import dataclasses
    s = problem.settings
    trials = [S for S in (3, 4, 6, 8, 9, 12, 16, 18, 24, 36)]
    results = {}

    def run(S):
        sub = dataclasses.replace(problem, settings=dataclasses.replace(
            s, stops=S, cameras_auto=False))
        rings, key, tables = yield from turntable_steps(sub, spec)
        results[S] = (rings, key, tables)
        return key

    top = yield from rigs.drive(run(trials[-1]), 0.0, 0.3)
    goal = math.ceil(s.coverage_min * top[1] - 1e-9)
    lo, hi = 0, len(trials) - 1          # bisection over the trials (coverage rises with S)
    while lo < hi:
        mid = (lo + hi) // 2
        key = yield from rigs.drive(run(trials[mid]), 0.3, 0.9)
        if key[1] >= goal:
            hi = mid
        else:
            lo = mid + 1
    S = trials[lo]
    rings, key, tables = results[S]
    spec = ring_spec_of(rings, tables)
    cameras = rigs.with_distance(problem, turntable_cameras(problem, spec), False)
    return cameras, {"rig": "turntable", "selection": "coordinate descent",
                     "rings": _rings_out(problem, spec), "description": _ring_text(spec),
                     "cameras_auto": {"coverage_min": s.coverage_min, "goal_targets": int(goal),
                                      "densest_tried": {"stops": trials[-1],
                                                        "reconstructed": int(top[1])},
                                      "stops": S, "proven": False},
                     "feasibility": rigs.rig_feasibility(problem, merged_table(results[S][2]),
                                                    len(cameras), "the rings' possible stops")}


def merged_table(tables):
    ts = [t.table for t in tables.values()]
    return rigs.PoseTable(np.concatenate([t.matrix_world for t in ts]),
                     np.concatenate([t.visible for t in ts]), None, ts[0].term_scale,
                     ts[0].model, sum(t.n_geometric for t in ts), sum(t.n_in_view for t in ts),
                     sum(t.rays for t in ts))


def _rings_out(problem, spec):
    r = problem.sphere.radius
    return [{"ring": k, "elevation_deg": e, "stops": S, "start_deg": a, "step_deg": 360.0 / S,
             "distance": r, "tripod_distance": r * math.cos(math.radians(e)),
             "height": r * math.sin(math.radians(e))} for k, (e, S, a) in enumerate(spec)]


def _ring_text(spec):
    return "; ".join(f"ring {k + 1}: {S} stops at {e:g} deg from {a:.4g} deg"
                     for k, (e, S, a) in enumerate(spec))
