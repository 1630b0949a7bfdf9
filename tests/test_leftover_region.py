"""Automatic tagging keeps the targets that the greedy M-camera network leaves out in a region of
their own (tagging.automatic_regions_steps), so that the other regions can be captured together;
the search ranks automatic regions after coverage and reconstructs more than that network."""
import os
import sys

import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import engines, feasibility as fe, planner
from parisian_addon.core.settings import PlanSettings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # tests/objects.py
import objects  # noqa: E402


def _scan():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, f = objects.scan()
    return bm.mesh_data(objects.link("scan", v, f))


@pytest.fixture(scope="module")
def scan_problem():
    return planner.prepare(_scan(), PlanSettings(seed=0))


def test_the_targets_the_greedy_network_misses_form_the_last_region(scan_problem):
    p = scan_problem
    R = p.settings.regions
    assert p.regions_source == "automatic" and p.leftover_region == R - 1
    g = p.feasibility["greedy_network"]
    assert len(g["azimuth_deg"]) == p.settings.cameras
    dirs = p.database.grid.nearest(np.array(g["azimuth_deg"]), np.array(g["elevation_deg"]))
    # counted from the database's visibility, not by the tagging's own helper
    twice = p.database.visible[dirs].sum(axis=0) >= 2
    valid = ~p.excluded
    left = p.target_region == R - 1
    np.testing.assert_array_equal(left[valid], ~twice[valid])
    assert 20 < left[valid].sum() < 0.2 * valid.sum()
    # the criterion (f1 of each target) captures every other region with that network, together
    ev = p.evaluator.evaluate(dirs[None], penalise_incomplete=True, graded=True)
    assert ev.captured[0].tolist() == [True] * (R - 1) + [False]
    assert p.feasibility["regions_captured_by_greedy_network"] == R - 1
    assert [r["leftover"] for r in p.feasibility["regions"]] == [False] * (R - 1) + [True]
    # captured together means capturable by the network, whatever the one-region greedy says
    assert all(r["capturable_by_network"] for r in p.feasibility["regions"][:R - 1])
    assert any("leaves out" in line for line in fe.warning_lines(p.feasibility))
    # the fix names a camera count: the greedy network stalls (no allowed direction adds a
    # target) before it reaches every target, and says how many it leaves
    more = [f for f in p.feasibility["suggestions"] if f.get("setting") == "cameras"]
    assert len(more) == 1 and more[0]["value"] > p.settings.cameras
    assert more[0]["value"] % p.settings.subnet_size == 0 and "all but" in more[0]["text"]
    # the greedy network keeps the engines' spacing rule
    units = engines.sphere_positions(*p.database.grid.angles(), (0.0, 0.0, 0.0), 1.0)[dirs]
    assert engines.spacing_violations(units[None], p.settings.min_camera_spacing_deg)[0] == 0


def test_without_the_exact_stage_the_search_reconstructs_more_than_the_greedy_network():
    # automatic regions rank after coverage in the engine and the refinement too (docs/design.md,
    # "Coverage first for automatic regions"): the plan reconstructs at least what its greedy
    # start does, recounted from the database at the greedy network's directions
    problem, rep = planner.plan(_scan(), PlanSettings(seed=4, generations=30, exact=False))
    assert rep["feasibility"]["leftover_region"] == problem.settings.regions - 1
    g = rep["feasibility"]["greedy_network"]
    dirs = problem.database.grid.nearest(np.array(g["azimuth_deg"]), np.array(g["elevation_deg"]))
    greedy = int((problem.database.visible[dirs][:, ~problem.excluded].sum(axis=0) >= 2).sum())
    assert rep["summary"]["n_reconstructable"] > greedy
    az = np.radians([c["azimuth_deg"] for c in rep["cameras"]])
    el = np.radians([c["elevation_deg"] for c in rep["cameras"]])
    u = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    cos = np.clip(u @ u.T, -1, 1)[np.triu_indices(len(u), 1)]
    assert np.degrees(np.arccos(cos)).min() >= problem.settings.min_camera_spacing_deg - 1e-6


def test_with_the_exact_stage_the_plan_reconstructs_at_least_what_the_greedy_network_does():
    problem, rep = planner.plan(_scan(), PlanSettings(seed=4, generations=30))
    greedy = rep["feasibility"]["coverage_bound"]["greedy_targets"]
    assert rep["summary"]["n_reconstructable"] >= greedy
    compared = rep["summary"]["optimality"]["networks_compared"]["candidates"]
    assert rep["summary"]["n_reconstructable"] == max(c["reconstructed"] for c in compared)


def test_no_leftover_region_where_the_greedy_network_reaches_every_target():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    md = bm.mesh_data(bm.create_default_object())
    p = planner.prepare(md, PlanSettings(retag_regions=True, generations=1))
    assert p.regions_source == "automatic" and p.leftover_region is None
    assert p.feasibility["coverage_bound"]["greedy_targets"] == int((~p.excluded).sum())
    assert not any(r["leftover"] for r in p.feasibility["regions"])


