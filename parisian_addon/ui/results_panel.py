"""The Results panel of the "Camera Planner" tab: the outcome and the headline first, the buttons
that act on the plan, then collapsible sections (docs/ui.md, docs/design.md "Outcomes in the
sidebar")."""
from __future__ import annotations

import re

import bpy

from ..blender import attributes as battr
from ..blender import scene as bscene
from . import outcome as uoutcome
from . import plot, results
from . import props as uprops
from .panel import _Panel, draw_precision_legend, draw_region_legend, wrapped_label


def _headline_lines(oc, entry):
    return uoutcome.headline(oc, entry.worst_sigma_mm if entry.worst_sigma_mm >= 0 else None,
                             entry.rms_sigma_mm if entry.rms_sigma_mm >= 0 else None,
                             entry.coverage, entry.regions_captured, entry.n_regions)


def _draw_summary(layout, context, entry):
    """The outcome, then the headline (the share of all the object's targets reconstructed and
    why the rest are not, sigma, regions); for a region that cannot be captured from this rig,
    why."""
    oc = entry.outcome()
    col = layout.column(align=True)
    if oc is None:       # a file from before outcomes were stored
        worst, rms = uoutcome.length_texts([entry.worst_sigma_mm, entry.rms_sigma_mm])
        wrapped_label(col, context, f"Worst \u03c3 {worst}, RMS {rms}", boxes=1)
        wrapped_label(col, context, f"Regions captured {entry.regions_captured}/{entry.n_regions}",
                      boxes=1)
        return None
    if oc["state"] == "ok":
        wrapped_label(col, context, "Every region captured", icon='CHECKMARK', boxes=1)
    else:
        missed = sum(1 for r in oc["regions"] if r["n_targets"] and not r["captured"])
        lost = uoutcome.missed_targets(oc)
        wrapped_label(col, context, "Nothing is reconstructed" if oc["state"] == "none" else
                      f"{lost} target{'s' if lost != 1 else ''} missed by this network" if lost
                      else f"{missed} of {entry.n_regions} regions not captured", icon='ERROR',
                      alert=True, boxes=1)
    for line in _headline_lines(oc, entry):
        # automatic regions are the optimiser's division of the surface: not a failure
        alert = (line.startswith("Regions captured") and not entry.all_captured
                 and not oc.get("regions_automatic"))
        wrapped_label(col, context, line, alert=alert, boxes=1)
    for line in oc.get("cannot") or ():
        wrapped_label(col, context, line, icon='CANCEL', alert=True, boxes=1)
    if oc["few_targets"]:
        wrapped_label(col, context, f"only {oc['n_targets']} targets: too few for these "
                      f"figures to mean much (raise Min targets)", icon='ERROR', alert=True,
                      boxes=1)
    return oc


def _draw_details(layout, context, entry, oc, object_name):
    """What ranks networks but is not a measure a person reads: the optimiser's fitness, the
    share of the valid targets (the report's ``coverage``), then the proven bound and the
    run's trade-off."""
    col = layout.column(align=True)
    wrapped_label(col, context, uoutcome.fitness_text(entry.global_fitness, entry.all_captured,
                                                      oc["unit"] if oc else ""), boxes=1)
    if oc is not None:
        wrapped_label(col, context, f"Of the valid targets (not excluded): "
                      f"{uoutcome.hl.percent(entry.coverage)} reconstructed "
                      f"({oc['n_reconstructable']} of {oc['n_valid']})", boxes=1)
        _draw_optimality(layout, context, oc, object_name)


def _draw_optimality(layout, context, oc, object_name):
    """The plan's proven bound and the least camera count, then the non-dominated networks of
    the run (coverage against p95 sigma), each with a button that makes it the plan
    (``parisian.apply_pareto``)."""
    lines = uoutcome.optimality_lines(oc)
    rows = oc.get("pareto") or []
    if not lines and len(rows) < 2:
        return
    box = layout.box().column(align=True)
    for line in lines:
        wrapped_label(box, context, line, icon='INFO', boxes=2)
    if len(rows) < 2:
        return
    wrapped_label(box, context, "Trade-off: reconstructed share against p95 \u03c3",
                  icon='SORTSIZE', boxes=2)
    for i, r in enumerate(rows):
        split = box.split(factor=0.8, align=True)
        text = (f"{r['name']}: {uoutcome.hl.percent(r['coverage'])}, "
                f"p95 {uoutcome.length_text(r['p95_sigma_mm'])}")
        wrapped_label(split, context, text, icon='RADIOBUT_ON' if r["kept"] else 'RADIOBUT_OFF',
                      boxes=2, reserve=60)
        if not r["kept"]:
            op = split.operator("parisian.apply_pareto", text="Use")
            op.object_name, op.index = object_name, i


def _fix_button(layout, context, fix, primary):
    op = layout.operator("parisian.apply_fix", text=_fix_label(uprops.get(context.scene), fix),
                         icon='CHECKMARK', depress=primary)
    op.setting, op.value = fix["setting"], float(fix["value"])


