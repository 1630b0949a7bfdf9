"""The "Camera Planner" tab of the 3D View sidebar (docs/design.md, "Inside Blender")."""
from __future__ import annotations

import math
import textwrap

import bpy

from ..blender import attributes as battr
from ..blender import scene as bscene
from . import outcome as uoutcome
from . import plot, results
from . import props as uprops
from .jobs import scheduler

CATEGORY = "Camera Planner"


class _Panel:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = CATEGORY

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "parisian_planner")


def wrapped_label(layout, context, text, icon='NONE', alert=False):
    """A label broken over several lines to fit the region's width."""
    width = max(int((context.region.width if context.region else 300) / 7.0) - 4, 20)
    col = layout.column(align=True)
    col.alert = alert
    for i, line in enumerate(textwrap.wrap(text, width) or [""]):
        col.label(text=line, icon=icon if i == 0 else 'BLANK1')


LEGEND_STEPS = 10      # swatches of the precision colour bar


def _mm(v):
    """A sigma in mm as text ("n/a" for the stored -1 or None: nothing reconstructed)."""
    return uoutcome.length_text(v if v is not None and v >= 0 else None)


def legend_values(lo_mm, hi_mm, n=LEGEND_STEPS):
    """The sigma (mm) each swatch of the colour bar shows: log-spaced from lo to hi."""
    if not hi_mm > lo_mm > 0:
        return [lo_mm] * n
    return [lo_mm * (hi_mm / lo_mm) ** (k / (n - 1)) for k in range(n)]


def legend_rgb(lo_mm, hi_mm, n=LEGEND_STEPS):
    """Linear RGB of the swatches: the colours the mesh shows for those sigmas."""
    from ..core import precision
    srgb = precision.precision_colors(legend_values(lo_mm, hi_mm, n),
                                      (lo_mm, hi_mm) if hi_mm > lo_mm else None)
    return precision.srgb_to_linear(srgb)


def draw_precision_legend(layout, obj):
    """The precision colour bar of the object's sigma range (mm), or nothing without one."""
    rng = obj.get(battr.SIGMA_RANGE) if obj is not None else None
    if rng is None or len(rng) != 2:
        return
    lo, hi = float(rng[0]), float(rng[1])
    col = layout.column(align=True)
    col.label(text="Precision colours (σ, log):")
    row = col.row(align=True)
    for rgb in legend_rgb(lo, hi):
        row.label(text="", icon_value=plot.swatch_icon(rgb))
    row = col.row()
    row.label(text=f"{_mm(lo)} (best)")
    row.label(text=f"{_mm(hi)} (worst)")
    from ..core import precision
    row = col.row(align=True)
    row.label(text="not seen twice", icon_value=plot.swatch_icon(
        precision.srgb_to_linear(precision.NOT_RECONSTRUCTED_RGB)))


def draw_region_legend(layout, context, oc):
    """One line per region: its colour, targets, captured or not (with the reason and a
    button that shows its faces)."""
    col = layout.column(align=True)
    col.label(text="Regions:")
    for r in oc["regions"]:
        row = col.row(align=True)
        row.alert = bool(r["n_targets"]) and not r["captured"]
        state = "ok" if r["captured"] else ("no targets" if not r["n_targets"] else "MISSED")
        row.label(text=f"{r['index']}: {r['n_targets']} targets, {state}",
                  icon_value=plot.swatch_icon(battr.region_color(r["index"])))
        row.operator("parisian.select_region", text="", icon='RESTRICT_SELECT_OFF').region = r["index"]
        if r["reason"]:
            wrapped_label(col, context, r["reason"], alert=True)
        if r["excluded"]:
            wrapped_label(col, context, f"excluded: {r['excluded']}")


# ---------------------------------------------------------------- panels

