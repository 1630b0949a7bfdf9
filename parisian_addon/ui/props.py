"""Settings of the planner, stored on the scene (``scene.parisian_planner``).

Every field of ``core.planner.PlanSettings`` has a property here (angles with the ANGLE subtype, so
they are stored in radians and shown in degrees; lengths with the LENGTH unit); ``plan_settings``
turns them back into a ``PlanSettings``.  Results of finished plans and evaluations are kept in
``scene.parisian_planner.results`` (a summary per object, the full report in a text datablock),
so they are saved in the .blend and follow undo.
"""
from __future__ import annotations

import json
import math

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, PointerProperty, StringProperty)

from ..core import operators as gaops
from ..core.planner import PlanSettings

_D = PlanSettings()

METHOD_ITEMS = [
    ("parisian", "Parisian", "Parisian evolution: a population of N-camera subnetworks, J = M / N "
     "of them aggregated into the network (the paper's method)"),
    ("canonical", "Canonical GA", "Canonical genetic algorithm: each individual is a whole network "
     "of M cameras (the paper's baseline)"),
    ("ring", "Ring heuristic", "M cameras evenly spaced on one or two rings, the best over a grid "
     "of elevations (what people place by hand)"),
    ("random", "Random search", "Uniform random networks with the GA's evaluation budget"),
]
COVARIANCE_ITEMS = [
    ("linear", "Linear (paper)", "First-order propagation through linear least-squares "
     "triangulation, the paper's model"),
    ("ml", "Maximum likelihood", "Bundle-style covariance (J^T Lambda^-1 J)^-1; never larger than "
     "the linear one"),
]
FIT_ITEMS = [("AUTO", "Auto", "Fit to the larger image side (Blender's default)"),
             ("HORIZONTAL", "Horizontal", "Sensor width fits the image width"),
             ("VERTICAL", "Vertical", "Sensor height fits the image height")]
EVAL_SOURCE_ITEMS = [("SELECTED", "Selected cameras", "The selected camera objects"),
                     ("COLLECTION", "Collection", "Every camera in a collection")]


def _is_mesh(_self, obj):
    return obj.type == 'MESH'


def _short(v):
    """A float property's value without float32 noise (0.949999988 -> 0.95)."""
    return float(f"{v:.7g}")


def _deg(v):
    return round(math.degrees(v), 4)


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
    worst_sigma_mm: FloatProperty(name="Worst sigma", description="Worst target precision, "
                                  "sqrt(trace of the covariance), millimetres")
    rms_sigma_mm: FloatProperty(name="RMS sigma", description="RMS of the target precisions, "
                                "millimetres")
    coverage: FloatProperty(name="Coverage", subtype='FACTOR', min=0.0, max=1.0,
                            description="Fraction of the valid targets that are reconstructable")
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

    def history(self):
        try:
            return json.loads(self.history_json) if self.history_json else []
        except ValueError:
            return []


