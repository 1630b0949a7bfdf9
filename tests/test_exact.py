"""The exact stage against an independent exact answer: a brute force over every subset of
directions on small random instances (max coverage, its bound, the fewest cameras, a share of
the targets), and the plan's use of it on a coarse grid where the brute force is still cheap."""
import itertools
import math

import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import exact, exact_stage, planner
from parisian_addon.core.settings import PlanSettings

pytestmark = pytest.mark.skipif(not exact.available(), reason="highspy is not installed")


def _instance(seed):
    rng = np.random.default_rng(seed)
    D, T = int(rng.integers(6, 11)), int(rng.integers(5, 30))
    visible = rng.random((D, T)) < rng.uniform(0.2, 0.6)
    directions = rng.normal(size=(D, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    spacing = float(rng.choice([0.0, 30.0, 60.0]))
    return visible, directions, spacing, int(rng.integers(2, 5))


def _spaced(subset, directions, spacing):
    """Brute-force spacing test: every pair's angle, from arccos."""
    d = directions[list(subset)]
    angles = np.degrees(np.arccos(np.clip(d @ d.T, -1.0, 1.0)))
    pairs = angles[np.triu_indices(len(d), 1)]
    return spacing <= 0 or bool(np.all(pairs > spacing + 1e-6))


def _twice(visible, subset):
    return sum(1 for t in range(visible.shape[1]) if sum(visible[d, t] for d in subset) >= 2)


def _brute_max(visible, directions, spacing, cameras):
    """The most targets seen twice by any spaced subset of ``cameras`` directions (None if none)."""
    best = None
    for subset in itertools.combinations(range(len(visible)), cameras):
        if _spaced(subset, directions, spacing):
            n = _twice(visible, subset)
            best = n if best is None else max(best, n)
    return best


def _brute_min(visible, directions, spacing, need):
    """The fewest spaced directions that see ``need`` targets twice (None if no subset does)."""
    for k in range(1, len(visible) + 1):
        for subset in itertools.combinations(range(len(visible)), k):
            if _spaced(subset, directions, spacing) and _twice(visible, subset) >= need:
                return k
    return None


@pytest.mark.parametrize("seed", range(12))
def test_max_coverage_equals_the_brute_force_optimum_and_its_bound_holds(seed):
    visible, directions, spacing, cameras = _instance(seed)
    best = _brute_max(visible, directions, spacing, cameras)
    r = exact.max_coverage(visible, cameras, directions, spacing, 20.0)
    if best is None:
        assert not r.feasible and r.directions == []
        return
    assert r.feasible and r.optimal
    assert r.value == best
    assert r.bound >= best
    assert len(r.directions) == cameras and _spaced(r.directions, directions, spacing)
    assert _twice(visible, r.directions) == r.value     # the value is what it chose


@pytest.mark.parametrize("seed", range(12))
def test_min_cameras_equals_the_brute_force_minimum(seed):
    visible, directions, spacing, _ = _instance(100 + seed)
    reach = visible[:, visible.sum(axis=0) >= 2]
    best = _brute_min(reach, directions, spacing, reach.shape[1])
    r = exact.min_cameras(reach, directions, spacing, 1.0, 20.0)
    if best is None:
        assert not r.feasible
        return
    assert r.feasible and r.optimal and r.value == best and r.bound == best
    assert _twice(reach, r.directions) == reach.shape[1]
    assert _spaced(r.directions, directions, spacing)


@pytest.mark.parametrize("seed, share", [(s, sh) for s in range(6) for sh in (0.5, 0.8)])
def test_min_cameras_for_a_share_of_the_targets_equals_the_brute_force(seed, share):
    visible, directions, spacing, _ = _instance(200 + seed)
    need = math.ceil(share * visible.shape[1] - 1e-9)
    best = _brute_min(visible, directions, spacing, need)
    r = exact.min_cameras(visible, directions, spacing, share, 20.0)
    if best is None:
        assert not r.feasible
        return
    assert r.optimal and r.value == best
    assert _twice(visible, r.directions) >= need


def test_targets_seen_from_the_same_directions_are_one_group_of_their_count():
    rng = np.random.default_rng(7)
    base = rng.random((9, 6)) < 0.5
    base[:2] = True                                       # every column seen at least twice
    visible = base[:, [0, 1, 1, 2, 3, 3, 3, 4, 5, 5]]
    visible = np.concatenate([visible, np.eye(9, 1, dtype=bool)], axis=1)   # seen once: out
    cols, weights = exact.target_groups(visible)
    assert sorted(weights.tolist()) == sorted([1, 2, 1, 3, 1, 2])
    for g in range(len(weights)):
        same = (visible == cols[:, [g]]).all(axis=0).sum()
        assert same == weights[g]


def test_a_warm_start_that_breaks_the_spacing_is_ignored_and_the_optimum_found():
    visible, directions, spacing, cameras = _instance(3)
    close = exact.close_pairs(directions, spacing)
    assert len(close), "instance 3 must have close pairs"
    start = list(close[0]) + [d for d in range(len(visible)) if d not in close[0]][:cameras - 2]
    r = exact.max_coverage(visible, cameras, directions, spacing, 20.0, start=start)
    assert r.value == _brute_max(visible, directions, spacing, cameras)


@pytest.fixture(scope="module")
def coarse_problem():
    """The built-in object on a 30-degree grid: 48 directions, brute force over subsets of 3;
    automatic regions (painted ones come first in the choice: see the test below)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    mesh = bm.mesh_data(bm.create_default_object(bpy.context))
    return mesh, PlanSettings(grid_step=30.0, cameras=3, subnet_size=3, population=8,
                              generations=5, seed=1, retag_regions=True)


def _grid_twice(V, subsets):
    """Targets seen twice (B,) by each of the direction subsets (B, k), from ``V`` (D, T)."""
    return (V[subsets].sum(axis=1) >= 2).sum(axis=1)


def _grid_spaced(dirs, spacing, subsets):
    """(B,) bool: no pair of a subset closer than ``spacing`` (angles from arccos)."""
    u = dirs[subsets]                                        # (B, k, 3)
    angles = np.degrees(np.arccos(np.clip(u @ np.swapaxes(u, 1, 2), -1.0, 1.0)))
    i, j = np.triu_indices(subsets.shape[1], 1)
    return (angles[:, i, j] > spacing + 1e-6).all(axis=1)


def _grid_brute(problem, cameras):
    """The most valid targets any spaced subset of ``cameras`` grid directions sees twice."""
    V, dirs, spacing = exact_stage.grid_problem(problem)
    subsets = np.array(list(itertools.combinations(range(len(V)), cameras)))
    return int(_grid_twice(V, subsets)[_grid_spaced(dirs, spacing, subsets)].max())


def _grid_brute_min(problem):
    """The fewest spaced grid directions that see every valid target twice."""
    V, dirs, spacing = exact_stage.grid_problem(problem)
    for k in range(2, len(V) + 1):
        subsets = np.array(list(itertools.combinations(range(len(V)), k)))
        ok = _grid_spaced(dirs, spacing, subsets)
        if (_grid_twice(V, subsets[ok]) == V.shape[1]).any():
            return k
    return None


def test_the_plan_reconstructs_at_least_the_grid_optimum_and_its_bound_holds(coarse_problem):
    mesh, s = coarse_problem
    problem, report = planner.plan(mesh, s)
    best = _grid_brute(problem, 3)
    o = report["summary"]["optimality"]
    assert o["upper_bound"] >= best
    assert report["summary"]["n_reconstructable"] >= best
    if o["solver"] is not None:             # the solve ran (the refined network missed some)
        assert o["solver"]["value"] == best and o["solver"]["optimal"]


def test_painted_regions_come_before_coverage_in_the_choice(coarse_problem):
    mesh, s = coarse_problem
    s = PlanSettings(**{**s.to_dict(), "resolution": tuple(s.resolution), "retag_regions": False})
    problem, report = planner.plan(mesh, s)
    assert problem.regions_source == "attribute"
    compared = report["summary"]["optimality"]["networks_compared"]["candidates"]
    kept = report["summary"]["optimality"]["networks_compared"]["kept"]
    most = max(c["regions_captured"] for c in compared)
    among = [c for c in compared if c["regions_captured"] == most]
    assert next(c for c in compared if c["name"] == kept) in among
    assert report["summary"]["regions_captured"] == most
    assert report["summary"]["n_reconstructable"] == max(c["reconstructed"] for c in among)
    # on this object the solver's network reconstructs more but captures fewer painted regions
    assert max(c["reconstructed"] for c in compared) > report["summary"]["n_reconstructable"]


def test_cameras_auto_lands_on_the_brute_force_minimum_rounded_up_to_n(coarse_problem):
    mesh, s = coarse_problem
    s = PlanSettings(**{**s.to_dict(), "resolution": tuple(s.resolution), "cameras_auto": True,
                        "subnet_size": 2, "cameras": 6, "grid_step": 45.0})
    problem, report = planner.plan(mesh, s)
    least = _grid_brute_min(problem)
    assert report["summary"]["cameras_lower_bound"] == least
    assert len(report["cameras"]) == math.ceil(least / 2) * 2
    assert report["summary"]["n_reconstructable"] == report["summary"]["n_valid_targets"]


def test_coverage_at_spec_is_a_recount_from_the_reports_covariances(coarse_problem):
    mesh, s = coarse_problem
    _, plain = planner.plan(mesh, s)
    sigmas = [t["sigma_total"] * plain["summary"]["mm_per_unit"] for t in plain["targets"]
              if t["covariance"] is not None and not t["excluded"]]
    spec = float(np.median(sigmas))
    s = PlanSettings(**{**s.to_dict(), "resolution": tuple(s.resolution), "sigma_max": spec})
    _, report = planner.plan(mesh, s)
    mm = report["summary"]["mm_per_unit"]
    n_valid = sum(not t["excluded"] for t in report["targets"])
    within = sum(1 for t in report["targets"] if t["covariance"] is not None and not t["excluded"]
                 and math.sqrt(np.trace(np.asarray(t["covariance"]))) * mm <= spec)
    assert report["summary"]["sigma_max_mm"] == spec
    assert report["summary"]["n_within_spec"] == within
    assert report["summary"]["coverage_at_spec"] == pytest.approx(within / n_valid)
    assert 0 < within < n_valid             # the median spec splits the targets


def test_the_more_cameras_fix_quotes_the_proven_minimum(coarse_problem):
    mesh, s = coarse_problem
    s = PlanSettings(**{**s.to_dict(), "resolution": tuple(s.resolution), "grid_step": 45.0})
    problem, report = planner.plan(mesh, s)
    fixes = [g for g in report["feasibility"]["suggestions"] if g.get("setting") == "cameras"]
    assert len(fixes) == 1 and fixes[0]["proven"]
    least = _grid_brute_min(problem)
    assert fixes[0]["cameras_lower_bound"] == least
    assert fixes[0]["value"] == math.ceil(least / s.subnet_size) * s.subnet_size
    assert f"{least} cameras do it, proven the fewest" in fixes[0]["text"]


def test_pareto_holds_the_kept_network_and_no_network_another_candidate_beats(coarse_problem):
    mesh, s = coarse_problem
    _, report = planner.plan(mesh, s)
    compared = report["summary"]["optimality"]["networks_compared"]["candidates"]
    names = {c["name"] for c in compared}
    assert {"refined", "greedy", "ring"} <= names
    rows = report["pareto"]
    assert [r["name"] for r in rows if r["kept"]] == [report["summary"]["optimality"][
        "networks_compared"]["kept"]]
    # recount each row from its own cameras with --method none; no other row beats a row on
    # both coverage and p95 sigma, and none beats the kept one on coverage and on the share
    # within every spec (its k-th best sigma no worse for every k: docs/design.md)
    sigmas = {}
    for r in rows:
        again = planner.plan(mesh, PlanSettings(**{**s.to_dict(), "resolution":
                                                   tuple(s.resolution), "method": "none"}),
                             seed_cameras=r["cameras"])[1]
        assert again["summary"]["n_reconstructable"] == r["reconstructed"]
        sig = sorted(t["sigma_total"] * again["summary"]["mm_per_unit"] for t in again["targets"]
                     if t["covariance"] is not None and not t["excluded"])
        assert np.percentile(sig, 95) == pytest.approx(r["p95_sigma_mm"], rel=1e-9)
        sigmas[r["name"]] = np.array(sig)
    for r in rows:
        for o in rows:
            if o is r:
                continue
            a, b = sigmas[o["name"]], sigmas[r["name"]]
            if r["kept"]:
                assert not (len(a) >= len(b) and np.all(a[:len(b)] <= b) and
                            (len(a) > len(b) or np.any(a[:len(b)] < b)))
            else:
                assert not (o["reconstructed"] >= r["reconstructed"] and
                            o["p95_sigma_mm"] <= r["p95_sigma_mm"] and
                            (o["reconstructed"] > r["reconstructed"] or
                             o["p95_sigma_mm"] < r["p95_sigma_mm"]))


@pytest.mark.parametrize("seed", range(6))
def test_max_regions_equals_the_brute_force_most_regions(seed):
    visible, directions, spacing, cameras = _instance(300 + seed)
    region = np.random.default_rng(seed).integers(0, 3, visible.shape[1])
    needed = [max(1, int(np.ceil(0.6 * np.sum(region == r)))) for r in range(3)]
    best = None
    for subset in itertools.combinations(range(len(visible)), cameras):
        if _spaced(subset, directions, spacing):
            twice = visible[list(subset)].sum(axis=0) >= 2
            n = sum(int(twice[region == r].sum() >= needed[r]) for r in range(3))
            best = n if best is None else max(best, n)
    r = exact.max_regions(visible, region, needed, cameras, directions, spacing, 20.0)
    if best is None:
        assert not r.feasible
        return
    assert r.optimal and r.value == best and r.bound >= best


def test_painted_regions_the_plan_misses_are_proven_out_of_reach(coarse_problem):
    mesh, s = coarse_problem
    s = PlanSettings(**{**s.to_dict(), "resolution": tuple(s.resolution), "retag_regions": False,
                        "grid_step": 45.0})
    problem, report = planner.plan(mesh, s)
    painted = report["summary"]["optimality"]["painted_regions"]
    V, dirs, spacing = exact_stage.grid_problem(problem)
    region = problem.target_region[~problem.excluded]
    subsets = np.array(list(itertools.combinations(range(len(V)), 3)))
    subsets = subsets[_grid_spaced(dirs, spacing, subsets)]
    twice = V[subsets].sum(axis=1) >= 2                     # (B, T)
    most = max(sum(bool(t[region == r].all()) for r in range(s.regions) if (region == r).any())
               for t in twice)
    assert painted["upper_bound"] == most and painted["proven_most"]
    assert report["summary"]["regions_captured"] == most < painted["required"]


def test_every_target_means_the_most_a_spaced_network_reaches_when_not_all_can_be(monkeypatch):
    """Two targets seen only from two close pairs of directions: no spaced network sees both
    twice. The count's goal is then the most a spaced network reconstructs, proven by a brute
    force over every subset."""
    from types import SimpleNamespace
    dirs = np.array([[1, 0, 0], [np.cos(0.1), np.sin(0.1), 0], [0, 1, 0], [0, 0, 1],
                     [-1, 0, 0]], float)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    V = np.zeros((5, 4), bool)
    V[[0, 2], 0] = True            # target 0: directions 0 and 2
    V[[1, 3], 1] = True            # target 1: directions 1 (close to 0) and 3
    V[[2, 3, 4], 2] = True
    V[[3, 4], 3] = True
    problem = SimpleNamespace(
        greedy_directions=[2, 3, 4],
        settings=PlanSettings(min_camera_spacing_deg=20.0, subnet_size=2, exact_time_limit_s=10))
    monkeypatch.setattr(exact_stage, "grid_problem", lambda p: (V, dirs, 20.0))
    result, cameras = exact.run_steps(exact_stage.count_cameras_steps(problem, 1.0))
    best_cover = _brute_max_any(V, dirs, 20.0)
    assert exact.min_cameras(V, dirs, 20.0, 1.0, 10).feasible is False
    assert result.reachable == best_cover == 3 and result.reachable_proven
    assert result.value == _brute_min(V, dirs, 20.0, best_cover) and result.optimal
    assert cameras == math.ceil(result.value / 2) * 2


def _brute_max_any(visible, directions, spacing):
    """The most targets any spaced subset (of any size) sees twice."""
    return max(_twice(visible, subset) for k in range(1, len(visible) + 1)
               for subset in itertools.combinations(range(len(visible)), k)
               if _spaced(subset, directions, spacing))


def test_a_solve_stopped_by_its_time_limit_keeps_its_warm_start_and_claims_no_proof():
    """A scan-sized random instance and a limit far too short for the root LP: the solver has
    no bound (infinity) and may not even have taken the warm start."""
    rng = np.random.default_rng(5)
    V = rng.random((400, 1500)) < 0.3
    dirs = rng.normal(size=(400, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    start = [0]
    for d in range(1, 400):
        if len(start) < 10 and exact.keeps_spacing(start + [d], dirs, 15.0):
            start.append(d)
    got = int(exact.reconstructed(V, start).sum())
    for limit in (0.01, 0.05):
        r = exact.max_coverage(V, 10, dirs, 15.0, limit, start=start)
        assert r.feasible and r.value >= got and r.bound >= r.value
        assert r.optimal == (r.status == "Optimal" or r.value >= r.bound)
        m = exact.min_cameras(V, dirs, 15.0, 0.5, limit, start=exact.max_coverage(
            V, None, dirs, 15.0, 20.0).directions)
        assert m.status != "Infeasible" and m.bound >= 2


def test_an_empty_region_is_never_captured_by_the_regions_solve():
    V = np.zeros((4, 4), bool)
    V[[0, 1], 0] = V[[0, 1], 1] = V[[2, 3], 2] = V[[2, 3], 3] = True
    dirs = np.eye(4, 3) + [[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 1]]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    r = exact.max_regions(V, np.array([0, 0, 1, 1]), [2, 2, 0], 2, dirs, 0.0, 10.0)
    assert r.optimal and r.value == 1 and r.bound == 1      # region 2 has no target


def test_cameras_auto_never_plans_an_empty_count_when_the_solve_finds_nothing(monkeypatch):
    """A count solve stopped by its time limit before any network (a loaded machine: it once
    planned 3 cameras for the scan) falls back to the shortest start of the spaced greedy
    sequence that reaches the goal, unproven; with no such start, no count at all."""
    from types import SimpleNamespace
    rng = np.random.default_rng(2)
    V = rng.random((12, 30)) < 0.4
    V[:, 0] = False
    V[0, 0] = True                      # target 0 is seen once at most: all 30 are out of reach
    dirs = rng.normal(size=(12, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    sequence = [int(d) for d in rng.permutation(12)]
    problem = SimpleNamespace(greedy_directions=sequence,
                              settings=PlanSettings(subnet_size=3, exact_time_limit_s=10))
    monkeypatch.setattr(exact_stage, "grid_problem", lambda p: (V, dirs, 0.0))

    def nothing_found(*args, **kwargs):   # what exact.min_cameras_steps returns then
        return exact.ExactResult([], 0, 2, False, "Time limit reached", 10.0)
        yield
    monkeypatch.setattr(exact, "min_cameras_steps", nothing_found)
    share = 0.8
    result, cameras = exact.run_steps(exact_stage.count_cameras_steps(problem, share))
    need = math.ceil(share * V.shape[1] - 1e-9)
    twice = [int((V[sequence[:k]].sum(axis=0) >= 2).sum()) for k in range(1, 13)]
    k = next(i + 1 for i, t in enumerate(twice) if t >= need)      # recounted here
    assert result.value == k and sorted(result.directions) == sorted(sequence[:k])
    assert not result.optimal and "greedy" in result.status
    assert cameras == max(3, math.ceil(k / 3) * 3)
    # a goal the whole sequence does not reach: no count (the plan then says so)
    result, cameras = exact.run_steps(exact_stage.count_cameras_steps(problem, 1.0, False))
    assert cameras is None and not result.feasible
