"""Operators on the target's regions: tag them, show region or precision colours."""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty

from ...blender import attributes as battr
from ...core import regions as creg
from .. import props as uprops
from .. import results
from .base import poll_target


class PARISIAN_OT_tag_regions(bpy.types.Operator):
    """Partition the target mesh into R regions (a face attribute) and show them as face colours"""

    bl_idname = "parisian.tag_regions"
    bl_label = "Tag Regions"
    bl_options = {'REGISTER', 'UNDO'}

    keep_painted: BoolProperty(
        name="Keep painted regions", default=True,
        description="Keep an existing parisian_region face attribute (for example painted by "
        "hand) and only show it; off: partition the mesh again")
    use_setting: BoolProperty(default=True, options={'HIDDEN', 'SKIP_SAVE'},
                              description="Take Keep painted regions from the scene's settings")

    @classmethod
    def poll(cls, context):
        return poll_target(cls, context)

    def execute(self, context):
        obj, reason = results.checked_target(context)
        if reason:
            self.report({'ERROR'}, reason)
            return {'CANCELLED'}
        props = uprops.get(context.scene)
        keep = props.keep_painted if self.use_setting else self.keep_painted
        R = props.regions
        painted = battr.read_regions(obj.data)
        if keep and painted is not None:
            labels, values = creg.compact_regions(painted)
            battr.write_region_colors(obj, labels)
            results.show_in_viewports(context, props)
            msg = f"kept {len(values)} painted regions on {obj.name!r}"
            if len(values) != R:
                msg += (f"; R is {R}: plans re-tag automatically unless R = {len(values)} "
                        f"(or untick Keep painted regions to re-tag now)")
                self.report({'WARNING'}, msg)
            else:
                self.report({'INFO'}, msg)
            return {'FINISHED'}
        F = len(obj.data.polygons)
        if R > F:
            self.report({'ERROR'}, f"{R} regions asked for, but {obj.name!r} has only {F} faces")
            return {'CANCELLED'}
        c, n, a = battr.object_faces(obj)
        labels = creg.tag_regions(c, n, a, R, props.seed)
        battr.write_regions(obj, labels)
        battr.write_region_colors(obj, labels)
        results.show_in_viewports(context, props)
        self.report({'INFO'}, f"tagged {obj.name!r} into {R} regions")
        return {'FINISHED'}


class PARISIAN_OT_show_colors(bpy.types.Operator):
    """Show the regions or the per-face precision of the target as its active colour attribute"""

    bl_idname = "parisian.show_colors"
    bl_label = "Show Colours"
    bl_options = {'REGISTER', 'UNDO'}

    mode: EnumProperty(items=[("REGIONS", "Regions", "Face colour per region"),
                              ("PRECISION", "Precision", "Face colour by target sigma, blue (best) "
                               "to red (worst); grey: not a target, magenta: not reconstructable")],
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



CLASSES = (PARISIAN_OT_tag_regions, PARISIAN_OT_show_colors)
