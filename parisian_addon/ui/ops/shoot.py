"""Shooting Camera and Remove Shooting Camera (blender/shooting.py): the target's plan as one
camera animated through its shots (the object's turntable rotation keyframed for a turntable
plan), and putting the object and the scene back as they were. Both undoable."""
from __future__ import annotations

import bpy

from ...blender import shooting
from .. import results
from .base import PlanFileOperator, fail, plan_entry, poll_idle


class PARISIAN_OT_shooting_camera(PlanFileOperator, bpy.types.Operator):
    """One camera animated through the plan's shots, one frame per shot with a timeline marker
    named after it, made the scene camera: Render Animation renders the session. A turntable
    plan keyframes the object's rotation about the plan's centre instead (the camera moves only
    between rings); Remove Shooting Camera (or undo) puts the object back"""

    bl_idname = "parisian.shooting_camera"
    bl_label = "Shooting Camera"
    bl_options = {'REGISTER', 'UNDO'}
    what = "animate its shots"

    def execute(self, context):
        name, report = self.plan_report(context)
        if report is None:
            return {'CANCELLED'}
        obj = bpy.data.objects.get(name)
        if obj is None:
            self.report({'ERROR'}, f"object {name!r} not found")
            return {'CANCELLED'}
        try:
            cam = shooting.build_shooting(context.scene, obj, report)
        except ValueError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        turned = " (the object turns)" if report.get("rig", {}).get("rig") == "turntable" else ""
        self.report({'INFO'}, f"{cam.name}: {len(report['shots'])} shots on frames "
                              f"{context.scene.frame_start}-{context.scene.frame_end}{turned}")
        return {'FINISHED'}


class PARISIAN_OT_remove_shooting(bpy.types.Operator):
    """Remove the target's shooting camera and its markers, and put back the object's own
    animation, location and rotation, the scene camera and the frame range"""

    bl_idname = "parisian.remove_shooting"
    bl_label = "Remove Shooting Camera"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if not poll_idle(cls, context):
            return False
        name, _ = plan_entry(context)
        if name is None or shooting.shooting_collection(name) is None:
            return fail(cls, "no shooting camera for the target")
        return True

    def execute(self, context):
        name, _ = plan_entry(context)
        shooting.remove_shooting(context.scene, name)
        return {'FINISHED'}


CLASSES = (PARISIAN_OT_shooting_camera, PARISIAN_OT_remove_shooting)
