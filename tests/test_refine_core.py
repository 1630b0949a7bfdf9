"""Fast tests of the refinement (core/refine.py) on a small problem built without Blender
(tests/core_problem.py): the exact terms against the report's fresh evaluation, the screened and
bounded moves against a full evaluation of every candidate, the climbs against their own
definition (no single move left that improves the key), the kicks and the polish against the
spacing, the band and the start."""
import math
import os
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from parisian_addon.core import planner, refine, report
from parisian_addon.core.engines import Network
from parisian_addon.core.network_cameras import cameras_from_network

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import core_problem  # noqa: E402

_run = core_problem.run_collecting


@pytest.fixture(scope="module")
def problem():
    return core_problem.small_problem()


def _angle(u, v):
    return math.degrees(math.acos(max(-1.0, min(1.0, float(np.dot(u, v))))))


def _violations(az, el, spacing):
    u = refine._units(az, el)
    return sum(1 for i in range(len(u)) for j in range(i + 1, len(u))
               if _angle(u[i], u[j]) < spacing + 1e-9)


def test_units_and_better():
    u = refine._units([0.0, 90.0, 45.0], [0.0, 0.0, 90.0])
    assert u == pytest.approx(np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1.0]]), abs=1e-12)
    assert refine._better((0, 1.0 + 2e-9), (0, 1.0)) and not refine._better((0, 1.0 + 5e-10),
                                                                            (0, 1.0))
    assert not refine._better((0, 1.0), (0, 1.0))
    assert refine._better((0, 0.5), (-1, 9.0)) and not refine._better((-1, 9.0), (0, 0.5))
    assert refine._better((-1, 0.5), (-2, 9.0))


def test_worst_targets_first_the_unreconstructed():
    f1 = np.array([1.0, np.inf, 3.0, 2.0, np.inf, 0.5], np.float32)
    assert refine._worst(f1).tolist() == [1, 4, 2, 3, 0, 5]
    big = np.arange(50, dtype=np.float32)
    assert refine._worst(big).tolist() == list(range(49, 17, -1))      # 32 of them


def test_exact_terms_match_the_report(problem):
    p = problem
    ex = refine._Exact(p)
    net = planner.greedy_start(p)[0]
    cams = cameras_from_network(p, net)
    ev = report.evaluate_cameras(p, cams)
    sums, counts = 0, 0
    for j, (a, e) in enumerate(zip(net.azimuth_deg, net.elevation_deg)):
        t, m = ex.camera(a, e)
        assert np.array_equal(m, ev["mask"][:, j])
        sums, counts = sums + t, counts + m.astype(int)
        # at a few targets, and from pairs computed before
        idx = np.array([3, 0, 17])
        t2, m2 = ex.camera(None, None, ex.pairs(a, e), idx)
        assert np.array_equal(m2, m[idx]) and t2 == pytest.approx(t[idx])
    assert sums == pytest.approx(ev["sums"], rel=1e-9)
    assert np.array_equal(counts, ev["counts"])
    assert ex.rays > 0
    key = refine.exact_key(p, net.azimuth_deg, net.elevation_deg, 2.5)
    assert key[0] == -_violations(net.azimuth_deg, net.elevation_deg, 2.5) == 0
    assert ex.fitness(sums, counts) == key[1]
    # the graded fitness of exact f1: with every region captured it is the report's fitness
    q = core_problem.small_problem(cameras=12, min_targets=10, max_targets=500)
    net12 = planner.greedy_start(q)[0]
    ev12 = report.evaluate_cameras(q, cameras_from_network(q, net12))
    regions, glob = report.region_fitness(q, np.where(q.excluded, np.inf, ev12["f1"]))
    assert all(g["captured"] for g in regions if g["n_targets"])
    assert refine.exact_key(q, net12.azimuth_deg, net12.elevation_deg, 2.5)[1] == \
        pytest.approx(glob, rel=1e-6)
    # two cameras 10 degrees apart break a spacing of 20: one violation
    az = np.r_[net.azimuth_deg[:-1], net.azimuth_deg[0] + 10.0]
    el = np.r_[net.elevation_deg[:-1], net.elevation_deg[0]]
    assert refine.exact_key(p, az, el, 20.0)[0] == -_violations(az, el, 20.0) <= -1


