"""The Blender UI with the ``bpy`` wheel: Regions, Evaluate Cameras, Clear Plan, colours and selection, the convergence plot."""
import json
import math
import os
import sys

import bpy
import numpy as np
import pytest

from parisian_addon.blender import attributes as battr
from parisian_addon.blender import scene as bscene

from ui_helpers import (OBJ, default_object, fast, matrices, one_face_plane, poll_message, props,
                        report_of, result, select_only)


# ---------------------------------------------------------------- regions

def _plain_default_object():
    obj = default_object()
    obj.data.attributes.remove(obj.data.attributes[battr.REGION])
    return obj


def test_tag_regions_partitions_and_colours():
    obj = _plain_default_object()
    props().regions = 4
    assert bpy.ops.parisian.tag_regions() == {'FINISHED'}
    labels = battr.read_regions(obj.data)
    assert sorted(np.unique(labels)) == [0, 1, 2, 3]
    colors = obj.data.color_attributes.get(battr.REGION_COLOR)
    assert colors is not None and colors.domain == 'CORNER'
    assert obj.data.color_attributes.active_color.name == battr.REGION_COLOR


def test_painted_regions_are_kept_when_asked():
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


def _scan(name="Scan"):
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    import objects   # tests/objects.py
    props().occluder_mode = 'NONE'
    obj = objects.link(name, *objects.scan())
    select_only(obj)
    return obj


def test_tag_regions_keeps_apart_what_the_cameras_cannot_reach_and_the_plan_captures_the_rest():
    """Tag Regions tags as a plan does (where each target is seen from, and the targets the
    greedy M-camera network misses in the last region); the plan then reads them back from the
    mesh, names that region and, since they are the optimiser's regions, ranks coverage first
    as a plan that tagged them itself. The same labels painted (no stamp) are the user's
    requirements: that plan captures the five regions the greedy network captures, at a cost in
    targets reconstructed."""
    from parisian_addon.core import planner
    from parisian_addon.ui.jobs import scheduler
    obj = _scan()
    assert battr.read_regions(obj.data) is None
    assert bpy.ops.parisian.tag_regions() == {'FINISHED'}
    labels = battr.read_regions(obj.data)
    assert sorted(np.unique(labels)) == list(range(6))
    assert obj.data.color_attributes.active_color.name == battr.REGION_COLOR
    tagged = scheduler.last("tag")
    assert tagged.status == "FINISHED" and "captures 5 of them together" in tagged.message
    assert "region 5 holds the" in tagged.message and tagged.feasibility["leftover_region"] == 5
    database = next(iter(planner._DATABASE_CACHE.values()))
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    assert next(iter(planner._DATABASE_CACHE.values())) is database   # not built again
    rep = report_of("Scan")
    assert rep["object"]["regions_source"] == "attribute" and rep["object"]["regions_tagged"]
    assert rep["feasibility"]["leftover_region"] == 5
    assert np.array_equal(battr.read_regions(obj.data), labels)   # the plan leaves them alone
    # they are the optimiser's regions, as if the plan had tagged them: coverage first
    tagged_plan = rep["summary"]["n_reconstructable"]
    assert tagged_plan >= rep["feasibility"]["coverage_bound"]["greedy_targets"]
    # the same labels without the stamp are painted: the user's requirements, regions first
    del obj[battr.REGIONS_TAGGED]
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of("Scan")
    assert rep["object"]["regions_source"] == "attribute" and not rep["object"]["regions_tagged"]
    assert [r["captured"] for r in rep["regions"]] == [True] * 5 + [False]
    assert rep["summary"]["n_reconstructable"] < tagged_plan


def test_regions_tagged_for_other_settings_are_tagged_again_and_painted_ones_are_kept():
    """Tagged regions are tailored to the settings (the leftover region holds what 9 cameras
    cannot reach): a plan with 12 cameras tags them again and says so; regions painted over
    since are the user's and stay."""
    obj = _scan()
    assert bpy.ops.parisian.tag_regions() == {'FINISHED'}
    tagged = battr.read_regions(obj.data).copy()
    fast(cameras=12)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of("Scan")
    assert rep["object"]["regions_source"] == "automatic"
    assert any("tagged automatically for cameras 9 (now 12)" in n for n in rep["notes"])
    again = battr.read_regions(obj.data)
    assert not np.array_equal(again, tagged)      # the leftover region of 12 cameras differs
    assert json.loads(obj[battr.REGIONS_TAGGED])["settings"]["cameras"] == 12
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}       # tagged for these: kept
    assert report_of("Scan")["object"]["regions_source"] == "attribute"
    assert report_of("Scan")["object"]["regions_tagged"]
    # painted over (one face moved to another region): the user's, kept for other settings too
    painted = again.copy()
    painted[0] = (painted[0] + 1) % 6
    obj.data.attributes[battr.REGION].data.foreach_set("value", painted.astype(np.int32))
    fast(cameras=9)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of("Scan")
    assert rep["object"]["regions_source"] == "attribute" and not rep["object"]["regions_tagged"]
    assert not any("tagged automatically" in n for n in rep["notes"])
    assert np.array_equal(battr.read_regions(obj.data), painted)


