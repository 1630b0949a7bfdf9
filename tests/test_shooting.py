"""Shooting a turntable plan (blender/shooting.py): Render Animation of the shooting camera, with
the object's rotation keyframed, gives the images of the plan's static cameras, pixel for pixel
within Cycles' rounding; the camera moves only between rings; removing the shooting puts the
object and the scene back. A tiny Cycles render (64x36, 16 samples) of a dark object under a
uniform world: the images agree when the lighting does not depend on the azimuth (a real
turntable session lights the object evenly for the same reason)."""
import os

import numpy as np
import pytest

import bpy  # noqa: E402

from parisian_addon.blender import mesh as bmesh  # noqa: E402
from parisian_addon.blender import scene as bscene  # noqa: E402
from parisian_addon.blender import shooting  # noqa: E402
from parisian_addon.core import planner  # noqa: E402

W, H = 64, 36


def _render(scene, path):
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(path)
    px = np.array(img.pixels[:], float).reshape(H, W, 4)
    bpy.data.images.remove(img)
    return px[..., :3]


@pytest.fixture()
def turntable_plan():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = bmesh.create_default_object(bpy.context)
    # an object standing off the world origin, turned and with an action of its own: the turn
    # is about the plan's centre, and what the user had comes back
    obj.location = (0.3, -0.2, 0.0)
    obj.rotation_euler = (0.0, 0.0, 0.4)
    obj.keyframe_insert("location", frame=100)
    own_action = obj.animation_data.action
    mat = bpy.data.materials.new("dark")          # a dark object on a light world: contrast
    mat.use_nodes = True
    mat.node_tree.nodes["Principled BSDF"].inputs[0].default_value = (0.1, 0.1, 0.1, 1.0)
    obj.data.materials.append(mat)
    bpy.context.view_layer.update()
    s = planner.PlanSettings(rig="turntable", method="none", ring_elevations=(20.0, 50.0),
                             stops=3, grid_step=30.0, max_targets=60, min_targets=60,
                             exact=False)
    _, report = planner.plan(bmesh.mesh_data(obj), s)
    scene = bpy.context.scene
    world = bpy.data.worlds.new("even")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs[0].default_value = (0.8, 0.8, 0.8, 1.0)
    scene.world = world
    r = scene.render
    r.engine = 'CYCLES'
    scene.cycles.device = 'CPU'
    scene.cycles.samples = 16
    scene.cycles.use_denoising = False
    scene.cycles.seed = 0
    r.resolution_x, r.resolution_y, r.resolution_percentage = W, H, 100
    r.image_settings.file_format = 'PNG'
    r.image_settings.color_depth = '16'
    return scene, obj, report, own_action


def test_turntable_animation_renders_the_static_cameras(turntable_plan, tmp_path):
    scene, obj, report, own_action = turntable_plan
    M_before = np.array(obj.matrix_world)
    bscene.build_result(scene, obj.name, report)
    static = []
    for i, cam in enumerate(bscene.result_cameras(obj.name)):
        scene.camera = cam
        static.append(_render(scene, os.path.join(tmp_path, f"static_{i}.png")))
    shoot = shooting.build_shooting(scene, obj, report)
    assert [m.name for m in sorted(scene.timeline_markers, key=lambda m: m.frame)] == \
        [s["name"] for s in report["shots"]]
    assert (scene.frame_start, scene.frame_end) == (1, 6) and scene.camera == shoot
    moving, poses = [], []
    for f in range(1, 7):
        scene.frame_set(f)
        poses.append(np.array(shoot.matrix_world))
        moving.append(_render(scene, os.path.join(tmp_path, f"frame_{f}.png")))
    # the camera stands still within a ring and moves between the two
    assert np.allclose(poses[0], poses[1], atol=1e-6) and np.allclose(poses[1], poses[2],
                                                                        atol=1e-6)
    assert np.allclose(poses[3], poses[5], atol=1e-6) and not np.allclose(poses[0], poses[3])
    for i in range(6):
        same = np.abs(moving[i] - static[i])
        other = np.abs(moving[i] - static[(i + 1) % 3 + 3 * (i // 3)])   # the next stop's
        # stop 1 of each ring: no turn, the same image bit for bit; the others within the
        # rounding of rays cast in a turned world (a few 1e-4 on average)
        assert same.mean() < 0.003 and np.percentile(same, 99) < 0.03, (i, same.mean())
        assert other.mean() > 10 * max(same.mean(), 1e-4), i
    assert shooting.remove_shooting(scene, obj.name)
    scene.frame_set(1)
    assert np.allclose(np.array(obj.matrix_world), M_before, atol=1e-9)
    assert obj.animation_data.action == own_action
    assert shooting.shooting_collection(obj.name) is None and not len(scene.timeline_markers)
    assert not any(a.name.startswith("Shooting turntable") for a in bpy.data.actions)
