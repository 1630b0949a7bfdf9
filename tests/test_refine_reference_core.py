"""The refinement against plain re-implementations of its definitions (core/refine.py; small
problems of tests/core_problem.py, no Blender): the polish equals a polish that evaluates every
move exactly (the bound it uses to skip moves only skips moves that could not be accepted), the
exact terms of one camera equal the report's fresh evaluation under a lens, the ML model and other
noise settings, and the best-move search counts the pairs it evaluates."""
import math
import os
import sys

import numpy as np
import pytest

from parisian_addon.core import planner, refine, report
from parisian_addon.core.network_cameras import cameras_from_network

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import core_problem  # noqa: E402

_run = core_problem.run_collecting


def _reference_polish(p, az, el, spacing):
    """The polish by its definition (docs/design.md, "Refinement"): step lengths half the grid
    step, then a quarter, an eighth; at each, up to two sweeps over the cameras; a camera takes
    the first of its four moves (about one step of arc east, west, up, down, inside the band)
    that improves the exact key; a sweep that moves nothing ends the step length. Every move is
    evaluated from scratch (``refine.exact_key``)."""
    lo, hi = p.sphere.elevation_min_deg, p.sphere.elevation_max_deg
    az, el = np.array(az, float), np.array(el, float)
    current = refine.exact_key(p, az, el, spacing)
    evaluated = 0
    for level in range(refine.POLISH_LEVELS):
        h = p.database.grid.step_deg / 2.0 / 2 ** level
        for _ in range(refine.POLISH_PASSES):
            moved = False
            for j in range(len(az)):
                slow = h / max(math.cos(math.radians(el[j])), 0.25)
                for da, de in ((slow, 0.0), (-slow, 0.0), (0.0, h), (0.0, -h)):
                    a2, e2 = az.copy(), el.copy()
                    a2[j] = (az[j] + da) % 360.0
                    e2[j] = min(max(el[j] + de, lo), hi)
                    if e2[j] == el[j] and da == 0.0:
                        continue
                    key = refine.exact_key(p, a2, e2, spacing)
                    evaluated += 1
                    if refine._better(key, current):
                        az, el, current, moved = a2, e2, key, True
                        break
            if not moved:
                break
    return az, el, current, evaluated


@pytest.fixture(scope="module")
def painted():
    return core_problem.small_problem()


@pytest.fixture(scope="module")
def fine():
    """Automatic regions on a 10-degree grid: 27 coarse directions for the relocations, more
    than the RELOCATE_TOP the climb screens them to."""
    return planner.prepare(core_problem.box_mesh(regions=False),
                           core_problem.small_settings(grid_step=10.0), mm_per_unit=10.0)


@pytest.fixture(scope="module")
def lens():
    return core_problem.small_problem(f_number=1.4, focus="auto")


@pytest.fixture(scope="module")
def automatic_with_spec():
    """Automatic regions (coverage first) and a spec that some of the greedy network's targets
    miss: the graded values below the floor, ranked by the targets within the spec."""
    mesh = core_problem.box_mesh(regions=False)
    free = planner.prepare(mesh, core_problem.small_settings(), mm_per_unit=10.0)
    cams = cameras_from_network(free, planner.greedy_start(free)[0])
    ev = report.evaluate_cameras(free, cams)
    ok = np.isfinite(ev["f1"]) & ~free.excluded
    sigma = np.sqrt(np.trace(ev["covariances"][ok], axis1=1, axis2=2)) * 10.0
    spec = float(np.percentile(sigma, 70))
    return planner.prepare(mesh, core_problem.small_settings(sigma_max=spec), mm_per_unit=10.0)


@pytest.mark.parametrize("which,spacing", [("painted", 2.5), ("painted", 40.0),
                                           ("automatic_with_spec", 2.5), ("lens", 2.5)])
