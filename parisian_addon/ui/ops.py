"""Operators: thin wrappers that turn the scene's settings into a ``PlanSettings`` and call the
core (``core.planner``) and the Blender layer (``blender.mesh``, ``blender.scene``).

Every ``poll()`` says why an operator is disabled (``poll_message_set``: the button's tooltip);
operators that change data are undoable.  Plan Cameras runs a slice at a time from a timer when
invoked from the UI (Esc or Cancel stops it and keeps the best network so far), and Render Images
one image per timer tick (Esc or Cancel stops it after the image in hand and keeps the images
done); both run to completion inside ``execute()`` under ``blender -b``, in the ``bpy`` wheel,
and from scripts.  One job (plan or render) at a time: the other operators wait.
"""
from __future__ import annotations

import importlib
import importlib.util
import os
import time

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, IntProperty, IntVectorProperty, StringProperty

from ..blender import mesh as bmesh
from ..blender import scene as bscene
from ..core import planner
from ..core import regions as creg
from . import props as uprops
from . import results, runner

PACKAGE = __package__.rsplit(".", 1)[0]  # parisian_addon (or the extension's module path)


def _fail(cls, message):
    cls.poll_message_set(message)
    return False


def _poll_idle(cls, context):
    if context.scene is None or not hasattr(context.scene, "parisian_planner"):
        return _fail(cls, "no scene")
    job = runner.active()
    if job is not None and job.running:
        return _fail(cls, job.busy_text())
    return True


def _poll_target(cls, context):
    if not _poll_idle(cls, context):
        return False
    _, reason = results.checked_target(context)
    if reason:
        return _fail(cls, reason)
    return True


def _units_to_mm(scene):
    return float(scene.unit_settings.scale_length) * 1000.0


def _plan_entry(context):
    """(object name, results entry) of the target's plan, or (name or None, None)."""
    obj, _ = results.resolve_target(context)
    if obj is None:
        return None, None
    _, entry = uprops.find_result(uprops.get(context.scene), obj.name, "PLAN")
    return obj.name, entry


def _poll_plan(cls, context, what):
    if not _poll_idle(cls, context):
        return False
    name, entry = _plan_entry(context)
    if name is None:
        return _fail(cls, "no active object: select the planned mesh (or set Target)")
    if entry is None or results.load_report(entry) is None:
        return _fail(cls, f"no plan for {name!r} yet: run Plan Cameras first (needed to {what})")
    return True


def _abs_path(path):
    """An absolute path for a property path, or (None, reason)."""
    if not path:
        return None, "no path given"
    if path.startswith("//") and not bpy.data.filepath:
        return None, f"{path!r} is relative to the .blend: save the file first or use an absolute path"
    return os.path.abspath(bpy.path.abspath(path)), None


def _available(module):
    try:
        return importlib.util.find_spec(f"{PACKAGE}.{module}") is not None
    except (ImportError, ValueError):
        return False


# ---------------------------------------------------------------- regions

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
        return _poll_target(cls, context)

    def execute(self, context):
        obj, reason = results.checked_target(context)
        if reason:
            self.report({'ERROR'}, reason)
            return {'CANCELLED'}
        props = uprops.get(context.scene)
        keep = props.keep_painted if self.use_setting else self.keep_painted
        R = props.regions
        painted = results.stored_regions(obj)
        if keep and painted is not None:
            labels, values = creg.compact_regions(painted)
            results.write_region_colors(obj, labels)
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
        c, n, a = results.base_faces(obj)
        labels = creg.tag_regions(c, n, a, R, props.seed)
        bmesh.write_regions(obj, labels)
        results.write_region_colors(obj, labels)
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
        return _poll_target(cls, context)

    def execute(self, context):
        obj, reason = results.checked_target(context)
        if reason:
            self.report({'ERROR'}, reason)
            return {'CANCELLED'}
        props = uprops.get(context.scene)
        if self.mode == 'REGIONS':
            if obj.data.color_attributes.get(results.REGION_COLOR_ATTRIBUTE) is None:
                painted = results.stored_regions(obj)
                if painted is None:
                    self.report({'ERROR'}, f"{obj.name!r} has no regions yet: Tag Regions first")
                    return {'CANCELLED'}
                results.write_region_colors(obj, creg.compact_regions(painted)[0])
            results.set_active_color(obj, results.REGION_COLOR_ATTRIBUTE)
        else:
            if not results.set_active_color(obj, results.PRECISION_COLOR_ATTRIBUTE):
                self.report({'ERROR'}, f"{obj.name!r} has no precision colours: plan or evaluate "
                            f"first (meshes whose modifiers change the face count have none)")
                return {'CANCELLED'}
        results.show_in_viewports(context, props)
        return {'FINISHED'}


