"""The Blender UI (``parisian_addon.ui``) with the ``bpy`` wheel: every operator through
``bpy.ops``, the refusals, re-planning, settings and results through save and reload, the
timer-driven run driven by hand (timers never fire in the wheel), and clean (un)registration.

Small populations and generation counts keep it fast; the visibility database of the built-in
object is cached by the core between plans with the same geometry and settings.
"""
import dataclasses
import json
import math
import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import parisian_addon  # noqa: E402
from parisian_addon.blender import mesh as bmesh  # noqa: E402
from parisian_addon.blender import scene as bscene  # noqa: E402
from parisian_addon.blender import attributes as battr  # noqa: E402
from parisian_addon.core.settings import PlanSettings  # noqa: E402

OBJ = "ParisianTestObject"


@pytest.fixture(scope="module", autouse=True)
def addon():
    parisian_addon.register()
    yield
    parisian_addon.unregister()


@pytest.fixture(autouse=True)
def fresh_file():
    bpy.ops.wm.read_homefile(app_template="")
    yield
    from parisian_addon.ui import runner
    runner.stop("end of test")


# ---------------------------------------------------------------- helpers

def props():
    return bpy.context.scene.parisian_planner


def fast(**kw):
    p = props()
    p.population, p.generations = 10, 5
    for k, v in kw.items():
        setattr(p, k, v)
    return p


def select_only(*objs):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objs[0] if objs else None


def default_object(name=OBJ, select=True):
    obj = bmesh.create_default_object(bpy.context, name)
    if select:
        select_only(obj)
    return obj


def poll_message(op):
    """The message of a refused operator (its poll() failed)."""
    with pytest.raises(RuntimeError) as err:
        op()
    return str(err.value)


def result(name, kind="PLAN"):
    return next((r for r in props().results if r.object_name == name and r.kind == kind), None)


def report_of(name, kind="PLAN"):
    r = result(name, kind)
    return json.loads(bpy.data.texts[r.text_name].as_string())


def matrices(objs):
    return [np.array([list(r) for r in o.matrix_world]) for o in objs]


# ---------------------------------------------------------------- registration and settings

def test_register_unregister_is_clean():
    from parisian_addon.ui import ops, panel, props as uprops, runner
    classes = uprops.CLASSES + ops.CLASSES + panel.CLASSES
    assert all(c.is_registered for c in classes)
    assert hasattr(bpy.types.Scene, "parisian_planner")
    assert runner._on_load_pre in bpy.app.handlers.load_pre
    assert all(fn in getattr(bpy.app.handlers, name) for name, fn in runner._HANDLERS)
    assert bpy.ops.parisian.plan_cameras.idname() == "PARISIAN_OT_plan_cameras"
    parisian_addon.unregister()
    try:
        assert not any(c.is_registered for c in classes)
        assert not hasattr(bpy.types.Scene, "parisian_planner")
        assert runner._on_load_pre not in bpy.app.handlers.load_pre
        assert not any(fn in getattr(bpy.app.handlers, name) for name, fn in runner._HANDLERS)
        assert not hasattr(bpy.types, "PARISIAN_OT_plan_cameras")
        assert not hasattr(bpy.types, "PARISIAN_PT_run")
    finally:
        parisian_addon.register()
    assert all(c.is_registered for c in classes)
    bpy.context.view_layer.objects.active = None
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    assert not bpy.ops.parisian.plan_cameras.poll()        # no mesh to plan for...
    bpy.context.view_layer.objects.active = bpy.data.objects["Cube"]
    assert bpy.ops.parisian.plan_cameras.poll()            # ...until the cube is active


def test_package_imports_without_registering():
    import importlib
    mod = importlib.import_module("parisian_addon")
    assert callable(mod.register) and callable(mod.unregister)


def test_default_properties_are_plan_settings_defaults():
    from parisian_addon.ui import props as uprops
    s = uprops.plan_settings(props())
    assert s.to_dict() == PlanSettings().to_dict()
    names = {f.name for f in dataclasses.fields(PlanSettings)}
    assert names == set(uprops.settings_dict(props()))