def test_the_polish_is_its_definition(request, which, spacing):
    p = request.getfixturevalue(which)
    net = planner.greedy_start(p)[0]
    want_az, want_el, want, evaluated = _reference_polish(p, net.azimuth_deg,
                                                          net.elevation_deg, spacing)
    assert evaluated > 20
    (az, el, key), fr = _run(refine._polish(p, net.azimuth_deg, net.elevation_deg, spacing,
                                            0.25, 0.5))
    np.testing.assert_allclose(az, want_az, rtol=0, atol=1e-9)
    np.testing.assert_allclose(el, want_el, rtol=0, atol=1e-9)
    assert key[0] == want[0] and key[1] == pytest.approx(want[1], rel=1e-9)
    # it moved (the test is not idle) and its progress spans its share
    assert not (np.allclose(az, net.azimuth_deg) and np.allclose(el, net.elevation_deg))
    assert fr[0] == pytest.approx(0.25) and fr[-1] == pytest.approx(0.75)
    assert all(a <= b + 1e-12 for a, b in zip(fr, fr[1:]))


@pytest.mark.parametrize("kw", [
    dict(f_number=2.0, focus="auto"),                     # a lens: blurred observations out
    dict(covariance="ml", sigma_scale=2.5, noise_a=60.0, noise_b=0.002, noise_g=0.02),
    dict(max_incidence=50.0, covariance="linear", sigma_scale=0.5),
])
def test_exact_terms_of_one_camera_are_the_reports(kw):
    """At the greedy network's cameras, one camera at a time: the refinement's exact terms and
    mask at every target, and at a few targets, equal the report's fresh evaluation of the same
    cameras (the lens's blur limit, the noise model, the incidence limit and the model applied
    the same way), and the counted ray casts grow."""
    p = core_problem.small_problem(**kw)
    net = planner.greedy_start(p)[0]
    ev = report.evaluate_cameras(p, cameras_from_network(p, net))
    lens = p.optics is not None and p.optics.active
    assert lens == bool(kw.get("f_number"))
    ex = refine._Exact(p)
    sums, rays = 0, 0
    idx = np.array([5, 1, 30, 12])
    for j, (a, e) in enumerate(zip(net.azimuth_deg, net.elevation_deg)):
        t, m = ex.camera(a, e)
        assert np.array_equal(m, ev["mask"][:, j]), j
        assert ex.rays > rays
        rays = ex.rays
        t2, m2 = ex.camera(a, e, None, idx)
        if lens:   # at a few targets the blur test is left out: never fewer observations
            assert np.all(m2 >= m[idx])
        else:
            assert np.array_equal(m2, m[idx]) and np.allclose(t2, t[idx], rtol=1e-12, atol=0)
        sums = sums + t
    assert np.allclose(sums, ev["sums"], rtol=1e-9, atol=0)
    assert int(ev["mask"].sum()) < ev["mask"].size      # some pairs are left out


def test_a_lens_leaves_out_what_the_pinhole_sees():
    """The same cameras with and without the lens: the lens's exact masks are the pinhole's
    less the observations blurred past the limit, as in the report."""
    lens = core_problem.small_problem(f_number=1.0, focus="auto")
    pinhole = core_problem.small_problem()
    net = planner.greedy_start(pinhole)[0]
    ex_lens, ex_pin = refine._Exact(lens), refine._Exact(pinhole)
    m_lens = np.stack([ex_lens.camera(a, e)[1]
                       for a, e in zip(net.azimuth_deg, net.elevation_deg)], axis=1)
    m_pin = np.stack([ex_pin.camera(a, e)[1]
                      for a, e in zip(net.azimuth_deg, net.elevation_deg)], axis=1)
    assert np.all(m_lens <= m_pin) and m_lens.sum() < m_pin.sum()
    ev = report.evaluate_cameras(lens, cameras_from_network(lens, net))
    assert np.array_equal(m_lens, ev["mask"])


def test_the_best_move_counts_the_pairs_it_evaluates(painted):
    p, ev = painted, painted.evaluator
    units = refine._units(*p.database.grid.angles())
    start = planner.greedy_start(p)[0]
    dirs = p.database.grid.nearest(np.asarray(start.azimuth_deg), np.asarray(start.elevation_deg))
    j = 2
    others = np.delete(dirs, j)
    base_acc, base_cnt = ev.sums(others[None])
    base_acc, base_cnt = base_acc[0], base_cnt[0]
    base_f1 = ev.f1_from_sums(base_acc[None], base_cnt[None])[0]
    cand = np.array([d for d in range(len(units)) if d not in set(dirs.tolist())])
    nets = np.repeat(dirs[None], len(cand), axis=0)
    nets[:, j] = cand
    from parisian_addon.core.engines import spacing_violations
    viol = -spacing_violations(units[nets], 2.5)
    low = (0, 0.0)      # an incomplete network: every candidate is evaluated
    ev.pairs_evaluated = 1000
    refine._best_move(ev, cand, viol, base_acc, base_cnt, base_f1, refine._worst(base_f1), low,
                      chunk=8)
    assert ev.pairs_evaluated - 1000 == len(cand) * ev.n_targets


