"""Settings of the planner, stored on the scene (``scene.parisian_planner``).

The plan's settings are generated from the one settings schema (``core.settings``): every field
of ``PlanSettings`` becomes a property with its label, help, default and bounds (angles with the
ANGLE subtype, so they are stored in radians and shown in degrees; lengths with the LENGTH unit);
``plan_settings`` turns them back into a ``PlanSettings``. The UI's own choices (target, render
and export paths, evaluation source) are declared here. Results of finished plans and
evaluations are kept in ``scene.parisian_planner.results`` (a summary per object, the full report
in a text datablock), so they are saved in the .blend and follow undo.
"""
from __future__ import annotations

import json
import math

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, PointerProperty, StringProperty)

from ..blender.mesh import mm_per_unit
from ..core import settings
from ..core.settings import PlanSettings

# the open sections of the Results panel (not settings: Paper Defaults leaves them)
SECTION_PROPS = ("show_fixes", "show_other_fixes", "show_region_list", "show_precision",
                 "show_subnetworks", "show_plot", "show_details")
EVAL_SOURCE_ITEMS = [("SELECTED", "Selected cameras", "The selected camera objects"),
                     ("COLLECTION", "Collection", "Every camera in a collection")]
# fields with a switch, two properties or a unit of their own
_SPECIAL = ("radius", "center", "resolution", "occluders", "sigma_max", "ring_elevations",
            "candidates", "radius_min", "radius_max")
OCCLUDER_ITEMS = [("ALL", "All other meshes", "Every other mesh visible in the view layer blocks "
                   "views (fixtures, a turntable, other objects)"),
                  ("NONE", "None", "Only the target itself blocks views"),
                  ("COLLECTION", "Collection", "The meshes of one collection block views")]


def _is_mesh(_self, obj):
    return obj.type == 'MESH'


def _short(v):
    """A float property's value without float32 noise (0.949999988 -> 0.95)."""
    return float(f"{v:.7g}")


class ParisianResult(bpy.types.PropertyGroup):
    """Summary of one plan or evaluation (the full report is in the text datablock)."""

    object_name: StringProperty(name="Object", description="The planned object")
    kind: EnumProperty(name="Kind", items=[("PLAN", "Plan", "Cameras planned by the optimiser"),
                                           ("EVALUATION", "Evaluation", "The user's own cameras")])
    method: StringProperty(name="Method")
    text_name: StringProperty(name="Report", description="Text datablock holding the report JSON")
    global_fitness: FloatProperty(name="Global fitness", description="f_global of the network "
                                  "(#targets / worst f1, 1/scene units^2; exactly 1 when a region "
                                  "is missed)")
    worst_sigma_mm: FloatProperty(name="Worst \u03c3", description="Worst target precision, "
                                  "sqrt(trace of the covariance), millimetres")
    rms_sigma_mm: FloatProperty(name="RMS \u03c3", description="RMS of the target precisions, "
                                "millimetres")
    coverage: FloatProperty(name="Coverage", subtype='FACTOR', min=0.0, max=1.0,
                            description="Fraction of the valid targets that are reconstructable")
    sigma_max_mm: FloatProperty(name="Precision spec", description="The plan's precision spec, "
                                "millimetres (0: none)")
    coverage_at_spec: FloatProperty(name="Within spec", subtype='FACTOR', min=0.0, max=1.0,
                                    description="Fraction of the valid targets measured within "
                                    "the precision spec")
    all_captured: BoolProperty(name="All regions captured")
    regions_captured: IntProperty(name="Regions captured")
    n_regions: IntProperty(name="Regions")
    n_cameras: IntProperty(name="Cameras")
    n_targets: IntProperty(name="Targets")
    n_excluded: IntProperty(name="Excluded targets", description="Targets no two allowed camera "
                            "positions observe (excluded up front)")
    generations_run: IntProperty(name="Generations run")
    generations_total: IntProperty(name="Generations asked for")
    cancelled: BoolProperty(name="Cancelled", description="The run was stopped early; the best "
                            "network found so far was kept")
    total_s: FloatProperty(name="Time", unit='TIME_ABSOLUTE', description="Seconds the run took")
    history_json: StringProperty(name="History", description="[[best local, aggregate global], "
                                 "...] per generation, for the convergence plot")
    outcome_json: StringProperty(name="Outcome", description="ui.outcome.outcome(report): the "
                                 "state, failing regions with reasons, suggested fixes, unit")

    def outcome(self):
        """The stored ``ui.outcome.outcome`` dict, or None (older files)."""
        try:
            return json.loads(self.outcome_json) if self.outcome_json else None
        except ValueError:
            return None

    def history(self):
        try:
            return json.loads(self.history_json) if self.history_json else []
        except ValueError:
            return []


