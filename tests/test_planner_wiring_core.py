"""Fast tests of the planning pipeline's wiring (core/planner.py) without Blender: the built-in
object with the numpy ray caster (tests/core_problem.py). What ``prepare`` builds is checked
against a recount from the mesh (bounding box, distances, the spacing rule), the stages a plan
runs and what each leaves in the report against the settings that ask for them."""
import dataclasses
import math
import os
import sys

import numpy as np
import pytest

from parisian_addon.core import camera as cam
from parisian_addon.core import covariance as cov
from parisian_addon.core import engines, exact, feasibility, planner
from parisian_addon.core.bundle import BundleEvaluator
from parisian_addon.core.fitness import NetworkEvaluator
from parisian_addon.core.network_cameras import PlanError

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import core_problem  # noqa: E402
from core_problem import box_mesh, small_problem, small_settings  # noqa: E402


def _angle(a, b):
    return math.degrees(math.acos(max(-1.0, min(1.0, float(np.dot(a, b))))))


def test_prepare_builds_the_sphere_targets_and_exclusions_from_the_mesh():
    mesh = box_mesh()
    s = small_settings(min_camera_spacing_deg=80.0)
    p = planner.prepare(mesh, s)
    V = mesh.vertices
    centre = 0.5 * (V.min(0) + V.max(0))
    assert p.sphere.center == pytest.approx(tuple(centre))
    radius = cam.default_radius(V, centre, s.intrinsics(), s.frame_margin,
                                (s.elevation_min, s.elevation_max))
    assert p.sphere.radius == pytest.approx(radius)
    assert (p.sphere.elevation_min_deg, p.sphere.elevation_max_deg) == (0.0, 80.0)
    assert p.offset == pytest.approx(1e-5 * np.linalg.norm(V.max(0) - V.min(0)))
    assert p.settings is s and p.mesh is mesh and p.intrinsics == s.intrinsics()
    assert p.n_regions == 6 and p.regions_source == "attribute"
    assert np.array_equal(p.target_region, mesh.face_region[p.target_faces])
    assert np.array_equal(p.face_region, mesh.face_region)
    # a target is excluded unless two of its observing grid directions are the spacing apart
    grid = p.database.grid
    dirs = feasibility.direction_vectors(grid)
    assert grid.step_deg == 30.0
    for t in range(len(p.X)):
        d = np.nonzero(p.database.visible[:, t])[0]
        ok = any(_angle(dirs[a], dirs[b]) > 80.0 + 1e-9 for a in d for b in d)
        assert p.excluded[t] == (not ok), t
    assert 0 < p.excluded.sum() < len(p.X)
    # the evaluator covers the targets kept, in the regions of those targets
    ev = p.evaluator
    assert isinstance(ev, NetworkEvaluator) and ev.n_targets == int((~p.excluded).sum())
    assert ev.region_sizes.tolist() == np.bincount(p.target_region[~p.excluded],
                                                   minlength=6).tolist()
    assert ev.needed.tolist() == [max(1, k) for k in ev.region_sizes.tolist()]
    # the feasibility step on this problem
    assert p.exclusion_reasons.shape == (len(p.X),)
    assert [r is None for r in p.exclusion_reasons] == list(~p.excluded)
    assert p.feasibility["regions"][0]["n_targets"] == int(np.sum(p.target_region == 0))
    assert p.leftover_region == p.feasibility["leftover_region"]
    want = feasibility.greedy_sequence(p.database.visible[:, ~p.excluded], s, grid)
    assert p.greedy_directions == want
    assert not p.two_sided and p.sides_split
    assert not p.searches_surrogate


def test_prepare_refuses_bad_input_with_a_message():
    mesh = box_mesh()
    V = mesh.vertices
    centre = 0.5 * (V.min(0) + V.max(0))
    reach = float(np.max(np.linalg.norm(V - centre, axis=1)))
    with pytest.raises(PlanError, match=f"sphere radius 0.5 is inside the object \\(it reaches "
                                        f"{reach:g} from the centre\\)"):
        planner.prepare(mesh, small_settings(radius=0.5))
    with pytest.raises(PlanError, match=f"sphere radius {reach:g} is inside"):
        planner.prepare(mesh, small_settings(radius=reach))
    p = planner.prepare(mesh, small_settings(radius=reach * 1.001, center=(0.0, 0.0, 0.25)))
    assert p.sphere.radius == reach * 1.001 and p.sphere.center == (0.0, 0.0, 0.25)
    with pytest.raises(PlanError, match="40 regions asked for, but the mesh has only 32 usable "
                                        "faces"):
        planner.prepare(mesh, small_settings(regions=40))
    planner.prepare(mesh, small_settings(regions=32, min_targets=10, max_targets=500))
    empty = dataclasses.replace(mesh, polygons=[], name="empty")
    with pytest.raises(PlanError, match="mesh 'empty' has no faces"):
        planner.prepare(empty, small_settings())
    flat = dataclasses.replace(mesh, vertices=np.zeros_like(mesh.vertices), name="flat",
                               areas=np.zeros_like(mesh.areas))
    with pytest.raises(PlanError, match=f"mesh 'flat' has no usable face \\(0 with non-finite "
                                        f"vertices, {len(mesh.polygons)} of zero area\\)"):
        planner.prepare(flat, small_settings())
    with pytest.raises(ValueError):
        planner.prepare(mesh, small_settings(cameras=8))        # not a multiple of N