def test_with_auto_focus_the_bound_is_still_a_bound():
    """Auto focus depends on every target a shot sees, so at the few targets of a bound the
    blur test is left out: their observations are a superset of the whole shot's, and the bound
    is never below the exact fitness of the move, on moves of every camera (12 cameras, f/2:
    the network captures every region, some observations are blurred out)."""
    p = core_problem.small_problem(f_number=2.0, focus="auto", cameras=12)
    ex = refine._Exact(p)
    net = planner.greedy_start(p)[0]
    parts = [ex.camera(a, e) for a, e in zip(net.azimuth_deg, net.elevation_deg)]
    sums = sum(t for t, _ in parts)
    counts = sum(m.astype(np.int64) for _, m in parts)
    idx = np.arange(0, len(p.X), 3)
    wider, complete = 0, 0
    for j in range(len(parts)):
        base_s, base_c = sums - parts[j][0], counts - parts[j][1]
        for da, de in ((-20.0, 0.0), (0.0, 0.0), (35.0, 10.0)):
            pairs = ex.pairs(net.azimuth_deg[j] + da, net.elevation_deg[j] + de)
            t, m = ex.camera(None, None, pairs)
            m_few = ex.camera(None, None, pairs, idx)[1]
            assert np.all(m_few >= m[idx])
            wider += int((m_few > m[idx]).sum())
            f = ex.fitness(base_s + t, base_c + m)
            if f > p.evaluator.floor:
                complete += 1
                assert ex.bound(base_s, base_c, pairs) >= f * (1 - 1e-9)
    assert wider > 0 and complete > 0


def test_refine_steps_progress_shares_the_stages_by_their_work(painted):
    """Progress: 0.3 per start climbed, 0.15 per kick, 0.7 for the polish, normalised; so with
    two starts and two kicks the climbs end at 0.375 and the kicks at 0.5625 (the fractions the
    stages report: the polish's first is 0.5625, as ``_polish`` is given that start)."""
    from types import SimpleNamespace
    p = painted
    start = planner.greedy_start(p)[0]
    other = refine.Network(np.mod(start.azimuth_deg + 15.0, 360.0), start.elevation_deg,
                           start.subnetwork, 0.0)
    s = SimpleNamespace(min_camera_spacing_deg=2.5, refine_kicks=2, seed=3)
    seen = []
    real = refine._polish

    def polish(problem, az, el, spacing, begin, share):
        seen.append((begin, share))
        return (yield from real(problem, az, el, spacing, begin, share))
    refine._polish = polish
    try:
        net, fr = _run(refine.refine_steps(p, start, s, candidates=[start, other]))
    finally:
        refine._polish = real
    assert seen == [(pytest.approx(0.5625), pytest.approx(0.4375))]
    assert fr[-1] == 1.0 and all(0.0 <= a <= b + 1e-12 <= 1.0 + 1e-12 for a, b in zip(fr, fr[1:]))
    climbs = [f for f in fr if f < 0.375 - 1e-12]
    assert climbs and max(climbs) > 0.1        # the two climbs report inside their share
    # without kicks (the attribute missing: REFINE_KICKS) the polish starts after the climbs
    seen.clear()
    refine._polish = polish
    try:
        _run(refine.refine_steps(p, start, SimpleNamespace(min_camera_spacing_deg=2.5)))
    finally:
        refine._polish = real
    k = refine.REFINE_KICKS
    done = (0.3 + 0.15 * k) / (0.3 + 0.15 * k + 0.7)
    assert seen == [(pytest.approx(done), pytest.approx(1.0 - done))]


