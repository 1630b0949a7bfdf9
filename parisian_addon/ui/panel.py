"""The "Camera Planner" tab of the 3D View sidebar (docs/design.md, "Inside Blender")."""
from __future__ import annotations

import math

import bpy

from ..blender import attributes as battr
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


DRAWN_LINES = []     # the lines wrapped_label drew at the last redraw (the GUI test reads them)
_CHAR_PX = 7.0       # a character's width where no font can be measured (at UI scale 1)


def _ui_scale(context):
    prefs = getattr(context, "preferences", None)
    scale = prefs.system.ui_scale if prefs is not None else 1.0
    return scale if scale and scale > 0 else 1.0


def text_width_fn(context):
    """A function giving a text's width in pixels as the sidebar draws it (Blender's UI font
    at the widget style's size times the UI scale), or a character count estimate where
    the font cannot be measured."""
    scale = _ui_scale(context)
    try:
        import blf
        prefs = context.preferences
        blf.size(0, prefs.ui_styles[0].widget.points * scale)
        if blf.dimensions(0, "abc")[0] > 0:
            return lambda t: blf.dimensions(0, t)[0]
    except (ImportError, AttributeError, IndexError, TypeError):
        pass
    return lambda t: len(t) * _CHAR_PX * scale


def wrap_text(text, width_px, measure):
    """``text`` broken at word boundaries into lines no wider than ``width_px`` (``measure``:
    a text's width); a single word wider than the line is broken where it must be."""
    lines = []
    for para in str(text).split("\n"):
        line = ""
        for word in para.split():
            trial = f"{line} {word}" if line else word
            if measure(trial) <= width_px or not line and measure(word) <= width_px:
                line = trial
                continue
            if line:
                lines.append(line)
            while measure(word) > width_px and len(word) > 1:   # a very long word
                k = len(word) - 1
                while k > 1 and measure(word[:k]) > width_px:
                    k -= 1
                lines.append(word[:k])
                word = word[k:]
            line = word
        lines.append(line)
    return lines or [""]


def label_width(context, boxes=0, icon=True, reserve=0):
    """The pixels a label's text has in the sidebar: the region's width less the category
    tabs and the panel's margins (66 px at UI scale 1, measured on Blender 4.3's screen: a line
    Blender would cut with "..." is read back off the screenshot), ``boxes`` nested boxes, the
    icon and ``reserve`` (buttons beside it)."""
    scale = _ui_scale(context)
    width = context.region.width if getattr(context, "region", None) else 300
    return max(width - (66 + 12 * boxes + (22 if icon else 0) + reserve) * scale, 60 * scale)


def wrapped_label(layout, context, text, icon='NONE', alert=False, boxes=0, reserve=0):
    """A label broken at word boundaries over as many lines as the sidebar's width needs
    (never cut with "..."): the first line with the icon, the others indented like it."""
    has_icon = icon != 'NONE'
    width = label_width(context, boxes, icon=has_icon, reserve=reserve)
    col = layout.column(align=True)
    col.alert = alert
    lines = wrap_text(text, width, text_width_fn(context))
    for i, line in enumerate(lines):
        col.label(text=line, icon=icon if i == 0 or not has_icon else 'BLANK1')
    DRAWN_LINES.extend(lines)
    return col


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


def draw_precision_legend(layout, context, obj):
    """The precision colour bar of the object's sigma range (one unit for both ends), or
    nothing without one."""
    rng = obj.get(battr.SIGMA_RANGE) if obj is not None else None
    if rng is None or len(rng) != 2:
        return
    lo, hi = float(rng[0]), float(rng[1])
    col = layout.column(align=True)
    wrapped_label(col, context, "Precision colours (\u03c3, log scale): purple is the most "
                  "precise, yellow the least", boxes=1)
    row = col.row(align=True)
    for rgb in legend_rgb(lo, hi):
        row.label(text="", icon_value=plot.swatch_icon(rgb))
    lo_t, hi_t = uoutcome.length_texts([lo if lo >= 0 else None, hi if hi >= 0 else None])
    row = col.row()
    row.label(text=f"{lo_t} (best)")
    row.label(text=f"{hi_t} (worst)")
    DRAWN_LINES.extend([f"{lo_t} (best)", f"{hi_t} (worst)"])
    from ..core import precision
    row = col.row(align=True)
    row.label(text="not seen twice", icon_value=plot.swatch_icon(
        precision.srgb_to_linear(precision.NOT_RECONSTRUCTED_RGB)))


def draw_region_legend(layout, context, oc):
    """One line per region: its colour, targets, captured or not (with the reason and a
    button that shows its faces)."""
    col = layout.column(align=True)
    for r in oc["regions"]:
        row = col.row(align=True)
        row.alert = bool(r["n_targets"]) and not r["captured"]
        state = "ok" if r["captured"] else ("no targets" if not r["n_targets"] else "MISSED")
        text = f"Region {r['index']}: {r['n_targets']} targets, {state}"
        row.label(text=text, icon_value=plot.swatch_icon(battr.region_color(r["index"])))
        DRAWN_LINES.append(text)
        row.operator("parisian.select_region", text="", icon='RESTRICT_SELECT_OFF').region = r["index"]
        if r["reason"]:
            wrapped_label(col, context, r["reason"], alert=True, boxes=1)
        if r["excluded"]:
            wrapped_label(col, context, f"excluded: {r['excluded']}", boxes=1)


# ---------------------------------------------------------------- panels

class PARISIAN_PT_targets(_Panel, bpy.types.Panel):
    bl_idname = "PARISIAN_PT_targets"
    bl_label = "Targets and Regions"
    bl_order = 0

    def draw(self, context):
        DRAWN_LINES.clear()        # the first panel of the tab: a new redraw of the sidebar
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
            wrapped_label(box, context, f"{run.object_name}: {run.settings.method}, "
                          f"{run.settings.cameras} cameras", icon='OUTLINER_OB_CAMERA', boxes=1)
            miss = run._best_misses
            if miss is not None:
                wrapped_label(box, context, "Best so far misses a region" if miss else
                              "Best so far captures every region", alert=miss, boxes=1)
            w = run.worst_sigma_mm
            wrapped_label(box, context, "Worst \u03c3 (estimate): -" if w is None else
                          f"Worst \u03c3 \u2248 {_mm(w)} (estimate)" if math.isfinite(w) else
                          "Worst \u03c3: n/a, a target unseen", boxes=1)
            plot.draw_plot(col, plot.live_key(run), plot.live_history(run), live=True,
                           context=context)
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
        # the stored outcome knows whether the regions on the mesh were tagged automatically
        _, entry = uprops.find_result(uprops.get(context.scene), getattr(last, "object_name", ""),
                                      "PLAN")
        oc = (entry.outcome() if entry is not None else None) or uoutcome.outcome(report)
        if oc["state"] != "ok":      # a plan that misses regions is not a success
            message, icon, alert = uoutcome.status_line(oc, message), 'ERROR', True
    wrapped_label(layout, context, message, icon=icon, alert=alert)
    for note in last.notes:
        wrapped_label(layout, context, note, icon='INFO')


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
           PARISIAN_PT_run, PARISIAN_PT_export)
