"""Validate Plan: render the plan's targets as discs, measure them in the images, triangulate and
compare with the predicted precision (``blender.targets``; docs/validation.md). From the UI a
timer-driven job, one render per tick; Esc or Cancel stops it and restores the scene."""
from __future__ import annotations

import bpy
from bpy.props import FloatProperty, StringProperty

from ...blender import targets
from .. import props as uprops
from ..jobs.validate import ValidateJob
from .base import MODE, CancelJob, JobOperator, PlanFileOperator


class PARISIAN_OT_validate_plan(JobOperator, PlanFileOperator, bpy.types.Operator):
    """Check the plan's predicted precision against targets measured in rendered images:
    discs are rendered at the targets, found in the images, triangulated and compared with the
    prediction (validation.json and validation.png in the folder). The scene is restored"""

    bl_idname = "parisian.validate_plan"
    bl_label = "Validate Plan"
    what = "validation"

    directory: StringProperty(name="Folder", subtype='DIR_PATH', options={'SKIP_SAVE'},
                              description="Output folder; empty: a 'validation' folder beside "
                              "the render folder")
    target_px: FloatProperty(name="Target size", default=10.0, min=2.0, soft_max=40.0,
                             subtype='PIXEL', options={'SKIP_SAVE'},
                             description="Disc diameter in pixels in the images that see it")
    mode: MODE

    def _make_run(self, context):
        scene = context.scene
        props = uprops.get(scene)
        got = self.plan_and_folder(context, self.directory or bpy.path.abspath(
            props.render_dir).rstrip("/\\") + "_validation")
        if got is None:
            return None
        name, report, out = got
        try:
            # a plan with depth of field renders in Cycles (Workbench's is an approximation)
            lens = any(c.get("f_number") for c in report["cameras"])
            steps = targets.validate_steps(scene, name, report, out, target_px=self.target_px,
                                           engine="CYCLES" if lens else "BLENDER_WORKBENCH")
        except ValueError as exc:
            self.report({'ERROR'}, str(exc))
            return None
        return ValidateJob(scene_name=scene.name, object_name=name, steps=steps, out_dir=out)

    def _report_end(self, run):
        for note in run.notes:
            self.report({'WARNING'}, note)
        level = {'FINISHED': 'INFO', 'CANCELLED': 'WARNING'}.get(run.status, 'ERROR')
        if run.status == "FINISHED" and not run.result["decision"]["pass"]:
            level = 'WARNING'
        self.report({level}, run.message)
        return {'FINISHED'} if run.status in ("FINISHED", "CANCELLED") else {'CANCELLED'}


class PARISIAN_OT_cancel_validation(CancelJob, bpy.types.Operator):
    """Stop the validation after the render in hand; the targets are removed and the scene
    restored (Esc does the same)"""

    bl_idname = "parisian.cancel_validation"
    bl_label = "Cancel"
    kind = "validate"


CLASSES = (PARISIAN_OT_validate_plan, PARISIAN_OT_cancel_validation)