def test_every_setting_has_a_tooltip():
    from parisian_addon.ui.props import ParisianPlannerSettings
    for prop in ParisianPlannerSettings.bl_rna.properties:
        if prop.identifier in ("rna_type", "name", "results"):
            continue
        assert len(prop.description) > 15, prop.identifier
    # units and paper values where there are some
    d = {p.identifier: p.description for p in ParisianPlannerSettings.bl_rna.properties}
    assert "Paper: 30" in d["population"] and "Paper: 0.75" in d["sharing_radius"]
    assert "millimetres" in d["lens"] and "degrees" in d["max_incidence"]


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
    # faces differ from the base mesh: no per-face colours, and said so
    from parisian_addon.ui import runner
    assert any("face count" in n for n in runner.last().notes)
    assert cube.data.color_attributes.get("parisian_sigma") is None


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
    plane = bpy.data.meshes.new("Plane")
    plane.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [], [(0, 1, 2, 3)])
    ob = bpy.data.objects.new("Plane", plane)
    bpy.context.scene.collection.objects.link(ob)
    select_only(ob)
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
    from parisian_addon.ui import runner
    default_object()
    fast(generations=generations)
    assert bpy.ops.parisian.plan_cameras(mode='TIMER') == {'FINISHED'}
    run = runner.active()
    assert run is not None and run.running
    return runner, run


def test_timer_run_slices_and_finishes():
    runner, run = _start_timer_run(generations=20)
    assert bpy.app.timers.is_registered(runner._timer)
    ticks = 0
    while runner.tick():
        ticks += 1
        assert not bscene.result_collections(OBJ)  # nothing is built until the end
    assert run.status == "FINISHED" and runner.active() is None and ticks >= 1
    assert len(bscene.result_cameras(OBJ)) == 9 and result(OBJ).generations_run == 20
    # slices stay short (the last one builds the report and the collections)
    assert np.median(run.slice_times) < 0.2


def test_cancel_keeps_the_best_network_so_far():
    runner, run = _start_timer_run(generations=40)
    while run.generation < 3:
        runner.tick()
    assert bpy.ops.parisian.cancel_plan() == {'FINISHED'}
    assert run.status == "CANCELLED" and runner.active() is None
    r = result(OBJ)
    assert r.cancelled and 3 <= r.generations_run < 40 and r.generations_total == 40
    assert len(bscene.result_cameras(OBJ)) == 9
    assert "no plan is running" in poll_message(bpy.ops.parisian.cancel_plan)


def test_cancel_before_the_first_generation_builds_nothing():
    runner, run = _start_timer_run()
    bpy.ops.parisian.cancel_plan()
    assert run.status == "CANCELLED" and "nothing was created" in run.message
    assert not bscene.result_collections(OBJ) and len(props().results) == 0


def test_deleting_the_object_mid_run_stops_cleanly():
    runner, run = _start_timer_run()
    while run.generation < 2:
        runner.tick()
    bpy.data.objects.remove(bpy.data.objects[OBJ])
    assert runner.tick() is False
    assert run.status == "ABORTED" and "deleted" in run.message and runner.active() is None
    assert not [c for c in bpy.data.collections if c.get(battr.PLAN_FOR)]
    assert not [o for o in bpy.data.objects if o.get(battr.SUBNETWORK) is not None]
    assert len(props().results) == 0


def test_loading_a_file_mid_run_stops_cleanly():
    runner, run = _start_timer_run()
    runner.tick()
    bpy.ops.wm.read_homefile(app_template="")
    assert run.status == "ABORTED" and runner.active() is None
    assert not bpy.app.timers.is_registered(runner._timer)
    assert not [c for c in bpy.data.collections if c.get(battr.PLAN_FOR)]


def test_disabling_the_addon_mid_run_stops_cleanly():
    runner, run = _start_timer_run()
    runner.tick()
    parisian_addon.unregister()
    try:
        assert run.status == "ABORTED" and runner.active() is None
        assert not bpy.app.timers.is_registered(runner._timer)
        assert not [c for c in bpy.data.collections if c.get(battr.PLAN_FOR)]
    finally:
        parisian_addon.register()


