"""The Blender UI with the ``bpy`` wheel: Plan Cameras: results, re-planning, other methods, world space and modifiers, refusals, and the timer-driven run driven by hand (timers never fire in the wheel)."""
import math

import bpy
import numpy as np
import pytest

import parisian_addon
from parisian_addon.blender import attributes as battr
from parisian_addon.blender import scene as bscene

from ui_helpers import (OBJ, default_object, fast, matrices, one_face_plane, poll_message, props,
                        report_of, result, select_only)


# ---------------------------------------------------------------- planning

def test_plan_cameras_builds_collections_and_results():
    user_cam = bpy.context.scene.camera
    user_m = matrices([user_cam])[0]
    user_colls = {c.name for c in bpy.data.collections}
    obj = default_object()
    # the paper's settings (population 30, 100 generations); seed 3 is one of the 19 in 20 seeds
    # whose run captures every region (seed 0 does not: see docs/results.md)
    bpy.context.scene.parisian_planner.seed = 3
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    parents = bscene.result_collections(OBJ)
    assert len(parents) == 1
    children = sorted(parents[0].children, key=lambda c: c[battr.SUBNETWORK])
    assert [c[battr.SUBNETWORK] for c in children] == [0, 1, 2]
    assert len({c.color_tag for c in children}) == 3
    assert all(len(c.objects) == 3 and all(o.type == 'CAMERA' for o in c.objects) for c in children)
    r = result(OBJ)
    assert r.n_cameras == 9 and r.generations_run == 100 and not r.cancelled
    assert r.global_fitness > 1 and 0 < r.worst_sigma_mm < 1 and 0 < r.rms_sigma_mm <= r.worst_sigma_mm
    assert r.coverage == pytest.approx(1.0) and r.all_captured and r.regions_captured == 6
    assert len(r.history()) == 100
    rep = report_of(OBJ)
    assert rep["format"] == "parisian-camera-plan" and len(rep["cameras"]) == 9
    assert {c["name"] for c in rep["cameras"]} == {o.name for o in bscene.result_cameras(OBJ)}
    assert obj.data.color_attributes.get("parisian_sigma") is not None
    assert obj.data.color_attributes.active_color.name == "parisian_sigma"
    # the user's camera, collections and the scene camera are untouched
    assert bpy.context.scene.camera == user_cam
    assert np.allclose(matrices([user_cam])[0], user_m)
    assert user_colls <= {c.name for c in bpy.data.collections}


def test_replanning_replaces_only_that_objects_result():
    a = default_object("ObjA")
    b = default_object("ObjB", select=False)
    b.location.x = 3.0
    fast()
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    select_only(b)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    b_cams = bscene.result_cameras("ObjB")
    b_names, b_mats = [c.name for c in b_cams], matrices(b_cams)
    select_only(a)
    props().seed = 3
    a_before = matrices(bscene.result_cameras("ObjA"))
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    assert len(bscene.result_collections("ObjA")) == 1
    a_cams = bscene.result_cameras("ObjA")
    assert len(a_cams) == 9 and not any(c.name.endswith(".001") for c in a_cams)
    assert not all(np.allclose(x, y) for x, y in zip(a_before, matrices(a_cams)))
    assert [c.name for c in bscene.result_cameras("ObjB")] == b_names
    assert all(np.allclose(x, y) for x, y in zip(b_mats, matrices(bscene.result_cameras("ObjB"))))
    assert len([r for r in props().results if r.kind == "PLAN"]) == 2
    assert bpy.context.scene.camera.name == "Camera"


def test_scene_camera_set_to_a_planned_camera_stays_active_after_replan():
    default_object()
    fast()
    bpy.ops.parisian.plan_cameras()
    cam = bscene.result_cameras(OBJ)[4]
    bpy.context.scene.camera = cam
    props().seed = 5
    bpy.ops.parisian.plan_cameras()
    new = bpy.context.scene.camera
    assert new is not None and new in bscene.result_cameras(OBJ) and new["parisian_index"] == 4


@pytest.mark.parametrize("method", ["canonical", "ring", "random"])
def test_other_methods(method):
    default_object()
    fast(method=method)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    assert len(bscene.result_cameras(OBJ)) == 9
    assert result(OBJ).method == method


def test_rotated_scaled_object_plans_in_world_space():
    obj = default_object()
    obj.rotation_euler = (0.3, 0.0, math.radians(40))
    obj.scale = (2.0, 2.0, 2.0)
    obj.location = (1.0, -2.0, 0.5)
    bpy.context.view_layer.update()
    fast()
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of(OBJ)
    world = np.array([list(obj.matrix_world @ v.co) for v in obj.data.vertices])
    assert np.allclose(rep["object"]["center"], 0.5 * (world.min(0) + world.max(0)), atol=1e-6)
    for c in rep["cameras"]:
        d = np.linalg.norm(np.array(c["location"]) - rep["object"]["center"])
        assert d == pytest.approx(rep["object"]["sphere_radius"], rel=1e-6)
    assert result(OBJ).coverage > 0.5