def test_tag_regions_from_a_timer_shows_progress_and_a_cancel_leaves_the_mesh_alone():
    from parisian_addon.core import planner
    from parisian_addon.ui.jobs import scheduler
    obj = _scan()
    planner._DATABASE_CACHE.clear()    # the database is built a slice at a time
    assert bpy.ops.parisian.tag_regions(mode='TIMER') == {'FINISHED'}
    run = scheduler.active("tag")
    assert run is not None and run.running and 0.0 < run.progress < 0.9
    assert "region tagging is running" in poll_message(bpy.ops.parisian.plan_cameras)
    scheduler.tick()
    assert bpy.ops.parisian.cancel_tagging() == {'FINISHED'}
    assert run.status == "CANCELLED" and scheduler.active() is None
    assert battr.read_regions(obj.data) is None
    assert obj.data.color_attributes.get(battr.REGION_COLOR) is None
    assert bpy.ops.parisian.tag_regions(mode='TIMER') == {'FINISHED'}
    run = scheduler.active("tag")
    fractions = [run.progress]
    while scheduler.tick():
        fractions.append(run.progress)
    assert run.status == "FINISHED" and run.progress == 1.0
    assert len(fractions) > 2 and np.all(np.diff(fractions) >= 0)
    assert sorted(np.unique(battr.read_regions(obj.data))) == list(range(6))


def test_tagging_stops_when_the_mesh_goes_into_edit_mode_and_leaves_it_alone():
    from parisian_addon.core import planner
    from parisian_addon.ui.jobs import scheduler
    obj = _scan()
    planner._DATABASE_CACHE.clear()
    assert bpy.ops.parisian.tag_regions(mode='TIMER') == {'FINISHED'}
    run = scheduler.active("tag")
    assert run.running
    bpy.ops.object.mode_set(mode='EDIT')
    assert scheduler.tick() is False
    assert run.status == "ABORTED" and "edit mode" in run.message
    bpy.ops.object.mode_set(mode='OBJECT')
    assert battr.read_regions(obj.data) is None
    assert "no region tagging is running" in poll_message(bpy.ops.parisian.cancel_tagging)


def test_tagging_a_mesh_whose_modifiers_add_faces_stores_the_regions_on_its_own_faces():
    obj = _plain_default_object()
    obj.modifiers.new("sub", "SUBSURF").levels = 1
    props().regions = 4
    assert bpy.ops.parisian.tag_regions() == {'FINISHED'}
    from parisian_addon.ui.jobs import scheduler
    assert "modifiers change the face count" in scheduler.last("tag").message
    labels = battr.read_regions(obj.data)
    assert len(labels) == len(obj.data.polygons) and sorted(np.unique(labels)) == [0, 1, 2, 3]
    # a plan reads them through the modifier (each new face keeps its face's region)
    fast(regions=4)
    bpy.ops.parisian.plan_cameras()
    rep = report_of(OBJ)
    assert rep["object"]["regions_source"] == "attribute"
    assert rep["object"]["n_faces"] == 4 * len(obj.data.polygons)


def test_tag_regions_refuses_impossible_settings_and_leaves_the_mesh_alone():
    obj = _scan()
    props().cameras = 8     # not a multiple of N = 3
    with pytest.raises(RuntimeError, match="multiple of the subnetwork size"):
        bpy.ops.parisian.tag_regions()
    plane = one_face_plane().data
    props().cameras = 9
    with pytest.raises(RuntimeError, match="6 regions asked for"):
        bpy.ops.parisian.tag_regions()
    assert battr.read_regions(plane) is None and battr.read_regions(obj.data) is None


def test_plan_stores_automatic_regions_on_an_untagged_mesh():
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