def test_prepare_steps_yields_fractions_and_caches_the_database():
    mesh = box_mesh()
    s = small_settings(grid_step=45.0)
    planner._DATABASE_CACHE.clear()
    steps = planner.prepare_steps(mesh, s)
    fractions = []
    try:
        while True:
            fractions.append(next(steps))
    except StopIteration as stop:
        p = stop.value
    assert all(0.0 <= f <= 1.0 for f in fractions) and fractions[-1] == 1.0
    assert fractions == sorted(fractions) or fractions.count(1.0) >= 2
    q = planner.prepare(mesh, s)
    assert q.database is p.database                       # cached
    r = planner.prepare(mesh, small_settings(grid_step=45.0, max_incidence=60.0))
    assert r.database is not p.database
    # every ingredient of the key changes it
    X, n = p.X, p.n
    key = planner._database_key(X, n, p.sphere, p.intrinsics, s, "g")
    assert key == planner._database_key(X.copy(), n.copy(), p.sphere, p.intrinsics, s, "g")
    others = [planner._database_key(X + 1e-9, n, p.sphere, p.intrinsics, s, "g"),
              planner._database_key(X, -n, p.sphere, p.intrinsics, s, "g"),
              planner._database_key(X, n, dataclasses.replace(p.sphere, radius=9.0),
                                    p.intrinsics, s, "g"),
              planner._database_key(X, n, p.sphere, small_settings(lens=35.0).intrinsics(), s,
                                    "g"),
              planner._database_key(X, n, p.sphere, p.intrinsics, s, "h"),
              planner._database_key(X, n, p.sphere, p.intrinsics, s)]
    for kw in (dict(max_incidence=60.0), dict(grid_step=40.0), dict(covariance=cov.ML),
               dict(noise_b=2e-3), dict(sigma_scale=2.0)):
        others.append(planner._database_key(X, n, p.sphere, p.intrinsics,
                                            small_settings(**{"grid_step": 45.0, **kw}), "g"))
    assert len({key, *others}) == len(others) + 1


def test_prepare_without_evaluator_and_with_automatic_regions():
    mesh = box_mesh(regions=False)
    s = small_settings(regions=3)
    p = planner.vis.run_steps(planner.prepare_steps(mesh, s, evaluator=False))
    assert p.evaluator is None and p.feasibility is not None
    assert p.regions_source == "automatic"
    assert p.face_region.shape == (len(mesh.polygons),)
    assert set(np.unique(p.target_region)) <= {0, 1, 2}
    assert np.array_equal(p.target_region, p.face_region[p.target_faces])
    q = planner.prepare(mesh, s)
    assert isinstance(q.evaluator, NetworkEvaluator)
    assert np.array_equal(q.target_region, p.target_region)


