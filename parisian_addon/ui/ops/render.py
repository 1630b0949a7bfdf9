"""Render Images (one image per planned camera, a timer-driven job from the UI: Esc or Cancel
stops after the image in hand and keeps the images done) and its Cancel."""
from __future__ import annotations

import bpy
from bpy.props import EnumProperty, IntVectorProperty, StringProperty

from ...blender import render
from ...blender import scene as bscene
from .. import props as uprops
from ..jobs.render import RenderJob
from .base import MODE, CancelJob, JobOperator, PlanFileOperator


RENDER_ENGINES = [("CYCLES", "Cycles", "Cycles on the CPU"),
                  ("EEVEE", "EEVEE", "EEVEE"),
                  ("BLENDER_WORKBENCH", "Workbench", "Workbench (solid shading, fastest)")]


class PARISIAN_OT_render_plan(JobOperator, PlanFileOperator, bpy.types.Operator):
    """Render one image from every planned camera into the render folder, with cameras.json
    (intrinsics and poses). From the UI one image per timer tick with a progress bar; Esc or
    Cancel stops after the image in hand and keeps the images done"""

    bl_idname = "parisian.render_plan"
    bl_label = "Render Images"
    what = "rendering"

    directory: StringProperty(name="Folder", subtype='DIR_PATH', options={'SKIP_SAVE'},
                              description="Output folder; empty: the Render folder setting")
    engine: EnumProperty(name="Engine", items=RENDER_ENGINES, default="CYCLES",
                         options={'SKIP_SAVE'}, description="Render engine")
    resolution: IntVectorProperty(
        name="Resolution", size=2, default=(0, 0), min=0, options={'SKIP_SAVE'}, subtype='NONE',
        description="Image size in pixels; 0, 0: the plan's resolution (the intrinsics in "
        "cameras.json follow the size rendered)")
    mode: MODE

    def _make_run(self, context):
        scene = context.scene
        props = uprops.get(scene)
        got = self.plan_and_folder(context, self.directory or props.render_dir)
        if got is None:
            return None
        name, report, out = got
        # the operator's own options (scripts) win over the panel's settings
        if min(self.resolution) > 0:
            resolution = tuple(self.resolution)
        else:
            pct = props.render_percentage / 100.0
            resolution = tuple(max(1, int(round(v * pct))) for v in report["settings"]["resolution"])
        cams = bscene.result_cameras(name)
        names = [c.name for c in cams] if len(cams) == len(report["cameras"]) else []
        engine = render.engine_id(self.engine if self.properties.is_property_set("engine")
                                  else props.render_engine)
        denoise = props.render_denoise
        no_denoise = denoise and engine == "CYCLES" and render.cannot_denoise_here()
        steps = render.render_steps(scene, name, report, out, samples=props.render_samples,
                                    engine=engine, resolution=resolution,
                                    denoise=False if no_denoise else denoise,
                                    even_light=props.render_even_light)
        job = RenderJob(scene_name=scene.name, object_name=name, steps=steps,
                        total=len(report["cameras"]), out_dir=out, camera_names=names)
        if no_denoise:
            job.notes.append("rendered without denoising (no OpenImageDenoise in this Blender)")
        return job

    def _report_end(self, run):
        for note in run.notes:
            self.report({'WARNING'}, note)
        if run.status == "FINISHED":
            self.report({'INFO'}, run.message)
        elif run.status == "CANCELLED":
            self.report({'WARNING'}, run.message)
        else:
            self.report({'ERROR'}, run.message)
        return {'FINISHED'} if run.status in ("FINISHED", "CANCELLED") else {'CANCELLED'}


class PARISIAN_OT_cancel_render(CancelJob, bpy.types.Operator):
    """Stop rendering after the image in hand: the images done stay, cameras.json lists them
    (marked cancelled) and the scene's camera and render settings are restored (Esc does the
    same)"""

    bl_idname = "parisian.cancel_render"
    bl_label = "Cancel"
    kind = "render"


CLASSES = (PARISIAN_OT_render_plan, PARISIAN_OT_cancel_render)