class PARISIAN_PT_targets(_Panel, bpy.types.Panel):
    bl_idname = "PARISIAN_PT_targets"
    bl_label = "Targets and Regions"
    bl_order = 0

    def draw(self, context):
        layout = self.layout
        props = uprops.get(context.scene)
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(props, "target")
        obj, reason = results.checked_target(context)
        active = getattr(context, "active_object", None)
        if reason and active is not None and active.type == 'CAMERA' and props.target is None:
            wrapped_label(layout, context, f"{active.name} is a camera: select the mesh to "
                          f"plan for", icon='INFO')
        elif reason:
            wrapped_label(layout, context, reason, icon='ERROR', alert=True)
        else:
            layout.label(text=f"{obj.name}: {len(obj.data.polygons)} faces", icon='MESH_DATA')
        col = layout.column()
        col.prop(props, "regions")
        col.prop(props, "max_targets")
        col.prop(props, "min_targets")
        col.prop(props, "occluder_mode")
        if props.occluder_mode == 'COLLECTION':
            col.prop(props, "occluder_collection", text="")
        col.prop(props, "keep_painted")
        col.prop(props, "retag_regions")
        col.prop(props, "show_colors")
        run = scheduler.active("tag")
        if run is not None and run.running:
            # the Cancel button takes the Tag Regions button's place
            layout.operator("parisian.cancel_tagging", text="Cancel (Esc)", icon='CANCEL',
                            depress=True)
            layout.progress(factor=run.progress, type='BAR', text=run.message)
            return
        row = layout.row(align=True)
        row.operator("parisian.tag_regions", icon='MOD_EXPLODE')
        row.operator("parisian.show_colors", text="Show", icon='COLOR').mode = 'REGIONS'
        last = scheduler.last("tag")
        if last is not None and obj is not None and last.object_name == obj.name:
            _draw_last(layout, context, last)


class PARISIAN_PT_sphere(_Panel, bpy.types.Panel):
    bl_idname = "PARISIAN_PT_sphere"
    bl_label = "Viewing Sphere and Camera"
    bl_order = 1
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        props = uprops.get(context.scene)
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column()
        col.prop(props, "auto_radius", text="Auto Radius")
        if props.auto_radius:
            col.label(text=_radius_in_use(context, props))
            col.prop(props, "frame_margin")
        else:
            col.prop(props, "radius")
        col.prop(props, "use_center")
        sub = col.column()
        sub.active = props.use_center
        sub.prop(props, "center")
        col = layout.column(align=True)
        col.prop(props, "elevation_min", text="Elevation Min")
        col.prop(props, "elevation_max", text="Max")
        col = layout.column()
        col.prop(props, "grid_step")
        col.prop(props, "max_incidence")
        col.prop(props, "capture_fraction")
        col = layout.column(heading="Camera")
        col.prop(props, "lens")
        sub = col.column(align=True)
        sub.prop(props, "sensor_width", text="Sensor Width")
        sub.prop(props, "sensor_height", text="Height")
        col.prop(props, "sensor_fit")
        sub = col.column(align=True)
        sub.prop(props, "resolution_x", text="Resolution X")
        sub.prop(props, "resolution_y", text="Y")
        sub = col.column(align=True)
        sub.prop(props, "shift_x", text="Shift X")
        sub.prop(props, "shift_y", text="Y")
        col = layout.column(heading="Lens")      # depth of field and image scale (core/optics)
        col.prop(props, "f_number")
        sub = col.column()
        sub.active = props.f_number > 0           # 0: a pinhole, everything sharp
        sub.prop(props, "coc_px")
        sub.prop(props, "focus")
        row = sub.row()
        row.active = props.focus == "distance"
        row.prop(props, "focus_distance")
        col.prop(props, "gsd_max")


def _radius_in_use(context, props):
    """The automatic radius as the target's last plan used it (it depends on the object)."""
    obj, _ = results.resolve_target(context)
    _, entry = uprops.find_result(props, obj.name, "PLAN") if obj is not None else (-1, None)
    oc = entry.outcome() if entry is not None else None
    if oc is None:
        return "Radius: set when planning"
    return f"Radius in use: {uoutcome.scene_length_text(oc['sphere_radius'], oc['unit'])}"


