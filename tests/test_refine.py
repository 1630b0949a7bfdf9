"""Refinement: never worse (evaluated by the report's own exact path), inside the elevation band,
cameras at least the minimum spacing apart, a network that breaks the spacing repaired."""
import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import default_object, planner, refine, report
from parisian_addon.core.engines import ENGINES, EngineSettings, Network


@pytest.fixture(scope="module")
def problem():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return planner.prepare(bm.mesh_data(bm.create_default_object()), planner.PlanSettings(radius=default_object.REPRODUCTION_RADIUS))


def _exact(problem, net):
    ev = report.evaluate_cameras(problem, planner.cameras_from_network(problem, net))
    regions, glob = report.region_fitness(problem, np.where(problem.excluded, np.inf, ev["f1"]))
    return glob, all(r["captured"] for r in regions if r["n_targets"])


def _angles(net):
    a, e = np.radians(net.azimuth_deg), np.radians(net.elevation_deg)
    u = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], 1)
    return np.degrees(np.arccos(np.clip(u @ u.T, -1, 1)[np.triu_indices(len(u), 1)]))


def _refine(problem, net, spacing):
    steps = refine.refine_steps(problem, net, EngineSettings(min_camera_spacing_deg=spacing))
    fractions = []
    while True:
        try:
            fractions.append(next(steps))
        except StopIteration as stop:
            return stop.value, fractions


@pytest.mark.parametrize("method, kw", [
    ("parisian", dict(parisian_variant="paper", criterion="paper", min_camera_spacing_deg=0, seed=1)),
    ("canonical", dict(seed=0))])
def test_refinement_improves_within_the_constraints(problem, method, kw):
    start = ENGINES[method](problem.evaluator, problem.database.grid,
                            EngineSettings(generations=30, **kw)).run()
    f0, complete0 = _exact(problem, start)
    out, fractions = _refine(problem, start, 10.0)
    f1, complete1 = _exact(problem, out)
    assert complete1 and f1 >= f0 and f1 > 1.05 * f0  # a 30-generation run leaves room
    # the refined value is the exact global fitness the report computes
    assert out.fitness == pytest.approx(f1, rel=1e-9)
    assert _angles(out).min() >= 10.0 - 1e-9
    assert np.all(out.elevation_deg >= 0.0) and np.all(out.elevation_deg <= 80.0)
    np.testing.assert_array_equal(out.subnetwork, start.subnetwork)
    assert fractions[-1] == 1.0 and all(0 <= a <= b <= 1 for a, b in zip(fractions, fractions[1:]))