def _label(f):
    return f.metadata["label"] or f.name.replace("_", " ").capitalize()


def _bounds(f, convert=float):
    """Hard min/max keyword arguments of a property from the schema (``ui_min`` where the
    schema's bound is open)."""
    m, kw = f.metadata, {}
    lo = m["ui_min"] if m["ui_min"] is not None else m["min"]
    hi = m["ui_max"] if m["ui_max"] is not None else m["max"]
    if lo is not None:
        kw["min"] = convert(lo)
    if hi is not None:
        kw["max"] = convert(hi)
    if m["soft_max"] is not None:
        kw["soft_max"] = convert(m["soft_max"])
    return kw


def _setting_properties():
    """Blender properties for every settings field (``core.settings``): angles in radians with
    the ANGLE subtype (shown in degrees), lengths with the LENGTH unit, camera sizes in mm; the
    optional radius and centre get a switch (``auto_radius``, ``use_center``), the resolution
    two integers."""
    props = {}
    for f in settings.schema():
        m, name, d, text = f.metadata, _label(f), f.default, f.metadata["help"]
        if f.name == "radius":
            props["auto_radius"] = BoolProperty(
                name="Automatic radius", default=True,
                description="Pick the sphere radius so that the whole object fits the camera's "
                "field of view with a 15% margin")
            props["radius"] = FloatProperty(name=name, default=3.0, subtype='DISTANCE',
                                            unit='LENGTH', description=text, **_bounds(f))
        elif f.name == "center":
            props["use_center"] = BoolProperty(
                name="Custom centre", default=False,
                description="Use the centre below instead of the object's bounding-box centre")
            props["center"] = FloatVectorProperty(name=name, size=3, subtype='XYZ',
                                                  unit='LENGTH', description=text)
        elif f.name == "occluders":
            props["occluder_mode"] = EnumProperty(name="Occluders", items=OCCLUDER_ITEMS,
                                                  default="ALL", description=text)
            props["occluder_collection"] = PointerProperty(
                name="Occluder collection", type=bpy.types.Collection,
                description="The collection whose meshes block views")
        elif f.name == "sigma_max":   # a length in the scene's unit (the setting is in mm)
            props["sigma_max"] = FloatProperty(
                name=name, default=0.0, min=0.0, soft_max=0.01, subtype='DISTANCE',
                unit='LENGTH', precision=5, description=text.replace(
                    "millimetres (whatever the scene unit)", "in the scene's unit"))
        elif f.name == "ring_elevations":   # the turntable's fixed rings (core/rigs.py)
            props["ring_elevations"] = StringProperty(
                name="Ring elevations", default="", description="Turntable: fixed ring "
                "elevations in degrees, separated by commas (15, 45); empty: the plan chooses "
                "the rings' elevations within the elevation band")
        elif f.name == "candidates":        # the candidates rig: a collection in Blender
            props["candidates_collection"] = PointerProperty(
                name="Candidates", type=bpy.types.Collection, description="Candidates rig: the "
                "collection of cameras (used with their own orientation) and empties (looking "
                "at the centre) the plan picks its cameras from")
        elif f.name == "radius_min":
            props["use_band"] = BoolProperty(
                name="Distance band", default=False, description="Sphere rig: cameras on a "
                "band of shells between the distances below instead of one radius")
            props["radius_min"] = FloatProperty(name="Distance min", default=3.0,
                                                subtype='DISTANCE', unit='LENGTH',
                                                description=text, **_bounds(f))
        elif f.name == "radius_max":
            props["radius_max"] = FloatProperty(name="Distance max", default=4.0,
                                                subtype='DISTANCE', unit='LENGTH',
                                                description=text, **_bounds(f))
        elif f.name == "resolution":
            for axis, value in zip("xy", d):
                props[f"resolution_{axis}"] = IntProperty(
                    name=f"Resolution {axis.upper()}", default=int(value), min=1,
                    soft_max=8192, subtype='PIXEL', description=f"Image {'width' if axis == 'x' else 'height'}, pixels. Default {value}")
        elif m["items"]:
            # Evaluate Cameras is the UI's method "none"
            items = [i for i in m["items"] if not (f.name == "method" and i[0] == "none")]
            props[f.name] = EnumProperty(name=name, items=items, default=d, description=text)
        elif f.type == "bool":
            props[f.name] = BoolProperty(name=name, default=d, description=text)
        elif f.type == "int":
            props[f.name] = IntProperty(name=name, default=d, description=text,
                                        **_bounds(f, int))
        elif m["unit"] == "deg":
            kw = {k: math.radians(v) for k, v in _bounds(f).items()}
            props[f.name] = FloatProperty(name=name, default=math.radians(d), subtype='ANGLE',
                                          unit='ROTATION', description=text, **kw)
        else:
            kw = _bounds(f)
            if m["unit"] == "mm":
                kw.update(subtype='DISTANCE_CAMERA', unit='CAMERA')
            elif m["unit"] == "scene":           # a length in the scene's unit
                kw.update(subtype='DISTANCE', unit='LENGTH')
            elif m["min"] == 0.0 and m["max"] == 1.0:
                kw["subtype"] = 'FACTOR'
            if m["digits"]:
                kw.update(precision=m["digits"], step=0.01)
            props[f.name] = FloatProperty(name=name, default=d, description=text, **kw)
    return props