class PARISIAN_PT_noise(_Panel, bpy.types.Panel):
    bl_idname = "PARISIAN_PT_noise"
    bl_label = "Precision Model"
    bl_parent_id = "PARISIAN_PT_sphere"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        props = uprops.get(context.scene)
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(props, "covariance")
        col = layout.column()
        col.active = props.covariance == "bundle"
        col.prop(props, "bundle_search")
        col.prop(props, "self_calibration")
        col = layout.column(align=True)
        col.prop(props, "noise_a")
        col.prop(props, "noise_b")
        col.prop(props, "noise_g")
        layout.prop(props, "sigma_scale")


class PARISIAN_PT_optimiser(_Panel, bpy.types.Panel):
    bl_idname = "PARISIAN_PT_optimiser"
    bl_label = "Optimiser"
    bl_order = 2
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        props = uprops.get(context.scene)
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(props, "method")
        col = layout.column(align=True)
        col.active = props.method == "parisian"
        col.prop(props, "parisian_variant")
        sub = col.row()
        sub.active = props.method == "parisian" and props.parisian_variant == "improved"
        sub.prop(props, "islands")
        col = layout.column()
        col.prop(props, "refine")
        sub = col.row()
        sub.active = props.refine
        sub.prop(props, "refine_kicks")
        col.prop(props, "min_camera_spacing_deg")
        col.prop(props, "criterion")
        col = layout.column()
        col.prop(props, "exact")
        sub = col.row()
        sub.active = props.exact
        sub.prop(props, "exact_time_limit_s")
        col = layout.column(align=True)
        row = col.row(align=True)
        row.prop(props, "cameras")
        row.prop(props, "cameras_auto", toggle=True)
        if props.cameras_auto:
            col.prop(props, "coverage_min")
        col.prop(props, "subnet_size")
        J = props.cameras // props.subnet_size
        if props.cameras % props.subnet_size:
            row = layout.row()
            row.alert = True
            row.label(text=f"M = {props.cameras} is not a multiple of N = {props.subnet_size}",
                      icon='ERROR')
        elif props.method == "parisian" and props.population < J:
            row = layout.row()
            row.alert = True
            row.label(text=f"Population {props.population} < J = {J} subnetworks", icon='ERROR')
        elif props.method == "parisian":
            layout.label(text=f"J = {J} subnetworks of {props.subnet_size} cameras")
        col = layout.column(align=True)
        col.active = props.method not in ("ring", "greedy")
        col.prop(props, "population")
        col.prop(props, "generations")
        col = layout.column(align=True)
        col.active = props.method == "parisian"
        col.prop(props, "lambda1")
        col.prop(props, "lambda2")
        col.prop(props, "sharing_radius")
        sub = col.column(align=True)
        sub.active = props.parisian_variant == "improved"
        sub.prop(props, "elite_step_deg")
        col = layout.column(align=True)
        col.active = props.method in ("parisian", "canonical")
        col.prop(props, "crossover_probability", text="Crossover")
        col.prop(props, "mutation_probability", text="Mutation")
        col.prop(props, "sbx_eta")
        col.prop(props, "mutation_eta")
        col.prop(props, "elitism")
        layout.prop(props, "seed")
        layout.operator("parisian.reset_settings", icon='LOOP_BACK')


