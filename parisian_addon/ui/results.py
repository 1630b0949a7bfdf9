"""What a finished plan or evaluation leaves in the file: camera collections (``blender.scene``),
the report JSON in a text datablock, a summary in ``scene.parisian_planner.results``, the region
and per-face precision colour attributes on the mesh (``blender.attributes``).  Also the target
checks the operators share.
"""
from __future__ import annotations

import json
import math

import bpy
import numpy as np

from ..blender import attributes as battr
from ..blender import mesh as bmesh
from ..blender import scene as bscene
from ..core import export
from . import outcome as uoutcome
from . import props as uprops


# ---------------------------------------------------------------- targets

def resolve_target(context):
    """(object, None) or (None, reason): the Target setting, else the active object."""
    scene = context.scene
    props = uprops.get(scene)
    if props.target is not None:
        return props.target, None
    meshes = [o for o in getattr(context, "selected_objects", None) or () if o.type == 'MESH']
    if len(meshes) > 1:
        return None, (f"{len(meshes)} meshes are selected: select only the mesh to plan for "
                      f"(or set Target)")
    obj = getattr(context, "active_object", None)
    if obj is None and len(meshes) == 1:
        obj = meshes[0]
    if obj is None:
        return None, "no active object: select a mesh (or set Target)"
    planned = plan_object_of(obj, scene)
    return (planned or obj), None


def plan_object_of(obj, scene):
    """The object a planned camera belongs to (the plan's mesh in ``scene``), or None for any
    other object: selecting one of a plan's cameras keeps that plan as the target."""
    if obj is None or obj.type != 'CAMERA' or obj.get(battr.SUBNETWORK) is None:
        return None
    for parent in (c for c in bpy.data.collections if c.get(battr.PLAN_FOR)):
        if any(obj.name in c.objects for c in (parent, *parent.children_recursive)):
            target = scene.objects.get(parent[battr.PLAN_FOR])
            if target is not None and target.type == 'MESH':
                return target
    return None


def target_problem(obj, scene):
    """Why ``obj`` cannot be planned for in ``scene`` (one line), or None."""
    reason = bmesh.check_object(obj)
    if reason:
        return reason
    if obj.library is not None:
        return (f"{obj.name!r} is linked from {obj.library.filepath!r}: make it local first "
                f"(Object > Relations > Make Local)")
    if obj.data.library is not None:
        return (f"the mesh of {obj.name!r} is linked from {obj.data.library.filepath!r}: make it "
                f"local first (Object > Relations > Make Local > Object and Data)")
    if scene.objects.get(obj.name) is not obj:
        return f"{obj.name!r} is not in scene {scene.name!r}"
    return None


def checked_target(context):
    """(object, None) or (None, reason)."""
    obj, reason = resolve_target(context)
    if reason:
        return None, reason
    reason = target_problem(obj, context.scene)
    return (None, reason) if reason else (obj, None)


# ---------------------------------------------------------------- colours on the mesh

def show_in_viewports(context, props):
    """Solid viewports show attribute colours (only in the GUI, only when asked)."""
    if bpy.app.background or not props.show_colors:
        return
    wm = getattr(context, "window_manager", None)
    for win in (wm.windows if wm else ()):
        for area in win.screen.areas:
            if area.type != 'VIEW_3D':
                continue
            for space in area.spaces:
                if space.type == 'VIEW_3D' and space.shading.type == 'SOLID':
                    items = space.shading.bl_rna.properties["color_type"].enum_items.keys()
                    # 'VERTEX' shows the active colour attribute up to 4.x, 'ATTRIBUTE' in 5.0
                    mode = 'ATTRIBUTE' if 'ATTRIBUTE' in items else 'VERTEX'
                    if mode in items:
                        space.shading.color_type = mode
            area.tag_redraw()


# ---------------------------------------------------------------- reports

def report_json(report):
    """The report as JSON text (inf and NaN as null, like the command line's --out). Indented:
    Blender's text datablocks are slow with very long lines (seconds for one 400 kB line)."""
    return json.dumps(export.plain(report), indent=1)


def text_name(object_name, kind):
    return f"Parisian {'plan' if kind == 'PLAN' else 'evaluation'}: {object_name}.json"


def load_report(entry):
    """The report dict of a results entry, or None."""
    if entry is None or not entry.text_name:
        return None
    txt = bpy.data.texts.get(entry.text_name)
    if txt is None:
        return None
    try:
        return json.loads(txt.as_string())
    except ValueError:
        return None


