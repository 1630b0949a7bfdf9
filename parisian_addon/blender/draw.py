"""Drawing in the 3D viewports: the live preview of a running plan's best network as camera
outlines (the same outlines, at the same size, as the planned cameras once built:
``camera_draw.preview_segments``), one colour per subnetwork (``attributes.SUBNET_RGBA``).

``set_preview(lines)`` hands over what to draw: [(subnetwork, (2k, 3) segment end points)], or
None to draw nothing; the draw handler is added on the first call in a GUI session and removed by
``remove_handler``. Nothing is added to the file.
"""
from __future__ import annotations

import bpy

from .attributes import SUBNET_RGBA

_HANDLE = None
_LINES = None       # [(subnetwork, (2k, 3) float32 points)]
_VERSION = 0
_BATCHES = None     # (version, [(rgba, batch)])


def set_preview(lines):
    """Draw these segments from now on (None: nothing)."""
    global _LINES, _VERSION
    _LINES = lines
    _VERSION += 1
    if lines is not None:
        _add_handler()


def _draw():
    global _BATCHES
    if not _LINES:
        return
    import gpu
    from gpu_extras.batch import batch_for_shader
    shader = gpu.shader.from_builtin('UNIFORM_COLOR')
    if _BATCHES is None or _BATCHES[0] != _VERSION:
        _BATCHES = (_VERSION, [(SUBNET_RGBA[s % len(SUBNET_RGBA)],
                                batch_for_shader(shader, 'LINES', {"pos": p.tolist()}))
                               for s, p in _LINES])
    gpu.state.line_width_set(2.0)
    gpu.state.depth_test_set('LESS_EQUAL')     # as the built cameras: the object hides some
    shader.bind()
    for rgba, batch in _BATCHES[1]:
        shader.uniform_float("color", rgba)
        batch.draw(shader)
    gpu.state.depth_test_set('NONE')
    gpu.state.line_width_set(1.0)


def _add_handler():
    global _HANDLE
    if _HANDLE is None and not bpy.app.background:
        _HANDLE = bpy.types.SpaceView3D.draw_handler_add(_draw, (), 'WINDOW', 'POST_VIEW')


def remove_handler():
    """Stop drawing the preview (the run ended)."""
    global _HANDLE, _BATCHES, _LINES
    if _HANDLE is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_HANDLE, 'WINDOW')
        _HANDLE = None
    _BATCHES = None
    _LINES = None


def redraw(viewport=True):
    """Tag the 3D views' sidebars (and with ``viewport`` their main regions) for redraw: only
    what changed, since a redraw can cost far more than a slice of work (software OpenGL)."""
    wm = getattr(bpy.context, "window_manager", None)
    if wm is None:
        return
    for win in wm.windows:
        for area in win.screen.areas:
            if area.type == 'VIEW_3D':
                for region in area.regions:
                    if region.type == 'UI' or (viewport and region.type == 'WINDOW'):
                        region.tag_redraw()
