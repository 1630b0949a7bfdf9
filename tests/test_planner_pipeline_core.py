"""The plan pipeline's later stages without Blender (core/planner.py, small problems of
tests/core_problem.py): a cancel during the exact stage or the camera count keeps what it says it
keeps, ``--cameras auto`` replans at the count it found (population grown with it), the count
equals a brute force over every subset, and the exact stage's network is the one the report
gives."""
import os
import sys

import numpy as np
import pytest

from parisian_addon.core import exact, planner
from parisian_addon.core.network_cameras import PlanError

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from core_problem import box_mesh, small_settings  # noqa: E402

pytestmark = pytest.mark.skipif(not exact.available(), reason="needs highspy")


def _until(settings, phase):
    """A pipeline stepped until it is in ``phase`` (or done)."""
    pl = planner.PlanPipeline(box_mesh(), settings, mm_per_unit=10.0)
    while pl.phase != phase and pl.step():
        pass
    return pl


def _angles(cameras):
    return [(round(c["azimuth_deg"] % 360.0, 9), round(c["elevation_deg"], 9)) for c in cameras]


def _network_angles(net):
    return _angles([{"azimuth_deg": a, "elevation_deg": e}
                    for a, e in zip(net.azimuth_deg, net.elevation_deg)])


def test_a_cancel_during_the_exact_stage_reports_the_refined_network():
    pl = _until(small_settings(generations=2, exact=True, exact_time_limit_s=5.0), "exact")
    assert pl.phase == "exact" and pl.network is not None
    refined = pl.network
    assert pl.cancel() is True and pl.done
    rep = pl.report
    assert rep["cancelled"] is True and pl.exact_result is None
    assert rep["notes"] == ["cancelled during the exact stage: the refined network"]
    assert _angles(rep["cameras"]) == _network_angles(refined)
    assert pl.cancel() is True          # done: nothing more
    # the same plan run to its end keeps a network the exact stage measured
    full = planner.PlanPipeline(box_mesh(), small_settings(generations=2, exact=True,
                                                           exact_time_limit_s=5.0),
                                mm_per_unit=10.0)
    rep_full = full.run()
    compared = rep_full["summary"]["optimality"]["networks_compared"]
    # the kept candidate is the largest by (painted regions, within the spec, reconstructed,
    # -worst f1), the first of equals
    order = [(c["regions_captured"], c["within_spec"], c["reconstructed"],
              -(c["worst_f1"] if c["worst_f1"] is not None else np.inf))
             for c in compared["candidates"]]
    best = max(range(len(order)), key=lambda i: (order[i], -i))
    assert compared["kept"] == compared["candidates"][best]["name"]
    assert rep_full["summary"]["n_reconstructable"] == compared["candidates"][best]["reconstructed"]
    assert not rep_full["cancelled"] and not any("cancelled" in n for n in rep_full["notes"])
    kept = full.network          # the candidate the exact stage kept is the plan's network
    assert _angles(rep_full["cameras"]) == _network_angles(kept)
    assert full.timing["exact_s"] > 0 and full.timing["visibility_s"] > 0


def test_close_ends_a_running_plan_without_a_report():
    pl = _until(small_settings(generations=5, refine=False), "optimise")
    pl.step()
    assert pl.phase == "optimise" and pl.generation >= 1
    pl.close()
    assert pl.done and pl.report is None and pl.step() is False
    pl.close()                      # again: nothing changes
    assert pl.done and pl.report is None


def test_plan_evaluates_the_cameras_given():
    seeds = [{"azimuth_deg": 40.0 * k, "elevation_deg": 25.0} for k in range(6)]
    _, rep = planner.plan(box_mesh(), small_settings(method="none"), seeds, mm_per_unit=10.0)
    assert _angles(rep["cameras"]) == [(40.0 * k, 25.0) for k in range(6)]


def test_a_cancel_while_counting_cameras_has_nothing_to_keep():
    pl = _until(small_settings(generations=2, exact=True, cameras_auto=True), "count")
    assert pl.phase == "count" and not pl.can_keep_result()
    assert pl.cancel() is False and pl.done and pl.report is None
    assert pl.step() is False