class PARISIAN_PT_run(_Panel, bpy.types.Panel):
    bl_idname = "PARISIAN_PT_run"
    bl_label = "Run"
    bl_order = 3

    def draw(self, context):
        layout = self.layout
        run = scheduler.active("plan")
        props = uprops.get(context.scene)
        spec = layout.column()      # always drawn: the Cancel button takes the Plan button's place
        spec.use_property_split = True
        spec.use_property_decorate = False
        spec.active = run is None or not run.running
        spec.prop(props, "sigma_max")
        col = layout.column()
        row = col.row()
        row.scale_y = 1.6
        if run is not None and run.running:
            # the Cancel button takes the Plan button's place
            row.operator("parisian.cancel_plan", text="Cancel (Esc)", icon='CANCEL', depress=True)
            col.progress(factor=run.progress, type='BAR',
                         text=(f"Generation {run.generation}/{run.total_generations}"
                               if run.pipeline.phase == "optimise" else run.message))
            box = col.box().column(align=True)
            box.label(text=f"{run.object_name}: {run.settings.method}, "
                      f"M = {run.settings.cameras}", icon='OUTLINER_OB_CAMERA')
            box.label(text=f"Best fitness: {run.best_fitness:.3g}"
                      if run.best_fitness is not None else "Best fitness: -")
            w = run.worst_sigma_mm
            box.label(text=("Worst σ (estimate): -" if w is None else
                            f"Worst σ ≈ {_mm(w)}" if math.isfinite(w) else
                            "Worst σ: n/a, a target unseen"))
            plot.draw_plot(col, plot.live_key(run), plot.live_history(run), live=True)
            return
        # highlighted only when it can run (a disabled highlighted button looks clickable)
        row.operator("parisian.plan_cameras", icon='OUTLINER_OB_CAMERA',
                     depress=bpy.ops.parisian.plan_cameras.poll())
        _draw_last(col, context, scheduler.last("plan"))
        box = layout.box()
        box.label(text="Evaluate your own cameras", icon='CAMERA_DATA')
        box.use_property_split = True
        box.use_property_decorate = False
        box.prop(props, "eval_source")
        if props.eval_source == 'COLLECTION':
            box.prop(props, "eval_collection")
        box.prop(props, "eval_use_camera_lens")
        box.operator("parisian.evaluate_cameras", icon='VIEWZOOM')


def _draw_last(layout, context, last):
    """The outcome of the last job of a kind (finished, cancelled, aborted, failed)."""
    if last is None:
        return
    icon = {'FINISHED': 'CHECKMARK', 'CANCELLED': 'CANCEL'}.get(last.status, 'ERROR')
    message, alert = last.message, last.status in ("FAILED", "ABORTED")
    report = getattr(last, "report", None)
    if last.kind == "plan" and report is not None:
        oc = uoutcome.outcome(report)
        if oc["state"] != "ok":      # a plan that misses regions is not a success
            message, icon, alert = uoutcome.status_line(oc, message), 'ERROR', True
    wrapped_label(layout, context, message, icon=icon, alert=alert)
    for note in last.notes:
        wrapped_label(layout, context, note, icon='INFO')


def _draw_summary(layout, context, entry):
    """Headline numbers, then the fitness; for a missed region the failing regions, reasons and
    fixes."""
    oc = entry.outcome()
    col = layout.column(align=True)
    if oc is None:       # a file from before outcomes were stored
        col.label(text=f"Worst σ {_mm(entry.worst_sigma_mm)}, RMS {_mm(entry.rms_sigma_mm)}")
        col.label(text=f"Regions captured {entry.regions_captured}/{entry.n_regions}")
        return
    for i, line in enumerate(uoutcome.headline(oc, entry.worst_sigma_mm
                                               if entry.worst_sigma_mm >= 0 else None,
                                               entry.rms_sigma_mm if entry.rms_sigma_mm >= 0
                                               else None, entry.coverage,
                                               entry.regions_captured, entry.n_regions)):
        row = col.row()
        row.alert = line.startswith("Regions captured") and not entry.all_captured
        row.label(text=line)
    sub = col.row()
    sub.active = False      # secondary
    sub.label(text=uoutcome.fitness_text(entry.global_fitness, entry.all_captured, oc["unit"]))
    if oc["few_targets"]:
        wrapped_label(col, context, f"only {oc['n_targets']} targets: too few for these "
                      f"figures to mean much (raise Min targets)", icon='ERROR', alert=True)
    if oc["state"] != "ok":
        box = layout.box()
        wrapped_label(box, context, "Not every region is captured" if oc["state"] == "missed"
                      else "Nothing is reconstructed", icon='ERROR', alert=True)
        _draw_fixes(box, context, oc)
    return oc


