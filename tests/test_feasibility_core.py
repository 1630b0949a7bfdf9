"""Fast tests of the feasibility step (core/feasibility.py) on hand-made visibility and on a small
problem built without Blender: the greedy networks, the coverage bound and the analysis of the
regions, every figure against a recount in loops (a reference greedy, angles by arccos); what it
tells the user: test_feasibility_advice_core.py."""
import math
import os
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from parisian_addon.core import feasibility as fe
from parisian_addon.core import visibility as vis

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import core_problem  # noqa: E402


def _angle(a, b):
    return math.degrees(math.acos(max(-1.0, min(1.0, float(np.dot(a, b))))))


def _greedy_ref(V, limit, dirs, needed=None, spacing=2.5):
    """The greedy network in plain loops: the direction (lowest index on ties) seeing most targets
    seen fewer than twice, never within ``spacing`` degrees (to 1e-5) of a chosen one."""
    D, T = V.shape
    needed = T if needed is None else needed
    counts = [0] * T
    chosen = []
    while len(chosen) < limit and sum(c >= 2 for c in counts) < needed:
        best, best_gain = None, 0
        for d in range(D):
            if any(_angle(dirs[d], dirs[c]) < spacing + 1e-5 for c in chosen):
                continue
            gain = sum(1 for t in range(T) if V[d, t] and counts[t] < 2)
            if gain > best_gain:
                best, best_gain = d, gain
        if best is None:
            break
        chosen.append(best)
        for t in range(T):
            counts[t] += int(V[best, t])
    return chosen, sum(c >= 2 for c in counts)


def _ring(n, el=0.0):
    az = np.radians(np.arange(n) * 360.0 / n)
    e = math.radians(el)
    return np.stack([np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.full(n, math.sin(e))], 1)


def test_direction_vectors_are_the_grid_angles():
    grid = vis.DirectionGrid(30.0, -30.0, 60.0)
    u = fe.direction_vectors(grid)
    az, el = grid.angles()
    assert u.shape == (len(az), 3)
    for i in range(len(az)):
        a, e = math.radians(az[i]), math.radians(el[i])
        assert u[i] == pytest.approx([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a),
                                      math.sin(e)], abs=1e-12)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("spacing", [0.0, 25.0, 70.0])
def test_greedy_network_against_a_loop_greedy(seed, spacing):
    rng = np.random.default_rng(seed)
    dirs = _ring(24, 10.0)
    V = rng.random((24, 30)) < 0.2
    for limit, needed in ((4, None), (30, None), (30, 10), (2, 30)):
        got = fe.greedy_network(V, limit, dirs, needed, spacing)
        want = _greedy_ref(V, limit, dirs, needed, spacing)
        assert (list(got[0]), got[1]) == want, (limit, needed)


def test_greedy_network_stops_when_no_direction_adds_a_target():
    V = np.zeros((4, 3), bool)
    V[0, :2] = V[1, :2] = True          # targets 0 and 1 seen twice, target 2 never
    chosen, twice = fe.greedy_network(V, 4, np.eye(4))
    assert chosen == [0, 1] and twice == 2
    # a target seen once still counts as a gain: the third direction is taken for it
    V[2, 2] = True
    assert fe.greedy_network(V, 4, np.eye(4)) == ([0, 1, 2], 2)
    # the limit stops it, and so does the number of targets needed
    assert fe.greedy_network(V, 1, np.eye(4)) == ([0], 0)
    assert fe.greedy_network(V, 4, np.eye(4), needed=2) == ([0, 1], 2)
    # two directions exactly the spacing apart: the second is not allowed
    dirs = _ring(4)                       # 90 degrees apart
    assert fe.greedy_network(V, 4, dirs, min_separation_deg=90.0) == ([0, 2], 0)
    assert fe.greedy_network(V, 4, dirs, min_separation_deg=89.0) == ([0, 1, 2], 2)