def test_cameras_auto_replans_at_the_count_with_a_population_to_match():
    s = small_settings(generations=1, exact=True, cameras_auto=True, refine=False, cameras=3,
                       subnet_size=3, population=2)
    pl = planner.PlanPipeline(box_mesh(), s, mm_per_unit=10.0)
    rep = pl.run()
    n = pl.count_result.value
    M = pl.settings.cameras
    assert M % 3 == 0 and M >= n > 3 and len(rep["cameras"]) == M
    assert pl.settings.population == max(2, M // 3) == rep["settings"]["population"]
    assert pl.problem.settings.cameras == M          # prepared again at the count
    assert rep["summary"]["cameras_auto"]["value"] == n


def test_cameras_auto_counts_the_shots_a_brute_force_finds_on_a_small_problem():
    """The count of ``--cameras auto`` against every subset of the grid: the fewest spaced
    directions that observe every reconstructable target twice, on a 45-degree grid."""
    from itertools import combinations
    s = small_settings(generations=1, exact=True, cameras_auto=True, refine=False,
                       grid_step=45.0, min_camera_spacing_deg=40.0)
    pl = planner.PlanPipeline(box_mesh(), s, mm_per_unit=10.0)
    pl.run()
    p = pl.problem
    V = p.database.visible[:, ~p.excluded]
    dirs = planner.feas.direction_vectors(p.database.grid)
    reach = V.sum(axis=0) >= 2
    cos = np.cos(np.radians(40.0))
    best = None
    for k in range(2, len(V) + 1):
        for c in combinations(range(len(V)), k):
            d = dirs[list(c)]
            g = d @ d.T
            if (g[np.triu_indices(k, 1)] >= cos).any():
                continue
            if np.all(V[list(c)].sum(axis=0)[reach] >= 2):
                best = k
                break
        if best is not None:
            break
    assert pl.count_result.value == best and 2 < best < len(V)


def test_the_preparation_time_adds_up_over_its_slices():
    import time
    pl = planner.PlanPipeline(box_mesh(), small_settings(generations=1, refine=False),
                              mm_per_unit=10.0)
    planner._DATABASE_CACHE.clear()
    spent, slices = 0.0, 0
    while pl.phase == "prepare":
        t0 = time.perf_counter()
        pl.step()
        spent += time.perf_counter() - t0
        slices += 1
    assert slices > 3
    assert 0.5 * spent <= pl.timing["visibility_s"] <= spent
    pl.close()


def _result(status, value=0, directions=(), optimal=False, bound=2):
    return exact.ExactResult(list(directions), value, bound, optimal, status, 0.1,
                             feasible=status != "Infeasible")


@pytest.mark.parametrize("share,text", [(1.0, "every reconstructable target"),
                                        (0.9, "90% of the reconstructable targets")])
def test_a_count_without_a_network_refuses_with_the_reason(share, text):
    """``--cameras auto`` when the count found no network: proven impossible, or the solve ran
    out of time; the message names the goal, the spacing or the time limit, and the fix."""
    s = small_settings(cameras_auto=True, exact=True, coverage_min=share,
                       min_camera_spacing_deg=12.5, exact_time_limit_s=7.0)
    pl = planner.PlanPipeline(box_mesh(), s, mm_per_unit=10.0)
    with pytest.raises(PlanError) as err:
        pl._counted(_result("Infeasible"), None)
    assert str(err.value) == (f"no network keeping the minimum spacing of 12.5 degrees "
                              f"reconstructs {text} (proven): lower --coverage-min or "
                              f"--min-spacing")
    with pytest.raises(PlanError) as err:
        pl._counted(_result("Time limit reached"), None)
    assert str(err.value) == (f"--cameras auto found no network that reconstructs {text} "
                              f"within the exact time limit (7 s): raise --exact-time-limit or "
                              f"give --cameras")
    pl.close()


def test_a_count_replans_with_the_scenes_unit_and_notes_the_count():
    """The count's plan is prepared again at the new M with the scene's unit (a lens reads it)
    and its note counts the valid targets."""
    s = small_settings(cameras_auto=True, exact=True, f_number=2.0, focus="auto")
    pl = _until(s, "count")
    assert pl.problem.optics.mm_per_unit == 10.0
    n_valid = int((~pl.problem.excluded).sum())
    res = _result("Optimal", 5, range(5), optimal=True, bound=5)
    pl._counted(res, 6)
    from parisian_addon.core import exact_stage
    assert pl.notes[-1] == exact_stage.count_note(res, 6, 1.0, n_valid)
    assert pl.settings.cameras == 6 and pl.phase == "prepare"
    while pl.phase == "prepare":
        pl.step()
    assert pl.problem.settings.cameras == 6 and pl.problem.optics.mm_per_unit == 10.0
    pl.close()


def test_prepare_and_plan_pass_the_scene_unit_and_the_candidate_poses():
    """``prepare`` gives the lens the scene's unit; ``plan`` plans a candidates rig from the
    poses it is given (every camera one of them)."""
    p = planner.prepare(box_mesh(), small_settings(f_number=2.0, focus="auto"), mm_per_unit=25.4)
    assert p.optics.mm_per_unit == 25.4
    ring = [{"azimuth_deg": 45.0 * k, "elevation_deg": 20.0} for k in range(8)]
    _, rep = planner.plan(box_mesh(), small_settings(rig="candidates", candidates="given",
                                                      cameras=3, min_camera_spacing_deg=0.0),
                          mm_per_unit=10.0, candidates=ring)
    chosen = _angles(rep["cameras"])
    assert len(chosen) == 3 and set(chosen) <= {(45.0 * k, 20.0) for k in range(8)}