class ParisianPlannerSettings(bpy.types.PropertyGroup):
    """The scene's planner settings: the schema's fields (added by ``_setting_properties``) and
    the UI's own."""

    target: PointerProperty(
        name="Target", type=bpy.types.Object, poll=_is_mesh,
        description="Mesh object to plan cameras for; empty: the active object")
    keep_painted: BoolProperty(
        name="Keep painted", default=True,
        description="Tag Regions keeps an existing parisian_region face attribute (for example "
        "painted by hand) and only shows it; off: partition the mesh again")
    show_colors: BoolProperty(
        name="Show colours", default=True,
        description="Switch solid viewports to attribute colours when regions or precision are "
        "written to the mesh")

    # ------------------------------------------------------------- evaluation
    eval_source: EnumProperty(name="Cameras", items=EVAL_SOURCE_ITEMS, default="SELECTED",
                              description="Which cameras Evaluate Cameras reports on")
    eval_collection: PointerProperty(
        name="Collection", type=bpy.types.Collection,
        description="Collection whose cameras are evaluated")
    eval_use_camera_lens: BoolProperty(
        name="Cameras' lens", default=True,
        description="Evaluate with the first camera's lens, sensor and shift and the scene's "
        "render resolution instead of the settings above")

    # ------------------------------------------------------------- render and export
    render_dir: StringProperty(name="Render folder", subtype='DIR_PATH', default="//renders/",
                               description="Folder for one image per planned camera")
    render_samples: IntProperty(name="Samples", default=16, min=1, soft_max=4096,
                                description="Render samples per pixel. Default 16")
    render_engine: EnumProperty(
        name="Engine", default="CYCLES",
        items=[("CYCLES", "Cycles", "Cycles on the CPU (path traced)"),
               ("EEVEE", "EEVEE", "EEVEE (rasterised, fast with a GPU)"),
               ("BLENDER_WORKBENCH", "Workbench", "Solid shading, fastest")],
        description="Render engine of Render Images")
    render_percentage: IntProperty(
        name="Size %", default=100, min=1, max=100,
        description="Image size as a percentage of the plan's resolution (the intrinsics in "
        "cameras.json follow the size rendered). Default 100")
    render_denoise: BoolProperty(
        name="Denoise", default=True,
        description="Cycles denoising (off where this Blender has no OpenImageDenoise)")
    render_even_light: BoolProperty(
        name="Even lighting", default=True,
        description="Light the object evenly for photogrammetry (a uniform white world, the "
        "scene's lights and world switched off for the render; all restored afterwards)")
    frame_after_plan: BoolProperty(
        name="Frame after plan", default=True,
        description="After a plan (and when its preview starts), fit the 3D views to the "
        "object and the planned cameras")
    colmap_dir: StringProperty(name="COLMAP folder", subtype='DIR_PATH', default="//colmap/",
                               description="Folder for the COLMAP text model (cameras.txt, "
                               "images.txt, points3D.txt)")
    nerf_path: StringProperty(name="NeRF file", subtype='FILE_PATH',
                              default="//transforms.json",
                              description="transforms.json for NeRF tools")

    # ------------------------------------------------------------- results
    results: CollectionProperty(type=ParisianResult)
    # which sections of the Results panel are open (``layout.panel_prop``)
    show_fixes: BoolProperty(name="Fixes", default=True,
                             description="The suggested fix that gains most (others folded)")
    show_other_fixes: BoolProperty(name="Other fixes", default=False,
                                   description="The other suggested fixes, best first")
    show_region_list: BoolProperty(name="Regions", default=False,
                                   description="Each region: its colour, targets, captured or "
                                   "not and why")
    show_precision: BoolProperty(name="Precision", default=False,
                                 description="The precision colours' legend")
    show_subnetworks: BoolProperty(name="Subnetworks", default=False,
                                   description="The cameras of each subnetwork")
    show_plot: BoolProperty(name="Plot", default=False,
                            description="The search's progress per generation")
    show_details: BoolProperty(name="Details", default=False,
                               description="The optimiser's fitness, the share of the valid "
                               "targets, the proven bound and the run's trade-off")


