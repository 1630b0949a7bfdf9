"""The Blender UI with the ``bpy`` wheel: a turntable plan and a candidates plan from the
sidebar's Capture Rig fields, the shooting camera made and removed by its operators."""
import bpy
import numpy as np
import pytest
from mathutils import Vector

from parisian_addon.blender import scene as bscene
from parisian_addon.blender import shooting
from parisian_addon.core import shots

from ui_helpers import OBJ, default_object, fast, matrices, poll_message, report_of, result

FAST = dict(grid_step=np.radians(30.0), max_targets=60, min_targets=60, exact=False)


def test_turntable_plan_and_shooting_camera_from_the_sidebar(tmp_path):
    obj = default_object()
    before = np.array(obj.matrix_world)
    p = fast(**FAST)
    p.rig, p.ring_elevations, p.stops = "turntable", "10, 40", 4
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of(OBJ)
    assert rep["rig"]["rig"] == "turntable" and len(rep["shots"]) == 8
    assert sorted({round(s["elevation_deg"], 6) for s in rep["shots"]}) == [10.0, 40.0]
    assert result(OBJ).n_cameras == 8 and len(bscene.result_cameras(OBJ)) == 8
    path = tmp_path / "shots.csv"
    assert bpy.ops.parisian.write_shot_list(filepath=str(path)) == {'FINISHED'}
    back = shots.read_csv(path)
    assert [e["name"] for e in back] == [s["name"] for s in rep["shots"]]
    assert [e["turntable_deg"] for e in back] == pytest.approx(
        [s["turntable_deg"] for s in rep["shots"]], abs=1e-9)
    assert "no shooting camera" in poll_message(bpy.ops.parisian.remove_shooting)
    assert bpy.ops.parisian.shooting_camera() == {'FINISHED'}
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, 8) and len(scene.timeline_markers) == 8
    scene.frame_set(3)                      # the third stop: the object turned by its angle
    turned = np.array(obj.matrix_world)
    angle = rep["shots"][2]["turntable_deg"]
    assert not np.allclose(turned, before)
    assert np.allclose(turned, shooting.turn(rep["object"]["center"], -angle) @ before,
                       atol=1e-6)
    assert bpy.ops.parisian.remove_shooting() == {'FINISHED'}
    scene.frame_set(3)
    assert np.allclose(np.array(obj.matrix_world), before, atol=1e-9)
    assert shooting.shooting_collection(OBJ) is None


def test_candidates_plan_uses_the_collections_cameras_and_empties():
    default_object()
    coll = bpy.data.collections.new("Dome")
    bpy.context.scene.collection.children.link(coll)
    poses = []
    for i in range(8):
        a = np.radians(45.0 * i)
        loc = (3.5 * np.cos(a), 3.5 * np.sin(a), 0.25 + (0.5 if i % 2 else 2.0))
        if i < 4:    # a camera keeps its own pose (aimed at the origin, not the centre)
            ob = bpy.data.objects.new(f"cam{i}", bpy.data.cameras.new(f"cam{i}"))
            ob.location = loc
            ob.rotation_euler = Vector(-np.asarray(loc)).to_track_quat('-Z', 'Y').to_euler()
        else:
            ob = bpy.data.objects.new(f"empty{i}", None)
            ob.location = loc
        coll.objects.link(ob)
        poses.append(ob)
    bpy.context.view_layer.update()
    p = fast(**FAST)
    p.rig, p.candidates_collection, p.cameras = "candidates", coll, 3
    p.min_camera_spacing_deg = 0.0
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of(OBJ)
    assert len(rep["cameras"]) == 3 == len(rep["shots"])
    for c, shot in zip(rep["cameras"], rep["shots"]):
        src = bpy.data.objects[shot["candidate"]]       # used where it is, as it looks
        if src.type == 'CAMERA':
            assert np.allclose(np.asarray(c["matrix_world"]), matrices([src])[0], atol=1e-6)
        else:                                          # an empty: there, looking at the centre
            assert np.allclose(c["location"], list(src.location), atol=1e-9)
            forward = -np.asarray(c["matrix_world"])[:3, 2]
            to_centre = np.asarray(rep["object"]["center"]) - np.asarray(c["location"])
            assert np.allclose(forward, to_centre / np.linalg.norm(to_centre), atol=1e-9)
