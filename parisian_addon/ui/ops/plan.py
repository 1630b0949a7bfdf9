"""Operators that plan, evaluate and clear: Plan Cameras (a timer-driven job from the UI, Esc or
Cancel keeps the best network so far), Cancel, Evaluate Cameras, Clear Plan, Select Cameras and
Paper Defaults."""
from __future__ import annotations

import bpy
import numpy as np
from bpy.props import IntProperty, StringProperty

from ...blender import attributes as battr
from ...blender import mesh as bmesh
from ...blender import scene as bscene
from ...core import planner
from ...core.headline import status_text as summary_text
from ...core.settings import PlanSettings, schema
from .. import props as uprops
from .. import results
from .. import outcome as uoutcome
from ..jobs import scheduler
from ..jobs.plan import PlanRun
from . import view
from .base import MODE, CancelJob, JobOperator, fail, poll_idle, poll_target, settings_and_mesh


class PARISIAN_OT_plan_cameras(JobOperator, bpy.types.Operator):
    """Plan a camera network for the target mesh: build the visibility database, run the optimiser
    and create one collection per subnetwork. From the UI it runs in the background of the UI a
    slice at a time; Esc or Cancel stops it and keeps the best network found so far"""

    bl_idname = "parisian.plan_cameras"
    bl_label = "Plan Cameras"
    bl_options = {'REGISTER', 'UNDO'}

    mode: MODE

    @classmethod
    def poll(cls, context):
        return poll_target(cls, context)

    def _make_run(self, context):
        obj, reason = results.checked_target(context)
        if reason:
            self.report({'ERROR'}, reason)
            return None
        scene = context.scene
        got = settings_and_mesh(self, context, obj)
        if got is None:
            return None
        settings, mesh = got
        settings, retagged = battr.retag_if_stale(obj, settings)
        try:
            run = PlanRun(scene_name=scene.name, object_name=obj.name, settings=settings,
                          mesh=mesh, mm_per_unit=bmesh.mm_per_unit(scene),
                          notes=[retagged] if retagged else [])
        except (planner.PlanError, ValueError) as exc:
            self.report({'ERROR'}, str(exc))
            return None
        run.tick(budget=0.0)  # bad input fails before the first step: report it from here
        if run.status == "FAILED":
            scheduler.set_last(run)
            self.report({'ERROR'}, run.message)
            return None
        return run

    _framed = False

    def modal(self, context, event):
        # the live preview stays in view: fit the views to the sphere once it is known
        run = self._run
        if (not self._framed and run is not None and run.pipeline.problem is not None
                and uprops.get(context.scene).frame_after_plan):
            self._framed = True
            sph, st = run.pipeline.problem.sphere, run.pipeline.problem.settings
            view.frame_views(context, sph.center, sph.radius, view.sphere_points(
                sph.center, sph.radius * 1.1, st.elevation_min, st.elevation_max))
        return super().modal(context, event)

    def _report_end(self, run):
        for note in run.notes:
            self.report({'WARNING'}, note)
        scene = bpy.context.scene
        if run.report is not None and uprops.get(scene).frame_after_plan:
            obj = scene.objects.get(run.object_name)
            if obj is not None:
                view.frame_views(bpy.context, *view.plan_sphere(obj, run.report),
                                 view.plan_points(obj))
        if run.status == "FINISHED":
            oc = uoutcome.outcome(run.report)
            text = f"{run.object_name}: {summary_text(run.report)}"
            if oc["state"] == "ok":
                self.report({'INFO'}, text)
            else:
                self.report({'WARNING'}, uoutcome.status_line(oc, text))
        elif run.status == "CANCELLED":
            self.report({'WARNING'}, run.message)
        else:
            self.report({'ERROR'}, run.message)
        return {'FINISHED'} if run.report is not None else {'CANCELLED'}


class PARISIAN_OT_cancel_plan(CancelJob, bpy.types.Operator):
    """Stop the running plan and keep the best network found so far (Esc does the same)"""

    bl_idname = "parisian.cancel_plan"
    bl_label = "Cancel"
    kind = "plan"