def test_padded_adds_the_farthest_directions_until_the_spacing_stops_it():
    dirs = _ring(12)                      # 30 degrees apart
    assert fe.padded([], dirs, 4, 10.0) == []
    assert fe.padded([0, 1], dirs, 2, 10.0) == [0, 1]
    # from direction 0: the opposite one (6), then the farthest from both (3 and 9: lowest first)
    out = fe.padded([0], dirs, 4, 10.0)
    assert out[:2] == [0, 6] and sorted(out[2:]) == [3, 9]
    out = fe.padded([0], dirs, 12, 10.0)
    assert sorted(out) == list(range(12))
    # a spacing of 89 degrees leaves room for 4 directions only (the fifth would be 60 away)
    out = fe.padded([0], dirs, 8, 89.0)
    assert out[:2] == [0, 6] and sorted(out[2:]) == [3, 9]
    assert fe.padded([0], dirs, 8, 90.0) == [0, 6]
    # exactly the spacing apart is too close (the engines' rule)
    assert fe.padded([0], dirs, 8, 180.0) == [0]
    assert fe.padded([0], dirs, 8, 179.0) == [0, 6]


def test_network_spacing_and_greedy_sequence_limit():
    grid = vis.DirectionGrid(30.0, 0.0, 60.0)
    assert fe.network_spacing(SimpleNamespace(min_camera_spacing_deg=2.5), grid) == 15.0
    assert fe.network_spacing(SimpleNamespace(min_camera_spacing_deg=20.0), grid) == 20.0
    D = len(grid.angles()[0])                                      # 36 directions
    # every direction sees a target of its own and its successor's: many cameras needed
    V = np.zeros((D, D), bool)
    V[np.arange(D), np.arange(D)] = V[np.arange(D), (np.arange(D) + 1) % D] = True
    s = SimpleNamespace(cameras=1, min_camera_spacing_deg=0.0)
    seq = fe.greedy_sequence(V, s, grid)
    dirs = fe.direction_vectors(grid)
    want, _ = _greedy_ref(V, 6 * 1 + 12, dirs, None, 15.0)
    assert seq == want and len(seq) == 18
    s = SimpleNamespace(cameras=3, min_camera_spacing_deg=0.0)
    want, twice = _greedy_ref(V, 30, dirs, None, 15.0)
    assert fe.greedy_sequence(V, s, grid) == want


def test_coverage_bound_first_step_and_cap():
    V = np.ones((4, 10), bool)
    # lambda = 1/4 everywhere: T / 2 + k * T / 4, capped at T
    assert fe.coverage_bound(V, 3, iterations=1) == 10.0
    assert fe.coverage_bound(V, 1, iterations=1) == pytest.approx(7.5)
    assert fe.coverage_bound(np.zeros((3, 0), bool), 2) == 0.0
    rng = np.random.default_rng(4)
    V = rng.random((8, 20)) < 0.3
    c = 0.25 * V.sum(axis=1)
    k = 3
    first = 0.5 * 20 + np.sort(c)[-k:].sum()
    assert fe.coverage_bound(V, k, iterations=1) == pytest.approx(min(first, 20.0), rel=1e-6)
    # more cameras than directions: every direction
    assert fe.coverage_bound(V, 50, iterations=1) == pytest.approx(min(10 + c.sum(), 20.0))


def test_coverage_bound_is_tight_on_disjoint_pairs():
    # direction pairs (2i, 2i+1) see 5 targets of their own: k = 2 j cameras reconstruct 5 j
    V = np.zeros((6, 15), bool)
    for i in range(3):
        V[2 * i:2 * i + 2, 5 * i:5 * i + 5] = True
    for k, best in ((2, 5), (4, 10), (6, 15)):
        b = fe.coverage_bound(V, k, lower=best)
        assert best - 1e-6 <= b <= best + 0.6, (k, b)
    b = fe.coverage_bound(V, 2)                   # without the greedy value as the target
    assert 5 - 1e-6 <= b <= 7.6


def _regions_ref(problem):
    """The per-region capture entries of ``analyse``, recounted with the loop greedy."""
    s, db = problem.settings, problem.database
    dirs = fe.direction_vectors(db.grid)
    sep = max(0.5 * db.grid.step_deg, s.min_camera_spacing_deg)
    valid = ~problem.excluded
    twice = db.visible[problem.greedy_directions[:s.cameras]].sum(axis=0) >= 2
    out = []
    for r in range(s.regions):
        m = valid & (problem.target_region == r)
        n_t = int(np.sum(problem.target_region == r))
        if not m.any():
            out.append((n_t, False, False, None, False))
            continue
        need = max(1, math.ceil(s.capture_fraction * m.sum() - 1e-9))
        V = db.visible[:, m]
        _, sub = _greedy_ref(V, s.subnet_size, dirs, need, sep)
        full, got = _greedy_ref(V, 4 * s.cameras + 8, dirs, need, sep)
        together = int(twice[m].sum()) >= need
        alone = int((V[full[:s.cameras]].sum(axis=0) >= 2).sum()) >= need
        out.append((n_t, sub >= need, alone or together, len(full) if got >= need else None,
                    together))
    return out