def test_kicks_follow_the_seed(painted):
    """The kicks draw from ``settings.seed``: the same seed gives the same network, and some
    other seed another one."""
    from types import SimpleNamespace
    p = painted
    start = planner.greedy_start(p)[0]

    def refined(seed):
        return _run(refine.refine_steps(p, start, SimpleNamespace(
            min_camera_spacing_deg=2.5, refine_kicks=3, seed=seed)))[0]
    a, b = refined(5), refined(5)
    assert np.array_equal(a.azimuth_deg, b.azimuth_deg) and a.fitness == b.fitness
    others = [refined(s) for s in (6, 7, 8, 9)]
    assert any(not np.allclose(o.azimuth_deg, a.azimuth_deg)
               or not np.allclose(o.elevation_deg, a.elevation_deg) for o in others)


def test_a_refinement_worse_than_its_start_returns_the_start(painted):
    """The starts climbed are the candidates; when the best refined one is worse than the
    network given (evaluated the same exact way), the network given is returned, with its
    subnetworks and its exact fitness."""
    from types import SimpleNamespace
    p = painted
    good = planner.greedy_start(p)[0]
    bad = refine.Network(np.zeros(len(good.azimuth_deg)), np.zeros(len(good.azimuth_deg)),
                         np.zeros(len(good.azimuth_deg), int), 0.0)
    s = SimpleNamespace(min_camera_spacing_deg=2.5, refine_kicks=0)
    net, _ = _run(refine.refine_steps(p, good, s, grid_reach=0, candidates=[bad]))
    key = refine.exact_key(p, good.azimuth_deg, good.elevation_deg, 2.5)
    assert np.array_equal(net.azimuth_deg, good.azimuth_deg)
    assert np.array_equal(net.elevation_deg, good.elevation_deg)
    assert net.subnetwork.tolist() == good.subnetwork.tolist() and net.fitness == key[1]