def test_regions_tagged_by_automatic_tagging_rank_after_coverage_and_painted_ones_first():
    """The same stored labels: painted (the user's requirements) the criterion ranks regions
    first and the exact stage counts them; written by automatic tagging (Tag Regions, the
    mesh's ``regions_tagged``) coverage first, as a plan that tagged them itself, and the exact
    stage counts no regions. The two orders differ on a pair of networks picked here."""
    from parisian_addon.core import exact_stage
    painted_mesh = box_mesh()
    tagged_mesh = dataclasses.replace(painted_mesh, regions_tagged=True)
    s = small_settings()
    painted, tagged = planner.prepare(painted_mesh, s), planner.prepare(tagged_mesh, s)
    assert painted.regions_source == tagged.regions_source == "attribute"
    assert np.array_equal(painted.target_region, tagged.target_region)
    assert painted.regions_painted and not painted.evaluator.coverage_first
    assert tagged.regions_automatic and tagged.evaluator.coverage_first
    # two networks from the grid: one capturing more regions, the other more targets (counted
    # here from the visibility database: a target is reconstructed from two rays)
    rng = np.random.default_rng(5)
    visible, region = painted.database.visible[:, ~painted.excluded], painted.target_region[
        ~painted.excluded]
    needed = painted.evaluator.needed
    drawn = []
    for _ in range(300):
        dirs = rng.choice(len(visible), s.cameras, replace=False)
        twice = visible[dirs].sum(axis=0) >= 2
        got = sum(int(twice[region == r].sum()) >= needed[r] for r in np.unique(region))
        drawn.append((got, int(twice.sum()), dirs))
    pair = next((a, b) for a in drawn for b in drawn if a[0] > b[0] and a[1] < b[1])
    (n_regions, _, more_regions), (_, _, more_targets) = pair
    fit = {name: [float(p.evaluator.evaluate(np.array([d]), True, True).fitness[0])
                  for d in (more_regions, more_targets)]
           for name, p in (("painted", painted), ("tagged", tagged))}
    assert fit["painted"][0] > fit["painted"][1] and fit["tagged"][1] > fit["tagged"][0], fit
    network = exact_stage.network_on_grid(painted, list(more_regions), s.subnet_size)
    assert exact_stage.measure(painted, network, 1.0).regions_captured == n_regions
    assert exact_stage.measure(tagged, network, 1.0).regions_captured == 0
    assert planner.plan(tagged_mesh, s)[1]["object"]["regions_tagged"]
    assert not planner.plan(painted_mesh, s)[1]["object"]["regions_tagged"]


def test_the_bundle_criterion_searches_on_its_surrogate():
    p = small_problem(covariance="bundle")
    assert isinstance(p.evaluator, BundleEvaluator)
    assert isinstance(p.surrogate, NetworkEvaluator) and p.surrogate.model == cov.ML
    assert p.searches_surrogate
    q = planner.search_problem(p)
    assert q is not p and q.evaluator is p.surrogate and q.settings.covariance == cov.ML
    assert p.settings.covariance == "bundle" and q.database is p.database
    d = small_problem(covariance="bundle", bundle_search="direct")
    assert not d.searches_surrogate and planner.search_problem(d) is d
    assert planner.search_problem(small_problem()) is not None
    lin = small_problem()
    assert planner.search_problem(lin) is lin and lin.surrogate is None


