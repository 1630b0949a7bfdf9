"""Parisian camera placement: camera network planner for photogrammetry.

Placeholder package entry point; importable without bpy.  ``register`` and
``unregister`` load the Blender UI module (``.ui``) lazily, only if it exists.
"""

import importlib
import importlib.util


def _ui():
    if importlib.util.find_spec(".ui", __name__) is None:
        return None
    return importlib.import_module(".ui", __name__)


def register():
    ui = _ui()
    if ui is not None:
        ui.register()


def unregister():
    ui = _ui()
    if ui is not None:
        ui.unregister()