# ---------------------------------------------------------------- planning

def _finish_plan(run, problem, report):
    scene = bpy.data.scenes.get(run.scene_name)
    obj = scene.objects.get(run.object_name) if scene else None
    if obj is None:
        raise planner.PlanError(f"object {run.object_name!r} disappeared before its plan was built")
    try:
        _, notes = results.finish_plan(scene, obj, problem, report,
                                       cancelled=report.get("cancelled"),
                                       generations_total=run.total_generations,
                                       units_to_mm=run.units_to_mm, context=bpy.context)
    except Exception:
        # nothing half-built: take away what this plan had made so far
        bscene.clear_result(run.object_name)
        results.remove_result(scene, run.object_name, "PLAN")
        raise
    return notes


_MODE = EnumProperty(
    name="Mode", options={'HIDDEN', 'SKIP_SAVE'}, default="AUTO",
    items=[("AUTO", "Auto", "Timer-driven when invoked from the UI, else blocking"),
           ("BLOCKING", "Blocking", "Run to completion inside the operator"),
           ("TIMER", "Timer", "Start the timer-driven job and return at once")])


class _JobOperator:
    """Invoke, modal and cancel of the operators that start a runner job from the UI: the job
    runs from ``bpy.app.timers``; the operator stays modal only to catch Esc (everything else
    passes through) and to report the end.  Subclasses give ``_make_run`` and ``_report_end``."""

    _run = None
    _timer = None

    def execute(self, context):
        run = self._make_run(context)
        if run is None:
            return {'CANCELLED'}
        if self.mode == 'TIMER':
            runner.start(run, use_timer=True)
            return {'FINISHED'}
        run.run_to_end()
        runner.set_last(run)
        return self._report_end(run)

    def invoke(self, context, event):
        if bpy.app.background or self.mode != 'AUTO' or context.window is None:
            return self.execute(context)
        run = self._make_run(context)
        if run is None:
            return {'CANCELLED'}
        runner.start(run, use_timer=True)
        self._run = run
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        runner.set_watch_timer(wm, self._timer)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        run = self._run
        if run is None:
            return self._end(context, {'CANCELLED'})
        if run.running and runner.active() is run:
            if event.type == 'ESC' and event.value == 'PRESS':
                runner.cancel()
            else:
                return {'PASS_THROUGH'}
        # the job has ended (finished, cancelled, aborted or failed)
        return self._end(context, self._report_end(run))

    def _end(self, context, result):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            runner.set_watch_timer(None, None)
            self._timer = None
        self._run = None
        return result

    def cancel(self, context):
        # the window manager ends the operator (another file loaded, window closed)
        if self._run is not None and runner.active() is self._run:
            runner.stop("interrupted")
        self._end(context, {'CANCELLED'})


