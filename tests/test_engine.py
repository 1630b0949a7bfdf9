"""The optimisers on the built-in object: steppable, deterministic, better than chance."""
import dataclasses

import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import planner
from parisian_addon.core import engines, report
from parisian_addon.core.engines import Network


@pytest.fixture(scope="module")
def mesh():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bm.mesh_data(bm.create_default_object())


def _exact_fitness(problem, az, el, sub):
    cams = planner.cameras_from_network(problem, Network(np.asarray(az), np.asarray(el), np.asarray(sub), 0.0))
    ev = report.evaluate_cameras(problem, cams)
    return report.region_fitness(problem, np.where(problem.excluded, np.inf, ev["f1"]))


def test_engine_is_steppable_and_deterministic(mesh):
    s = planner.PlanSettings(population=12, generations=6, seed=11)
    problem = planner.prepare(mesh, s)
    a, b = planner.make_engine(problem), planner.make_engine(problem)
    steps = 0
    while a.step():
        steps += 1
    assert steps == 5 and a.generation == 6 and not a.step()
    b.run()
    assert [h["aggregate_global"] for h in a.history] == [h["aggregate_global"] for h in b.history]
    np.testing.assert_array_equal(a.result().azimuth_deg, b.result().azimuth_deg)
    other = planner.make_engine(planner.prepare(mesh, planner.PlanSettings(population=12, generations=6, seed=12)))
    other.run()
    assert not np.array_equal(other.result().azimuth_deg, a.result().azimuth_deg)
    # the history is complete and counts the evaluation work
    h = a.history
    assert [e["generation"] for e in h] == list(range(6))
    # the paper's procedure logs the local fitness of the population it evaluates
    paper = planner.prepare(mesh, planner.PlanSettings(population=12, generations=6, seed=11,
                                                       parisian_variant="paper"))
    first = planner.make_engine(paper)
    local = paper.evaluator.evaluate(first.directions(first.population.copy())).fitness
    first.step()
    e = first.history[0]
    assert (e["best_local"], e["worst_local"]) == (pytest.approx(local.max()), pytest.approx(local.min()))
    assert e["mean_local"] == pytest.approx(local.mean())
    assert np.all(np.diff([e["evaluations"] for e in h]) > 0)
    # membership: J = 3 subnetworks of N = 3 cameras
    assert sorted(a.result().subnetwork.tolist()) == [0, 0, 0, 1, 1, 1, 2, 2, 2]


def test_cancel_keeps_the_best_network_so_far(mesh):
    s = planner.PlanSettings(population=10, generations=50, seed=1)
    engine = planner.make_engine(planner.prepare(mesh, s))
    engine.run(lambda e: e.generation < 3)
    assert engine.generation == 3 and engine.result() is not None
    assert engine.result().fitness == max(h["aggregate_global"] for h in engine.history)


def test_parisian_captures_every_region_and_beats_random_placement(mesh):
    s = planner.PlanSettings(seed=3)  # the paper's settings: M 9, N 3, R 6, population 30, 100 generations
    problem = planner.prepare(mesh, s)
    engine = planner.make_engine(problem)
    net = engine.run()
    regions, parisian = _exact_fitness(problem, net.azimuth_deg, net.elevation_deg, net.subnetwork)
    assert all(r["captured"] for r in regions)
    # random placements of the same 9 cameras, evaluated exactly in the same way
    rng = np.random.default_rng(0)
    lo, hi = np.radians([s.elevation_min, s.elevation_max])
    scores = []
    for _ in range(30):
        az = rng.uniform(0, 360, 9)
        el = np.degrees(np.arcsin(rng.uniform(np.sin(lo), np.sin(hi), 9)))
        scores.append(_exact_fitness(problem, az, el, np.zeros(9, int))[1])
    assert parisian > 3.0 * np.median(scores)
    assert parisian > 1.3 * max(scores)


@pytest.mark.parametrize("method", ["canonical", "ring", "random"])
def test_baselines_run_and_report(mesh, method):
    s = planner.PlanSettings(method=method, population=10, generations=5, seed=2)
    _, report = planner.plan(mesh, s)
    assert len(report["cameras"]) == 9
    assert report["settings"]["method"] == method
    assert len(report["history"]) == (1 if method == "ring" else 5)


def test_optimiser_criterion_agrees_with_the_exact_report(mesh):
    """The float32 table lookup the optimisers use against fresh ray casts and float64 algebra
    at the same (grid) camera positions."""
    s = planner.PlanSettings(seed=5)
    problem = planner.prepare(mesh, s)
    az, el = problem.database.grid.angles()
    rng = np.random.default_rng(0)
    ev = problem.evaluator
    keep = ~problem.excluded
    for _ in range(5):
        d = rng.choice(len(az), 9, replace=False)
        fast = ev.target_f1(d[None])[0]
        cams = planner.cameras_from_network(problem, Network(az[d], el[d], np.zeros(9, int), 0.0))
        exact = report.evaluate_cameras(problem, cams)["f1"][keep][ev.order]
        finite = np.isfinite(exact)
        np.testing.assert_array_equal(np.isfinite(fast), finite)
        np.testing.assert_allclose(fast[finite], exact[finite], rtol=2e-3)