ParisianPlannerSettings.__annotations__.update(_setting_properties())

CLASSES = (ParisianResult, ParisianPlannerSettings)


def settings_dict(props) -> dict:
    """The properties as a plain dict of PlanSettings fields (degrees, scene units)."""
    d = {}
    for f in settings.schema():
        if f.name in _SPECIAL:
            continue
        v = getattr(props, f.name)
        if f.metadata["unit"] == "deg":
            v = round(math.degrees(v), 4)
        d[f.name] = _short(v) if isinstance(v, float) else v
    d["radius"] = None if props.auto_radius else _short(props.radius)
    d["center"] = tuple(_short(v) for v in props.center) if props.use_center else None
    d["resolution"] = (int(props.resolution_x), int(props.resolution_y))
    coll = props.occluder_collection
    d["occluders"] = {"ALL": "all", "NONE": "none"}.get(
        props.occluder_mode, coll.name if coll is not None else "none")
    d["sigma_max"] = _short(props.sigma_max * mm_per_unit(props.id_data))   # scene unit -> mm
    d["ring_elevations"] = ring_elevations(props.ring_elevations)
    coll = props.candidates_collection
    d["candidates"] = coll.name if coll is not None and d["rig"] == "candidates" else ""
    band = props.use_band and d["rig"] == "sphere"
    d["radius_min"] = _short(props.radius_min) if band else None
    d["radius_max"] = _short(props.radius_max) if band else None
    return d



def ring_elevations(text):
    """"15, 45" -> (15.0, 45.0); empty -> None (the plan chooses); ValueError for other text."""
    words = [w for w in str(text).replace(";", ",").split(",") if w.strip()]
    if not words:
        return None
    try:
        return tuple(float(w) for w in words)
    except ValueError:
        raise ValueError(f"ring elevations must be degrees separated by commas, not "
                         f"{text!r}") from None


def plan_settings(props, **overrides) -> PlanSettings:
    """A ``PlanSettings`` from the scene's properties (not validated)."""
    d = settings_dict(props)
    d.update(overrides)
    return PlanSettings(**d)


def apply_settings(props, d):
    """Set the properties from a report's settings dict (the inverse of ``settings_dict``)."""
    for f in settings.schema():
        v = d.get(f.name)
        if f.name in _SPECIAL or v is None or (f.name == "method" and v == "none"):
            continue
        setattr(props, f.name, math.radians(v) if f.metadata["unit"] == "deg" else v)
    if "radius" in d:
        props.auto_radius = d["radius"] is None
        if d["radius"] is not None:
            props.radius = d["radius"]
    if "center" in d:
        props.use_center = d["center"] is not None
        if d["center"] is not None:
            props.center = d["center"]
    if d.get("resolution"):
        props.resolution_x, props.resolution_y = (int(v) for v in d["resolution"])
    if "ring_elevations" in d:
        props.ring_elevations = ", ".join(f"{v:g}" for v in d["ring_elevations"] or ())
    if d.get("candidates"):
        props.candidates_collection = bpy.data.collections.get(d["candidates"])
    if "radius_min" in d:
        props.use_band = d["radius_min"] is not None
        if d["radius_min"] is not None:
            props.radius_min, props.radius_max = d["radius_min"], d["radius_max"]
    if "sigma_max" in d:
        props.sigma_max = float(d["sigma_max"] or 0.0) / mm_per_unit(props.id_data)
    if d.get("occluders"):
        coll = bpy.data.collections.get(d["occluders"])
        props.occluder_mode = {"all": "ALL", "none": "NONE"}.get(
            d["occluders"], "COLLECTION" if coll is not None else "ALL")
        if coll is not None:
            props.occluder_collection = coll


def get(scene):
    return scene.parisian_planner


def find_result(props, object_name, kind="PLAN"):
    for i, r in enumerate(props.results):
        if r.object_name == object_name and r.kind == kind:
            return i, r
    return -1, None


def register_properties():
    bpy.types.Scene.parisian_planner = PointerProperty(type=ParisianPlannerSettings)


def unregister_properties():
    if hasattr(bpy.types.Scene, "parisian_planner"):
        del bpy.types.Scene.parisian_planner