class PARISIAN_OT_plan_cameras(_JobOperator, bpy.types.Operator):
    """Plan a camera network for the target mesh: build the visibility database, run the optimiser
    and create one collection per subnetwork. From the UI it runs in the background of the UI a
    slice at a time; Esc or Cancel stops it and keeps the best network found so far"""

    bl_idname = "parisian.plan_cameras"
    bl_label = "Plan Cameras"
    bl_options = {'REGISTER', 'UNDO'}

    mode: _MODE

    @classmethod
    def poll(cls, context):
        return _poll_target(cls, context)

    def _make_run(self, context):
        obj, reason = results.checked_target(context)
        if reason:
            self.report({'ERROR'}, reason)
            return None
        scene = context.scene
        settings = uprops.plan_settings(uprops.get(scene))
        try:
            settings.validate()
            mesh = bmesh.mesh_data(obj, context.evaluated_depsgraph_get())
        except (planner.PlanError, ValueError) as exc:
            self.report({'ERROR'}, str(exc))
            return None
        run = runner.PlanRun(scene_name=scene.name, object_name=obj.name, settings=settings,
                             mesh=mesh, finish=_finish_plan, units_to_mm=_units_to_mm(scene))
        run.tick(budget=0.0)  # bad input fails before the first step: report it from here
        if run.status == "FAILED":
            runner.set_last(run)
            self.report({'ERROR'}, run.message)
            return None
        return run

    def _report_end(self, run):
        for note in run.notes:
            self.report({'WARNING'}, note)
        if run.status == "FINISHED":
            self.report({'INFO'}, f"{run.object_name}: {results.summary_text(run.report)}")
        elif run.status == "CANCELLED":
            self.report({'WARNING'}, run.message)
        else:
            self.report({'ERROR'}, run.message)
        return {'FINISHED'} if run.report is not None else {'CANCELLED'}


class _CancelJob:
    """Shared by the Cancel buttons: stop the running job of ``kind``."""

    kind = ""

    @classmethod
    def poll(cls, context):
        if not runner.is_running(cls.kind):
            return _fail(cls, f"no {cls.kind} is running")
        return True

    def execute(self, context):
        run = runner.cancel()
        if run is not None:
            self.report({'WARNING'}, run.message)
        return {'FINISHED'}


class PARISIAN_OT_cancel_plan(_CancelJob, bpy.types.Operator):
    """Stop the running plan and keep the best network found so far (Esc does the same)"""

    bl_idname = "parisian.cancel_plan"
    bl_label = "Cancel"
    kind = "plan"