@pytest.mark.parametrize("kw", [dict(), dict(cameras=3), dict(cameras=6, capture_fraction=0.6),
                                dict(elevation_min=50.0, elevation_max=80.0, cameras=3),
                                dict(min_camera_spacing_deg=35.0)])
def test_analyse_against_a_recount(kw):
    p = core_problem.small_problem(**kw)
    f, s, db = p.feasibility, p.settings, p.database
    valid = ~p.excluded
    regions = f["regions"]
    want = _regions_ref(p)
    assert [(g["n_targets"], g["capturable_by_subnetwork"], g["capturable_by_network"],
             g["greedy_cameras"], g["captured_by_greedy_network"]) for g in regions] == want
    for r, g in enumerate(regions):
        in_r = p.target_region == r
        assert g["index"] == r
        assert g["n_excluded"] == int(np.sum(in_r & p.excluded))
        assert g["excluded_by_reason"] == {k: int(np.sum(in_r & (p.exclusion_reasons == k)))
                                           for k in fe.REASONS
                                           if np.sum(in_r & (p.exclusion_reasons == k))}
    assert f["regions_captured_by_greedy_network"] == sum(w[4] for w in want)
    # the greedy sequence and its first M cameras
    dirs = fe.direction_vectors(db.grid)
    sep = max(0.5 * db.grid.step_deg, s.min_camera_spacing_deg)
    seq, got = _greedy_ref(db.visible[:, valid], 6 * s.cameras + 12, dirs, None, sep)
    assert p.greedy_directions == seq
    n_valid = int(valid.sum())
    assert f["greedy_cameras_for_all_targets"] == (len(seq) if got >= n_valid else None)
    gaz, gel = db.grid.angles()
    assert f["greedy_network"] == {"azimuth_deg": list(gaz[seq[:s.cameras]]),
                                   "elevation_deg": list(gel[seq[:s.cameras]])}
    twice_m = int(((db.visible[seq[:s.cameras]].sum(axis=0) >= 2) & valid).sum())
    b = f["coverage_bound"]
    assert b["cameras"] == s.cameras and b["greedy_targets"] == twice_m
    bound = fe.coverage_bound(db.visible[:, valid], s.cameras, lower=twice_m)
    assert b["targets"] == math.floor(bound + 1e-6)
    assert twice_m <= b["targets"] <= n_valid
    assert b["share"] == pytest.approx(b["targets"] / n_valid)
    assert f"no network of {s.cameras} cameras" in b["note"] and f"the {n_valid} " in b["note"]
    total = {k: int(np.sum(p.exclusion_reasons == k)) for k in fe.REASONS}
    assert f["excluded_by_reason"] == {k: v for k, v in total.items() if v}
    # a leftover region needs exactly one region missed, holding exactly the targets missed
    missed = valid & ~(db.visible[seq[:s.cameras]].sum(axis=0) >= 2)
    missed_regions = [r for r, w in enumerate(want) if w[0] - regions[r]["n_excluded"] > 0
                      and not w[4]]
    leftover = missed_regions[0] if len(missed_regions) == 1 and missed.any() and np.array_equal(
        valid & (p.target_region == missed_regions[0]), missed) else None
    assert f["leftover_region"] == leftover
    assert [g["leftover"] for g in regions] == [r == leftover for r in range(s.regions)]
    assert f["note"].startswith("capture tests are greedy")
    assert ("holds every target" in f["note"]) == (leftover is not None)
    assert f["suggestions"] == fe.suggestions(
        p, p.exclusion_reasons, regions, f["greedy_cameras_for_all_targets"],
        bound / n_valid, None if f["greedy_cameras_for_all_targets"] else (len(seq),
                                                                          n_valid - got))


