"""Shooting Camera and Remove Shooting Camera (blender/shooting.py): the target's plan as one
camera animated through its shots (the object's turntable rotation keyframed for a turntable
plan), and putting the object and the scene back as they were, both undoable; Write Shot List:
the plan's shot list as CSV (core/shots.py), as --shot-list writes it."""
from __future__ import annotations

import bpy
from bpy.props import StringProperty

from ...blender import shooting
from ...core import shots as shot_list
from ...core.report import unit_name
from .base import PlanFileOperator, abs_path, fail, plan_entry, poll_idle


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


class PARISIAN_OT_write_shot_list(PlanFileOperator, bpy.types.Operator):
    """Write the plan's shot list as CSV: one row per shot (ring, stop, turntable angle,
    elevation, tripod distance, height, tilt, pose); the command line's --cameras-from reads it
    back"""

    bl_idname = "parisian.write_shot_list"
    bl_label = "Write Shot List"
    what = "write its shot list"

    filepath: StringProperty(name="File", subtype='FILE_PATH', default="//shots.csv",
                             description="The CSV file to write")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        name, report = self.plan_report(context)
        if report is None:
            return {'CANCELLED'}
        if not report.get("shots"):
            self.report({'ERROR'}, "the plan has no shot list (plan it again)")
            return {'CANCELLED'}
        path, reason = abs_path(self.filepath)
        if reason:
            self.report({'ERROR'}, reason)
            return {'CANCELLED'}
        try:
            shot_list.write_csv(report["shots"], path, unit_name(
                report["summary"].get("mm_per_unit", 1000.0)))
        except OSError as exc:
            self.report({'ERROR'}, f"cannot write {path}: {exc.strerror or exc}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"{len(report['shots'])} shots written to {path}")
        return {'FINISHED'}


CLASSES = (PARISIAN_OT_shooting_camera, PARISIAN_OT_remove_shooting,
           PARISIAN_OT_write_shot_list)