def _write_text(name, content, previous=None):
    txt = bpy.data.texts.get(previous) if previous else None
    if txt is None:
        txt = bpy.data.texts.get(name) or bpy.data.texts.new(name)
    txt.from_string(content)
    return txt.name


def store_result(scene, object_name, report, kind, *, cancelled=False, generations_total=0,
                 regions_automatic=None):
    """Write (or replace) the results entry and the report text for an object; returns it."""
    props = uprops.get(scene)
    _, entry = uprops.find_result(props, object_name, kind)
    if entry is None:
        entry = props.results.add()
        entry.object_name, entry.kind = object_name, kind
    entry.text_name = _write_text(text_name(object_name, kind), report_json(report), entry.text_name)
    s, o = report["summary"], report["object"]
    entry.method = str(report["settings"].get("method", ""))
    entry.global_fitness = float(report["fitness"]["global"])
    entry.worst_sigma_mm = _finite_or(s["worst_sigma_total_mm"], -1.0)
    entry.rms_sigma_mm = _finite_or(s["rms_sigma_total_mm"], -1.0)
    entry.coverage = float(s["coverage"])
    entry.sigma_max_mm = float(s.get("sigma_max_mm") or 0.0)
    entry.coverage_at_spec = float(s.get("coverage_at_spec") or 0.0)
    entry.all_captured = bool(s["all_regions_captured"])
    entry.regions_captured = sum(1 for r in report["regions"] if r["captured"])
    entry.n_regions = int(o["n_regions"])
    entry.n_cameras = len(report["cameras"])
    entry.n_targets = int(o["n_targets"])
    entry.n_excluded = int(o["n_excluded"])
    entry.generations_run = len(report["history"])
    entry.generations_total = int(generations_total)
    entry.cancelled = bool(cancelled)
    entry.total_s = float(report.get("timing", {}).get("total_s", 0.0) or 0.0)
    entry.outcome_json = json.dumps(uoutcome.outcome(report, regions_automatic))
    entry.history_json = json.dumps([[_finite_or(h["best_local"], 0.0),
                                      _finite_or(h["aggregate_global"], 0.0)]
                                     + ([int(bool(h["best_misses_region"]))]
                                        if "best_misses_region" in h else [])
                                     for h in report["history"]])
    return entry


def _finite_or(v, default):
    return float(v) if v is not None and math.isfinite(v) else default


def remove_result(scene, object_name, kind=None):
    """Remove an object's results entries (and their texts); with kind None, all of them."""
    props = uprops.get(scene)
    removed = 0
    for i in reversed(range(len(props.results))):
        r = props.results[i]
        if r.object_name == object_name and (kind is None or r.kind == kind):
            txt = bpy.data.texts.get(r.text_name) if r.text_name else None
            if txt is not None:
                bpy.data.texts.remove(txt)
            props.results.remove(i)
            removed += 1
    return removed


def finish_plan(scene, obj, problem, report, *, generations_total=0, context=None):
    """Build the camera collections and store the plan; returns (parent collection, notes)."""
    notes = []
    # The active scene camera stays what it was; if it was one of this object's planned cameras
    # (about to be replaced), the new camera with the same index takes its place.
    keep_index = None
    if scene.camera is not None and scene.camera in bscene.result_cameras(obj.name):
        keep_index = scene.camera.get(battr.CAMERA_INDEX)
    parent = bscene.build_result(scene, obj.name, report)
    if keep_index is not None:
        for cam in bscene.result_cameras(obj.name):
            if cam.get(battr.CAMERA_INDEX) == keep_index:
                scene.camera = cam
    s = problem.settings
    painted = battr.read_regions(obj.data)
    if problem.regions_source == "automatic":
        if painted is None or s.retag_regions:
            if not battr.write_tagged_regions(obj, problem.face_region, s):
                notes.append("modifiers change the face count: the automatic regions are not "
                             "stored on the mesh")
        else:
            notes.append(f"the painted regions have {len(np.unique(painted))} values, not R = "
                         f"{s.regions}: tagged automatically for this plan (the painted ones "
                         f"are kept on the mesh)")
    if battr.write_sigma_colors(obj, report, report["summary"]["mm_per_unit"]) == "nearest":
        notes.append("modifiers change the face count: each face shows the precision of its nearest target")
    store_result(scene, obj.name, report, "PLAN", cancelled=report.get("cancelled", False),
                 generations_total=generations_total,
                 regions_automatic=problem.regions_automatic)
    if context is not None:
        try:
            show_in_viewports(context, uprops.get(scene))
        except (TypeError, AttributeError, RuntimeError) as exc:
            notes.append(f"could not switch the viewport to attribute colours: {exc}")
    return parent, notes