# ---------------------------------------------------------------- regions

def _plain_default_object():
    obj = default_object()
    obj.data.attributes.remove(obj.data.attributes[battr.REGION])
    return obj


def test_tag_regions_partitions_and_colours():
    obj = _plain_default_object()
    props().regions = 4
    assert bpy.ops.parisian.tag_regions() == {'FINISHED'}
    from parisian_addon.ui import results
    labels = battr.read_regions(obj.data)
    assert sorted(np.unique(labels)) == [0, 1, 2, 3]
    colors = obj.data.color_attributes.get(battr.REGION_COLOR)
    assert colors is not None and colors.domain == 'CORNER'
    assert obj.data.color_attributes.active_color.name == battr.REGION_COLOR


def test_painted_regions_are_kept_when_asked():
    from parisian_addon.ui import results
    obj = _plain_default_object()
    painted = np.where(np.arange(len(obj.data.polygons)) % 2 == 0, 7, 9)
    attr = obj.data.attributes.new(battr.REGION, 'INT', 'FACE')
    attr.data.foreach_set("value", painted.astype(np.int32))
    props().regions = 2
    assert bpy.ops.parisian.tag_regions() == {'FINISHED'}  # keep painted is on by default
    assert np.array_equal(battr.read_regions(obj.data), painted)
    fast(regions=2, cameras=4, subnet_size=2)
    bpy.ops.parisian.plan_cameras()
    assert report_of(OBJ)["object"]["regions_source"] == "attribute"
    assert np.array_equal(battr.read_regions(obj.data), painted)  # the plan leaves them alone
    props().keep_painted = False
    props().regions = 3
    assert bpy.ops.parisian.tag_regions() == {'FINISHED'}
    assert sorted(np.unique(battr.read_regions(obj.data))) == [0, 1, 2]


def test_plan_stores_automatic_regions_on_an_untagged_mesh():
    from parisian_addon.ui import results
    obj = _plain_default_object()
    fast()
    bpy.ops.parisian.plan_cameras()
    assert report_of(OBJ)["object"]["regions_source"] == "automatic"
    assert sorted(np.unique(battr.read_regions(obj.data))) == list(range(6))


# ---------------------------------------------------------------- evaluation, clearing, display

def _user_cameras(obj, n=8):
    from mathutils import Vector
    centre = sum((obj.matrix_world @ Vector(c) for c in obj.bound_box), Vector()) / 8
    cams = []
    for i in range(n):
        a = 2 * math.pi * i / n
        data = bpy.data.cameras.new(f"MyCam{i}")
        cam = bpy.data.objects.new(f"MyCam{i}", data)
        cam.location = centre + Vector((3 * math.cos(a), 3 * math.sin(a), 2.5))
        cam.rotation_euler = (centre - cam.location).to_track_quat('-Z', 'Y').to_euler()
        bpy.context.scene.collection.objects.link(cam)
        cams.append(cam)
    bpy.context.view_layer.update()
    return cams


def test_evaluate_selected_cameras():
    obj = default_object()
    cams = _user_cameras(obj)
    before = matrices(cams)
    props().target = obj
    select_only(*cams)
    assert bpy.ops.parisian.evaluate_cameras() == {'FINISHED'}
    r = result(OBJ, "EVALUATION")
    assert r.n_cameras == 8 and r.coverage > 0.5
    rep = report_of(OBJ, "EVALUATION")
    assert [c["name"] for c in rep["cameras"]] == [c.name for c in cams]
    assert all(c["subnetwork"] == -1 for c in rep["cameras"])
    assert all(np.allclose(x, y) for x, y in zip(before, matrices(cams)))
    assert not bscene.result_collections(OBJ)
    select_only(obj)
    assert "select the cameras" in poll_message(bpy.ops.parisian.evaluate_cameras)