def test_exact_bound_is_never_below_the_exact_fitness(problem):
    p = problem
    ex = refine._Exact(p)
    net = planner.greedy_start(p)[0]
    parts = [ex.camera(a, e) for a, e in zip(net.azimuth_deg, net.elevation_deg)]
    sums = sum(t for t, _ in parts)
    counts = sum(m.astype(np.int64) for _, m in parts)
    for j in range(len(parts)):
        base_s, base_c = sums - parts[j][0], counts - parts[j][1]
        for da in (-20.0, 0.0, 35.0):
            pairs = ex.pairs(net.azimuth_deg[j] + da, net.elevation_deg[j])
            t, m = ex.camera(None, None, pairs)
            f = ex.fitness(base_s + t, base_c + m)
            b = ex.bound(base_s, base_c, pairs)
            if f > p.evaluator.floor:                      # a complete network
                assert b >= f * (1 - 1e-9)
            assert b > 0


def _base(p, dirs, j):
    ev = p.evaluator
    acc, cnt = ev.sums(np.asarray(dirs)[None])
    base_acc = acc[0] - ev.terms[dirs[j]]
    base_cnt = cnt[0] - ev.counts[dirs[j]]
    base_f1 = ev.f1_from_sums(base_acc[None], base_cnt[None])[0]
    return base_acc, base_cnt, base_f1


def _dirs(p):
    net = planner.greedy_start(p)[0]
    return p.database.grid.nearest(net.azimuth_deg, net.elevation_deg)


def test_few_targets_are_the_full_evaluation_at_those_targets(problem):
    p, ev = problem, problem.evaluator
    dirs = _dirs(p)
    base_acc, base_cnt, base_f1 = _base(p, dirs, 2)
    targets = np.array([5, 1, 40, 22])
    cand = np.array([0, 7, 30, 13])
    f, c = refine._few_targets(ev, cand, targets, base_acc, base_cnt)
    for i, d in enumerate(cand):
        full_acc = base_acc + ev.terms[d]
        full_cnt = base_cnt + ev.counts[d]
        want = ev.f1_from_sums(full_acc[None], full_cnt[None])[0][targets]
        assert c[i].tolist() == full_cnt[targets].tolist()
        assert f[i] == pytest.approx(want, rel=1e-5)
    few = refine._FewTargets(ev, np.array([30, 0, 13, 7, 0, 44]), targets, base_acc, base_cnt)
    assert few.table is None
    f2, c2 = few(np.array([13, 30]))
    assert few.pool.tolist() == [0, 7, 13, 30, 44]
    assert f2 == pytest.approx(f[[3, 2]]) and np.array_equal(c2, c[[3, 2]])
    assert ev.n_targets == len(p.X) - int(p.excluded.sum())


def test_relocations_are_the_best_screened_directions_that_keep_the_spacing(problem):
    p, ev = problem, problem.evaluator
    grid = p.database.grid
    units = refine._units(*grid.angles())
    na = grid.n_azimuth
    row, col = np.divmod(np.arange(na * grid.n_elevation), na)
    coarse = np.nonzero((row % 2 == 0) & (col % 2 == 0))[0]
    dirs = _dirs(p)
    for j, spacing in ((0, 2.5), (4, 40.0)):
        base_acc, base_cnt, base_f1 = _base(p, dirs, j)
        worst = refine._worst(base_f1)
        cos_sep = math.cos(math.radians(spacing))
        got = refine._relocations(ev, units, coarse, dirs, j, base_acc, base_cnt, worst, cos_sep)
        others = [d for k, d in enumerate(dirs) if k != j]
        ok = [d for d in coarse if all(_angle(units[d], units[o]) > spacing for o in others)]
        scored = []
        for d in ok:
            f, c = refine._few_targets(ev, np.array([d]), worst, base_acc, base_cnt)
            scored.append((-(int((c[0] >= 2).sum())), float(f[0].max()), d))
        # lexsort: by twice-seen count (more first), then the largest worst f1 (smaller first),
        # ties in the order of ``coarse``
        want = [d for _, _, d in sorted(scored, key=lambda s: (s[0], s[1]))][:refine.RELOCATE_TOP]
        assert got.tolist() == want
        assert len(got) == min(refine.RELOCATE_TOP, len(ok))
    empty = SimpleNamespace(n_targets=0)
    assert refine._relocations(empty, units, coarse, dirs, 0, None, None, None, 1.0).tolist() == []