def test_analyse_names_the_leftover_region():
    """A plan whose greedy network of M cameras misses the targets of one region only, all of
    them: that region is the leftover one, and the note says so."""
    kw = dict(cameras=3, min_targets=10, max_targets=500)     # a target per face
    base = core_problem.small_problem(**kw)
    valid = ~base.excluded
    twice = base.database.visible[base.greedy_directions[:3]].sum(axis=0) >= 2
    # regions: 0 = what the greedy network reconstructs, 1 = what it misses
    mesh = core_problem.box_mesh()
    region = np.zeros(len(mesh.polygons), np.int64)
    missed_faces = base.target_faces[valid & ~twice]
    region[missed_faces] = 1
    mesh.face_region = region
    p = core_problem.small_problem(mesh, regions=2, **kw)
    assert np.array_equal(p.target_faces, base.target_faces)
    f = p.feasibility
    assert f["leftover_region"] == 1
    assert [g["leftover"] for g in f["regions"]] == [False, True]
    assert "region 1 holds every target that network leaves out" in f["note"]
    lines = fe.warning_lines(f)
    n1 = f["regions"][1]["n_targets"] - f["regions"][1]["n_excluded"]
    assert lines[0] == (f"warning: region 1 holds the {n1} targets that the greedy network of "
                        f"this many cameras leaves out (automatic tagging keeps them apart so "
                        f"that the other regions can be captured together)")


def test_spread_enough_input_types_and_small_spacings():
    dirs = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0],
                     [math.cos(math.radians(0.3)), math.sin(math.radians(0.3)), 0]])
    V = np.array([[1, 1, 0, 1], [1, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 1]])   # int 0/1
    # target 0: two identical directions (the pole of a grid): seen twice, no spread needed at
    # spacing 0; target 1: 90 degrees; target 2: one direction; target 3: 0.3 degrees apart
    assert fe.spread_enough(V, dirs, 0.0).tolist() == [True, True, False, True]
    assert fe.spread_enough(V.astype(bool), dirs, 0.0).tolist() == [True, True, False, True]
    assert fe.spread_enough(V, dirs, 0.5).tolist() == [False, True, False, False]
    assert fe.spread_enough(V, dirs, 0.2).tolist() == [False, True, False, True]


def test_greedy_network_default_spacing_is_2_5_degrees():
    a = np.radians([0.0, 3.0])
    dirs = np.stack([np.cos(a), np.sin(a), np.zeros(2)], axis=1)
    V = np.ones((2, 1), bool)
    assert fe.greedy_network(V, 2, dirs) == ([0, 1], 1)
    assert fe.greedy_network(V, 2, dirs, min_separation_deg=3.5) == ([0], 0)


def _bound_ref(V, cameras, lower=0.0, iterations=fe.BOUND_ITERATIONS):
    """The Lagrangian bound step by step in plain loops, from its description: lambda = 1/4,
    value = sum_t max(0, 1 - 2 lambda_t) + the k largest c_d; Polyak steps theta (value - lower)
    / |g|^2 (at least 1e-3 above lower) on the subgradient g_t = (times the k best directions see
    t) - 2 [lambda_t < 1/2], lambda clipped to [0, 1/2]; theta halves after 10 steps without an
    improvement of 1e-6; it stops when g = 0 or the best value is within 1e-3 of ``lower``."""
    V = np.asarray(V, np.float32)
    D, T = V.shape
    k = min(cameras, D)
    lam = [np.float32(0.25)] * T
    best, theta, stall = math.inf, 1.0, 0
    for _ in range(iterations):
        c = [sum(float(V[d, t]) * float(lam[t]) for t in range(T)) for d in range(D)]
        c32 = np.array(c, np.float32)
        top = list(np.argpartition(-c32, k - 1)[:k])
        value = sum(max(0.0, 1.0 - 2.0 * float(l)) for l in lam) + sum(float(c32[d]) for d in top)
        if value < best - 1e-6:
            best, stall = value, 0
        else:
            stall += 1
            if stall >= 10:
                theta, stall = theta / 2.0, 0
        g = [sum(float(V[d, t]) for d in top) - (2.0 if lam[t] < 0.5 else 0.0) for t in range(T)]
        norm = sum(x * x for x in g)
        if norm == 0.0 or best - lower < 1e-3:
            break
        step = theta * max(value - lower, 1e-3) / norm
        lam = [np.float32(min(0.5, max(0.0, float(l) - step * x))) for l, x in zip(lam, g)]
    return min(best, float(T))