def _draw_optimality(layout, oc, object_name):
    """The plan's proven bound and the least camera count, then the non-dominated networks of
    the run (coverage against p95 sigma), each with a button that makes it the plan
    (``parisian.apply_pareto``)."""
    lines = uoutcome.optimality_lines(oc)
    rows = oc.get("pareto") or []
    if not lines and len(rows) < 2:
        return
    box = layout.box().column(align=True)
    for line in lines:
        box.label(text=line, icon='INFO')
    if len(rows) < 2:
        return
    box.label(text="Trade-off: coverage against p95 σ", icon='SORTSIZE')
    for i, r in enumerate(rows):
        row = box.row(align=True)
        row.label(text=f"{r['name']}: {100 * r['coverage']:.1f}%, "
                       f"p95 {uoutcome.length_text(r['p95_sigma_mm'])}",
                  icon='RADIOBUT_ON' if r["kept"] else 'RADIOBUT_OFF')
        if not r["kept"]:
            op = row.operator("parisian.apply_pareto", text="Use")
            op.object_name, op.index = object_name, i


def _draw_fixes(layout, context, oc):
    """The suggested fixes, a button for each that is one setting."""
    if not oc["fixes"]:
        return
    layout.label(text="Suggested fixes:")
    for fix in oc["fixes"]:
        col = layout.column(align=True)
        wrapped_label(col, context, fix["text"], icon='LIGHT')
        if fix.get("setting"):
            # highlighted: the thing to do next
            op = col.operator("parisian.apply_fix", text=_fix_label(uprops.get(context.scene), fix),
                              icon='CHECKMARK', depress=True)
            op.setting, op.value = fix["setting"], float(fix["value"])


def _fix_label(props, fix):
    """The fix button's text: "Set elevation min = -40\u00b0" (degrees for angle settings)."""
    name, value = fix["setting"], fix["value"]
    rna = props.bl_rna.properties.get(name)
    unit = "\u00b0" if rna is not None and rna.subtype == 'ANGLE' else ""
    return f"Set {name.replace('_', ' ')} = {value:g}{unit}"