class ParisianPlannerSettings(bpy.types.PropertyGroup):
    # ------------------------------------------------------------- targets and regions
    target: PointerProperty(
        name="Target", type=bpy.types.Object, poll=_is_mesh,
        description="Mesh object to plan cameras for; empty: the active object")
    regions: IntProperty(
        name="Regions (R)", default=_D.regions, min=1, soft_max=32,
        description="Number of regions R the faces are partitioned into; a network must capture "
        "every region (each target seen by two cameras). Paper: 6")
    max_targets: IntProperty(
        name="Max targets", default=_D.max_targets, min=1, soft_max=20000,
        description="Largest number of target points (face centroids); above it an area-weighted "
        "sample of faces is taken with the seed. Default 2000")
    retag_regions: BoolProperty(
        name="Re-tag on plan", default=_D.retag_regions,
        description="Tag regions automatically for every plan, even when the mesh carries "
        "(hand-painted) regions in its parisian_region face attribute")
    keep_painted: BoolProperty(
        name="Keep painted", default=True,
        description="Tag Regions keeps an existing parisian_region face attribute (for example "
        "painted by hand) and only shows it; off: partition the mesh again")
    show_colors: BoolProperty(
        name="Show colours", default=True,
        description="Switch solid viewports to attribute colours when regions or precision are "
        "written to the mesh")

    # ------------------------------------------------------------- viewing sphere and camera
    auto_radius: BoolProperty(
        name="Automatic radius", default=True,
        description="Pick the sphere radius so that the whole object fits the camera's field of "
        "view with a 15% margin")
    radius: FloatProperty(
        name="Radius", default=3.0, min=1e-4, soft_max=100.0, subtype='DISTANCE', unit='LENGTH',
        description="Radius of the viewing sphere the cameras sit on (scene units); must be "
        "outside the object")
    use_center: BoolProperty(
        name="Custom centre", default=False,
        description="Use the centre below instead of the object's bounding-box centre")
    center: FloatVectorProperty(
        name="Centre", size=3, subtype='XYZ', unit='LENGTH',
        description="Centre of the viewing sphere, world space (scene units); every camera "
        "looks at it")
    elevation_min: FloatProperty(
        name="Elevation min", default=math.radians(_D.elevation_min), min=-math.pi / 2,
        max=math.pi / 2, subtype='ANGLE', unit='ROTATION',
        description="Lowest camera elevation above the sphere's equator (degrees; workspace "
        "limit). Default 0")
    elevation_max: FloatProperty(
        name="Elevation max", default=math.radians(_D.elevation_max), min=-math.pi / 2,
        max=math.pi / 2, subtype='ANGLE', unit='ROTATION',
        description="Highest camera elevation (degrees; workspace limit). Default 80")
    grid_step: FloatProperty(
        name="Grid step", default=math.radians(_D.grid_step), min=math.radians(0.5),
        max=math.pi / 2, subtype='ANGLE', unit='ROTATION',
        description="Step of the azimuth x elevation grid of the visibility database (degrees). "
        "Default 5")
    max_incidence: FloatProperty(
        name="Max incidence", default=math.radians(_D.max_incidence), min=math.radians(1.0),
        max=math.radians(89.0), subtype='ANGLE', unit='ROTATION',
        description="Largest angle between a target's normal and its view ray that still counts "
        "as an observation (degrees); the paper's noise model grows steeply above about 70. "
        "Default 65")
    capture_fraction: FloatProperty(
        name="Capture fraction", default=_D.capture_fraction, min=0.05, max=1.0,
        subtype='FACTOR', description="Share of a region's targets that must be reconstructable "
        "(seen by two cameras) for the region to count as captured. The paper: 1.0 (all)")
    lens: FloatProperty(
        name="Focal length", default=_D.lens, min=1.0, soft_max=300.0, subtype='DISTANCE_CAMERA',
        unit='CAMERA', description="Camera focal length, millimetres. Default 50")
    sensor_width: FloatProperty(
        name="Sensor width", default=_D.sensor_width, min=1.0, soft_max=100.0,
        subtype='DISTANCE_CAMERA', unit='CAMERA',
        description="Sensor width, millimetres (Blender's default 36)")
    sensor_height: FloatProperty(
        name="Sensor height", default=_D.sensor_height, min=1.0, soft_max=100.0,
        subtype='DISTANCE_CAMERA', unit='CAMERA',
        description="Sensor height, millimetres (used with vertical fit). Default 24")
    sensor_fit: EnumProperty(
        name="Sensor fit", items=FIT_ITEMS, default=_D.sensor_fit,
        description="Which image side the sensor size fits (Blender's meaning)")
    resolution_x: IntProperty(
        name="Resolution X", default=int(_D.resolution[0]), min=1, soft_max=8192, subtype='PIXEL',
        description="Image width, pixels. Default 1920")
    resolution_y: IntProperty(
        name="Resolution Y", default=int(_D.resolution[1]), min=1, soft_max=8192, subtype='PIXEL',
        description="Image height, pixels. Default 1080")
    shift_x: FloatProperty(
        name="Shift X", default=_D.shift_x, soft_min=-1.0, soft_max=1.0,
        description="Lens shift, in units of the larger image side (Blender's meaning). Default 0")
    shift_y: FloatProperty(
        name="Shift Y", default=_D.shift_y, soft_min=-1.0, soft_max=1.0,
        description="Lens shift, in units of the larger image side (Blender's meaning). Default 0")
    covariance: EnumProperty(
        name="Covariance", items=COVARIANCE_ITEMS, default=_D.covariance,
        description="Reconstruction covariance model of the criterion. Paper: linear")
    noise_a: FloatProperty(
        name="Noise a", default=_D.noise_a, min=0.0, precision=3,
        description="a of the image-noise model sigma(x) = b (exp(a/(90-x)) + exp(a/(90+x))) + g, "
        "degrees. Paper: 79.74")
    noise_b: FloatProperty(
        name="Noise b", default=_D.noise_b, min=0.0, precision=6, step=0.01,
        description="b of the image-noise model, pixels. Paper: 1.31e-3")
    noise_g: FloatProperty(
        name="Noise g", default=_D.noise_g, min=0.0, precision=5, step=0.01,
        description="g of the image-noise model, pixels. Paper: 8e-3")
    sigma_scale: FloatProperty(
        name="Noise scale", default=_D.sigma_scale, min=1e-6, soft_max=100.0,
        description="Global factor on the image noise sigma(x) (pixels). Default 1")

    # ------------------------------------------------------------- optimiser
    method: EnumProperty(name="Method", items=METHOD_ITEMS, default=_D.method,
                         description="Optimiser. Paper: Parisian, against the canonical GA")
    cameras: IntProperty(
        name="Cameras (M)", default=_D.cameras, min=2, soft_max=60,
        description="M, cameras in the network; a multiple of N. Paper: 9 (and 12)")
    subnet_size: IntProperty(
        name="Subnetwork size (N)", default=_D.subnet_size, min=2, soft_max=30,
        description="N, cameras per subnetwork (Parisian individual); J = M / N subnetworks form "
        "the network. Paper: 3 (and 2, 4, 6 for M = 12)")
    population: IntProperty(
        name="Population", default=_D.population, min=2, soft_max=500,
        description="Individuals per generation. Paper: 30 (50 for M = 12)")
    generations: IntProperty(
        name="Generations", default=_D.generations, min=1, soft_max=2000,
        description="Generations to run. Paper: 100")
    lambda1: FloatProperty(
        name="Lambda 1", default=_D.lambda1, min=0.0, soft_max=5.0,
        description="Reward/punishment of the aggregate's members by the change of the global "
        "fitness (paper eq. 7, dimensionless). Paper: 1.0")
    lambda2: FloatProperty(
        name="Lambda 2", default=_D.lambda2, min=0.0, soft_max=5.0,
        description="Boost of individuals that capture a region the aggregate misses "
        "(dimensionless). Paper: 1.0")
    sharing_radius: FloatProperty(
        name="Sharing radius", default=_D.sharing_radius, min=0.0, soft_max=2.0,
        description="sigma_sh of fitness sharing and aggregation: Hausdorff distance between "
        "subnetworks on the unit sphere (0..2); 0: the variant's default, 1.0 for the improved "
        "engine. Paper: 0.75")
    crossover_probability: FloatProperty(
        name="Crossover probability", default=_D.crossover_probability, min=0.0, max=1.0,
        subtype='FACTOR', description="Probability that a pair of parents is crossed (SBX). "
        "Paper: 0.95")
    mutation_probability: FloatProperty(
        name="Mutation probability", default=_D.mutation_probability, min=0.0, max=1.0,
        subtype='FACTOR', description="Probability that a gene is mutated (polynomial "
        "mutation). Paper: 0.05")
    sbx_eta: FloatProperty(
        name="SBX eta", default=_D.sbx_eta, min=0.0, soft_max=100.0,
        description=f"Distribution index of SBX crossover (dimensionless; larger keeps children "
        f"closer to their parents). Default {gaops.SBX_ETA:g} (pymoo)")
    mutation_eta: FloatProperty(
        name="Mutation eta", default=_D.mutation_eta, min=0.0, soft_max=100.0,
        description=f"Distribution index of polynomial mutation (dimensionless). Default "
        f"{gaops.MUTATION_ETA:g} (pymoo)")
    elitism: BoolProperty(
        name="Elitism", default=_D.elitism,
        description="Carry the best network found so far into the next generation (the paper's "
        "heuristic provisions). Default on")
    seed: IntProperty(name="Seed", default=_D.seed, min=0,
                      description="Random seed: the same seed and settings give the same plan")
    # [engine branch] improved engine, refinement, minimum camera spacing
    parisian_variant: EnumProperty(
        name="Parisian variant", default=_D.parisian_variant,
        items=(("improved", "Improved", "The default: best combination of leaders, context "
                "fitness, graded criterion, camera spacing"),
               ("paper", "Paper", "The paper's procedure exactly (reproduces its figures)")),
        description="Which Parisian procedure runs. Default improved")
    refine: BoolProperty(
        name="Refine", default=_D.refine,
        description="After the engine, move one camera at a time to a better grid direction, "
        "then polish the angles with exact ray casts. Default on")
    min_camera_spacing_deg: FloatProperty(
        name="Minimum camera spacing", default=_D.min_camera_spacing_deg, min=0.0, max=89.0,
        description="No two cameras closer than this angle seen from the centre, degrees "
        "(0: off; the paper variant ignores it, the refinement enforces it). Default 10")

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
    colmap_dir: StringProperty(name="COLMAP folder", subtype='DIR_PATH', default="//colmap/",
                               description="Folder for the COLMAP text model (cameras.txt, "
                               "images.txt, points3D.txt)")
    nerf_path: StringProperty(name="NeRF file", subtype='FILE_PATH',
                              default="//transforms.json",
                              description="transforms.json for NeRF tools")

    # ------------------------------------------------------------- results
    results: CollectionProperty(type=ParisianResult)


