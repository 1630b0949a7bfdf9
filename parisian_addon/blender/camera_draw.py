"""Planned cameras drawn in their subnetwork's colour in the 3D views.

Blender draws camera objects in the theme's wire colour whatever their object colour, so a draw
handler (added when a plan is built in a GUI session, removed by ``remove_handler``) draws over
every visible planned camera (objects with ``SUBNETWORK``) the outline Blender draws for it
(the frame at the camera's display size, and the lines to the camera's origin) in
``attributes.subnetwork_rgba``, the colour of its collection's colour tag. Nothing is stored.

``Camera.view_frame()`` gives the frame at display size 1 whatever the camera's display size
(Blender scales it by the display size, divided by the object's mean scale, when it draws the
camera), so the corners are scaled here; drawn as ``view_frame`` gives them, the outlines were
``1 / display size`` times too large (13x for a 0.25 m object).  The live preview of a running
plan (``blender.draw``) draws the same outline from the plan's intrinsics
(``preview_segments``), so the cameras keep their size when the plan ends.
"""
from __future__ import annotations

import bpy
import numpy as np

from .attributes import SUBNETWORK, subnetwork_rgba

DISPLAY_FRACTION = 0.08   # planned cameras are drawn this fraction of the sphere radius
_HANDLE = None


def display_scale(ob):
    """What Blender multiplies ``view_frame``'s corners by (in the camera's local space) when it
    draws the camera: the display size over the object's mean scale."""
    scale = ob.matrix_world.to_scale()
    mean = (abs(scale[0]) + abs(scale[1]) + abs(scale[2])) / 3.0
    return ob.data.display_size / max(mean, 1e-12)


def camera_segments(ob, scene):
    """World-space segment end points [(x, y, z), ...] (pairs) of a camera's outline as Blender
    draws it: the four sides of its frame at the display size and the four lines from its
    origin to the corners."""
    mw = ob.matrix_world
    k = display_scale(ob)
    corners = [mw @ (v * k) for v in ob.data.view_frame(scene=scene)]
    origin = mw.translation
    pts = []
    for i in range(4):
        pts += [corners[i], corners[(i + 1) % 4], origin, corners[i]]
    return [tuple(p) for p in pts]


def frame_depth(intrinsics, display_size):
    """Depth (scene units) of the frame Blender draws for a camera of these intrinsics at this
    display size: the frame's side along the sensor fit is the display size."""
    K = intrinsics.K()
    if intrinsics.fit() == "HORIZONTAL":
        return display_size * K[0, 0] / intrinsics.width
    return display_size * K[1, 1] / intrinsics.height


def preview_segments(matrix_world, intrinsics, display_size):
    """(C, 16, 3) segment end points of the outlines of cameras ``matrix_world`` (C, 4, 4) as
    ``camera_segments`` gives them for planned cameras of that display size (numpy, no
    objects)."""
    from ..core import camera as cam
    return cam.frustum_segments(np.asarray(matrix_world, float), intrinsics.K(),
                                intrinsics.width, intrinsics.height,
                                frame_depth(intrinsics, display_size))


def _draw():
    ctx = bpy.context
    scene, layer = ctx.scene, ctx.view_layer
    if scene is None or layer is None:
        return
    by_colour = {}
    for ob in scene.objects:
        if ob.type != 'CAMERA' or ob.get(SUBNETWORK) is None or not ob.visible_get(view_layer=layer):
            continue
        by_colour.setdefault(tuple(subnetwork_rgba(int(ob[SUBNETWORK]))), []).extend(
            camera_segments(ob, scene))
    if not by_colour:
        return
    import gpu
    from gpu_extras.batch import batch_for_shader
    shader = gpu.shader.from_builtin('UNIFORM_COLOR')
    gpu.state.line_width_set(2.0)
    gpu.state.depth_test_set('LESS_EQUAL')     # the object hides the cameras behind it
    shader.bind()
    for rgba, pts in by_colour.items():
        shader.uniform_float("color", rgba)
        batch_for_shader(shader, 'LINES', {"pos": pts}).draw(shader)
    gpu.state.depth_test_set('NONE')
    gpu.state.line_width_set(1.0)


def add_handler():
    """Start drawing planned cameras in colour (GUI sessions only; once)."""
    global _HANDLE
    if _HANDLE is None and not bpy.app.background:
        _HANDLE = bpy.types.SpaceView3D.draw_handler_add(_draw, (), 'WINDOW', 'POST_VIEW')


def remove_handler():
    global _HANDLE
    if _HANDLE is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_HANDLE, 'WINDOW')
        _HANDLE = None
