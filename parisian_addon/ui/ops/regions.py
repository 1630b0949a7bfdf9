"""Operators on the target's regions: tag them (a timer-driven job from the UI, as a plan tags
them), cancel that, show region or precision colours."""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty

from ...blender import attributes as battr
from ...core import regions as creg
from .. import props as uprops
from .. import results
from ..jobs import scheduler
from ..jobs.tag_regions import TagRegionsJob
from .base import MODE, CancelJob, JobOperator, poll_target, settings_and_mesh


class PARISIAN_OT_tag_regions(JobOperator, bpy.types.Operator):
    """Partition the target mesh into R regions as a plan does (position, normal and where each
    target is seen from, the visibility database built for it) and show them as face colours.
    From the UI it runs a slice at a time; Esc or Cancel leaves the regions as they were"""

    bl_idname = "parisian.tag_regions"
    bl_label = "Tag Regions"
    bl_options = {'UNDO'}     # no redo panel: a redo would run the whole tagging blocking

    keep_painted: BoolProperty(
        name="Keep painted regions", default=True,
        description="Keep an existing parisian_region face attribute (for example painted by "
        "hand) and only show it; off: partition the mesh again")
    use_setting: BoolProperty(default=True, options={'HIDDEN', 'SKIP_SAVE'},
                              description="Take Keep painted regions from the scene's settings")
    mode: MODE

    @classmethod
    def poll(cls, context):
        return poll_target(cls, context)

    def execute(self, context):
        return self._show_painted(context) or JobOperator.execute(self, context)

    def invoke(self, context, event):
        return self._show_painted(context) or JobOperator.invoke(self, context, event)

    def _show_painted(self, context):
        """Painted regions kept and shown: the operator's result; None: tag them."""
        obj, reason = results.checked_target(context)
        if reason:
            self.report({'ERROR'}, reason)
            return {'CANCELLED'}
        props = uprops.get(context.scene)
        keep = props.keep_painted if self.use_setting else self.keep_painted
        painted = battr.read_regions(obj.data)
        if not keep or painted is None:
            return None
        scheduler.forget("tag")
        labels, values = creg.compact_regions(painted)
        battr.write_region_colors(obj, labels)
        results.show_in_viewports(context, props)
        msg = f"kept {len(values)} painted regions on {obj.name!r}"
        if len(values) != props.regions:
            msg += (f"; R is {props.regions}: plans re-tag automatically unless R = "
                    f"{len(values)} (or untick Keep painted regions to re-tag now)")
            self.report({'WARNING'}, msg)
        else:
            self.report({'INFO'}, msg)
        return {'FINISHED'}

    def _make_run(self, context):
        scheduler.forget("tag")
        obj, _ = results.checked_target(context)
        got = settings_and_mesh(self, context, obj)
        if got is None:
            return None
        settings, mesh = got
        run = TagRegionsJob(scene_name=context.scene.name, object_name=obj.name,
                            settings=settings, mesh=mesh)
        run.tick()  # bad input fails before the first step: report it from here
        if run.status == "FAILED":
            scheduler.set_last(run)
            self.report({'ERROR'}, run.message)
            return None
        return run

    def _report_end(self, run):
        if run.status == "FINISHED":
            results.show_in_viewports(bpy.context, uprops.get(bpy.context.scene))
        level = {'FINISHED': 'INFO', 'CANCELLED': 'WARNING'}.get(run.status, 'ERROR')
        self.report({level}, run.message)
        return {'FINISHED'} if run.status == "FINISHED" else {'CANCELLED'}


class PARISIAN_OT_cancel_tagging(CancelJob, bpy.types.Operator):
    """Stop the region tagging; the mesh's regions stay as they were (Esc does the same)"""

    bl_idname = "parisian.cancel_tagging"
    bl_label = "Cancel"
    kind = "tag"
    what = "region tagging"


class PARISIAN_OT_show_colors(bpy.types.Operator):
    """Show the regions or the per-face precision of the target as its active colour attribute"""

    bl_idname = "parisian.show_colors"
    bl_label = "Show Colours"
    bl_options = {'REGISTER', 'UNDO'}

    mode: EnumProperty(items=[("REGIONS", "Regions", "Face colour per region"),
                              ("PRECISION", "Precision", "Face colour by target \u03c3 on a log scale, "
                               "purple (most precise) through green to yellow (least), as the "
                               "legend shows; grey: not a target, magenta: not seen twice")],
                       name="Show")

    @classmethod
    def poll(cls, context):
        return poll_target(cls, context)

    def execute(self, context):
        obj, reason = results.checked_target(context)
        if reason:
            self.report({'ERROR'}, reason)
            return {'CANCELLED'}
        props = uprops.get(context.scene)
        if self.mode == 'REGIONS':
            if obj.data.color_attributes.get(battr.REGION_COLOR) is None:
                painted = battr.read_regions(obj.data)
                if painted is None:
                    self.report({'ERROR'}, f"{obj.name!r} has no regions yet: Tag Regions first")
                    return {'CANCELLED'}
                battr.write_region_colors(obj, creg.compact_regions(painted)[0])
            battr.set_active_color(obj, battr.REGION_COLOR)
        else:
            if not battr.set_active_color(obj, battr.SIGMA_COLOR):
                self.report({'ERROR'}, f"{obj.name!r} has no precision colours: plan or evaluate "
                            f"first")
                return {'CANCELLED'}
        results.show_in_viewports(context, props)
        return {'FINISHED'}



CLASSES = (PARISIAN_OT_tag_regions, PARISIAN_OT_cancel_tagging, PARISIAN_OT_show_colors)