CLASSES = (ParisianResult, ParisianPlannerSettings)

# PlanSettings fields that have a property of the same name and need no conversion.
_PLAIN = ("method", "cameras", "subnet_size", "regions", "population", "generations", "seed",
          "lambda1", "lambda2", "sharing_radius", "crossover_probability", "mutation_probability",
          "sbx_eta", "mutation_eta", "elitism", "covariance", "lens", "sensor_width",
          "sensor_height", "sensor_fit", "shift_x", "shift_y", "max_targets", "noise_a", "noise_b",
          "noise_g", "sigma_scale", "retag_regions", "capture_fraction",
          "parisian_variant", "refine", "min_camera_spacing_deg")  # [engine branch] last three
_ANGLES = ("max_incidence", "elevation_min", "elevation_max", "grid_step")


def settings_dict(props) -> dict:
    """The properties as a plain dict of PlanSettings fields (degrees, scene units)."""
    d = {}
    for name in _PLAIN:
        v = getattr(props, name)
        d[name] = _short(v) if isinstance(v, float) else v
    for name in _ANGLES:
        d[name] = _deg(getattr(props, name))
    d["radius"] = None if props.auto_radius else _short(props.radius)
    d["center"] = tuple(_short(v) for v in props.center) if props.use_center else None
    d["resolution"] = (int(props.resolution_x), int(props.resolution_y))
    return d


def plan_settings(props, **overrides) -> PlanSettings:
    """A ``PlanSettings`` from the scene's properties (not validated)."""
    d = settings_dict(props)
    d.update(overrides)
    return PlanSettings(**d)


def apply_settings(props, d):
    """Set the properties from a report's settings dict (the inverse of ``settings_dict``)."""
    for name in _PLAIN:
        if name in d and d[name] is not None:
            setattr(props, name, d[name])
    for name in _ANGLES:
        if d.get(name) is not None:
            setattr(props, name, math.radians(d[name]))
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
