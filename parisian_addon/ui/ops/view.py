"""Operators that act on what a plan showed: apply a suggested fix (one setting), highlight a
region's faces, frame the object and the plan's cameras in the 3D views (docs/design.md, section
"Outcomes in the sidebar")."""
from __future__ import annotations

import math

import bpy
import numpy as np
from bpy.props import FloatProperty, IntProperty, StringProperty
from mathutils import Vector

from ...blender import attributes as battr
from ...blender import scene as bscene
from ...core import regions as creg
from .. import outcome as uoutcome
from .. import props as uprops
from .. import results
from .base import fail, poll_idle

HIGHLIGHT_OTHER_RGB = (0.05, 0.05, 0.05)         # linear
FRAME_MARGIN = 1.1                                # the framed sphere is this much larger


class PARISIAN_OT_apply_fix(bpy.types.Operator):
    """Apply a suggested fix: set one planner setting to the suggested value (then plan again)"""

    bl_idname = "parisian.apply_fix"
    bl_label = "Apply Fix"
    bl_options = {'REGISTER', 'UNDO'}

    setting: StringProperty(name="Setting", description="A planner setting (core/settings.py)")
    value: FloatProperty(name="Value", description="The value, as the suggestions give it "
                         "(angles in degrees)")

    @classmethod
    def poll(cls, context):
        return poll_idle(cls, context)

    @classmethod
    def description(cls, context, properties):
        return f"Set {properties.setting} to {properties.value:g}, then plan again"

    def execute(self, context):
        props = uprops.get(context.scene)
        rna = props.bl_rna.properties.get(self.setting)
        if rna is None or self.setting in ("target", "results", "rna_type", "name"):
            self.report({'ERROR'}, f"{self.setting!r} is not a planner setting")
            return {'CANCELLED'}
        if rna.type == 'INT':
            value = int(round(self.value))
        elif rna.type == 'FLOAT' and rna.array_length == 0:
            value = uoutcome.fix_value(self.value, rna.subtype == 'ANGLE')
        else:
            self.report({'ERROR'}, f"{self.setting!r} cannot be set by a fix")
            return {'CANCELLED'}
        lo, hi = rna.hard_min, rna.hard_max
        if not lo <= value <= hi:
            self.report({'ERROR'}, f"{self.value:g} is outside the range of {rna.name}")
            return {'CANCELLED'}
        setattr(props, self.setting, value)
        shown = f"{self.value:g}\u00b0" if rna.subtype == 'ANGLE' else f"{value:g}"
        self.report({'INFO'}, f"{rna.name} set to {shown}: plan again")
        return {'FINISHED'}


class PARISIAN_OT_select_region(bpy.types.Operator):
    """Highlight one region of the target: its faces selected (Tab shows them in Edit Mode) and
    shown lit, the other faces dark (Regions or Precision colours bring the others back)"""

    bl_idname = "parisian.select_region"
    bl_label = "Show Region"
    bl_options = {'REGISTER', 'UNDO'}

    region: IntProperty(name="Region", min=0)

    @classmethod
    def poll(cls, context):
        if not poll_idle(cls, context):
            return False
        obj, reason = results.checked_target(context)
        if reason:
            return fail(cls, reason)
        if battr.read_regions(obj.data) is None:
            return fail(cls, f"{obj.name!r} has no region attribute on its faces")
        return True

    def execute(self, context):
        obj, _ = results.checked_target(context)
        labels, _ = creg.compact_regions(battr.read_regions(obj.data))
        faces = labels == self.region
        if not faces.any():
            self.report({'ERROR'}, f"{obj.name!r} has no region {self.region}")
            return {'CANCELLED'}
        rgb = np.tile(np.asarray(HIGHLIGHT_OTHER_RGB), (len(labels), 1))
        rgb[faces] = battr.region_color(self.region)
        battr.write_face_colors(obj, battr.REGION_HIGHLIGHT, rgb)
        me = obj.data
        me.polygons.foreach_set("select", faces)
        me.update()
        results.show_in_viewports(context, uprops.get(context.scene))
        self.report({'INFO'}, f"region {self.region} of {obj.name!r}: {int(faces.sum())} faces "
                    f"selected")
        return {'FINISHED'}


# ---------------------------------------------------------------- framing

def view_distance(radius, lens_mm, width_px, height_px):
    """Distance from a perspective 3D view's pivot at which a sphere of ``radius`` fits the
    view: the viewport's lens covers a 36 mm sensor across its larger side, so the narrower
    half-angle is atan(18 / lens * min/max); the sphere fits when distance = radius / sin of
    that angle."""
    aspect = min(width_px, height_px) / max(width_px, height_px, 1)
    half = math.atan(18.0 / lens_mm * aspect)
    return radius / math.sin(half)


def plan_sphere(obj, report=None):
    """(centre, radius) in world space around the object's bounding box and its plan's cameras
    (when there are some), scene units."""
    pts = [obj.matrix_world @ Vector(c) for c in obj.bound_box]
    for cam in bscene.result_cameras(obj.name):
        pts.append(cam.matrix_world.translation)
    if report is not None:
        centre = Vector(report["object"]["center"])
    else:
        centre = sum(pts, Vector()) / len(pts)
    radius = max((p - centre).length for p in pts)
    return centre, radius


def frame_views(context, centre, radius):
    """Fit every 3D view of the window manager to a sphere; returns how many were framed."""
    wm = getattr(context, "window_manager", None)
    n = 0
    for win in (wm.windows if wm else ()):
        for area in win.screen.areas:
            if area.type != 'VIEW_3D':
                continue
            space = area.spaces.active
            region = next((r for r in area.regions if r.type == 'WINDOW'), None)
            r3d = space.region_3d
            if region is None or r3d is None:
                continue
            r3d.view_location = Vector(centre)
            r = FRAME_MARGIN * radius
            if r3d.view_perspective == 'ORTHO':
                r3d.view_distance = 2.0 * r   # Blender's ortho scale follows the distance
            else:
                r3d.view_distance = view_distance(r, space.lens, region.width, region.height)
            space.clip_end = max(space.clip_end, 4.0 * r3d.view_distance)
            area.tag_redraw()
            n += 1
    return n


class PARISIAN_OT_frame_plan(bpy.types.Operator):
    """Fit the 3D views to the target and its planned cameras"""

    bl_idname = "parisian.frame_plan"
    bl_label = "Frame Plan"

    @classmethod
    def poll(cls, context):
        obj, reason = results.resolve_target(context)
        if reason:
            return fail(cls, reason)
        if not bscene.result_cameras(obj.name):
            return fail(cls, f"no planned cameras for {obj.name!r}")
        return True

    def execute(self, context):
        obj, _ = results.resolve_target(context)
        _, entry = uprops.find_result(uprops.get(context.scene), obj.name, "PLAN")
        centre, radius = plan_sphere(obj, results.load_report(entry))
        if not frame_views(context, centre, radius):
            self.report({'INFO'}, "no 3D view to frame")
        return {'FINISHED'}


CLASSES = (PARISIAN_OT_apply_fix, PARISIAN_OT_select_region, PARISIAN_OT_frame_plan)