def test_mesh_with_modifiers_plans_on_the_evaluated_mesh():
    bpy.data.objects["Cube"].select_set(True)
    cube = bpy.data.objects["Cube"]
    select_only(cube)
    mod = cube.modifiers.new("Subdivision", 'SUBSURF')
    mod.levels = 2
    fast(regions=4, cameras=6, subnet_size=2, max_targets=500)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of("Cube")
    assert rep["object"]["n_faces"] == 6 * 16 and len(cube.data.polygons) == 6
    assert len(bscene.result_cameras("Cube")) == 6
    assert rep["object"]["modifiers"] == ["Subdivision"]
    # faces differ from the base mesh: each of the 6 faces shows its nearest target, and said so
    from parisian_addon.ui.jobs import scheduler
    assert any("nearest target" in n for n in scheduler.last().notes)
    assert cube.data.color_attributes.get("parisian_sigma") is not None
    face_mm = np.empty(6, np.float32)
    cube.data.attributes["parisian_sigma_mm"].data.foreach_get("value", face_mm)
    X = np.array([t["position"] for t in rep["targets"]])
    for f in range(6):
        c = np.array(cube.data.polygons[f].center)
        t = rep["targets"][int(np.argmin(np.linalg.norm(X - c, axis=1)))]
        expected = t["sigma_total"] * 1000.0 if t["covariance"] is not None else np.nan
        np.testing.assert_allclose(face_mm[f], expected, rtol=1e-5)


# ---------------------------------------------------------------- refusals

def test_refuses_a_non_mesh():
    select_only(bpy.data.objects["Camera"])
    msg = poll_message(bpy.ops.parisian.plan_cameras)
    assert "'Camera' is a camera, not a mesh" in msg


def test_refuses_no_active_object():
    select_only()
    assert "no active object" in poll_message(bpy.ops.parisian.plan_cameras)


def test_refuses_an_empty_mesh():
    me = bpy.data.meshes.new("Nothing")
    obj = bpy.data.objects.new("Nothing", me)
    bpy.context.scene.collection.objects.link(obj)
    select_only(obj)
    assert "has no faces" in poll_message(bpy.ops.parisian.plan_cameras)
    assert "has no faces" in poll_message(bpy.ops.parisian.tag_regions)


def test_refuses_edit_mode():
    select_only(bpy.data.objects["Cube"])
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        assert "edit mode" in poll_message(bpy.ops.parisian.plan_cameras)
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')


def test_refuses_several_selected_meshes_unless_target_is_set():
    obj = default_object()
    cube = bpy.data.objects["Cube"]
    select_only(obj, cube)
    assert "2 meshes are selected" in poll_message(bpy.ops.parisian.plan_cameras)
    fast(target=obj)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    assert len(bscene.result_cameras(OBJ)) == 9 and not bscene.result_collections("Cube")


def test_refuses_a_linked_object(tmp_path):
    lib = tmp_path / "lib.blend"
    cube = bpy.data.objects["Cube"]
    cube.name = "LibCube"
    bpy.data.libraries.write(str(lib), {cube})
    bpy.ops.wm.read_homefile(app_template="")
    with bpy.data.libraries.load(str(lib), link=True) as (src, dst):
        dst.objects = ["LibCube"]
    linked = dst.objects[0]
    bpy.context.scene.collection.objects.link(linked)
    bpy.data.objects["Cube"].select_set(False)
    select_only(linked)
    msg = poll_message(bpy.ops.parisian.plan_cameras)
    assert "is linked from" in msg and "make it local" in msg.lower()


def test_bad_settings_are_reported_and_nothing_is_built():
    default_object()
    fast(cameras=8, subnet_size=3)
    with pytest.raises(RuntimeError, match="multiple of the subnetwork size"):
        bpy.ops.parisian.plan_cameras()
    one_face_plane()
    fast(cameras=9, subnet_size=3, regions=6)
    with pytest.raises(RuntimeError, match="6 regions asked for"):
        bpy.ops.parisian.plan_cameras()
    assert not [c for c in bpy.data.collections if c.get(battr.PLAN_FOR)]
    assert len(props().results) == 0


def test_operators_refuse_while_a_plan_runs():
    default_object()
    fast(generations=50)
    bpy.ops.parisian.plan_cameras(mode='TIMER')
    for op in (bpy.ops.parisian.plan_cameras, bpy.ops.parisian.tag_regions,
               bpy.ops.parisian.clear_plan):
        assert "a plan is running" in poll_message(op)


# ---------------------------------------------------------------- the timer-driven run

def _start_timer_run(generations=40):
    from parisian_addon.ui.jobs import scheduler
    default_object()
    fast(generations=generations)
    assert bpy.ops.parisian.plan_cameras(mode='TIMER') == {'FINISHED'}
    run = scheduler.active()
    assert run is not None and run.running
    return scheduler, run


