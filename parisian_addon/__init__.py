"""Parisian camera placement: camera network planner for photogrammetry.

Importable without ``bpy``: the numpy core (``parisian_addon.core``) never imports it, and
``register``/``unregister`` load the Blender UI (``parisian_addon.ui``) only when called.
"""

import importlib


def _ui():
    return importlib.import_module(".ui", __name__)


def register():
    _ui().register()


def unregister():
    _ui().unregister()