def test_evaluate_a_collection():
    obj = default_object()
    cams = _user_cameras(obj, 3)
    coll = bpy.data.collections.new("MyRig")
    bpy.context.scene.collection.children.link(coll)
    for c in cams:
        coll.objects.link(c)
    p = props()
    p.eval_source = 'COLLECTION'
    assert "collection that holds cameras" in poll_message(bpy.ops.parisian.evaluate_cameras)
    p.eval_collection = coll
    assert bpy.ops.parisian.evaluate_cameras() == {'FINISHED'}
    assert result(OBJ, "EVALUATION").n_cameras == 3


def test_clear_plan_removes_only_the_plan():
    obj = default_object()
    fast()
    bpy.ops.parisian.plan_cameras()
    text = result(OBJ).text_name
    assert bpy.ops.parisian.clear_plan() == {'FINISHED'}
    assert not bscene.result_collections(OBJ) and result(OBJ) is None
    assert text not in bpy.data.texts
    assert obj.data.color_attributes.get("parisian_sigma") is None
    assert obj.data.attributes.get(battr.REGION) is not None  # regions stay
    assert bpy.data.objects.get("Camera") is not None and bpy.context.scene.camera.name == "Camera"
    assert "no plan or evaluation" in poll_message(bpy.ops.parisian.clear_plan)


def test_show_colors_and_select_cameras():
    obj = default_object()
    assert "no precision colours" in str(pytest.raises(
        RuntimeError, bpy.ops.parisian.show_colors, mode='PRECISION').value)
    fast()
    bpy.ops.parisian.plan_cameras()
    assert bpy.ops.parisian.show_colors(mode='REGIONS') == {'FINISHED'}
    assert obj.data.color_attributes.active_color.name == "parisian_region_color"
    assert bpy.ops.parisian.show_colors(mode='PRECISION') == {'FINISHED'}
    assert obj.data.color_attributes.active_color.name == "parisian_sigma"
    assert bpy.ops.parisian.select_cameras(object_name=OBJ, subnetwork=1) == {'FINISHED'}
    sel = bpy.context.selected_objects
    assert len(sel) == 3 and all(o[battr.SUBNETWORK] == 1 for o in sel)


def test_reset_settings_to_paper_defaults():
    p = props()
    p.population, p.lambda1, p.max_incidence, p.auto_radius = 7, 0.2, 0.5, False
    assert bpy.ops.parisian.reset_settings() == {'FINISHED'}
    assert p.population == 30 and p.lambda1 == 1.0 and p.auto_radius
    assert math.degrees(p.max_incidence) == pytest.approx(65.0, abs=1e-4)


def test_convergence_plot_pixels():
    from parisian_addon.ui.plot import PLOT_SIZE, plot_pixels
    w, h = PLOT_SIZE
    assert plot_pixels([]).shape == (h, w, 4)
    img = plot_pixels([[1e9, 1.0], [2e9, 1.5e9], [3e9, 3e9]])
    assert img.shape == (h, w, 4) and np.isfinite(img).all()
    assert (np.abs(img[..., :3] - (0.95, 0.55, 0.15)).sum(-1) < 1e-6).sum() > 20  # the line
    assert plot_pixels([[5.0, 5.0]] * 4).shape == (h, w, 4)  # constant history


# ---------------------------------------------------------------- persistence