def _reference_climb(p, dirs, spacing, reach):
    """The grid climb by its definition (docs/design.md, "Refinement", stage 1): cameras in turn;
    camera j's candidates are the directions within ``reach`` grid steps (elevation clipped,
    azimuth wrapping) and the ``RELOCATE_TOP`` spaced directions of the coarse grid (every
    ``RELOCATE_STRIDE``-th elevation and azimuth) that observe most of the network's worst
    targets twice, then give the smallest worst f1 among them; every candidate is evaluated
    in full and the best key (-violations, graded fitness; ties to the larger direction) is
    taken when it beats the network; the climb ends after M trials without a move."""
    from parisian_addon.core import covariance as cov
    from parisian_addon.core.engines import spacing_violations
    ev, grid = p.evaluator, p.database.grid
    units = refine._units(*grid.angles())
    na, ne = grid.n_azimuth, grid.n_elevation
    coarse = [d for d in range(na * ne)
              if (d // na) % refine.RELOCATE_STRIDE == 0 and (d % na) % refine.RELOCATE_STRIDE == 0]
    dirs = [int(d) for d in dirs]
    M = len(dirs)

    def key_of(acc, cnt, net):
        f = ev.evaluate_sums(acc[None], cnt[None], True, True).fitness[0]
        return (-int(spacing_violations(units[np.array(net)][None], spacing)[0]), float(f))

    acc, cnt = (x[0] for x in ev.sums(np.array(dirs)[None]))
    current = key_of(acc, cnt, dirs)
    unmoved, trials = 0, 0
    passes = max(refine.MAX_PASSES, -(-refine.MAX_TRIALS // M))
    while unmoved < M and trials < passes * M:
        j = trials % M
        trials += 1
        ie, ia = divmod(dirs[j], na)
        local = {min(max(ie + de, 0), ne - 1) * na + (ia + da) % na
                 for de in range(-reach, reach + 1) for da in range(-reach, reach + 1)}
        base_acc, base_cnt = acc - ev.terms[dirs[j]], cnt - ev.counts[dirs[j]]
        base_f1 = ev.f1_from_sums(base_acc[None], base_cnt[None])[0]
        worst = refine._worst(base_f1)
        others = [d for i, d in enumerate(dirs) if i != j]
        screened = []
        for pos, d in enumerate(coarse):
            if spacing > 0 and any(units[d] @ units[o] >= math.cos(math.radians(spacing))
                                   for o in others):
                continue
            c = ev.counts[d][worst].astype(int) + base_cnt[worst]
            f = cov.criterion((ev.terms[d][:, worst] + base_acc[:, worst])[None], c[None],
                              ev.model, axis=1)[0] / np.float32(ev.term_scale)
            screened.append((-(c >= 2).sum(), float(np.max(f)), pos, d))
        reloc = {d for *_, d in sorted(screened)[:refine.RELOCATE_TOP]}
        best = None
        for d in sorted((local | reloc) - {dirs[j]}):
            net = dirs[:j] + [d] + dirs[j + 1:]
            k = key_of(base_acc + ev.terms[d], base_cnt + ev.counts[d], net)
            if best is None or (k, d) > best:
                best = (k, d)
        unmoved += 1
        if best is not None and refine._better(best[0], current):
            dirs[j], current, unmoved = best[1], best[0], 0
            acc, cnt = (x[0] for x in ev.sums(np.array(dirs)[None]))
    return dirs, current


@pytest.mark.parametrize("which,spacing,reach", [("painted", 2.5, refine.GRID_REACH),
                                                 ("painted", 40.0, 1),
                                                 ("automatic_with_spec", 2.5, 2),
                                                 ("automatic_with_spec", 10.0, 0),
                                                 ("fine", 12.0, 0),   # relocations only
                                                 ("fine", 12.0, 1)])
def test_the_grid_climb_is_its_definition(request, which, spacing, reach):
    p = request.getfixturevalue(which)
    net = planner.greedy_start(p)[0]
    start = p.database.grid.nearest(np.asarray(net.azimuth_deg), np.asarray(net.elevation_deg))
    start = np.roll(start, 1)          # another order of the cameras than the greedy one
    if reach == 0:   # relocations only, to the coarse grid's free directions (the first row's
        na = p.database.grid.n_azimuth  # every fourth azimuth), from the rows above
        start = na + np.array([d for d in range(2 * na) if d % 4][:len(start)])
    want, want_key = _reference_climb(p, start, spacing, reach)
    (dirs, key), fr = _run(refine._grid_climb(p, start.copy(), spacing, 0.1, 0.4, reach))
    assert list(dirs) == want and key[0] == want_key[0]
    assert key[1] == pytest.approx(want_key[1], rel=1e-6)
    assert list(dirs) != list(start)                      # it moved: the test is not idle
    assert all(0.1 <= a <= b + 1e-12 < 0.5 for a, b in zip(fr, fr[1:]))


def test_with_a_spec_the_grid_criterion_ranks_the_targets_within_it(automatic_with_spec):
    """The engines' criterion on the visibility database (float32 terms scaled by the
    database's term scale) with a spec: the graded value of a grid network is the one the
    report's covariances of the same cameras give (targets whose sigma total is within the spec,
    then their number / the worst f1 among them)."""
    from parisian_addon.core.fitness import GUARD
    p = automatic_with_spec
    ev = p.evaluator
    assert ev.term_scale != 1.0 and ev.spec2 is not None
    net = planner.greedy_start(p)[0]
    dirs = p.database.grid.nearest(np.asarray(net.azimuth_deg), np.asarray(net.elevation_deg))
    got = float(ev.evaluate(dirs[None], penalise_incomplete=True, graded=True).fitness[0])
    az, el = p.database.grid.angles()
    grid_net = refine.Network(az[dirs], el[dirs], net.subnetwork, 0.0)
    rep = report.evaluate_cameras(p, cameras_from_network(p, grid_net))
    valid = ~p.excluded
    f1 = rep["f1"][valid]
    ok = np.isfinite(f1)
    trace = np.trace(np.nan_to_num(rep["covariances"][valid], nan=np.inf), axis1=1, axis2=2)
    good = ok & (trace <= ev.spec2)
    assert 0 < good.sum() < ok.sum()
    x = good.sum() / f1[good].max() / ev.reference
    want = GUARD * ev.reference * (good.sum() + x / (1 + x)) / (int(valid.sum()) + 1)
    assert got == pytest.approx(want, rel=1e-5)