def test_timer_run_slices_and_finishes():
    scheduler, run = _start_timer_run(generations=20)
    assert bpy.app.timers.is_registered(scheduler._timer)
    ticks = 0
    while scheduler.tick():
        ticks += 1
        assert not bscene.result_collections(OBJ)  # nothing is built until the end
    assert run.status == "FINISHED" and scheduler.active() is None and ticks >= 1
    assert len(bscene.result_cameras(OBJ)) == 9 and result(OBJ).generations_run == 20
    # slices stay short (the last one builds the report and the collections)
    assert np.median(run.slice_times) < 0.2


def test_cancel_keeps_the_best_network_so_far():
    scheduler, run = _start_timer_run(generations=40)
    while run.generation < 3:
        scheduler.tick()
    assert bpy.ops.parisian.cancel_plan() == {'FINISHED'}
    assert run.status == "CANCELLED" and scheduler.active() is None
    r = result(OBJ)
    assert r.cancelled and 3 <= r.generations_run < 40 and r.generations_total == 40
    assert len(bscene.result_cameras(OBJ)) == 9
    assert "no plan is running" in poll_message(bpy.ops.parisian.cancel_plan)


def test_what_the_plan_decided_reaches_the_panel_notes():
    """The report's notes (here: a cancel during the refinement keeps the engine's network)
    are the run's notes, which the sidebar shows and the operator reports."""
    scheduler, run = _start_timer_run(generations=5)
    while run.pipeline.phase != "refine":
        assert scheduler.tick()
    assert bpy.ops.parisian.cancel_plan() == {'FINISHED'}
    assert run.status == "CANCELLED"
    note = "cancelled during refinement: the engine's network, unrefined"
    assert note in report_of(OBJ)["notes"] and note in run.notes


def test_cancel_before_the_first_generation_builds_nothing():
    scheduler, run = _start_timer_run()
    bpy.ops.parisian.cancel_plan()
    assert run.status == "CANCELLED" and "nothing was created" in run.message
    assert not bscene.result_collections(OBJ) and len(props().results) == 0


def test_deleting_the_object_mid_run_stops_cleanly():
    scheduler, run = _start_timer_run()
    while run.generation < 2:
        scheduler.tick()
    bpy.data.objects.remove(bpy.data.objects[OBJ])
    assert scheduler.tick() is False
    assert run.status == "ABORTED" and "deleted" in run.message and scheduler.active() is None
    assert not [c for c in bpy.data.collections if c.get(battr.PLAN_FOR)]
    assert not [o for o in bpy.data.objects if o.get(battr.SUBNETWORK) is not None]
    assert len(props().results) == 0


def test_loading_a_file_mid_run_stops_cleanly():
    scheduler, run = _start_timer_run()
    scheduler.tick()
    bpy.ops.wm.read_homefile(app_template="")
    assert run.status == "ABORTED" and scheduler.active() is None
    assert not bpy.app.timers.is_registered(scheduler._timer)
    assert not [c for c in bpy.data.collections if c.get(battr.PLAN_FOR)]


def test_disabling_the_addon_mid_run_stops_cleanly():
    scheduler, run = _start_timer_run()
    scheduler.tick()
    parisian_addon.unregister()
    try:
        assert run.status == "ABORTED" and scheduler.active() is None
        assert not bpy.app.timers.is_registered(scheduler._timer)
        assert not [c for c in bpy.data.collections if c.get(battr.PLAN_FOR)]
    finally:
        parisian_addon.register()


def test_other_meshes_block_views_unless_told_otherwise():
    obj = default_object()
    fast(generations=2)
    props().occluder_mode = 'ALL'          # the start-up cube encloses the object
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of(OBJ)
    assert rep["object"]["occluders"] == ["Cube"]
    assert rep["summary"]["coverage"] == 0.0
    assert rep["feasibility"]["excluded_by_reason"] == {"occluded": len(rep["targets"])}
    props().occluder_mode = 'COLLECTION'
    props().occluder_collection = bpy.data.collections.new("Fixtures")  # empty: blocks nothing
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of(OBJ)
    assert rep["object"]["occluders"] == [] and rep["summary"]["coverage"] > 0.5
    assert obj.name in bpy.data.objects


def test_a_plan_waits_while_its_mesh_is_in_edit_mode():
    """Edit Mode mid-run: the run pauses (a mesh in Edit Mode takes no attributes), goes on in
    object mode and builds the plan."""
    scheduler, run = _start_timer_run(generations=20)
    while run.generation < 2:
        scheduler.tick()
    bpy.ops.object.mode_set(mode='EDIT')
    g = run.generation
    assert scheduler.tick() is True and run.generation == g and "edit mode" in run.message
    bpy.ops.object.mode_set(mode='OBJECT')
    while scheduler.tick():
        pass
    assert run.status == "FINISHED" and len(bscene.result_cameras(OBJ)) == 9
    assert battr.read_regions(bpy.data.objects[OBJ].data) is not None


def test_a_plan_cancelled_in_edit_mode_builds_nothing_and_says_why():
    scheduler, run = _start_timer_run(generations=20)
    while run.generation < 2:
        scheduler.tick()
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.parisian.cancel_plan()
    assert run.status == "FAILED" and "edit mode" in run.message
    bpy.ops.object.mode_set(mode='OBJECT')
    assert not bscene.result_collections(OBJ) and len(props().results) == 0
