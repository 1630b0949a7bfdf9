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


# ---------------------------------------------------------------- the default engine
# PlanSettings() runs the improved Parisian variant in islands (3 at M 9 with the refinement),
# without elite steps there; the tests below check that each engine setting reaches that engine
# and changes what it does, against the paper's formulas computed here from the recorded inputs.

def _hausdorff_brute_force(a, b):
    def one_way(p, q):
        return max(min(float(np.linalg.norm(x - y)) for y in q) for x in p)
    return max(one_way(a, b), one_way(b, a))


def _unit(genes):
    az, el = np.radians(genes[:, 0::2]), np.radians(genes[:, 1::2])
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


def _record_default_engine(mesh, monkeypatch, **kw):
    """Run the default engine with ``kw`` for a few generations, recording what each generation
    hands the redistribution, the aggregation and the reproduction."""
    calls = {"redistribute": [], "aggregate": [], "reproduce": []}
    real = engines.redistribute, engines.aggregate, variation.reproduce

    def redistribute(local, members, helps, ratio, lambda1, lambda2):
        out = real[0](local, members, helps, ratio, lambda1, lambda2)
        calls["redistribute"].append(dict(local=np.array(local), members=np.array(members),
                                          helps=np.array(helps), ratio=float(ratio),
                                          lambdas=(lambda1, lambda2)))
        return out

    def aggregate(f, distances, J, radius):
        calls["aggregate"].append(dict(distances=np.array(distances), radius=radius))
        return real[1](f, distances, J, radius)

    def reproduce(pop, fit, limits, rng, pc, pm, eta_c, eta_m):
        calls["reproduce"].append(dict(pop=np.array(pop), fit=np.array(fit),
                                       probabilities=(pc, pm, eta_c, eta_m)))
        return real[2](pop, fit, limits, rng, pc, pm, eta_c, eta_m)

    monkeypatch.setattr(engines, "redistribute", redistribute)
    monkeypatch.setattr(engines, "aggregate", aggregate)
    monkeypatch.setattr(variation, "reproduce", reproduce)
    s = PlanSettings(population=12, generations=9, seed=2, **kw)
    engine = planner.make_engine(planner.prepare(mesh, s))
    assert isinstance(engine, engines.Islands) and len(engine.islands) == 3
    assert all(not i.settings.paper and i.settings.elite_step_in_use == 0 for i in engine.islands)
    engine.run()
    monkeypatch.undo()
    return engine, calls


@pytest.mark.parametrize("lambda1, lambda2, radius", [(0.3, 1.7, 0.6), (2.0, 0.0, 1.4)])
def test_default_engine_selects_by_the_redistributed_shared_context_fitness(
        mesh, monkeypatch, lambda1, lambda2, radius):
    """The selection weights of every generation are, recomputed here from the context fitness,
    the aggregate and the population: f += lambda1 f (ratio - 1) for the members, f += lambda2
    (f_best - f) for the helpers, divided by sum_j (1 - d_ij / radius) over the symmetric
    Hausdorff distances d_ij < radius (brute force), then windowed."""
    engine, calls = _record_default_engine(mesh, monkeypatch, lambda1=lambda1, lambda2=lambda2,
                                           sharing_radius=radius)
    assert len(calls["reproduce"]) == len(calls["redistribute"]) == 9
    lambda1_mattered = lambda2_mattered = 0
    for red, agg, rep in zip(calls["redistribute"], calls["aggregate"], calls["reproduce"]):
        assert red["lambdas"] == (lambda1, lambda2) and agg["radius"] == radius
        units = _unit(rep["pop"])
        d = np.array([[_hausdorff_brute_force(a, b) for b in units] for a in units])
        np.testing.assert_allclose(agg["distances"], d, atol=1e-6)
        f = red["local"].copy()
        members = red["members"]
        best = f.max()
        f[members] += lambda1 * f[members] * (red["ratio"] - 1.0)
        helpers = red["helps"].copy()
        helpers[members] = False
        f[helpers] += lambda2 * (best - f[helpers])
        shared = f / np.where(d < radius, 1.0 - d / radius, 0.0).sum(axis=1)
        spread = shared.max() - shared.min()
        expected = shared - shared.min() + engines.WINDOW_FLOOR * spread if spread > 0 \
            else np.ones_like(shared)
        # the engine's chords come from cosines (about 1e-8 from the norms here)
        np.testing.assert_allclose(rep["fit"], expected, rtol=1e-6)
        lambda1_mattered += lambda1 > 0 and red["ratio"] != 1.0
        lambda2_mattered += lambda2 > 0 and bool(helpers.any())
    assert lambda1_mattered + lambda2_mattered > 0   # some generation used a lambda


def test_default_engine_aggregates_leaders_outside_the_sharing_radius(mesh, monkeypatch):
    engine, calls = _record_default_engine(mesh, monkeypatch, sharing_radius=0.9)
    spread = 0
    for agg, red in zip(calls["aggregate"], calls["redistribute"]):
        lead = red["members"]
        d = agg["distances"][np.ix_(lead, lead)]
        far = d[~np.eye(len(lead), dtype=bool)]
        # the J leaders are pairwise at least the radius apart whenever the population allows it
        spread += bool((far >= 0.9).all())
    assert spread >= 6


@pytest.mark.parametrize("pc, pm, copies_only", [(0.0, 0.0, True), (0.95, 0.0, False),
                                                 (0.0, 0.5, False)])
def test_default_engine_crossover_and_mutation_probabilities_change_the_children(
        mesh, monkeypatch, pc, pm, copies_only):
    """Without crossover and mutation every child is a copy of a member of the population it
    came from; with either, new rows appear."""
    engine, calls = _record_default_engine(mesh, monkeypatch, crossover_probability=pc,
                                           mutation_probability=pm)
    assert all(r["probabilities"][:2] == (pc, pm) for r in calls["reproduce"])
    new_rows = 0
    # generation g of island i is followed by that island's next reproduction's population
    turns = engine.turns
    for island_index in range(3):
        gens = [g for g, t in enumerate(turns) if t == island_index]
        for g, g_next in zip(gens, gens[1:]):
            before, after = calls["reproduce"][g]["pop"], calls["reproduce"][g_next]["pop"]
            is_copy = np.array([np.any(np.all(before == row, axis=1)) for row in after])
            new_rows += int((~is_copy).sum())
    assert (new_rows == 0) == copies_only


@pytest.mark.parametrize("elitism", [True, False])
def test_default_engine_elitism_keeps_each_islands_best_network(mesh, monkeypatch, elitism):
    s = PlanSettings(population=12, generations=24, seed=5, elitism=elitism)
    engine = planner.make_engine(planner.prepare(mesh, s))
    assert isinstance(engine, engines.Islands)
    lost = 0
    while engine.step():
        for island in engine.islands:
            if island.record.best_genes is None:
                continue
            rows = island.record.best_genes.reshape(-1, island.population.shape[1])
            lost += sum(not np.any(np.all(island.population == r, axis=1)) for r in rows)
    assert (lost == 0) == elitism