class PARISIAN_PT_results(_Panel, bpy.types.Panel):
    bl_idname = "PARISIAN_PT_results"
    bl_label = "Results"
    bl_order = 4

    def draw(self, context):
        layout = self.layout
        props = uprops.get(context.scene)
        obj, _ = results.resolve_target(context)
        if obj is None:
            layout.label(text="Select a planned mesh")
            return
        _, plan = uprops.find_result(props, obj.name, "PLAN")
        _, evaluation = uprops.find_result(props, obj.name, "EVALUATION")
        if plan is None and evaluation is None:
            layout.label(text=f"No plan for {obj.name} yet")
            return
        if plan is not None:
            box = layout.box()
            box.label(text=f"Plan: {plan.method}, {plan.n_cameras} cameras",
                      icon='OUTLINER_OB_CAMERA')
            if plan.cancelled:
                box.label(text=f"cancelled at generation {plan.generations_run}/"
                          f"{plan.generations_total}", icon='CANCEL')
            oc = _draw_summary(box, context, plan)
            plot.draw_plot(box, f"plan:{obj.name}", plan.history())
            if oc is not None:
                draw_region_legend(box, context, oc)
            for parent in bscene.result_collections(obj.name):
                children = sorted(parent.children,
                                  key=lambda c: c.get(battr.SUBNETWORK, 0))
                for child in children:
                    sub = child.get(battr.SUBNETWORK, -1)
                    cams = sorted((o for o in child.objects if o.type == 'CAMERA'),
                                  key=lambda o: o.get("parisian_index", 0))
                    cbox = box.box().column(align=True)
                    row = cbox.row()
                    icon = f"COLLECTION_{child.color_tag}" if child.color_tag != 'NONE' else 'OUTLINER_COLLECTION'
                    row.label(text=f"Subnetwork {sub}: {len(cams)} cameras", icon=icon)
                    op = row.operator("parisian.select_cameras", text="", icon='RESTRICT_SELECT_OFF')
                    op.object_name, op.subnetwork = obj.name, int(sub)
                    flow = cbox.grid_flow(columns=3, align=True)
                    for cam in cams:
                        flow.label(text=cam.name)
        if evaluation is not None:
            box = layout.box()
            box.label(text=f"Evaluation: {evaluation.n_cameras} of your cameras", icon='VIEWZOOM')
            _draw_summary(box, context, evaluation)
        draw_precision_legend(layout, obj)
        row = layout.row(align=True)
        row.operator("parisian.show_colors", text="Regions", icon='COLOR').mode = 'REGIONS'
        row.operator("parisian.show_colors", text="Precision", icon='MOD_VERTEX_WEIGHT').mode = 'PRECISION'
        row = layout.row(align=True)
        row.operator("parisian.frame_plan", icon='ZOOM_ALL')
        row.prop(props, "frame_after_plan", text="Auto")
        layout.operator("parisian.clear_plan", icon='TRASH')
        oc = plan.outcome() if plan is not None else None
        if oc is not None:      # at the end: the figures above keep their places
            _draw_optimality(layout, oc, obj.name)


class PARISIAN_PT_export(_Panel, bpy.types.Panel):
    bl_idname = "PARISIAN_PT_export"
    bl_label = "Render and Export"
    bl_order = 5
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        props = uprops.get(context.scene)
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column()
        col.prop(props, "render_dir", text="Folder")
        col.prop(props, "render_engine")
        col.prop(props, "render_percentage")
        col.prop(props, "render_samples")
        sub = col.column()
        sub.active = props.render_engine == "CYCLES"
        sub.prop(props, "render_denoise")
        col.prop(props, "render_even_light")
        job = scheduler.active("render")
        if job is not None and job.running:
            # the Cancel button takes the Render button's place while the images are rendered
            col.operator("parisian.cancel_render", text="Cancel (Esc)", icon='CANCEL',
                         depress=True)
            col.progress(factor=job.progress, type='BAR',
                         text=f"Rendering {job.done}/{job.total}")
            wrapped_label(col, context, job.message, icon='RENDER_STILL')
        else:
            col.operator("parisian.render_plan", icon='RENDER_STILL')
            _draw_last(col, context, scheduler.last("render"))
        col = layout.column()
        col.prop(props, "colmap_dir")
        col.operator("parisian.export_colmap", icon='EXPORT')
        col.prop(props, "nerf_path")
        col.operator("parisian.export_nerf", icon='EXPORT')
        col = layout.column()
        job = scheduler.active("validate")
        if job is not None and job.running:
            col.operator("parisian.cancel_validation", text="Cancel (Esc)", icon='CANCEL',
                         depress=True)
            col.progress(factor=job.progress, type='BAR', text="Validating")
            wrapped_label(col, context, job.message, icon='CHECKMARK')
        else:
            col.operator("parisian.validate_plan", icon='CHECKMARK')
            _draw_last(col, context, scheduler.last("validate"))
        layout.operator("parisian.import_plan", icon='IMPORT')


CLASSES = (PARISIAN_PT_targets, PARISIAN_PT_sphere, PARISIAN_PT_noise, PARISIAN_PT_optimiser,
           PARISIAN_PT_run, PARISIAN_PT_results, PARISIAN_PT_export)
