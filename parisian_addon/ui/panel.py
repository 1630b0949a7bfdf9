"""The "Camera Planner" tab of the 3D View sidebar (DESIGN 5)."""
from __future__ import annotations

import math
import textwrap
import time

import bpy
import numpy as np

from ..blender import scene as bscene
from . import props as uprops
from . import results, runner

CATEGORY = "Camera Planner"
PLOT_SIZE = (200, 160)
PLOT_SCALE = 10.0          # template_icon draws in a square of scale x 20 px
LIVE_PLOT_EVERY_S = 0.5
BEST_RGB = (0.95, 0.55, 0.15)
AGGREGATE_RGB = (0.30, 0.65, 1.00)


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


def _mm(v):
    if v is None or v < 0 or not math.isfinite(v):
        return "not reconstructable"
    return f"{v:.4g} mm"


# ---------------------------------------------------------------- convergence plot

_PREVIEWS = None
_PLOT_KEYS = {}


def _previews():
    global _PREVIEWS
    if _PREVIEWS is None:
        import bpy.utils.previews
        _PREVIEWS = bpy.utils.previews.new()
    return _PREVIEWS


def free_previews():
    global _PREVIEWS
    if _PREVIEWS is not None:
        import bpy.utils.previews
        bpy.utils.previews.remove(_PREVIEWS)
        _PREVIEWS = None
    _PLOT_KEYS.clear()


def plot_pixels(history, size=PLOT_SIZE):
    """RGBA float pixels (h, w, 4), bottom row first, of best local and aggregate global fitness
    per generation on a log scale."""
    w, h = size
    img = np.empty((h, w, 4), np.float32)
    img[:] = (0.11, 0.11, 0.11, 1.0)
    pad = 6
    img[pad - 1, pad - 1:w - pad + 1, :3] = 0.5        # x axis
    img[pad - 1:h - pad + 1, pad - 1, :3] = 0.5        # y axis
    for frac in (0.25, 0.5, 0.75):                      # faint grid
        img[pad + int(frac * (h - 2 * pad)), pad:w - pad, :3] = 0.2
    data = np.asarray(history, float).reshape(-1, 2) if len(history) else np.zeros((0, 2))
    if len(data) == 0:
        return img
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.where(data > 0, np.log10(data), np.nan)
    finite = logs[np.isfinite(logs)]
    if finite.size == 0:
        return img
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    n = len(data)
    xs = pad + (np.arange(n) / max(n - 1, 1)) * (w - 2 * pad - 1)
    for col, rgb in ((1, AGGREGATE_RGB), (0, BEST_RGB)):
        ys = pad + (logs[:, col] - lo) / (hi - lo) * (h - 2 * pad - 1)
        pts = [(x, y) for x, y in zip(xs, ys) if np.isfinite(y)]
        if len(pts) == 1:
            pts = pts * 2
        for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:]):
            k = int(max(abs(x1 - x0), abs(y1 - y0)) * 2) + 2
            t = np.linspace(0.0, 1.0, k)
            px = np.rint(x0 + t * (x1 - x0)).astype(int)
            py = np.rint(y0 + t * (y1 - y0)).astype(int)
            for dy in (0, 1):
                img[np.clip(py + dy, 0, h - 1), np.clip(px, 0, w - 1), :3] = rgb
    return img


def plot_icon(key, history, min_interval=0.0):
    """icon_id of a preview showing the plot (re-drawn only when the history changed, and at most
    every ``min_interval`` seconds)."""
    pcoll = _previews()
    stamp = (len(history), tuple(history[-1]) if len(history) else None)
    pv = pcoll.get(key) or pcoll.new(key)
    old = _PLOT_KEYS.get(key)
    now = time.perf_counter()
    if old is None or (old[0] != stamp and now - old[1] >= min_interval):
        pix = plot_pixels(history).ravel()
        if tuple(pv.image_size) != tuple(PLOT_SIZE):
            pv.image_size = (PLOT_SIZE[0], PLOT_SIZE[1])
        try:
            pv.image_pixels_float.foreach_set(pix)
        except (AttributeError, TypeError):
            pv.image_pixels_float[:] = pix.tolist()
        _PLOT_KEYS[key] = (stamp, now)
    return pv.icon_id


def live_key(run):
    return f"live:{run.object_name}"


def live_history(run):
    return [[h["best_local"], h["aggregate_global"]] for h in run.history]


def update_live_plot(run):
    """Re-draw the running plan's plot before its sidebar redraw is asked for (so the icon's
    change does not cost a redraw of its own)."""
    hist = live_history(run)
    if hist:
        plot_icon(live_key(run), hist, LIVE_PLOT_EVERY_S)