def test_settings_and_results_survive_save_and_reload(tmp_path):
    obj = default_object()
    p = fast(seed=11, lambda2=0.5, cameras=6, subnet_size=2, lens=35.0, resolution_x=1280,
             resolution_y=960, covariance="ml")
    p.max_incidence = math.radians(60)
    p.auto_radius, p.radius = False, 4.0
    p.target = obj
    bpy.ops.parisian.plan_cameras()
    from parisian_addon.ui import props as uprops
    before = uprops.settings_dict(p)
    summary = (result(OBJ).global_fitness, result(OBJ).worst_sigma_mm, result(OBJ).history_json)
    cams = [c.name for c in bscene.result_cameras(OBJ)]
    path = str(tmp_path / "saved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(app_template="")
    assert len(props().results) == 0
    bpy.ops.wm.open_mainfile(filepath=path)
    p = props()
    assert uprops.settings_dict(p) == before
    assert p.target is not None and p.target.name == OBJ
    r = result(OBJ)
    assert (r.global_fitness, r.worst_sigma_mm, r.history_json) == summary
    assert report_of(OBJ)["settings"]["seed"] == 11
    assert [c.name for c in bscene.result_cameras(OBJ)] == cams
    assert bscene.result_cameras(OBJ)[0].data.lens == pytest.approx(35.0)


# ---------------------------------------------------------------- render and export

def _have(module):
    import importlib.util
    return importlib.util.find_spec(f"parisian_addon.{module}") is not None


def test_export_operators_refuse_without_a_plan():
    default_object()
    if not _have("core.export"):
        assert "not available" in poll_message(bpy.ops.parisian.export_colmap)
        return
    for op in (bpy.ops.parisian.export_colmap, bpy.ops.parisian.export_nerf,
               bpy.ops.parisian.render_plan):
        assert "no plan for" in poll_message(op)


@pytest.mark.skipif(not _have("core.export"), reason="core/export.py is not there yet")
def test_export_and_import_plan(tmp_path):
    default_object()
    fast()
    bpy.ops.parisian.plan_cameras()
    assert bpy.ops.parisian.export_colmap(directory=str(tmp_path / "colmap")) == {'FINISHED'}
    assert {"cameras.txt", "images.txt", "points3D.txt"} <= set(os.listdir(tmp_path / "colmap"))
    nerf = tmp_path / "nerf" / "transforms.json"
    assert bpy.ops.parisian.export_nerf(filepath=str(nerf)) == {'FINISHED'}
    assert len(json.load(open(nerf))["frames"]) == 9
    # relative paths need a saved file
    assert "save the file first" in str(pytest.raises(
        RuntimeError, bpy.ops.parisian.export_colmap).value)
    # the report back in: clear, import, the same cameras again
    plan = tmp_path / "plan.json"
    plan.write_text(bpy.data.texts[result(OBJ).text_name].as_string())
    names = [c.name for c in bscene.result_cameras(OBJ)]
    bpy.ops.parisian.clear_plan()
    assert bpy.ops.parisian.import_plan(filepath=str(plan)) == {'FINISHED'}
    assert [c.name for c in bscene.result_cameras(OBJ)] == names and result(OBJ) is not None


needs_render = pytest.mark.skipif(not _have("blender.render"),
                                  reason="blender/render.py is not there yet")


def _planned_for_render(cameras=4):
    """A plan of ``cameras`` cameras, 1 render sample; the scene's render settings to compare
    with after a render."""
    default_object()
    fast(resolution_x=32, resolution_y=24, cameras=cameras, subnet_size=2)
    props().render_samples = 1
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    return _render_state()


def _render_state():
    scene = bpy.context.scene
    r = scene.render
    return (scene.camera, r.engine, r.resolution_x, r.resolution_y, r.resolution_percentage,
            r.filepath)


def _pngs(folder):
    if not os.path.isdir(folder):
        return []
    return sorted(f for f in os.listdir(folder) if f.endswith(".png"))


def _cameras_json(folder):
    with open(os.path.join(folder, "cameras.json")) as f:
        return json.load(f)


@needs_render
def test_render_operator(tmp_path):
    """The blocking path (the wheel, like blender -b): every image inside execute()."""
    from parisian_addon.ui import runner
    before = _planned_for_render()
    out = tmp_path / "img"
    assert bpy.ops.parisian.render_plan(directory=str(out), resolution=(32, 18)) == {'FINISHED'}
    assert len(_pngs(out)) == 4
    data = _cameras_json(out)
    assert not data["cancelled"] and len(data["images"]) == 4
    assert {(i["width"], i["height"]) for i in data["images"]} == {(32, 18)}
    assert _render_state() == before and runner.active() is None
    job = runner.last("render")
    assert job.status == "FINISHED" and job.ticks == 4 and job.done == 4
    assert runner.last("plan") is not None  # the Run panel keeps the plan's outcome


def _start_render_job(out, cameras=4):
    from parisian_addon.ui import runner
    before = _planned_for_render(cameras)
    assert bpy.ops.parisian.render_plan(directory=str(out), resolution=(32, 18),
                                        mode='TIMER') == {'FINISHED'}
    job = runner.active()
    assert isinstance(job, runner.RenderJob) and job.running and bpy.app.timers.is_registered(
        runner._timer)
    assert job.done == 0 and job.total == cameras and not _pngs(out)  # nothing before a tick
    return runner, job, before


@needs_render
def test_render_job_one_image_per_tick(tmp_path):
    out = tmp_path / "img"
    runner, job, before = _start_render_job(out)
    # one job at a time: the other operators say why they wait
    for op in (bpy.ops.parisian.render_plan, bpy.ops.parisian.plan_cameras,
               bpy.ops.parisian.export_colmap):
        assert "a render is running (0/4 images)" in poll_message(op)
    assert "no plan is running" in poll_message(bpy.ops.parisian.cancel_plan)
    with pytest.raises(RuntimeError):
        runner.start(job)
    seen = []
    while runner.tick():
        seen.append((job.done, job.progress, len(_pngs(out))))
        assert "a render is running" in poll_message(bpy.ops.parisian.render_plan)
    assert seen == [(1, 0.25, 1), (2, 0.5, 2), (3, 0.75, 3)]
    assert job.status == "FINISHED" and job.done == 4 and job.ticks == 4
    assert runner.active() is None and runner.last("render") is job
    assert len(_pngs(out)) == 4 and not _cameras_json(out)["cancelled"]
    assert _render_state() == before
    assert len(job.image_times) == 4 and job.seconds_per_image() > 0
    assert bpy.ops.parisian.render_plan.poll()  # free again


@needs_render
def test_render_job_cancel_keeps_the_images_done(tmp_path):
    out = tmp_path / "img"
    runner, job, before = _start_render_job(out)
    runner.tick()
    runner.tick()
    assert job.done == 2 and job.running
    assert bpy.context.scene.render.resolution_x == 32  # the render's own settings meanwhile
    assert bpy.ops.parisian.cancel_render() == {'FINISHED'}
    assert job.status == "CANCELLED" and "after 2/4 images" in job.message
    assert runner.active() is None and runner.tick() is False
    assert len(_pngs(out)) == 2
    data = _cameras_json(out)
    assert data["cancelled"] and [i["file"] for i in data["images"]] == _pngs(out)
    assert _render_state() == before
    assert not [o for o in bpy.data.objects if o.get("parisian_render_temp")]
    assert "no render is running" in poll_message(bpy.ops.parisian.cancel_render)


@needs_render
def test_render_job_cancel_before_the_first_image(tmp_path):
    out = tmp_path / "img"
    runner, job, before = _start_render_job(out)
    runner.cancel()
    assert job.status == "CANCELLED" and "nothing was rendered" in job.message
    assert not _pngs(out) and _render_state() == before


@needs_render
@pytest.mark.parametrize("how", ["load", "disable", "save", "camera deleted"])
def test_render_job_stopped_cleanly_mid_render(tmp_path, how):
    out = tmp_path / "img"
    runner, job, before = _start_render_job(out)
    runner.tick()
    assert job.done == 1
    if how == "load":
        bpy.ops.wm.read_homefile(app_template="")
    elif how == "disable":
        parisian_addon.unregister()
    elif how == "save":
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "saved.blend"))
    else:
        bpy.data.objects.remove(bpy.data.objects[job.camera_names[-1]])
        assert runner.tick() is False
    try:
        assert job.status == "ABORTED" and "after 1/4 images" in job.message, job.message
        assert runner.active() is None and len(_pngs(out)) == 1
        assert _cameras_json(out)["cancelled"]
        if how in ("save", "camera deleted"):
            assert _render_state() == before  # restored before the file was written
        if how == "disable":
            assert not bpy.app.timers.is_registered(runner._timer)
    finally:
        if how == "disable":
            parisian_addon.register()
    if how == "save":  # the file on disk has the user's settings, not the render's
        camera = before[0].name
        bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "saved.blend"))
        assert _render_state()[0].name == camera and _render_state()[1:] == before[1:]
        assert not [o for o in bpy.data.objects if o.get("parisian_render_temp")]