def test_the_greedy_network_never_takes_two_directions_exactly_the_spacing_apart():
    # azimuths 160, 170 and 185 degrees on the equator: in floating point the first two are a
    # hair more than 10 degrees apart, which engines.spacing_violations counts as too close
    ang = np.radians([160.0, 170.0, 185.0])
    dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], axis=1)
    V = np.zeros((3, 5), bool)
    V[1] = True                          # 170 degrees sees every target: the first choice
    V[0, :4] = True                      # then 160 would gain the most, but it stands the
    V[2, :2] = True                      # spacing away: 185 is taken
    chosen, _ = fe.greedy_network(V, 3, dirs, min_separation_deg=10.0)
    assert chosen == [1, 2]
    assert engines.spacing_violations(dirs[chosen][None], 10.0)[0] == 0


def test_padding_completes_a_greedy_network_that_stopped_early_without_crowding():
    # the 5-degree grid of the default band: three chosen directions, padded to 12 then to 100
    from parisian_addon.core.visibility import DirectionGrid
    grid = DirectionGrid(5.0, 0.0, 90.0)
    dirs = fe.direction_vectors(grid)
    start = [0, 40, 300]
    twelve = fe.padded(start, dirs, 12, 10.0)
    assert twelve[:3] == start and len(twelve) == 12 and len(set(twelve)) == 12
    assert engines.spacing_violations(dirs[twelve][None], 10.0)[0] == 0
    # brute force: each added direction is (one of) the farthest from those before it
    for k in range(3, 12):
        far = np.arccos(np.clip(dirs @ dirs[twelve[:k]].T, -1, 1)).min(axis=1)
        assert far[twelve[k]] == pytest.approx(far.max(), abs=1e-9)
    # the band holds only so many directions 30 degrees apart: padding stops there
    many = fe.padded([0], dirs, 100, 30.0)
    assert 12 < len(many) < 100
    assert engines.spacing_violations(dirs[many][None], 30.0)[0] == 0
    cos = dirs @ dirs[many].T
    assert (cos.max(axis=1) > np.cos(np.radians(30.0)) - 1e-12).all()   # nothing left to add


def test_regions_kept_from_an_automatic_plan_still_name_the_leftover_region(scan_problem):
    """A plan in Blender stores its automatic regions as the face attribute; the next plan reads
    them as painted, and the feasibility step finds the leftover region again (the only region
    the greedy network misses, holding every target it misses)."""
    md = _scan()
    md.face_region = scan_problem.face_region.copy()
    p = planner.prepare(md, PlanSettings(seed=0))
    assert p.regions_source == "attribute"
    assert p.leftover_region == scan_problem.leftover_region == p.settings.regions - 1
    # painted so that the targets it misses lie in two regions: no region is named
    split = scan_problem.face_region.copy()
    left_faces = np.nonzero(split == p.settings.regions - 1)[0]
    split[left_faces[::2]] = 0
    md.face_region = split
    q = planner.prepare(md, PlanSettings(seed=0))
    assert q.regions_source == "attribute" and q.leftover_region is None
    assert not any(r["leftover"] for r in q.feasibility["regions"])
    assert not q.feasibility["regions"][0]["captured_by_greedy_network"]
    # painted so that the region of the targets it misses also holds targets it reconstructs
    # (region 0 merged into it): the warning would miscount them, so it is not named either
    merged = scan_problem.face_region.copy()
    merged[np.nonzero(merged == 0)[0][1:]] = p.settings.regions - 1   # one face keeps value 0
    md.face_region = merged
    m = planner.prepare(md, PlanSettings(seed=0))
    assert m.regions_source == "attribute" and m.leftover_region is None


def test_one_region_is_never_a_leftover_region():
    p = planner.prepare(_scan(), PlanSettings(seed=0, regions=1))
    assert p.leftover_region is None
    assert p.feasibility["regions_captured_by_greedy_network"] == 0
    assert not any("leaves out" in line for line in fe.warning_lines(p.feasibility))


def test_two_regions_are_the_captured_targets_and_the_leftover_ones(scan_problem):
    p = planner.prepare(_scan(), PlanSettings(seed=0, regions=2))
    assert p.leftover_region == 1 and p.feasibility["regions_captured_by_greedy_network"] == 1
    valid = ~p.excluded
    # the same targets as the six-region tagging keeps apart (the same greedy network)
    np.testing.assert_array_equal((p.target_region == 1)[valid],
                                  (scan_problem.target_region == 5)[valid])


def test_on_a_low_poly_mesh_the_regions_read_back_are_the_regions_tagged():
    """Below min_targets usable faces several targets share a face, and a face stores one
    region: the targets of a face share it, so a plan reading the stored regions back (after Tag
    Regions or an earlier plan) gets the same regions and the same feasibility."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    md = bm.mesh_data(objects.link("low", *objects.scan(frequency=3)))   # 180 faces
    assert len(md.polygons) < PlanSettings().min_targets
    planner._DATABASE_CACHE.clear()
    p = planner.prepare(md, PlanSettings(seed=1, retag_regions=True))
    assert len(np.unique(p.target_faces)) < len(p.target_faces)    # shared faces
    np.testing.assert_array_equal(p.target_region, p.face_region[p.target_faces])
    md.face_region = p.face_region.copy()
    q = planner.prepare(md, PlanSettings(seed=1))
    assert q.regions_source == "attribute"
    np.testing.assert_array_equal(q.target_region, p.target_region)
    assert q.leftover_region == p.leftover_region
    assert (q.feasibility["regions_captured_by_greedy_network"]
            == p.feasibility["regions_captured_by_greedy_network"])