def _draw_fixes(layout, context, oc):
    """The primary fix (the one the feasibility analysis says gains most) with a highlighted
    button; the others folded below it, best first."""
    fixes = oc.get("fixes") or []
    props = uprops.get(context.scene)
    primary = next((f for f in fixes if f.get("primary")), None)
    others = [f for f in fixes if f is not primary]
    if primary is not None:
        wrapped_label(layout, context, primary["text"], icon='LIGHT', boxes=1)
        _fix_button(layout, context, primary, True)
    if not others:
        return
    header, body = layout.panel_prop(props, "show_other_fixes")
    header.label(text=f"Other fixes ({len(others)})" if primary is not None else
                 f"Suggestions ({len(others)})")
    if body is None:
        return
    for fix in others:
        col = body.column(align=True)
        wrapped_label(col, context, fix["text"], icon='LIGHT', boxes=2)
        if fix.get("setting"):
            _fix_button(col, context, fix, False)


def _fix_label(props, fix):
    """The fix button's text: "Set elevation min = -40\u00b0" (the setting's name as the panel
    shows it; degrees for angle settings)."""
    name, value = fix["setting"], fix["value"]
    rna = props.bl_rna.properties.get(name)
    unit = "\u00b0" if rna is not None and rna.subtype == 'ANGLE' else ""
    shown = (re.sub(r"\s*\(.*\)$", "", rna.name) if rna is not None else name.replace("_", " "))
    shown = shown[:1].lower() + shown[1:]
    return f"Set {shown} = {value:g}{unit}"


def _draw_subnetworks(layout, obj):
    for parent in bscene.result_collections(obj.name):
        children = sorted(parent.children, key=lambda c: c.get(battr.SUBNETWORK, 0))
        for child in children:
            sub = child.get(battr.SUBNETWORK, -1)
            cams = sorted((o for o in child.objects if o.type == 'CAMERA'),
                          key=lambda o: o.get("parisian_index", 0))
            cbox = layout.box().column(align=True)
            row = cbox.row()
            icon = (f"COLLECTION_{child.color_tag}" if child.color_tag != 'NONE'
                    else 'OUTLINER_COLLECTION')
            row.label(text=f"Subnetwork {sub}: {len(cams)} cameras", icon=icon)
            op = row.operator("parisian.select_cameras", text="", icon='RESTRICT_SELECT_OFF')
            op.object_name, op.subnetwork = obj.name, int(sub)
            flow = cbox.grid_flow(columns=3, align=True)
            for cam in cams:
                flow.label(text=cam.name)


def _section(layout, props, name, label):
    """A collapsible section in Blender's sub-panel style (``layout.panel_prop``): its body,
    or None when closed."""
    header, body = layout.panel_prop(props, name)
    header.label(text=label)
    return body


class PARISIAN_PT_results(_Panel, bpy.types.Panel):
    """The outcome and the headline first, the buttons that act on the plan, then collapsible
    sections: Fixes (open), Regions, Precision, Subnetworks, Plot, Details."""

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
            wrapped_label(layout, context, f"No plan for {obj.name} yet")
            return
        oc = None
        if plan is not None:
            box = layout.box()
            wrapped_label(box, context, f"Plan: {plan.method}, {plan.n_cameras} cameras",
                          icon='OUTLINER_OB_CAMERA', boxes=1)
            if plan.cancelled:
                wrapped_label(box, context, f"cancelled at generation {plan.generations_run}/"
                              f"{plan.generations_total}", icon='CANCEL', boxes=1)
            oc = _draw_summary(box, context, plan)
        if evaluation is not None:
            box = layout.box()
            wrapped_label(box, context, f"Evaluation: {evaluation.n_cameras} of your cameras",
                          icon='VIEWZOOM', boxes=1)
            _draw_summary(box, context, evaluation)
        # the buttons that act on the plan, where they are seen without scrolling
        row = layout.row(align=True)
        row.operator("parisian.show_colors", text="Regions", icon='COLOR').mode = 'REGIONS'
        row.operator("parisian.show_colors", text="Precision", icon='MOD_VERTEX_WEIGHT').mode = 'PRECISION'
        row = layout.row(align=True)
        row.operator("parisian.frame_plan", icon='ZOOM_ALL')
        row.prop(props, "frame_after_plan", text="Auto")
        row.operator("parisian.clear_plan", text="", icon='TRASH')
        entry = plan if plan is not None else evaluation
        oc = oc if oc is not None else entry.outcome()
        if oc is not None and oc["state"] != "ok" and oc.get("fixes"):
            body = _section(layout, props, "show_fixes", "Fixes")
            if body is not None:
                _draw_fixes(body, context, oc)
        if oc is not None:
            body = _section(layout, props, "show_region_list", "Regions")
            if body is not None:
                draw_region_legend(body, context, oc)
        if obj.get(battr.SIGMA_RANGE) is not None:
            body = _section(layout, props, "show_precision", "Precision")
            if body is not None:
                draw_precision_legend(body, context, obj)
        if plan is not None and bscene.result_collections(obj.name):
            body = _section(layout, props, "show_subnetworks", "Subnetworks")
            if body is not None:
                _draw_subnetworks(body, obj)
        if plan is not None and plan.history():
            body = _section(layout, props, "show_plot", "Plot")
            if body is not None:
                plot.draw_plot(body, f"plan:{obj.name}", plan.history(), context=context)
        body = _section(layout, props, "show_details", "Details")
        if body is not None:
            _draw_details(body, context, entry, oc, obj.name)


CLASSES = (PARISIAN_PT_results,)