@pytest.mark.parametrize("seed,k,lower", [(0, 3, 0.0), (1, 2, 4.0), (2, 4, 0.0), (3, 1, 0.0)])
def test_coverage_bound_follows_its_subgradient_steps(seed, k, lower):
    rng = np.random.default_rng(seed)
    V = rng.random((7, 12)) < 0.35
    for iterations in (1, 2, 5, 30):
        assert fe.coverage_bound(V, k, lower, iterations) == pytest.approx(
            _bound_ref(V, k, lower, iterations), rel=1e-4, abs=1e-4), iterations
    assert fe.coverage_bound(V, k, lower) == pytest.approx(_bound_ref(V, k, lower), rel=1e-4,
                                                          abs=1e-4)


def test_coverage_bound_of_one_target():
    V = np.array([[True], [True], [False]])
    assert fe.coverage_bound(V, 2) == pytest.approx(1.0)
    assert fe.coverage_bound(V, 1) == pytest.approx(0.5, abs=0.01)


def _hand_problem(V, region, excluded, greedy, normals_z=None, **settings):
    """A problem for ``analyse`` made by hand: visibility V (24 directions of a 30-degree grid
    at elevations 0 and 30, T), regions, exclusions, the greedy sequence."""
    s = dict(cameras=2, subnet_size=2, regions=int(max(region)) + 1, capture_fraction=1.0,
             min_camera_spacing_deg=2.5, max_incidence=60.0, elevation_min=0.0,
             elevation_max=30.0)
    s.update(settings)
    grid = vis.DirectionGrid(30.0, 0.0, 30.0)
    V = np.asarray(V, bool)
    T = V.shape[1]
    z = np.zeros(T) if normals_z is None else np.asarray(normals_z, float)
    excluded = np.asarray(excluded, bool)
    reasons = np.full(T, None, object)
    reasons[excluded] = "occluded"
    return SimpleNamespace(settings=SimpleNamespace(**s),
                           database=SimpleNamespace(grid=grid, visible=V),
                           exclusion_reasons=reasons, excluded=excluded, greedy_directions=greedy,
                           target_region=np.asarray(region),
                           n=np.stack([np.sqrt(1 - z ** 2), np.zeros(T), z], axis=1),
                           X=np.zeros((T, 3)))


def test_analyse_the_camera_limits_of_the_region_networks():
    """M = 2: a region's greedy network may have 4 M + 8 = 16 cameras. Region 0 needs 16
    (8 targets, each seen by its own two directions), region 1 needs 17 (one more target seen
    by one of those directions and a new one)."""
    V = np.zeros((24, 17), bool)
    for i in range(8):
        V[2 * i:2 * i + 2, i] = True
        V[2 * i:2 * i + 2, 8 + i] = True
    V[[0, 16], 16] = True
    region = [0] * 8 + [1] * 9
    p = _hand_problem(V, region, np.zeros(17, bool), list(range(17)))
    f = fe.analyse(p)
    assert [g["greedy_cameras"] for g in f["regions"]] == [16, None]
    assert [(w[3]) for w in _regions_ref(p)] == [16, None]
    assert f["greedy_cameras_for_all_targets"] == 17
    # a capture fraction: the greedy network stops at the share needed
    p = _hand_problem(V, region, np.zeros(17, bool), list(range(17)), capture_fraction=0.25)
    f = fe.analyse(p)
    assert [g["greedy_cameras"] for g in f["regions"]] == [4, 6]     # 2 targets, 3 targets
    assert [w[3] for w in _regions_ref(p)] == [4, 6]