def test_move_bounds_are_bounds_and_recount(problem):
    p, ev = problem, problem.evaluator
    dirs = _dirs(p)
    for j in range(len(dirs)):
        base_acc, base_cnt, base_f1 = _base(p, dirs, j)
        worst = refine._worst(base_f1)
        cand = np.arange(ev.counts.shape[0])
        b = refine._move_bounds(ev, cand, base_acc, base_cnt, base_f1, worst)
        full = ev.evaluate_sums(base_acc[None] + ev.terms[cand],
                                base_cnt[None] + ev.counts[cand], True, True)
        complete = full.fitness > ev.floor
        assert np.all(b[complete] >= full.fitness[complete] * (1 - 1e-6))
        # the formula, candidate by candidate
        f_w, _ = refine._few_targets(ev, cand, worst, base_acc, base_cnt)
        for i, d in enumerate(cand[:12]):
            seen = ev.counts[d] > 0
            kept = [float(x) for x, s in zip(base_f1, seen) if not s and np.isfinite(x)]
            lower = max(kept + [float(x) for x in f_w[i] if np.isfinite(x)] + [0.0])
            twice = int(((base_cnt + ev.counts[d]) >= 2).sum())
            assert b[i] == (pytest.approx(twice / lower, rel=1e-5) if lower > 0 else np.inf)


@pytest.mark.parametrize("spacing,j", [(2.5, 0), (40.0, 3), (2.5, 8)])
def test_best_move_is_the_move_a_full_evaluation_picks(problem, spacing, j):
    p, ev = problem, problem.evaluator
    units = refine._units(*p.database.grid.angles())
    dirs = _dirs(p)
    base_acc, base_cnt, base_f1 = _base(p, dirs, j)
    worst = refine._worst(base_f1)
    cand = np.array([d for d in range(len(units)) if d != dirs[j]])
    nets = np.repeat(dirs[None], len(cand), axis=0)
    nets[:, j] = cand
    from parisian_addon.core.engines import spacing_violations
    viol = -spacing_violations(units[nets], spacing)
    f = ev.evaluate_sums(base_acc[None] + ev.terms[cand], base_cnt[None] + ev.counts[cand],
                         True, True).fitness
    want = max(((int(v), float(x)), int(c)) for v, x, c in zip(viol, f, cand))
    acc, cnt = ev.sums(dirs[None])
    cur_f = float(ev.evaluate_sums(acc, cnt, True, True).fitness[0])
    current = (-int(spacing_violations(units[dirs][None], spacing)[0]), cur_f)
    for chunk in (1, 8):
        key, c = refine._best_move(ev, cand, viol, base_acc, base_cnt, base_f1, worst, current,
                                   chunk=chunk)
        if refine._better(want[0], current):
            assert (key, c) == want or (key[0] == want[0][0] and key[1] == pytest.approx(
                want[0][1]) and c == want[1])
        else:   # nothing beats the network: whatever is returned is not accepted
            assert key is None or not refine._better(key, current)
    # an incomplete network: every candidate evaluated, the best returned
    low = (current[0], 0.0)
    key, c = refine._best_move(ev, cand, viol, base_acc, base_cnt, base_f1, worst, low)
    assert key == (want[0][0], pytest.approx(want[0][1])) and c == want[1]


def _climb(p, dirs, spacing, reach=refine.GRID_REACH):
    steps = refine._grid_climb(p, np.asarray(dirs), spacing, 0.2, 0.5, reach)
    fr = []
    try:
        while True:
            fr.append(next(steps))
    except StopIteration as stop:
        out, key = stop.value
    return out, key, fr