class PARISIAN_OT_cancel_render(_CancelJob, bpy.types.Operator):
    """Stop rendering after the image in hand: the images done stay, cameras.json lists them
    (marked cancelled) and the scene's camera and render settings are restored (Esc does the
    same)"""

    bl_idname = "parisian.cancel_render"
    bl_label = "Cancel"
    kind = "render"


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
        if not _poll_target(cls, context):
            return False
        props = uprops.get(context.scene)
        if not cls.cameras(context):
            if props.eval_source == 'COLLECTION':
                return _fail(cls, "choose a collection that holds cameras")
            return _fail(cls, "select the cameras to evaluate (or use a collection), and keep "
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
        settings = uprops.plan_settings(props, **over)
        entries = [{"name": c.name, "subnetwork": -1,
                    "matrix_world": np.array([list(r) for r in c.matrix_world.normalized()])}
                   for c in cams]
        try:
            settings.validate()
            mesh = bmesh.mesh_data(obj, context.evaluated_depsgraph_get())
            t0 = time.perf_counter()
            problem = planner.prepare(mesh, settings)
            t1 = time.perf_counter()
            cameras = planner.cameras_from_entries(problem, entries)
            report = planner.build_report(problem, cameras, (), {"visibility_s": t1 - t0,
                                                                 "optimise_s": 0.0},
                                          units_to_mm=_units_to_mm(scene))
            report["timing"]["total_s"] = time.perf_counter() - t0
        except (planner.PlanError, ValueError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        results.store_result(scene, obj.name, report, "EVALUATION")
        if not results.write_precision(obj, report, _units_to_mm(scene)):
            notes.append("modifiers change the face count: per-face precision is not shown")
        results.show_in_viewports(context, props)
        for n in notes:
            self.report({'WARNING'}, n)
        self.report({'INFO'}, f"{obj.name}: {results.summary_text(report)}")
        return {'FINISHED'}


class PARISIAN_OT_clear_plan(bpy.types.Operator):
    """Delete the target's planned cameras and collections, its results and its precision
    colours (your own cameras and collections are kept)"""

    bl_idname = "parisian.clear_plan"
    bl_label = "Clear Plan"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if not _poll_idle(cls, context):
            return False
        obj, reason = results.resolve_target(context)
        if reason:
            return _fail(cls, reason)
        props = uprops.get(context.scene)
        if not (bscene.result_collections(obj.name)
                or any(r.object_name == obj.name for r in props.results)):
            return _fail(cls, f"no plan or evaluation for {obj.name!r} to clear")
        return True

    def execute(self, context):
        obj, _ = results.resolve_target(context)
        name = obj.name
        n = bscene.clear_result(name)
        results.remove_result(context.scene, name)
        if obj.type == 'MESH' and obj.library is None and obj.data.library is None:
            results.clear_precision(obj)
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
            return _fail(cls, "no view layer")
        return True

    def execute(self, context):
        cams = [c for c in bscene.result_cameras(self.object_name)
                if self.subnetwork == -2 or c.get(bscene.SUBNET_PROPERTY) == self.subnetwork]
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
        return _poll_idle(cls, context)

    def execute(self, context):
        props = uprops.get(context.scene)
        keep = {"target", "results", "eval_source", "eval_collection", "render_dir", "colmap_dir",
                "nerf_path", "rna_type", "name"}
        for name in props.bl_rna.properties.keys():
            if name not in keep:
                props.property_unset(name)
        self.report({'INFO'}, "settings reset to the defaults")
        return {'FINISHED'}


# ---------------------------------------------------------------- render and export

class _PlanFileOperator:
    module = ""
    what = ""

    @classmethod
    def poll(cls, context):
        if not _available(cls.module):
            return _fail(cls, f"{cls.what} is not available in this version "
                         f"({PACKAGE}.{cls.module} is missing)")
        return _poll_plan(cls, context, cls.what)

    def _report_dict(self, context):
        name, entry = _plan_entry(context)
        report = results.load_report(entry)
        if report is None:
            self.report({'ERROR'}, f"no plan for {name!r}")
        return name, report

    def _import(self):
        try:
            return importlib.import_module(f"{PACKAGE}.{self.module}")
        except ImportError as exc:
            self.report({'ERROR'}, f"{self.what} is not available: {exc}")
            return None


RENDER_ENGINES = [("CYCLES", "Cycles", "Cycles on the CPU"),
                  ("EEVEE", "EEVEE", "EEVEE"),
                  ("BLENDER_WORKBENCH", "Workbench", "Workbench (solid shading, fastest)")]


def _engine_id(engine):
    if engine != "EEVEE":
        return engine
    # EEVEE Next is BLENDER_EEVEE_NEXT in Blender 4.2 to 4.x and BLENDER_EEVEE again from 5.0
    return "BLENDER_EEVEE_NEXT" if bpy.app.version < (5, 0, 0) else "BLENDER_EEVEE"


def _cannot_denoise(scene, engine):
    """True where the scene asks Cycles to denoise and this Blender cannot (builds without
    OpenImageDenoise, such as some Linux distributions' packages): the render would fail."""
    if engine != "CYCLES" or not getattr(getattr(scene, "cycles", None), "use_denoising", False):
        return False
    try:
        import _cycles
    except ImportError:
        return False
    return not getattr(_cycles, "with_openimagedenoise", True)


class PARISIAN_OT_render_plan(_JobOperator, _PlanFileOperator, bpy.types.Operator):
    """Render one image from every planned camera into the render folder, with cameras.json
    (intrinsics and poses). From the UI one image per timer tick with a progress bar; Esc or
    Cancel stops after the image in hand and keeps the images done"""

    bl_idname = "parisian.render_plan"
    bl_label = "Render Images"
    module = "blender.render"
    what = "rendering"

    directory: StringProperty(name="Folder", subtype='DIR_PATH', options={'SKIP_SAVE'},
                              description="Output folder; empty: the Render folder setting")
    engine: EnumProperty(name="Engine", items=RENDER_ENGINES, default="CYCLES",
                         options={'SKIP_SAVE'}, description="Render engine")
    resolution: IntVectorProperty(
        name="Resolution", size=2, default=(0, 0), min=0, options={'SKIP_SAVE'}, subtype='NONE',
        description="Image size in pixels; 0, 0: the plan's resolution (the intrinsics in "
        "cameras.json follow the size rendered)")
    mode: _MODE

    def _make_run(self, context):
        mod = self._import()
        name, report = self._report_dict(context)
        if mod is None or report is None:
            return None
        scene = context.scene
        props = uprops.get(scene)
        out, reason = _abs_path(self.directory or props.render_dir)
        if reason:
            self.report({'ERROR'}, reason)
            return None
        resolution = tuple(self.resolution) if min(self.resolution) > 0 else None
        cams = bscene.result_cameras(name)
        names = [c.name for c in cams] if len(cams) == len(report["cameras"]) else []
        engine = _engine_id(self.engine)
        no_denoise = _cannot_denoise(scene, engine)
        steps = mod.render_steps(scene, name, report, out, samples=props.render_samples,
                                 engine=engine, resolution=resolution,
                                 denoise=False if no_denoise else None)
        job = runner.RenderJob(scene_name=scene.name, object_name=name, steps=steps,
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


class PARISIAN_OT_export_colmap(_PlanFileOperator, bpy.types.Operator):
    """Write the plan as a COLMAP text model (cameras.txt, images.txt, points3D.txt)"""

    bl_idname = "parisian.export_colmap"
    bl_label = "Export COLMAP"
    module = "core.export"
    what = "COLMAP export"

    directory: StringProperty(name="Folder", subtype='DIR_PATH', options={'SKIP_SAVE'},
                              description="Output folder; empty: the COLMAP folder setting")

    def execute(self, context):
        mod = self._import()
        _, report = self._report_dict(context)
        if mod is None or report is None:
            return {'CANCELLED'}
        out, reason = _abs_path(self.directory or uprops.get(context.scene).colmap_dir)
        if reason:
            self.report({'ERROR'}, reason)
            return {'CANCELLED'}
        try:
            os.makedirs(out, exist_ok=True)
            mod.write_colmap(report, out)
        except (ValueError, OSError) as exc:
            self.report({'ERROR'}, f"COLMAP export failed: {exc}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"wrote a COLMAP model into {out}")
        return {'FINISHED'}


class PARISIAN_OT_export_nerf(_PlanFileOperator, bpy.types.Operator):
    """Write the plan as a NeRF transforms.json (with the render folder's images when they
    exist)"""

    bl_idname = "parisian.export_nerf"
    bl_label = "Export NeRF"
    module = "core.export"
    what = "NeRF export"

    filepath: StringProperty(name="File", subtype='FILE_PATH', options={'SKIP_SAVE'},
                             description="Output file; empty: the NeRF file setting")

    def execute(self, context):
        mod = self._import()
        _, report = self._report_dict(context)
        if mod is None or report is None:
            return {'CANCELLED'}
        props = uprops.get(context.scene)
        out, reason = _abs_path(self.filepath or props.nerf_path)
        if reason:
            self.report({'ERROR'}, reason)
            return {'CANCELLED'}
        image_dir, _ = _abs_path(props.render_dir)
        if image_dir is not None and not os.path.isdir(image_dir):
            image_dir = None
        try:
            os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
            mod.write_nerf(report, out, image_dir=image_dir)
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
        if not _available("core.export"):
            return _fail(cls, f"importing plans is not available in this version "
                         f"({PACKAGE}.core.export is missing)")
        return _poll_idle(cls, context)

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        try:
            from ..core import export
        except ImportError as exc:
            self.report({'ERROR'}, f"importing plans is not available: {exc}")
            return {'CANCELLED'}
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
            results.write_precision(obj, report, _units_to_mm(scene))
        if self.apply_settings:
            uprops.apply_settings(uprops.get(scene), report.get("settings", {}))
        self.report({'INFO'}, f"imported a plan of {len(report['cameras'])} cameras for {obj.name!r}")
        return {'FINISHED'}


CLASSES = (PARISIAN_OT_tag_regions, PARISIAN_OT_show_colors, PARISIAN_OT_plan_cameras,
           PARISIAN_OT_cancel_plan, PARISIAN_OT_cancel_render, PARISIAN_OT_evaluate_cameras,
           PARISIAN_OT_clear_plan, PARISIAN_OT_select_cameras, PARISIAN_OT_reset_settings, PARISIAN_OT_render_plan,
           PARISIAN_OT_export_colmap, PARISIAN_OT_export_nerf, PARISIAN_OT_import_plan)