def test_analyse_a_leftover_region_of_one_target_and_a_region_all_excluded():
    # region 0: targets 0-3 seen by directions 0 and 1 (30 degrees apart); region 1: target 4,
    # seen by directions 5 and 9; region 2: targets 5 and 6, excluded (seen by nothing)
    V = np.zeros((24, 7), bool)
    V[[0, 1], :4] = True
    V[[5, 9], 4] = True
    region = [0, 0, 0, 0, 1, 2, 2]
    excluded = [False] * 5 + [True, True]
    p = _hand_problem(V, region, excluded, [0, 1, 5, 9], min_camera_spacing_deg=40.0)
    f = fe.analyse(p)
    r0, r1, r2 = f["regions"]
    # directions 0 and 1 are closer than the spacing: no subnetwork, but the network captures it
    assert (r0["capturable_by_subnetwork"], r0["capturable_by_network"],
            r0["captured_by_greedy_network"]) == (False, True, True)
    assert (r1["capturable_by_subnetwork"], r1["capturable_by_network"],
            r1["captured_by_greedy_network"], r1["greedy_cameras"]) == (True, True, False, 2)
    assert r2 == {"index": 2, "n_targets": 2, "n_excluded": 2,
                  "excluded_by_reason": {"occluded": 2}, "capturable_by_subnetwork": False,
                  "capturable_by_network": False, "greedy_cameras": None,
                  "captured_by_greedy_network": False, "leftover": False}
    assert f["leftover_region"] == 1 and r1["leftover"] and not r0["leftover"]
    assert f["greedy_cameras_for_all_targets"] == 4
    assert f["excluded_by_reason"] == {"occluded": 2}
    assert f["note"] == (
        "capture tests are greedy: 'capturable' is certain, a failure means no network was "
        "found; greedy camera counts are upper bounds; captured_by_greedy_network: captured "
        "together by the greedy network of M cameras (greedy_network, degrees, completed to M "
        "by farthest points when it stops early, is a start of the refinement); region 1 holds "
        "every target that network leaves out")
    b = fe.coverage_bound(V[:, :5], 2, lower=4)
    assert f["suggestions"] == [
        {"text": "2 targets are occluded from every allowed direction but one: they cannot be "
                 "reconstructed from this sphere (a smaller radius, another centre, or removing "
                 "occluders may help)"},
        {"text": f"use more cameras: a greedy network of 4 reconstructs every region (2 now; no "
                 f"network of 2 reconstructs more than {100 * b / 5:.1f}% of the targets)",
         "setting": "cameras", "value": 4},
        {"text": "regions 0 need more than one subnetwork of 2: use more regions (R) or larger "
                 "subnetworks (N)", "setting": "regions", "value": 4}]
    assert f["coverage_bound"]["greedy_targets"] == 4
    assert f["coverage_bound"]["note"] == (
        "no network of 2 cameras reconstructs more of the 5 reconstructable targets (a "
        "Lagrangian bound); the greedy network reconstructs greedy_targets")
    # without the spacing: region 0 is captured by a subnetwork too
    p = _hand_problem(V, region, excluded, [0, 1, 5, 9])
    assert fe.analyse(p)["regions"][0]["capturable_by_subnetwork"]
    f_none = fe.analyse(_hand_problem(V, [0, 0, 0, 0, 0, 1, 1], excluded, [0, 1, 5, 9]))
    assert f_none["leftover_region"] is None and f_none["note"].endswith("refinement)")


def test_analyse_of_a_greedy_network_that_stalls():
    # targets 0-3 seen by direction pairs, target 4 by one direction only: the greedy sequence
    # of 5 cameras leaves it, and no region is capturable (region 0 holds it)
    V = np.zeros((24, 5), bool)
    V[[0, 1], 0:2] = True
    V[[2, 3], 2:4] = True
    V[4, 4] = True
    p = _hand_problem(V, [0] * 5, np.zeros(5, bool), [0, 1, 2, 3, 4])
    f = fe.analyse(p)
    assert f["greedy_cameras_for_all_targets"] is None
    assert f["regions"][0]["greedy_cameras"] is None
    b = fe.coverage_bound(V, 2, lower=2)
    assert f["suggestions"] == [{
        "text": f"use more cameras: a greedy network of 6 reconstructs all but 1 of the targets "
                f"(2 now; no network of 2 reconstructs more than {100 * b / 5:.1f}% of the "
                f"targets)", "setting": "cameras", "value": 6}]


def test_analyse_with_every_target_excluded():
    V = np.zeros((24, 3), bool)
    V[0, 0] = True
    p = _hand_problem(V, [0, 0, 0], np.ones(3, bool), [])
    f = fe.analyse(p)
    assert f["coverage_bound"]["share"] is None and f["coverage_bound"]["targets"] == 0
    assert f["greedy_cameras_for_all_targets"] == 0 and f["leftover_region"] is None
    assert f["suggestions"] == [{"text": "3 targets are occluded from every allowed direction "
                                         "but one: they cannot be reconstructed from this sphere "
                                         "(a smaller radius, another centre, or removing "
                                         "occluders may help)"}]
