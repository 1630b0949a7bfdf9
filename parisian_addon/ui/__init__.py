"""The Blender UI of the planner: properties, operators, panels and the timer-driven run.

Registration comes from the per-module class lists (``props.CLASSES``, ``ops.CLASSES``,
``panel.CLASSES``, ``results_panel.CLASSES``, ``rig_panel.CLASSES``).  Only this package (and ``parisian_addon.blender``) imports ``bpy``.
"""
import bpy

from ..blender import camera_draw

from . import ops, panel, plot, props, results_panel, rig_panel
from .jobs import scheduler

MODULES = (props, ops, panel, results_panel, rig_panel)


def register():
    for module in MODULES:
        for cls in module.CLASSES:
            bpy.utils.register_class(cls)
    props.register_properties()
    scheduler.register()


def unregister():
    scheduler.unregister()
    camera_draw.remove_handler()
    plot.free_previews()
    props.unregister_properties()
    for module in reversed(MODULES):
        for cls in reversed(module.CLASSES):
            if getattr(cls, "is_registered", False):
                bpy.utils.unregister_class(cls)