def test_grid_climb_ends_where_no_local_move_improves(problem):
    p, ev = problem, problem.evaluator
    grid = p.database.grid
    units = refine._units(*grid.angles())
    from parisian_addon.core.engines import spacing_violations
    start = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8])                 # crowded on one ring
    for spacing in (2.5, 35.0):
        out, key, fr = _climb(p, start, spacing, reach=1)
        assert all(0.2 <= a <= b <= 0.7 for a, b in zip(fr, fr[1:]))
        acc, cnt = ev.sums(out[None])
        f = float(ev.evaluate_sums(acc, cnt, True, True).fitness[0])
        assert key == (-int(spacing_violations(units[out][None], spacing)[0]), pytest.approx(f))
        acc0, cnt0 = ev.sums(start[None])
        key0 = (-int(spacing_violations(units[start][None], spacing)[0]),
                float(ev.evaluate_sums(acc0, cnt0, True, True).fitness[0]))
        assert refine._better(key, key0)
        # no camera has a move within one grid step that beats the key
        na, ne = grid.n_azimuth, grid.n_elevation
        for j in range(len(out)):
            ie, ia = divmod(int(out[j]), na)
            for de in (-1, 0, 1):
                for da in (-1, 0, 1):
                    d = min(max(ie + de, 0), ne - 1) * na + (ia + da) % na
                    trial = out.copy()
                    trial[j] = d
                    a2, c2 = ev.sums(trial[None])
                    k2 = (-int(spacing_violations(units[trial][None], spacing)[0]),
                          float(ev.evaluate_sums(a2, c2, True, True).fitness[0]))
                    assert not refine._better(k2, key), (spacing, j, d)


def test_kicked_moves_cameras_to_free_directions(problem):
    p = problem
    units = refine._units(*p.database.grid.angles())
    dirs = _dirs(p)
    for n_move, spacing in ((1, 2.5), (2, 40.0), (20, 0.0)):
        rng = np.random.default_rng(n_move)
        out = refine._kicked(rng, dirs, units, spacing, n_move)
        moved = np.nonzero(out != dirs)[0]
        assert len(moved) == min(n_move, len(dirs))
        for j in moved:
            others = np.delete(out, j) if spacing > 0 else []
            for o in others:
                if o in np.delete(dirs, j):
                    assert _angle(units[out[j]], units[o]) > spacing
        assert np.array_equal(dirs, _dirs(p))                      # not changed in place
    # no free direction: the camera stays
    crowd = np.arange(len(units))[:5]
    out = refine._kicked(np.random.default_rng(0), crowd, units[:5], 89.0, 1)
    assert np.array_equal(out, crowd)


def test_kicks_never_lose_the_best_key(problem):
    p = problem
    dirs = np.array([0, 1, 2, 3, 4, 5, 6, 7, 8])
    ev = p.evaluator
    acc, cnt = ev.sums(dirs[None])
    key = (0, float(ev.evaluate_sums(acc, cnt, True, True).fitness[0]))
    gen = refine._kicks(p, dirs, key, 2.5, np.random.default_rng(0), 0, 0.1, 0.2, 1)
    try:
        next(gen)
        raise AssertionError("no kick, no step")
    except StopIteration as stop:
        out, k = stop.value
    assert np.array_equal(out, dirs) and k == key
    gen = refine._kicks(p, dirs, key, 2.5, np.random.default_rng(0), 2, 0.1, 0.2, 1)
    fr = []
    try:
        while True:
            fr.append(next(gen))
    except StopIteration as stop:
        out, k = stop.value
    assert fr and all(0.1 <= a <= b <= 0.3 + 1e-12 for a, b in zip(fr, fr[1:]))
    assert refine._better(k, key)
    a2, c2 = ev.sums(np.asarray(out)[None])
    assert k[1] == pytest.approx(float(ev.evaluate_sums(a2, c2, True, True).fitness[0]))


def test_polish_never_worse_and_inside_the_band(problem):
    p = problem
    net = planner.greedy_start(p)[0]
    start = refine.exact_key(p, net.azimuth_deg, net.elevation_deg, 2.5)
    (az, el, key), fr = _run(refine._polish(p, net.azimuth_deg, net.elevation_deg, 2.5, 0.5,
                                            0.5))
    assert all(0.5 <= a <= b <= 1.0 + 1e-12 for a, b in zip(fr, fr[1:])) and fr[-1] == 1.0
    assert not refine._better(start, key)
    again = refine.exact_key(p, az, el, 2.5)
    assert key[0] == again[0] and key[1] == pytest.approx(again[1], rel=1e-12)
    assert np.all((el >= 0.0) & (el <= 80.0)) and np.all((az >= 0) & (az < 360))
    # the moves are multiples of the steps tried: a sixteenth of the 30-degree grid in elevation
    assert np.allclose(np.round((el - net.elevation_deg) / (30.0 / 16)),
                       (el - net.elevation_deg) / (30.0 / 16), atol=1e-9)