def test_a_network_closer_than_the_spacing_is_repaired(problem):
    az = np.array([0.0, 2.0, 120.0, 125.0, 240.0, 240.0, 60.0, 180.0, 300.0])
    el = np.array([20.0, 20.0, 40.0, 40.0, 10.0, 10.0, 60.0, 60.0, 60.0])
    net = Network(az, el, np.arange(9) // 3, 0.0)
    out, _ = _refine(problem, net, 15.0)
    assert _angles(net).min() < 15.0 and _angles(out).min() >= 15.0 - 1e-9


def test_islands_share_the_generations_and_refinement_takes_the_best_start(problem):
    """``engines.Islands``: exactly ``generations`` generations among the islands, each island the
    same run as a ParisianEngine with its stream, the result the best of them; the refinement of
    several starts ends at least as good (exactly evaluated) as every start."""
    from parisian_addon.core.engines import Islands, ParisianEngine, build
    es = EngineSettings(population=12, generations=8, islands=3, seed=4)
    isl = build("parisian", problem.evaluator, problem.database.grid, es)
    assert isinstance(isl, Islands)
    isl.run()
    assert isl.generation == 8 and [i.generation for i in isl.islands] == [3, 3, 2]
    assert len(isl.history) == 8
    alone = ParisianEngine(problem.evaluator, problem.database.grid,
                           EngineSettings(population=12, generations=2,
                                          seed=isl.islands[2].settings.seed))
    alone.run()
    np.testing.assert_array_equal(alone.result().azimuth_deg, isl.islands[2].result().azimuth_deg)
    starts = isl.candidates()
    assert len(starts) == 3
    assert isl.result().fitness == max(n.fitness for n in starts)
    assert len({round(n.fitness, 3) for n in starts}) > 1   # independent islands differ
    spacing = EngineSettings(min_camera_spacing_deg=10.0)
    out = refine.refine_steps(problem, isl.result(), spacing, candidates=starts)
    out = planner.vis.run_steps(out)
    f_out = _exact(problem, out)[0]
    for start in starts:
        assert f_out >= _exact(problem, start)[0] * (1 - 1e-6)
    assert _angles(out).min() >= 10.0 - 1e-9
    # one island is the plain engine; the paper variant never splits
    assert type(build("parisian", problem.evaluator, problem.database.grid,
                      EngineSettings(islands=1))) is ParisianEngine
    assert type(build("parisian", problem.evaluator, problem.database.grid,
                      EngineSettings(parisian_variant="paper"))) is ParisianEngine


@pytest.mark.parametrize("refine_on, islands, expected", [(True, 0, 3), (False, 0, 1),
                                                           (False, 2, 2), (True, 1, 1)])
def test_automatic_islands_follow_the_refinement(problem, refine_on, islands, expected):
    """Islands 0 (the default): at M 9 three when the refinement climbs their results, one
    population without it; a number set by hand is kept. A plan builds the engine accordingly."""
    import dataclasses
    from parisian_addon.core.engines import Islands, ParisianEngine
    s = dataclasses.replace(problem.settings, refine=refine_on, islands=islands, population=8,
                            generations=6)
    assert s.cameras == 9 and s.engine_settings().islands == expected
    engine = planner.make_engine(dataclasses.replace(problem, settings=s))
    if expected == 1:
        assert type(engine) is ParisianEngine
    else:
        assert type(engine) is Islands and len(engine.islands) == expected


def test_automatic_islands_follow_the_network_size(problem):
    """With the refinement, islands 0 follows the network size (docs/design.md, section
    Islands): a plan at M 6 and at M 12 runs 6, at M 9 three (the test above), at M 27 six,
    above M 36 three; its report says how many ran, as does its summary; without the refinement
    one population runs."""
    import dataclasses
    mesh = problem.mesh
    ran = {}
    for M in (6, 12, 27):
        s = dataclasses.replace(problem.settings, cameras=M, population=max(8, M // 3), generations=8,
                                refine=True)
        _, rep = planner.plan(mesh, s)
        ran[M] = rep["settings"]["islands_in_use"]
        assert rep["settings"]["islands"] == 0
        assert rep["settings"]["elite_step_in_use"] == 0.0     # automatic: off in islands
        assert f"method parisian ({ran[M]} islands)" in report.summary_lines(rep)[1]
    assert ran == {6: 6, 12: 6, 27: 6}
    for M, islands in ((36, 6), (39, 3), (60, 3)):
        assert dataclasses.replace(problem.settings, cameras=M, refine=True).engine_settings() \
            .islands == islands
    _, one = planner.plan(mesh, dataclasses.replace(problem.settings, population=8, generations=4,
                                                 refine=False))
    assert one["settings"]["islands_in_use"] == 1
    assert one["settings"]["elite_step_in_use"] == 30.0     # automatic: on in one population
    assert "islands" not in report.summary_lines(one)[1]
    _, paper = planner.plan(mesh, dataclasses.replace(problem.settings, population=8,
                                                      generations=4, parisian_variant="paper"))
    assert paper["settings"]["islands_in_use"] == 1
    assert paper["settings"]["elite_step_in_use"] is None
    assert "islands" not in report.summary_lines(paper)[1]
    for method in ("ring", "canonical"):
        _, other = planner.plan(mesh, dataclasses.replace(problem.settings, method=method,
                                                          population=8, generations=4))
        assert other["settings"]["islands_in_use"] is None
        assert other["settings"]["elite_step_in_use"] is None


def test_the_climb_relocates_a_camera_anywhere_on_the_sphere(problem, monkeypatch):
    """A camera of a good network moved far from where it helps: the climb (local moves plus
    screened relocations) ends at least as high as the best single move of that camera found by
    brute force over every grid direction; local moves alone end lower."""
    grid, ev = problem.database.grid, problem.evaluator
    az = np.array([0.0, 80.0, 270.0, 230.0, 310.0, 150.0, 50.0, 130.0, 210.0])
    el = np.array([45.0, 45.0, 45.0, 5.0, 0.0, 40.0, 0.0, 5.0, 35.0])
    dirs = grid.nearest(az, el)
    dirs[0] = grid.nearest(np.array([180.0]), np.array([80.0]))[0]   # far from where it was
    units = refine._units(*grid.angles())

    def key(nets):
        v = -refine.spacing_violations(units[nets], 10.0)
        return v, ev.evaluate(nets, penalise_incomplete=True, graded=True).fitness

    every = np.repeat(dirs[None], grid.n_azimuth * grid.n_elevation, axis=0)
    every[:, 0] = np.arange(len(every))
    v, f = key(every)
    brute = f[v == 0].max()
    start = key(dirs[None])[1][0]
    assert brute > 1.2 * start

    def climb():
        out, _ = planner.vis.run_steps(refine._grid_climb(problem, dirs, 10.0, 0.0, 1.0,
                                                          refine.GRID_REACH))
        return key(out[None])

    v, f = climb()
    assert v[0] == 0 and f[0] >= brute * (1 - 1e-6)
    monkeypatch.setattr(refine, "RELOCATE_TOP", 0)
    v, f_local = climb()
    assert f_local[0] < 0.99 * f[0]


def test_a_bundle_evaluator_gets_the_paper_procedure(problem):
    """The improved variant and the islands add per-camera sums; an evaluator without them (the
    bundle criterion swapped in, as scripts/bundle_speedup.py does) gets the paper's procedure."""
    import dataclasses
    from parisian_addon.core.bundle import BundleEvaluator
    from parisian_addon.core.engines import ParisianEngine
    s = dataclasses.replace(problem.settings, population=8, generations=2)
    p = dataclasses.replace(problem, settings=s, evaluator=BundleEvaluator.from_problem(problem))
    engine = planner.make_engine(p)
    assert type(engine) is ParisianEngine and engine.settings.paper
    engine.run()
    assert engine.generation == 2 and engine.result() is not None


def test_relocations_with_no_target_left():
    """A problem whose targets are all excluded (a wall in front of everything): no relocation,
    no error."""
    from parisian_addon.core import fitness
    ev = fitness.NetworkEvaluator(np.zeros((4, 0, 12), np.float32), np.zeros((4, 0), bool),
                                  np.zeros(0, int), 1, "linear", 1.0)
    units = np.eye(3)[[0, 1, 2, 0]] * np.array([1.0, 1.0, 1.0, -1.0])[:, None]
    got = refine._relocations(ev, units, np.arange(4), np.array([0, 1]), 0,
                              np.zeros((12, 0), np.float32), np.zeros(0, np.uint8),
                              np.zeros(0, np.int64), 0.98)
    assert got.shape == (0,)


def _complete_networks(problem, count, rng):
    """Random 9-camera grid networks that capture every region, with the spacing kept."""
    ev, grid = problem.evaluator, problem.database.grid
    units = refine._units(*grid.angles())
    out = []
    while len(out) < count:
        dirs = rng.choice(grid.n_azimuth * grid.n_elevation, 9, replace=False)
        f = ev.evaluate(dirs[None], penalise_incomplete=True, graded=True).fitness[0]
        if f > ev.floor and refine.spacing_violations(units[dirs][None], 10.0)[0] == 0:
            out.append((dirs, float(f)))
    return out


def test_branch_and_bound_picks_the_move_a_full_evaluation_picks(problem):
    """``_best_move`` against evaluating every candidate: whenever some candidate beats the
    network within the spacing, the same candidate (ties to the larger direction index; those
    that break the spacing never chosen), with most candidates
    never evaluated in full; the bounds themselves are never below the fitness and often equal
    to it."""
    ev, grid = problem.evaluator, problem.database.grid
    gaz, gel = grid.angles()
    lo, hi = grid.elevation_min_deg, grid.elevation_max_deg
    units = refine._units(gaz, gel)
    rng = np.random.default_rng(7)
    improving, evaluated, offered, tight, breaking = 0, 0, 0, 0, 0
    for dirs, f in _complete_networks(problem, 60, rng):
        j = int(rng.integers(9))
        acc, cnt = ev.sums(dirs[None])
        base_acc, base_cnt = acc[0] - ev.terms[dirs[j]], cnt[0] - ev.counts[dirs[j]]
        base_f1 = ev.f1_from_sums(base_acc[None], base_cnt[None])[0]
        # half of the candidates near camera j: some of them break the spacing
        near = grid.nearest(gaz[dirs[j]] + rng.uniform(-15, 15, 24),
                            np.clip(gel[dirs[j]] + rng.uniform(-15, 15, 24), lo, hi))
        cand = np.setdiff1d(np.concatenate([near, rng.choice(len(ev.terms), 24)]), dirs)
        nets = np.repeat(dirs[None], len(cand), axis=0)
        nets[:, j] = cand
        viol = -refine.spacing_violations(units[nets], 10.0)
        breaking += (viol < 0).sum()
        full = ev.evaluate_sums(base_acc[None] + ev.terms[cand], base_cnt[None] + ev.counts[cand],
                                penalise_incomplete=True, graded=True).fitness
        bound = refine._move_bounds(ev, cand, base_acc, base_cnt, base_f1, refine._worst(base_f1))
        complete = full > ev.floor
        assert (bound[complete] >= full[complete]).all()
        tight += np.sum(bound[complete] <= full[complete] * (1 + 1e-6))
        before = ev.pairs_evaluated
        key, c = refine._best_move(ev, cand, viol, base_acc, base_cnt, base_f1,
                                   refine._worst(base_f1), (0, f))
        evaluated += (ev.pairs_evaluated - before) // ev.n_targets
        offered += len(cand)
        ok = viol == 0
        if ok.any() and full[ok].max() > f * (1 + refine.MIN_GAIN):
            improving += 1
            best = full[ok].max()
            assert key == (0, best) and c == cand[ok & (full == best)].max()
        else:
            assert key is None or not refine._better(key, (0, f))
    assert improving >= 10 and evaluated < 0.5 * offered and tight >= 100 and breaking >= 50


def test_the_polish_bound_is_never_below_the_exact_fitness(problem):
    """``_Exact.bound`` of a camera moved off the grid against the exact fitness of the moved
    network (fresh ray casts): never below it, and close enough to skip some trials."""
    ex = refine._Exact(problem)
    grid = problem.database.grid
    gaz, gel = grid.angles()
    rng = np.random.default_rng(3)
    skipped = 0
    for dirs, _ in _complete_networks(problem, 12, rng):
        parts = [ex.camera(a, e) for a, e in zip(gaz[dirs], gel[dirs])]
        sums, counts = sum(t for t, _ in parts), sum(m.astype(np.int64) for _, m in parts)
        now = ex.fitness(sums, counts)
        for j in rng.choice(9, 3, replace=False):
            base_s, base_c = sums - parts[j][0], counts - parts[j][1]
            a, e = gaz[dirs[j]] + rng.uniform(-3, 3), np.clip(gel[dirs[j]] + rng.uniform(-3, 3),
                                                              grid.elevation_min_deg,
                                                              grid.elevation_max_deg)
            pairs = ex.pairs(a, e)
            bound = ex.bound(base_s, base_c, pairs)
            t, m = ex.camera(a, e, pairs)
            f = ex.fitness(base_s + t, base_c + m)
            if f > problem.evaluator.floor:
                assert bound >= f * (1 - 1e-12)
            skipped += bound <= now
    assert skipped >= 3


def test_the_greedy_network_is_a_start_of_every_plan(problem):
    """The feasibility step's greedy network, padded to M cameras, is a start of the refinement
    for every method, also where it reaches every target (the built-in object: 4 cameras): a
    plan from random search over two networks then ends near the best known network (0.997 of
    it), where the climb from those two networks alone ends at 0.78-0.997 (seeds 0-3: 0.95,
    0.78, 0.78, 0.997)."""
    import json
    import os
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs",
                        "results", "engines.json")
    with open(path) as f:
        best = json.load(f)["settings"]["best_known"]["M9N3"]["value"]
    [start] = planner.greedy_start(problem)
    assert len(start.azimuth_deg) == problem.settings.cameras
    assert _angles(start).min() >= problem.settings.min_camera_spacing_deg - 1e-9
    for seed in (0, 1):
        s = planner.PlanSettings(radius=default_object.REPRODUCTION_RADIUS, method="random",
                                 population=2, generations=1, seed=seed, refine_kicks=0)
        pipe = planner.PlanPipeline(problem.mesh, s)
        pipe.run()
        engine_alone, _ = _exact(pipe.problem, pipe.engine.result())
        refined, complete = _exact(pipe.problem, pipe.network)
        assert complete and refined >= 0.95 * best > engine_alone


def test_the_greedy_method_plans_from_the_feasibility_steps_network_alone(problem):
    """--method greedy: no evolution, the greedy network evaluated at its grid directions, then
    the refinement; without the refinement the cameras are that network's directions."""
    [start] = planner.greedy_start(problem)
    s = planner.PlanSettings(radius=default_object.REPRODUCTION_RADIUS, method="greedy",
                             refine=False)
    pipe = planner.PlanPipeline(problem.mesh, s)
    pipe.run()
    cams = pipe.report["cameras"]
    np.testing.assert_allclose([c["azimuth_deg"] for c in cams], start.azimuth_deg, atol=1e-9)
    np.testing.assert_allclose([c["elevation_deg"] for c in cams], start.elevation_deg, atol=1e-9)
    assert pipe.engine.generation == 1
    plain, _ = _exact(pipe.problem, pipe.network)
    refined = []
    for seed in (0, 5):      # painted regions, one target per face, no kicks: the seed
        pipe = planner.PlanPipeline(problem.mesh, planner.PlanSettings(   # changes nothing
            radius=default_object.REPRODUCTION_RADIUS, method="greedy", seed=seed,
            refine_kicks=0))
        pipe.run()
        refined.append((_exact(pipe.problem, pipe.network), tuple(pipe.network.azimuth_deg)))
    assert refined[0] == refined[1]
    (value, complete), _ = refined[0]
    assert complete and value > 2 * plain


def test_a_kick_moves_cameras_to_directions_that_keep_the_spacing(problem):
    grid = problem.database.grid
    units = refine._units(*grid.angles())
    [start] = planner.greedy_start(problem)
    dirs = grid.nearest(start.azimuth_deg, start.elevation_deg)
    az, el = grid.angles()
    for n in (1, 2):
        for seed in range(5):
            out = refine._kicked(np.random.default_rng(seed), dirs, units, 10.0, n)
            moved = np.count_nonzero(out != dirs)
            assert 1 <= moved <= n
            net = Network(az[out], el[out], start.subnetwork, 0.0)
            assert _angles(net).min() >= 10.0 - 1e-6


@pytest.fixture(scope="module")
def poor_fixpoint(problem):
    """The lowest of a few random networks climbed until no single move improves them (the
    climb's fixpoints): (directions, key)."""
    grid, ev = problem.database.grid, problem.evaluator
    climbed = []
    for seed in range(4):
        start = ENGINES["random"](ev, grid, EngineSettings(population=1, generations=1,
                                                           seed=seed)).run()
        dirs0 = grid.nearest(start.azimuth_deg, start.elevation_deg)
        climbed.append(planner.vis.run_steps(refine._grid_climb(problem, dirs0, 10.0, 0.0, 1.0,
                                                                refine.GRID_REACH)))
    return min(climbed, key=lambda c: c[1])


def _kick(problem, dirs, key, rng, kicks=6):
    return planner.vis.run_steps(refine._kicks(problem, dirs, key, 10.0, rng, kicks, 0.0, 1.0,
                                               refine.GRID_REACH))


def test_kicks_leave_a_local_optimum_of_the_climb(problem, poor_fixpoint):
    """From a fixpoint of the climb, kicks never end below it, on some seed end above it, and
    the key they return is the evaluator's own value of the network they return."""
    dirs, key = poor_fixpoint
    again, _ = planner.vis.run_steps(refine._grid_climb(problem, dirs, 10.0, 0.0, 1.0,
                                                        refine.GRID_REACH))
    np.testing.assert_array_equal(again, dirs)    # a fixpoint: the climb alone cannot leave it
    gains = []
    for seed in range(3):
        out, out_key = _kick(problem, dirs, key, np.random.default_rng(seed))
        value = problem.evaluator.evaluate(out[None], penalise_incomplete=True,
                                           graded=True).fitness[0]
        assert out_key[1] == pytest.approx(value, rel=1e-6)
        assert out_key[0] == 0 and value >= key[1] * (1 - 1e-6)
        gains.append(value / key[1])
    assert max(gains) > 1.01


def test_kicks_draw_from_their_own_generator(problem, poor_fixpoint):
    """The kicks' result depends on the generator they are given (the plan's seed), not on the
    global random state, and the kicks do move the network there."""
    dirs, key = poor_fixpoint
    outs = []
    for global_seed in (0, 1):
        np.random.seed(global_seed)
        out, out_key = _kick(problem, dirs, key, np.random.default_rng(7))
        outs.append(out)
    np.testing.assert_array_equal(outs[0], outs[1])
    assert not np.array_equal(outs[0], dirs)
