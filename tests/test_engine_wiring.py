"""The engines use the settings they are given: lambda1/lambda2 reach the redistribution, the
crossover probability reaches reproduction, elitism keeps the best network in the population, and
the relaxed capture fraction is the optimiser's rule as well as the report's."""
import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import engines, planner, report, variation
from parisian_addon.core.settings import PlanSettings


@pytest.fixture(scope="module")
def mesh():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bm.mesh_data(bm.create_default_object())


def test_lambdas_and_crossover_probability_reach_the_operators(mesh, monkeypatch):
    seen = {"redistribute": [], "reproduce": []}
    real_redistribute, real_reproduce = engines.redistribute, variation.reproduce

    def redistribute(local, members, helps, ratio, lambda1, lambda2):
        seen["redistribute"].append((lambda1, lambda2, int(np.sum(helps))))
        return real_redistribute(local, members, helps, ratio, lambda1, lambda2)

    def reproduce(pop, fit, limits, rng, pc, pm, eta_c, eta_m):
        seen["reproduce"].append((pc, pm, eta_c, eta_m))
        return real_reproduce(pop, fit, limits, rng, pc, pm, eta_c, eta_m)

    monkeypatch.setattr(engines, "redistribute", redistribute)
    monkeypatch.setattr(variation, "reproduce", reproduce)
    s = PlanSettings(population=12, generations=6, seed=2, lambda1=0.3, lambda2=1.7,
                     parisian_variant="paper",
                     crossover_probability=0.6, mutation_probability=0.11, sbx_eta=9.0,
                     mutation_eta=31.0)
    engine = planner.make_engine(planner.prepare(mesh, s))
    engine.run()
    assert seen["redistribute"] and all(c[:2] == (0.3, 1.7) for c in seen["redistribute"])
    assert any(c[2] > 0 for c in seen["redistribute"])   # some individual got the lambda2 boost
    assert seen["reproduce"] and all(c == (0.6, 0.11, 9.0, 31.0) for c in seen["reproduce"])


@pytest.mark.parametrize("method", ["parisian", "canonical"])
def test_elitism_keeps_the_best_network_in_the_population(mesh, method):
    # the paper's Parisian procedure: its best network is always an aggregate of its population
    s = PlanSettings(method=method, population=12, generations=8, seed=4, parisian_variant="paper")
    engine = planner.make_engine(planner.prepare(mesh, s))
    for _ in range(s.generations):
        engine.step()
        best = engine.result()
        genes = np.empty(2 * len(best.azimuth_deg))
        genes[0::2], genes[1::2] = best.azimuth_deg, best.elevation_deg
        rows = genes.reshape(-1, engine.population.shape[1])
        for row in rows:
            assert np.any(np.all(np.isclose(engine.population, row), axis=1))


def test_relaxed_capture_is_the_optimisers_rule_and_the_reports(mesh):
    s = PlanSettings(capture_fraction=0.5, seed=1)
    problem = planner.prepare(mesh, s)
    grid = problem.database.grid
    az, el = grid.angles()
    rng = np.random.default_rng(3)
    nets = rng.integers(0, len(az), (120, 9))
    fit = problem.evaluator.evaluate(nets, penalise_incomplete=True).fitness
    relaxed_only = 0
    for d, f in zip(nets, fit):
        net = engines.Network(az[d], el[d], np.zeros(9, int), 0.0)
        cams = planner.cameras_from_network(problem, net)
        ev = report.evaluate_cameras(problem, cams)
        f1 = np.where(problem.excluded, np.inf, ev["f1"])
        _, exact = report.region_fitness(problem, f1)
        assert f == pytest.approx(exact, rel=2e-3)
        strict_regions = [bool(np.isfinite(f1[~problem.excluded & (problem.target_region == r)]).all())
                          for r in range(s.regions)]
        relaxed_only += exact > 1 and not all(strict_regions)
    assert relaxed_only >= 3   # networks that only the relaxed rule calls complete were checked
