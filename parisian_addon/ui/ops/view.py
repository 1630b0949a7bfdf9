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
FRAME_MARGIN = 1.05     # the framed points' extent is this much smaller than the view's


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
    view when the view's projection is not known yet: Blender's viewport doubles the field of a
    36 mm sensor (its zoom factor 2), so the narrower half-angle is atan(36 / lens * min/max);
    the sphere fits when distance = radius / sin of that angle."""
    aspect = min(width_px, height_px) / max(width_px, height_px, 1)
    half = math.atan(36.0 / lens_mm * aspect)
    return radius / math.sin(half)


def plan_points(obj, report=None):
    """World-space points a framed view must show: the object's bounding box corners and, for
    each planned camera, its origin and the corners of its drawn outline."""
    from ...blender import camera_draw
    pts = [obj.matrix_world @ Vector(c) for c in obj.bound_box]
    scene = bpy.context.scene
    for cam in bscene.result_cameras(obj.name):
        pts.extend(Vector(p) for p in camera_draw.camera_segments(cam, scene)[::2])
    return pts


def sphere_points(centre, radius, elevation_min_deg=-90.0, elevation_max_deg=90.0, n=24):
    """Points of the band of the viewing sphere the cameras can be on (the view during a run,
    before the cameras are known)."""
    lo, hi = math.radians(elevation_min_deg), math.radians(elevation_max_deg)
    pts = []
    for k in range(5):
        el = lo + (hi - lo) * k / 4
        for j in range(n):
            az = 2 * math.pi * j / n
            pts.append(Vector(centre) + radius * Vector((math.cos(el) * math.cos(az),
                                                         math.cos(el) * math.sin(az),
                                                         math.sin(el))))
    return pts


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


def _view_tangents(space, region, r3d):
    """(tan of the half field across the region's width, across its height) of a perspective
    3D view: from its projection matrix when it is one, else from its lens."""
    wm = r3d.window_matrix
    if abs(wm[3][3]) < 1e-9 and abs(wm[3][2] + 1.0) < 1e-6 and wm[0][0] > 0 and wm[1][1] > 0:
        return 1.0 / wm[0][0], 1.0 / wm[1][1]
    big = 36.0 / space.lens        # Blender's viewport: a 72 mm field across the larger side
    w, h = max(region.width, 1), max(region.height, 1)
    return (big, big * h / w) if w >= h else (big * w / h, big)


def _covered_right(area, region):
    """Pixels of the region's right side covered by the sidebar (region overlap), else 0."""
    if not bpy.context.preferences.system.use_region_overlap:
        return 0
    ui = next((r for r in area.regions if r.type == 'UI'), None)
    if ui is None or ui.width <= 1 or not area.spaces.active.show_region_ui:
        return 0
    right = region.x + region.width
    return max(0, min(ui.width, right - ui.x)) if ui.x < right and ui.x >= region.x else 0


def fit_view(points, rotation, tan_x, tan_y, covered=0.0, margin=FRAME_MARGIN):
    """(pivot, distance) of a perspective view with this rotation (view to world) that shows
    every point inside the part of the view not covered by the sidebar (``covered``: the
    covered fraction of the width, on the right), centred there.

    In the view's frame a point (x, y, z) seen from the eye (ex, ey, ez) lands at x_ndc =
    (x - ex) / ((ez - z) tan_x); it is inside the free part, shrunk by ``margin``, when ex lies
    in an interval that widens as the eye backs away. The eye is the nearest ez at which both
    axes' intervals are open (bisection), placed where the points' projected extent is centred
    in the free part; the pivot is at the depth midway through the points."""
    covered = min(max(covered, 0.0), 0.9)   # a sidebar over the whole view: frame the rest
    inv = rotation.to_matrix().transposed()
    q = [inv @ Vector(p) for p in points]
    zs = [v.z for v in q]
    axes = ((tuple(v.x for v in q), tan_x, -covered, (1.0 - covered) / margin),
            (tuple(v.y for v in q), tan_y, 0.0, 1.0 / margin))

    def interval(vals, tan, centre, half, ez):
        lo = max(v - (centre + half) * tan * (ez - z) for v, z in zip(vals, zs))
        hi = min(v - (centre - half) * tan * (ez - z) for v, z in zip(vals, zs))
        return lo, hi

    def fits(ez):
        return all(lo <= hi for lo, hi in (interval(*a, ez) for a in axes))

    size = max(max(a[0]) - min(a[0]) for a in axes) + max(zs) - min(zs)
    size = max(size, 1e-6 * (1.0 + max(abs(z) for z in zs)))   # one point: a small view
    # the eye at least a tenth of the points' size in front of the nearest one (never inside
    # their cloud, where the nearest would fill the view)
    near, far = max(zs) + 0.1 * size, max(zs) + size
    while not fits(far):
        far = near + 2.0 * (far - near)
    for _ in range(60):
        mid = 0.5 * (near + far)
        near, far = (near, mid) if fits(mid) else (mid, far)
    ez = far
    eye = []
    for vals, tan, centre, half in axes:   # the extent's centre on the free part's centre
        lo, hi = interval(vals, tan, centre, half, ez)
        for _ in range(60):
            e = 0.5 * (lo + hi)
            ndc = [(v - e) / ((ez - z) * tan) for v, z in zip(vals, zs)]
            lo, hi = (e, hi) if 0.5 * (min(ndc) + max(ndc)) > centre else (lo, e)
        eye.append(0.5 * (lo + hi))
    z_mid = 0.5 * (min(zs) + max(zs))
    return rotation.to_matrix() @ Vector((eye[0], eye[1], z_mid)), ez - z_mid


def frame_views(context, centre, radius, points=None):
    """Fit every 3D view of the window manager to ``points`` (world space; None: the sphere
    of ``radius`` around ``centre``), in the part of the view the sidebar leaves free; returns
    how many were framed."""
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
            if r3d.view_perspective == 'ORTHO' or not points:
                r3d.view_location = Vector(centre)
                r = FRAME_MARGIN * radius
                r3d.view_distance = (2.0 * r if r3d.view_perspective == 'ORTHO' else
                                     view_distance(r, space.lens, region.width, region.height))
            else:
                tx, ty = _view_tangents(space, region, r3d)
                covered = _covered_right(area, region) / max(region.width, 1)
                pivot, dist = fit_view(points, r3d.view_rotation, tx, ty, covered)
                r3d.view_location, r3d.view_distance = pivot, dist
            space.clip_end = max(space.clip_end, 4.0 * r3d.view_distance)
            space.clip_start = min(space.clip_start, 0.01 * r3d.view_distance)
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
        if not frame_views(context, centre, radius, plan_points(obj)):
            self.report({'INFO'}, "no 3D view to frame")
        return {'FINISHED'}


CLASSES = (PARISIAN_OT_apply_fix, PARISIAN_OT_select_region, PARISIAN_OT_frame_plan)