def test_greedy_start_is_the_feasibility_network_completed_by_padding():
    p = small_problem(cameras=12)
    s, grid = p.settings, p.database.grid
    dirs = feasibility.direction_vectors(grid)
    want = feasibility.padded(p.greedy_directions[:12], dirs, 12, max(15.0, 2.5))
    (net,) = planner.greedy_start(p)
    az, el = grid.angles()
    assert net.azimuth_deg.tolist() == az[want].tolist()
    assert net.elevation_deg.tolist() == el[want].tolist()
    assert net.subnetwork.tolist() == [j // 3 for j in range(12)] and net.fitness == 0.0
    # other directions to complete
    (net,) = planner.greedy_start(p, [0])
    want = feasibility.padded([0], dirs, 12, 15.0)
    assert net.azimuth_deg.tolist() == az[want].tolist()
    # no room for 30 cameras 40 degrees apart: no start, and the greedy method says why
    p = small_problem(cameras=30, min_camera_spacing_deg=40.0, method="greedy")
    assert planner.greedy_start(p) == []
    with pytest.raises(PlanError, match="no network of 30 cameras keeps the minimum spacing of "
                                        "40 degrees in the elevation band: lower the spacing "
                                        "or use fewer cameras"):
        planner.make_engine(p)


def test_make_engine_follows_the_method_and_the_seed():
    p = small_problem(method="greedy")
    eng = planner.make_engine(p)
    net = eng.run()
    (start,) = planner.greedy_start(p)
    assert sorted(zip(net.azimuth_deg, net.elevation_deg)) == sorted(
        zip(start.azimuth_deg, start.elevation_deg))
    p = small_problem(method="ring")
    assert isinstance(planner.make_engine(p), type(engines.build(
        "ring", p.evaluator, p.database.grid, p.settings.engine_settings())))
    p = small_problem(method="random", generations=1)
    seeds = [(30.0, 0.0), (60.0, 30.0)]
    e1 = planner.make_engine(p, seeds)
    e2 = engines.build("random", p.evaluator, p.database.grid, p.settings.engine_settings(),
                       seeds)
    n1, n2 = e1.run(), e2.run()
    assert np.array_equal(n1.azimuth_deg, n2.azimuth_deg) and n1.fitness == n2.fitness
    assert np.array_equal(n1.elevation_deg, n2.elevation_deg)


def _run(settings, mesh=None, seeds=None, stop_in=None):
    pl = planner.PlanPipeline(mesh or box_mesh(), settings, seeds, mm_per_unit=10.0)
    phases, progress = [], []
    while pl.step():
        if not phases or phases[-1] != pl.phase:
            phases.append(pl.phase)
        progress.append(pl.progress)
        if stop_in is not None and pl.phase == stop_in and (stop_in != "optimise"
                                                            or pl.generation >= 1):
            break
    return pl, phases, progress


def test_a_plan_runs_its_stages_and_reports_them():
    s = small_settings(refine=False, method="parisian", generations=3, islands=2)
    pl, phases, progress = _run(s)
    assert phases == ["optimise", "report"] or phases == ["prepare", "optimise", "report"]
    assert pl.done and pl.progress == 1.0
    assert all(0.0 <= a <= b <= 1.0 for a, b in zip(progress, progress[1:]))
    rep = pl.report
    t = rep["timing"]
    assert set(t) == {"visibility_s", "optimise_s", "refine_s", "report_s", "total_s"}
    assert t["refine_s"] == 0.0 and t["visibility_s"] > 0 and t["optimise_s"] > 0
    assert t["total_s"] == pytest.approx(t["visibility_s"] + t["optimise_s"] + t["report_s"])
    assert rep["cancelled"] is False and rep["notes"] == []
    assert rep["settings"]["islands_in_use"] == 2 == len(pl.engine.islands)
    assert rep["settings"]["elite_step_in_use"] == pl.engine.settings.elite_step_in_use
    assert rep["summary"]["mm_per_unit"] == 10.0
    assert rep["summary"]["optimality"]["cameras"] == 9
    assert rep["summary"]["cameras_lower_bound"] is None and "pareto" not in rep
    assert "cameras_auto" not in rep["summary"]
    assert len(rep["history"]) == 3 == pl.generation == pl.total_generations
    assert pl.history == pl.engine.history and pl.best_network() is not None
    # the network reported is the engine's (no refinement)
    best = pl.engine.result()
    assert [c["azimuth_deg"] for c in rep["cameras"]] == pytest.approx(
        list(np.mod(best.azimuth_deg, 360.0)))
    # one island, the paper's variant: no elite step
    pl, _, _ = _run(small_settings(refine=False, generations=2, islands=1,
                                   parisian_variant="paper"))
    assert pl.report["settings"]["islands_in_use"] == 1
    assert pl.report["settings"]["elite_step_in_use"] is None
    pl, _, _ = _run(small_settings(refine=False, generations=2, method="canonical"))
    assert pl.report["settings"]["islands_in_use"] is None
    assert pl.report["settings"]["elite_step_in_use"] is None


def test_progress_of_each_phase():
    pl = planner.PlanPipeline(box_mesh(), small_settings())
    assert pl.progress == 0.0 and pl.generation == 0 and pl.history == []
    assert pl.total_generations == 2 and pl.best_network() is None and not pl.can_keep_result()
    pl.db_fraction = 0.5
    assert pl.progress == pytest.approx(0.15)
    pl.phase = "optimise"
    assert pl.progress == pytest.approx(0.3)
    pl.phase, pl.refine_fraction = "refine", 0.5
    assert pl.progress == pytest.approx(0.925)
    pl.phase = "exact"
    assert pl.progress == 0.95
    pl.phase = "count"
    assert pl.progress == 0.3
    pl.phase = "report"
    assert pl.progress == 1.0
    pl.close()


def test_a_refined_plan_and_its_timing():
    pl, phases, progress = _run(small_settings(generations=1))
    assert "refine" in phases and pl.done
    t = pl.report["timing"]
    assert t["refine_s"] > 0
    assert any(0.9 < v < 0.95 for v in progress)
    # the refined network is the one reported, never worse than the engine's
    assert pl.report["fitness"]["global"] >= 1.0


def test_method_none_evaluates_the_given_cameras():
    with pytest.raises(PlanError, match="method 'none' needs cameras to evaluate "
                                        "\\(--cameras-from\\)"):
        planner.PlanPipeline(box_mesh(), small_settings(method="none"))
    seeds = [{"azimuth_deg": 30.0 * k, "elevation_deg": 20.0} for k in range(6)]
    pl, phases, _ = _run(small_settings(method="none"), seeds=seeds)
    assert "optimise" not in phases and pl.engine is None
    rep = pl.report
    assert [c["azimuth_deg"] for c in rep["cameras"]] == pytest.approx([30.0 * k
                                                                        for k in range(6)])
    assert [c["elevation_deg"] for c in rep["cameras"]] == pytest.approx([20.0] * 6)
    assert "optimality" not in rep["summary"]
    assert rep["settings"]["islands_in_use"] is None


def test_given_cameras_seed_the_search_and_the_notes_say_what_was_decided():
    seeds = [{"azimuth_deg": 30.0 * k, "elevation_deg": 20.0} for k in range(9)]
    pl, _, _ = _run(small_settings(refine=False, method="greedy"), seeds=seeds)
    assert pl.report["notes"] == ["the greedy method starts from the feasibility step's network: "
                                  "the given cameras were not used"]
    pl, _, _ = _run(small_settings(refine=False, method="random", generations=1), seeds=seeds)
    assert pl.report["notes"] == []
    pl, _, _ = _run(small_settings(covariance="bundle", refine=False, generations=1))
    assert pl.report["notes"] == [
        "the bundle criterion does not add up over cameras: the network was searched on the "
        "fixed-pose ML criterion (whose covariance is never larger), with the engine and the "
        "refinement; the report gives the bundle covariances of that network"]
    pl, _, _ = _run(small_settings(covariance="bundle", bundle_search="direct",
                                   generations=1))
    assert pl.report["notes"] == [
        "the improved Parisian variant adds per-camera terms, which the bundle criterion has "
        "not: the paper's procedure was run; with this criterion it ends far below the "
        "canonical GA (about 8 % of its fitness at M 9, docs/design.md): --method canonical "
        "plans better",
        "no refinement with the bundle criterion (its terms do not add up per camera)"]
    pl, _, _ = _run(small_settings(covariance="bundle", bundle_search="direct",
                                   generations=1, method="canonical", refine=False))
    assert pl.report["notes"] == []


def test_cancel_keeps_the_best_network_so_far():
    pl = planner.PlanPipeline(box_mesh(), small_settings())
    assert pl.cancel() is False and pl.done and pl.report is None
    pl, _, _ = _run(small_settings(generations=3), stop_in="optimise")
    assert pl.cancel() is True and pl.report["cancelled"] is True
    assert pl.cancel() is True                                   # done: nothing more
    pl, _, _ = _run(small_settings(generations=1), stop_in="refine")
    assert pl.phase == "refine"
    assert pl.cancel() and pl.report["notes"] == ["cancelled during refinement: the engine's "
                                                  "network, unrefined"]
    best = pl.engine.result()
    assert [c["azimuth_deg"] for c in pl.report["cameras"]] == pytest.approx(
        list(np.mod(best.azimuth_deg, 360.0)))
    # a callback that returns False cancels the run
    calls = []
    pl = planner.PlanPipeline(box_mesh(), small_settings(generations=5, refine=False))
    rep = pl.run(lambda p: calls.append(p.phase) or (p.generation < 2))
    assert rep is pl.report and rep["cancelled"] and len(rep["history"]) == 2
    problem, rep = planner.plan(box_mesh(), small_settings(generations=1, refine=False),
                                progress=lambda p: False)
    assert rep is None or rep["cancelled"]
    problem, rep = planner.plan(box_mesh(), small_settings(generations=1, refine=False),
                                mm_per_unit=25.4)
    assert problem.X.shape[0] == 60 and rep["summary"]["mm_per_unit"] == 25.4
    assert rep["object"]["unit"] == "in" and not rep["cancelled"]


@pytest.mark.skipif(not exact.available(), reason="needs highspy")
def test_the_exact_stage_and_cameras_auto():
    pl, phases, _ = _run(small_settings(generations=1, exact=True, cameras_auto=True,
                                        refine=False, cameras=12))
    assert phases[:3] == ["prepare", "count", "prepare"] and "exact" in phases
    rep = pl.report
    auto = rep["summary"]["cameras_auto"]
    assert auto["coverage_min"] == 1.0 and auto["value"] == pl.count_result.value
    n = auto["value"]
    M = pl.settings.cameras
    assert M == 3 * math.ceil(n / 3) and len(rep["cameras"]) == M
    assert rep["summary"]["cameras_lower_bound"] == pl.count_result.bound
    assert rep["notes"][0].startswith(f"--cameras auto: {n} grid cameras reconstruct every "
                                      f"reconstructable target")
    names = [c["name"] for c in rep["summary"]["optimality"]["networks_compared"]["candidates"]]
    assert names[0] == "refined" and "greedy" in names and "fewest cameras" in names
    assert "ring" in names
    assert "exact_s" in rep["timing"] and "count_s" in rep["timing"]
    assert rep["pareto"]
