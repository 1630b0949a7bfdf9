"""Lens optics in a plan (docs/design.md, "Lenses"): on the scan (0.24 x 0.20 x 0.32 m) at close
range, f/8 keeps a few centimetres sharp; every observation the report keeps is sharp by the
closed form recounted here, the lens takes observations away from the same cameras, feasibility
names the targets no shot holds sharp and the f-number it suggests holds every one."""
import os
import sys

import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import optics as opt
from parisian_addon.core import planner
from parisian_addon.core.settings import PlanSettings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # tests/objects.py
import objects  # noqa: E402

QUICK = dict(seed=4, population=10, generations=8, max_targets=400, min_targets=400,
             exact_time_limit_s=3.0, radius=0.55)


@pytest.fixture(scope="module")
def scan_mesh():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, f = objects.scan(frequency=6, seed=2)
    return bm.mesh_data(objects.link("scan", v, f))


@pytest.fixture(scope="module")
def lens_plan(scan_mesh):
    return planner.plan(scan_mesh, PlanSettings(f_number=8.0, coc_px=2.0, **QUICK))[1]


def test_every_kept_observation_is_sharp_by_the_closed_form(lens_plan):
    r = lens_plan
    assert r["lens"]["f_number"] == 8.0 and r["lens"]["dropped_blurred"] > 0
    f_px = r["cameras"][0]["K"][0][0]
    aperture = 50.0 / 8.0 / 1000.0                      # metres
    n_obs = 0
    for t in r["targets"]:
        X = np.append(t["position"], 1.0)
        for o in t["observations"]:
            c = r["cameras"][o["camera"]]
            depth = np.asarray(c["P"])[2] @ X
            s = c["focus_distance"]
            blur = f_px * aperture * abs(depth - s) / (depth * s)
            assert o["blur_px"] == pytest.approx(blur, rel=1e-6)
            assert blur <= 2.0 + 1e-9
            n_obs += 1
    assert n_obs > 500
    # the shots focus within the object's depth, not at the sphere's centre plane each
    radius = r["object"]["sphere_radius"]
    focus = np.array([c["focus_distance"] for c in r["cameras"]])
    assert np.all(np.abs(focus - radius) < 0.2)


def test_the_lens_takes_observations_away_from_the_same_cameras(scan_mesh, lens_plan):
    given = [{"matrix_world": c["matrix_world"]} for c in lens_plan["cameras"]]
    pinhole = planner.plan(scan_mesh, PlanSettings(method="none", **QUICK), given)[1]
    n_lens = sum(len(t["observations"]) for t in lens_plan["targets"])
    n_pin = sum(len(t["observations"]) for t in pinhole["targets"])
    assert n_lens == lens_plan["lens"]["observations_kept"]
    assert n_pin == lens_plan["lens"]["observations_pinhole"] > n_lens
    # every kept observation is one the pinhole has too
    for a, b in zip(lens_plan["targets"], pinhole["targets"]):
        assert {o["camera"] for o in a["observations"]} <= {o["camera"] for o in b["observations"]}
    assert pinhole["summary"]["n_reconstructable"] >= lens_plan["summary"]["n_reconstructable"]


def test_feasibility_names_blurred_targets_and_its_f_number_holds_them(scan_mesh):
    s = PlanSettings(f_number=1.4, coc_px=1.0, **QUICK)
    problem = planner.prepare(scan_mesh, s)
    reasons = problem.exclusion_reasons
    assert (reasons == "blurred").sum() > 0
    fixes = [f for f in problem.feasibility["suggestions"] if f.get("setting") == "f_number"]
    assert fixes and fixes[0]["value"] > 1.4
    fixed = planner.prepare(scan_mesh, PlanSettings(f_number=fixes[0]["value"], coc_px=1.0,
                                                    **QUICK))
    assert (fixed.exclusion_reasons == "blurred").sum() == 0
    # the lens took nothing away: every target is observed as by a pinhole
    assert np.array_equal(fixed.database.n_pinhole, fixed.database.visible.sum(axis=0))


def test_the_database_keeps_only_sharp_pairs(scan_mesh):
    s = PlanSettings(f_number=8.0, coc_px=2.0, focus="centre", **QUICK)
    problem = planner.prepare(scan_mesh, s)
    db = problem.database
    az, el = db.grid.angles()
    _, P = problem.sphere.cameras(az, el, problem.intrinsics.K())
    depth = opt.depths(P, problem.X).T                          # (D, T)
    radius = problem.sphere.radius
    f_px = problem.intrinsics.K()[0, 0]
    blur = f_px * (0.05 / 8.0) * np.abs(depth - radius) / (depth * radius)
    assert not np.any(db.visible & (blur > 2.0 + 1e-9))
    assert db.n_pinhole.sum() > db.visible.sum()


def test_plan_cameras_get_the_plan_depth_of_field(lens_plan):
    """Blender's cameras focus where the plan says, with its f-number as Blender reads it (the
    aperture lens / f-stop with the lens's mm as thousandths of a scene unit: a point source
    rendered in Cycles at f/2.8 measured the same blur in a metre scene and, with the f-stop
    scaled by mm_per_unit / 1000, in a millimetre scene: docs/design.md, "Lenses")."""
    from parisian_addon.blender import scene as bscene

    bscene.build_result(bpy.context.scene, "scan", lens_plan)
    obs = bscene.result_cameras("scan")
    assert len(obs) == len(lens_plan["cameras"])
    for ob, c in zip(obs, lens_plan["cameras"]):
        dof = ob.data.dof
        assert dof.use_dof and dof.aperture_blades == 0 and dof.focus_object is None
        assert dof.focus_distance == pytest.approx(c["focus_distance"], rel=1e-6)
        assert dof.aperture_fstop == pytest.approx(8.0)
    data = bpy.data.cameras.new("mm camera")
    bscene.set_camera_lens(data, {"f_number": 8.0, "focus_distance": 450.0}, mm_per_unit=1.0)
    assert (data.dof.aperture_fstop, data.dof.focus_distance) == pytest.approx((0.008, 450.0))
    bscene.set_camera_lens(data, {}, mm_per_unit=1.0)        # a pinhole plan: no depth of field
    assert not data.dof.use_dof
    bscene.clear_result("scan")