def draw_plot(layout, key, history, live=False):
    if not history:
        return
    col = layout.column(align=True)
    # the live plot is updated by the run itself (update_live_plot); a panel draw only makes it
    # when it is missing
    icon = plot_icon(key, history, float("inf") if live else 0.0)
    col.template_icon(icon_value=icon, scale=PLOT_SCALE)
    col.label(text="orange: best individual (local)")
    col.label(text="blue: aggregate (global)")
    vals = [v for pair in history for v in pair if v > 0]
    lo, hi = (min(vals), max(vals)) if vals else (0.0, 0.0)
    col.label(text=f"fitness, log scale {lo:.3g} .. {hi:.3g}")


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
        if reason:
            wrapped_label(layout, context, reason, icon='ERROR', alert=True)
        else:
            layout.label(text=f"{obj.name}: {len(obj.data.polygons)} faces", icon='MESH_DATA')
        col = layout.column()
        col.prop(props, "regions")
        col.prop(props, "max_targets")
        col.prop(props, "keep_painted")
        col.prop(props, "retag_regions")
        col.prop(props, "show_colors")
        row = layout.row(align=True)
        row.operator("parisian.tag_regions", icon='MOD_EXPLODE')
        row.operator("parisian.show_colors", text="Show", icon='COLOR').mode = 'REGIONS'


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
        col.prop(props, "auto_radius")
        sub = col.column()
        sub.active = not props.auto_radius
        sub.prop(props, "radius")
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
        col.prop(props, "cameras")
        col.prop(props, "subnet_size")
        if props.cameras % props.subnet_size:
            row = layout.row()
            row.alert = True
            row.label(text=f"M = {props.cameras} is not a multiple of N = {props.subnet_size}",
                      icon='ERROR')
        elif props.method == "parisian":
            layout.label(text=f"J = {props.cameras // props.subnet_size} subnetworks of "
                         f"{props.subnet_size} cameras")
        col = layout.column(align=True)
        col.active = props.method != "ring"
        col.prop(props, "population")
        col.prop(props, "generations")
        col = layout.column(align=True)
        col.active = props.method == "parisian"
        col.prop(props, "lambda1")
        col.prop(props, "lambda2")
        col.prop(props, "sharing_radius")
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
        run = runner.active("plan")
        col = layout.column()
        row = col.row()
        row.scale_y = 1.6
        if run is not None and run.running:
            # the Cancel button takes the Plan button's place
            row.operator("parisian.cancel_plan", text="Cancel (Esc)", icon='CANCEL', depress=True)
            col.progress(factor=run.progress, type='BAR',
                         text=(f"Generation {run.generation}/{run.total_generations}"
                               if run.phase == "optimise" else run.message))
            box = col.box().column(align=True)
            box.label(text=f"{run.object_name}: {run.settings.method}, "
                      f"M = {run.settings.cameras}", icon='OUTLINER_OB_CAMERA')
            box.label(text=f"Best fitness: {run.best_fitness:.4g}"
                      if run.best_fitness is not None else "Best fitness: -")
            box.label(text=f"Worst sigma: {_mm(run.worst_sigma_mm)} (grid estimate)"
                      if run.worst_sigma_mm is not None else "Worst sigma: -")
            draw_plot(col, live_key(run), live_history(run), live=True)
            return
        row.operator("parisian.plan_cameras", icon='OUTLINER_OB_CAMERA', depress=True)
        _draw_last(col, context, runner.last("plan"))
        props = uprops.get(context.scene)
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
    wrapped_label(layout, context, last.message, icon=icon,
                  alert=last.status in ("FAILED", "ABORTED"))
    for note in last.notes:
        wrapped_label(layout, context, note, icon='INFO')


def _draw_summary(layout, entry):
    col = layout.column(align=True)
    col.label(text=f"Global fitness: {entry.global_fitness:.5g}")
    col.label(text=f"Worst sigma: {_mm(entry.worst_sigma_mm)}")
    col.label(text=f"RMS sigma: {_mm(entry.rms_sigma_mm)}")
    col.label(text=f"Coverage: {100 * entry.coverage:.1f}% of {entry.n_targets - entry.n_excluded}"
              f" targets")
    row = col.row()
    row.alert = not entry.all_captured
    row.label(text=f"Regions captured: {entry.regions_captured}/{entry.n_regions}")
    if entry.n_excluded:
        col.label(text=f"Excluded (no two allowed views): {entry.n_excluded}", icon='INFO')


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
            _draw_summary(box, plan)
            draw_plot(box, f"plan:{obj.name}", plan.history())
            for parent in bscene.result_collections(obj.name):
                children = sorted(parent.children,
                                  key=lambda c: c.get(bscene.SUBNET_PROPERTY, 0))
                for child in children:
                    sub = child.get(bscene.SUBNET_PROPERTY, -1)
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
            _draw_summary(box, evaluation)
        row = layout.row(align=True)
        row.operator("parisian.show_colors", text="Regions", icon='COLOR').mode = 'REGIONS'
        row.operator("parisian.show_colors", text="Precision", icon='MOD_VERTEX_WEIGHT').mode = 'PRECISION'
        layout.operator("parisian.clear_plan", icon='TRASH')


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
        col.prop(props, "render_dir")
        col.prop(props, "render_samples")
        job = runner.active("render")
        if job is not None and job.running:
            # the Cancel button takes the Render button's place while the images are rendered
            col.operator("parisian.cancel_render", text="Cancel (Esc)", icon='CANCEL',
                         depress=True)
            col.progress(factor=job.progress, type='BAR',
                         text=f"Rendering {job.done}/{job.total}")
            wrapped_label(col, context, job.message, icon='RENDER_STILL')
        else:
            col.operator("parisian.render_plan", icon='RENDER_STILL')
            _draw_last(col, context, runner.last("render"))
        col = layout.column()
        col.prop(props, "colmap_dir")
        col.operator("parisian.export_colmap", icon='EXPORT')
        col.prop(props, "nerf_path")
        col.operator("parisian.export_nerf", icon='EXPORT')
        layout.operator("parisian.import_plan", icon='IMPORT')


CLASSES = (PARISIAN_PT_targets, PARISIAN_PT_sphere, PARISIAN_PT_noise, PARISIAN_PT_optimiser,
           PARISIAN_PT_run, PARISIAN_PT_results, PARISIAN_PT_export)
