"""Planned cameras drawn in their subnetwork's colour in the 3D views.

Blender draws camera objects in the theme's wire colour whatever their object colour, so a draw
handler (added when a plan is built in a GUI session, removed by ``remove_handler``) draws over
every visible planned camera (objects with ``SUBNETWORK``) the outline Blender draws for it
(``Camera.view_frame``: the frame at the display size, and the lines to the camera's origin) in
``attributes.subnetwork_rgba``, the colour of its collection's colour tag. Nothing is stored.
"""
from __future__ import annotations

import bpy

from .attributes import SUBNETWORK, subnetwork_rgba

_HANDLE = None


def camera_segments(ob, scene):
    """World-space segment end points [(x, y, z), ...] (pairs) of a camera's outline: the four
    sides of its frame and the four lines from its origin to the corners."""
    mw = ob.matrix_world
    corners = [mw @ v for v in ob.data.view_frame(scene=scene)]
    origin = mw.translation
    pts = []
    for i in range(4):
        pts += [corners[i], corners[(i + 1) % 4], origin, corners[i]]
    return [tuple(p) for p in pts]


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
    shader.bind()
    for rgba, pts in by_colour.items():
        shader.uniform_float("color", rgba)
        batch_for_shader(shader, 'LINES', {"pos": pts}).draw(shader)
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
