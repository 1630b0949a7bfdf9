"""Exports of the target's plan (COLMAP text model, NeRF transforms.json) and Import Plan."""
from __future__ import annotations

import os

import bpy
from bpy.props import BoolProperty, StringProperty

from ...blender import attributes as battr
from ...blender import mesh as bmesh
from ...blender import scene as bscene
from ...core import export
from .. import props as uprops
from .. import results
from .base import PlanFileOperator, abs_path, poll_idle


class PARISIAN_OT_export_colmap(PlanFileOperator, bpy.types.Operator):
    """Write the plan as a COLMAP text model (cameras.txt, images.txt, points3D.txt)"""

    bl_idname = "parisian.export_colmap"
    bl_label = "Export COLMAP"
    what = "COLMAP export"

    directory: StringProperty(name="Folder", subtype='DIR_PATH', options={'SKIP_SAVE'},
                              description="Output folder; empty: the COLMAP folder setting")

    def execute(self, context):
        _, report = self.plan_report(context)
        if report is None:
            return {'CANCELLED'}
        out, reason = abs_path(self.directory or uprops.get(context.scene).colmap_dir)
        if reason:
            self.report({'ERROR'}, reason)
            return {'CANCELLED'}
        try:
            os.makedirs(out, exist_ok=True)
            export.write_colmap(report, out)
        except (ValueError, OSError) as exc:
            self.report({'ERROR'}, f"COLMAP export failed: {exc}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"wrote a COLMAP model into {out}")
        return {'FINISHED'}


class PARISIAN_OT_export_nerf(PlanFileOperator, bpy.types.Operator):
    """Write the plan as a NeRF transforms.json (with the render folder's images when they
    exist)"""

    bl_idname = "parisian.export_nerf"
    bl_label = "Export NeRF"
    what = "NeRF export"

    filepath: StringProperty(name="File", subtype='FILE_PATH', options={'SKIP_SAVE'},
                             description="Output file; empty: the NeRF file setting")

    def execute(self, context):
        _, report = self.plan_report(context)
        if report is None:
            return {'CANCELLED'}
        props = uprops.get(context.scene)
        out, reason = abs_path(self.filepath or props.nerf_path)
        if reason:
            self.report({'ERROR'}, reason)
            return {'CANCELLED'}
        image_dir, _ = abs_path(props.render_dir)
        if image_dir is not None and not os.path.isdir(image_dir):
            image_dir = None
        try:
            os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
            export.write_nerf(report, out, image_dir=image_dir)
        except (ValueError, OSError) as exc:
            self.report({'ERROR'}, f"NeRF export failed: {exc}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"wrote {out}")
        return {'FINISHED'}


class PARISIAN_OT_import_plan(bpy.types.Operator):
    """Load a plan JSON (the command line's --out) and build its cameras for the object it names
    (or the target)"""

    bl_idname = "parisian.import_plan"
    bl_label = "Import Plan"
    bl_options = {'REGISTER', 'UNDO'}

    filepath: StringProperty(name="File", subtype='FILE_PATH')
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})
    apply_settings: BoolProperty(name="Apply its settings", default=False,
                                 description="Also copy the plan's settings into the scene")

    @classmethod
    def poll(cls, context):
        return poll_idle(cls, context)

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        path = bpy.path.abspath(self.filepath)
        try:
            report = export.load_plan(path)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            self.report({'ERROR'}, f"cannot load {path}: {exc}")
            return {'CANCELLED'}
        scene = context.scene
        name = (report.get("object") or {}).get("name")
        obj = scene.objects.get(name) if name else None
        if obj is None:
            obj, reason = results.resolve_target(context)
            if obj is None:
                self.report({'ERROR'}, f"the plan is for {name!r}, which is not in this scene; "
                            f"{reason}")
                return {'CANCELLED'}
        missing = [k for k in ("cameras", "settings", "summary", "fitness", "regions", "object")
                   if k not in report]
        if missing:
            self.report({'ERROR'}, f"{path} is not a plan report (no {', '.join(missing)})")
            return {'CANCELLED'}
        report["object"]["name"] = obj.name
        report.setdefault("history", [])
        bscene.build_result(scene, obj.name, report)
        results.store_result(scene, obj.name, report, "PLAN")
        if obj.type == 'MESH' and obj.data.library is None:
            battr.write_sigma_colors(obj, report, bmesh.mm_per_unit(scene))
        if self.apply_settings:
            uprops.apply_settings(uprops.get(scene), report.get("settings", {}))
        self.report({'INFO'}, f"imported a plan of {len(report['cameras'])} cameras for {obj.name!r}")
        return {'FINISHED'}



CLASSES = (PARISIAN_OT_export_colmap, PARISIAN_OT_export_nerf, PARISIAN_OT_import_plan)