class PARISIAN_OT_evaluate_cameras(bpy.types.Operator):
    """Precision report of the target mesh for your own cameras (the selected ones or a
    collection's); your cameras are not changed"""

    bl_idname = "parisian.evaluate_cameras"
    bl_label = "Evaluate Cameras"
    bl_options = {'REGISTER', 'UNDO'}

    @staticmethod
    def cameras(context):
        props = uprops.get(context.scene)
        if props.eval_source == 'COLLECTION':
            coll = props.eval_collection
            objs = coll.all_objects if coll is not None else ()
        else:
            objs = getattr(context, "selected_objects", None) or ()
        return sorted((o for o in objs if o.type == 'CAMERA'), key=lambda o: o.name)

    @classmethod
    def poll(cls, context):
        if not poll_target(cls, context):
            return False
        props = uprops.get(context.scene)
        if not cls.cameras(context):
            if props.eval_source == 'COLLECTION':
                return fail(cls, "choose a collection that holds cameras")
            return fail(cls, "select the cameras to evaluate (or use a collection), and keep "
                         "the mesh as Target")
        return True

    def execute(self, context):
        obj, reason = results.checked_target(context)
        cams = self.cameras(context)
        if reason or len(cams) < 1:
            self.report({'ERROR'}, reason or "no cameras to evaluate")
            return {'CANCELLED'}
        scene = context.scene
        props = uprops.get(scene)
        over = {"method": "none"}
        notes = []
        bad = [c.name for c in cams if c.data.type != 'PERSP']
        if bad:
            self.report({'ERROR'}, f"only perspective cameras can be evaluated: {', '.join(bad)}")
            return {'CANCELLED'}
        if props.eval_use_camera_lens:
            d = cams[0].data
            r = scene.render
            over.update(lens=d.lens, sensor_width=d.sensor_width, sensor_height=d.sensor_height,
                        sensor_fit=d.sensor_fit, shift_x=d.shift_x, shift_y=d.shift_y,
                        resolution=(max(1, r.resolution_x * r.resolution_percentage // 100),
                                    max(1, r.resolution_y * r.resolution_percentage // 100)))
            if any(abs(c.data.lens - d.lens) > 1e-6 or abs(c.data.sensor_width - d.sensor_width)
                   > 1e-6 for c in cams):
                notes.append(f"the cameras' lenses differ: all evaluated with {cams[0].name}'s "
                             f"({d.lens:g} mm)")
        built = settings_and_mesh(self, context, obj, **over)
        if built is None:
            return {'CANCELLED'}
        settings, mesh = built
        entries = [{"name": c.name, "subnetwork": -1,
                    "matrix_world": np.array([list(r) for r in c.matrix_world.normalized()])}
                   for c in cams]
        try:
            _, report = planner.plan(mesh, settings, entries,
                                     mm_per_unit=bmesh.mm_per_unit(scene))
        except (planner.PlanError, ValueError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        notes = list(report.get("notes", [])) + notes
        results.store_result(scene, obj.name, report, "EVALUATION")
        if battr.write_sigma_colors(obj, report, bmesh.mm_per_unit(scene)) == "nearest":
            notes.append("modifiers change the face count: each face shows the precision of its nearest target")
        results.show_in_viewports(context, props)
        for n in notes:
            self.report({'WARNING'}, n)
        self.report({'INFO'}, f"{obj.name}: {summary_text(report)}")
        return {'FINISHED'}


class PARISIAN_OT_clear_plan(bpy.types.Operator):
    """Delete the target's planned cameras and collections, its results and its precision
    colours (your own cameras and collections are kept)"""

    bl_idname = "parisian.clear_plan"
    bl_label = "Clear Plan"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if not poll_idle(cls, context):
            return False
        obj, reason = results.resolve_target(context)
        if reason:
            return fail(cls, reason)
        props = uprops.get(context.scene)
        if not (bscene.result_collections(obj.name)
                or any(r.object_name == obj.name for r in props.results)):
            return fail(cls, f"no plan or evaluation for {obj.name!r} to clear")
        return True

    def execute(self, context):
        obj, _ = results.resolve_target(context)
        name = obj.name
        n = bscene.clear_result(name)
        results.remove_result(context.scene, name)
        if obj.type == 'MESH' and obj.library is None and obj.data.library is None:
            battr.clear_sigma_colors(obj)
        self.report({'INFO'}, f"cleared the plan of {name!r} ({n} cameras removed)")
        return {'FINISHED'}


class PARISIAN_OT_select_cameras(bpy.types.Operator):
    """Select the cameras of one subnetwork of the plan (or all of them)"""

    bl_idname = "parisian.select_cameras"
    bl_label = "Select Cameras"
    bl_options = {'REGISTER', 'UNDO'}

    object_name: StringProperty(name="Object")
    subnetwork: IntProperty(name="Subnetwork", default=-2, description="-2: every camera")

    @classmethod
    def poll(cls, context):
        if context.view_layer is None:
            return fail(cls, "no view layer")
        return True

    def execute(self, context):
        cams = [c for c in bscene.result_cameras(self.object_name)
                if self.subnetwork == -2 or c.get(battr.SUBNETWORK) == self.subnetwork]
        if not cams:
            self.report({'ERROR'}, f"no planned cameras for {self.object_name!r}")
            return {'CANCELLED'}
        for o in context.view_layer.objects:
            o.select_set(False)
        for c in cams:
            if c.name in context.view_layer.objects:
                c.select_set(True)
        return {'FINISHED'}


class PARISIAN_OT_reset_settings(bpy.types.Operator):
    """Reset the viewing-sphere, camera and optimiser settings to their defaults (the paper's
    values where it gives them)"""

    bl_idname = "parisian.reset_settings"
    bl_label = "Paper Defaults"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return poll_idle(cls, context)

    def execute(self, context):
        props = uprops.get(context.scene)
        keep = {"target", "results", "eval_source", "eval_collection", "render_dir", "colmap_dir",
                "nerf_path", "rna_type", "name", "render_samples", "render_engine",
                "render_percentage", "render_denoise", "render_even_light", "frame_after_plan"}
        for name in props.bl_rna.properties.keys():
            if name not in keep and name not in uprops.SECTION_PROPS:   # the panel's sections
                props.property_unset(name)
        self.report({'INFO'}, "settings reset to the defaults")
        return {'FINISHED'}


class PARISIAN_OT_apply_pareto(bpy.types.Operator):
    """Make this network of the run's trade-off the plan: its cameras replace the planned ones,
    evaluated exactly with the plan's settings"""

    bl_idname = "parisian.apply_pareto"
    bl_label = "Use This Network"
    bl_options = {'REGISTER', 'UNDO'}

    object_name: StringProperty(name="Object", description="The planned object")
    index: IntProperty(name="Index", description="The network's row in the report's pareto",
                       min=0)

    @classmethod
    def poll(cls, context):
        return poll_idle(cls, context)

    def execute(self, context):
        scene = context.scene
        obj = scene.objects.get(self.object_name)
        _, entry = uprops.find_result(uprops.get(scene), self.object_name, "PLAN")
        report = results.load_report(entry)
        rows = (report or {}).get("pareto") or []
        if obj is None or obj.type != 'MESH' or not 0 <= self.index < len(rows):
            self.report({'ERROR'}, f"no trade-off network {self.index} for {self.object_name!r}")
            return {'CANCELLED'}
        names = {f.name for f in schema()}
        given = {k: v for k, v in report["settings"].items() if k in names}
        given.update(method="none", resolution=tuple(given["resolution"]),
                     center=None if given.get("center") is None else tuple(given["center"]))
        try:
            settings = PlanSettings(**given)
            mesh = bmesh.mesh_data(obj, context.evaluated_depsgraph_get(),
                                   bmesh.scene_occluders(scene, obj, settings.occluders))
            problem, new = planner.plan(mesh, settings, rows[self.index]["cameras"],
                                        mm_per_unit=bmesh.mm_per_unit(scene))
        except (planner.PlanError, ValueError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        new["settings"]["method"] = report["settings"]["method"]
        new["pareto"] = [dict(r, kept=j == self.index) for j, r in enumerate(rows)]
        new["notes"].append(f"the {rows[self.index]['name']} network of the run's trade-off, "
                            f"chosen by hand")
        results.finish_plan(scene, obj, problem, new, context=context)
        self.report({'INFO'}, f"{obj.name}: {summary_text(new)}")
        return {'FINISHED'}


CLASSES = (PARISIAN_OT_plan_cameras, PARISIAN_OT_cancel_plan, PARISIAN_OT_evaluate_cameras,
           PARISIAN_OT_clear_plan, PARISIAN_OT_select_cameras, PARISIAN_OT_reset_settings,
           PARISIAN_OT_apply_pareto)