def test_refine_steps_end_to_end(problem):
    p = problem
    s = p.settings
    start = planner.greedy_start(p)[0]
    (net, fr) = _run(refine.refine_steps(p, start, s))
    assert fr[-1] == 1.0 and all(0.0 <= a <= b <= 1.0 for a, b in zip(fr, fr[1:]))
    k0 = refine.exact_key(p, start.azimuth_deg, start.elevation_deg, s.min_camera_spacing_deg)
    k1 = refine.exact_key(p, net.azimuth_deg, net.elevation_deg, s.min_camera_spacing_deg)
    assert net.fitness == k1[1] and not refine._better(k0, k1)
    assert net.subnetwork.tolist() == start.subnetwork.tolist()
    # a start closer than the spacing is repaired first
    bad = Network(np.r_[start.azimuth_deg[:-1], start.azimuth_deg[0] + 5.0],
                  np.r_[start.elevation_deg[:-1], start.elevation_deg[0]],
                  np.arange(9) // 3, 0.0)
    spaced = SimpleNamespace(min_camera_spacing_deg=20.0, refine_kicks=0, seed=3)
    (net2, _) = _run(refine.refine_steps(p, bad, spaced))
    assert _violations(net2.azimuth_deg, net2.elevation_deg, 20.0) == 0
    # the best of several starts is climbed and kicked; its subnetworks are kept
    other = Network(start.azimuth_deg, start.elevation_deg, np.array([2, 2, 2, 1, 1, 1, 0, 0, 0]),
                    0.0)
    crowded = Network(np.arange(9) * 30.0, np.zeros(9), np.zeros(9, int), 0.0)
    (net3, _) = _run(refine.refine_steps(p, crowded, SimpleNamespace(
        min_camera_spacing_deg=2.5, refine_kicks=1), candidates=[crowded, other]))
    assert net3.subnetwork.tolist() == other.subnetwork.tolist()
    assert refine._better(refine.exact_key(p, net3.azimuth_deg, net3.elevation_deg, 2.5),
                          refine.exact_key(p, crowded.azimuth_deg, crowded.elevation_deg, 2.5))


def test_with_a_spec_the_exact_fitness_ranks_the_targets_within_it():
    """Automatic regions and a spec: the refinement's exact fitness of a network is the graded
    value of the targets within the spec (sigma total from the report's own covariances of the
    same cameras, recounted here), then their number / the worst f1 among them; the planner
    puts the spec into the scene's unit (mm_per_unit 10: a centimetre scene)."""
    from parisian_addon.core.fitness import GUARD
    mesh = core_problem.box_mesh(regions=False)
    free = planner.prepare(mesh, core_problem.small_settings(), mm_per_unit=10.0)
    net = planner.greedy_start(free)[0]
    cams = cameras_from_network(free, net)
    ev = report.evaluate_cameras(free, cams)
    valid = ~free.excluded
    Q = ev["covariances"][valid]
    ok = np.isfinite(ev["f1"][valid])
    sigma_mm = np.sqrt(np.trace(np.nan_to_num(Q, nan=np.inf), axis1=1, axis2=2)) * 10.0
    spec_mm = float(np.percentile(sigma_mm[ok], 60))
    p = planner.prepare(mesh, core_problem.small_settings(sigma_max=spec_mm), mm_per_unit=10.0)
    assert p.regions_automatic and p.evaluator.spec2 == pytest.approx((spec_mm / 10.0) ** 2)
    good = ok & (sigma_mm <= spec_mm)
    assert 0 < good.sum() < ok.sum()
    T = int(valid.sum())
    x = good.sum() / ev["f1"][valid][good].max() / p.evaluator.reference
    want = GUARD * p.evaluator.reference * (good.sum() + x / (1 + x)) / (T + 1)
    ex = refine._Exact(p)
    assert ex.fitness(ev["sums"], ev["counts"]) == pytest.approx(want, rel=1e-6)
    # without the spec the same network ranks by every target it reconstructs
    x = ok.sum() / ev["f1"][valid][ok].max() / free.evaluator.reference
    want_free = GUARD * free.evaluator.reference * (ok.sum() + x / (1 + x)) / (T + 1)
    assert refine._Exact(free).fitness(ev["sums"], ev["counts"]) == pytest.approx(want_free,
                                                                               rel=1e-6)