def test_visibility_database_is_cached_for_the_same_mesh_and_settings(mesh):
    a = planner.prepare(mesh, planner.PlanSettings(seed=1))
    b = planner.prepare(mesh, planner.PlanSettings(seed=2, population=10))   # optimiser-only change
    assert b.database is a.database
    c = planner.prepare(mesh, planner.PlanSettings(max_incidence=60.0))
    assert c.database is not a.database and c.database.visible.sum() < a.database.visible.sum()


@pytest.mark.parametrize("variant", ["improved", "paper"])
def test_a_population_of_exactly_j_subnetworks_plans_and_fewer_is_refused(mesh, variant):
    """The aggregate takes J = M / N distinct individuals: a population of J gives a network of
    M cameras in J subnetworks; one of J - 1 is refused by the settings and by the engine
    (it used to fail deep in the engine with a reshape error)."""
    from parisian_addon.core.engines import EngineSettings, ParisianEngine
    s = planner.PlanSettings(cameras=12, subnet_size=2, population=6, generations=4, seed=2,
                             parisian_variant=variant, refine=False)
    s.validate()
    net = planner.make_engine(planner.prepare(mesh, s)).run()
    assert len(net.azimuth_deg) == 12 and sorted(set(net.subnetwork.tolist())) == list(range(6))
    with pytest.raises(ValueError, match=r"the population \(5\) must be at least that"):
        planner.PlanSettings(cameras=12, subnet_size=2, population=5).validate()
    # the canonical GA's individuals are whole networks: any population will do
    planner.PlanSettings(cameras=12, subnet_size=2, population=2, method="canonical").validate()
    problem = planner.prepare(mesh, s)
    with pytest.raises(ValueError, match="aggregate of J = 6"):
        ParisianEngine(problem.evaluator, problem.database.grid,
                       EngineSettings(cameras=12, subnet_size=2, population=5))


def _one_camera_moves(engine):
    """Rows of the population that equal a member of the best aggregate in every camera but
    one: (row, member, azimuth change wrapped to +-180, elevation change) for each."""
    elite = engine.record.best_genes.reshape(engine.J, -1)
    found = []
    for r, row in enumerate(engine.population):
        for m, member in enumerate(elite):
            same = np.all((row == member).reshape(-1, 2), axis=1)
            if np.count_nonzero(~same) == 1:
                c = int(np.nonzero(~same)[0][0])
                d_az = (row[2 * c] - member[2 * c] + 180.0) % 360.0 - 180.0
                found.append((r, m, d_az, row[2 * c + 1] - member[2 * c + 1]))
    return found


def test_elite_steps_move_one_camera_of_each_aggregate_member(mesh):
    # with crossover and mutation off, the children are copies of the first population, so the
    # only rows one camera away from a member of the best aggregate are the elite steps
    problem = planner.prepare(mesh, planner.PlanSettings(population=12, generations=5, islands=1))
    steps_az = []
    for seed in range(50):
        settings = problem.settings.engine_settings()
        engine = engines.build("parisian", problem.evaluator, problem.database.grid,
                                       dataclasses.replace(settings, seed=seed,
                                                           crossover_probability=0.0,
                                                           mutation_probability=0.0))
        engine.step()
        moves = _one_camera_moves(engine)
        assert sorted(m for _, m, _, _ in moves) == list(range(engine.J))   # one per member
        assert not set(r for r, *_ in moves) & set(engine.elite_slots.tolist())
        lo, hi = engine.limits
        assert all(lo <= engine.population[r, 1::2].min() and engine.population[r, 1::2].max()
                   <= hi for r, *_ in moves)
        steps_az += [d for _, _, d, _ in moves]
    # normal steps of 30 degrees: 150 draws, sample deviation within about 3 standard errors
    assert 24.0 < np.std(steps_az) < 36.0 and abs(np.mean(steps_az)) < 8.0
    off = engines.build("parisian", problem.evaluator, problem.database.grid,
                                dataclasses.replace(settings, seed=0, elite_step_deg=0.0,
                                                    crossover_probability=0.0,
                                                    mutation_probability=0.0))
    off.step()
    assert _one_camera_moves(off) == []
    # automatic (-1): 30 degrees in one population, off in islands; a value given is kept
    islands = engines.build("parisian", problem.evaluator, problem.database.grid,
                            dataclasses.replace(settings, islands=3, crossover_probability=0.0,
                                                mutation_probability=0.0))
    assert [i.settings.elite_step_in_use for i in islands.islands] == [0.0] * 3
    given = engines.build("parisian", problem.evaluator, problem.database.grid,
                          dataclasses.replace(settings, islands=3, elite_step_deg=12.0))
    assert [i.settings.elite_step_in_use for i in given.islands] == [12.0] * 3
    assert engine.settings.elite_step_deg == -1.0 and engine.settings.elite_step_in_use == 30.0
    islands.step(), islands.step(), islands.step()          # one generation on each island
    assert all(i.generation == 1 and _one_camera_moves(i) == [] for i in islands.islands)
    # a population with fewer free rows than members: as many steps as free rows
    small = engines.build("parisian", problem.evaluator, problem.database.grid,
                          dataclasses.replace(settings, population=4))
    small.step()
    assert len(_one_camera_moves(small)) == 1
