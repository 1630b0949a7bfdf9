"""The one settings schema of a plan (docs/design.md, "Settings").

Every parameter is a dataclass field declared once, with its metadata: the group it belongs to,
its unit, its range, its help text and (for choices) its items. The command line's options
(``cli.build_parser``) and the Blender properties (``ui.props``) are generated from these fields,
and ``PlanSettings.validate`` is the only place the values are checked.

``EngineSettings`` holds what the optimisers read; ``PlanSettings`` extends it with the targets,
the viewing sphere, the camera and the precision model, so every field is reached flat
(``s.cameras``, ``s.lens``) and defined in one place.

Units (``unit`` metadata): ``deg`` degrees, ``scene`` scene units, ``mm`` millimetres (lens and
sensor), ``px`` pixels, ``None`` dimensionless.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from . import covariance as cov
from . import variation
from .camera import Intrinsics
from .optics import Optics

METHOD_ITEMS = (
    ("parisian", "Parisian", "Parisian evolution: a population of N-camera subnetworks, J = M / N "
     "of them aggregated into the network (the paper's method)"),
    ("canonical", "Canonical GA", "Canonical genetic algorithm: each individual is a whole network "
     "of M cameras (the paper's baseline)"),
    ("ring", "Ring heuristic", "M cameras evenly spaced on one or two rings, the best over a grid "
     "of elevations (what people place by hand)"),
    ("random", "Random search", "Uniform random networks with the GA's evaluation budget"),
    ("greedy", "Greedy network", "No evolution: the feasibility step's greedy network (each "
     "camera where it makes the most new targets reconstructable, then spread out to M), then "
     "the refinement (the seed picks the targets, the regions and the refinement's kicks), "
     "about twice as fast as the Parisian plan and as close to the best known network on the "
     "built-in object"),
    ("none", "None", "No optimiser: evaluate given cameras"),
)
METHODS = tuple(m for m, _, _ in METHOD_ITEMS)
BUNDLE_SEARCH_ITEMS = (
    ("surrogate", "Fixed-pose surrogate", "Search on the fixed-pose maximum-likelihood criterion "
     "(additive over cameras: every engine and the refinement), report the bundle covariances"),
    ("direct", "Bundle criterion", "Search on the bundle criterion itself (the paper's Parisian "
     "procedure, no refinement)"),
)

COVARIANCE_ITEMS = (
    (cov.LINEAR, "Linear (paper)", "First-order propagation through linear least-squares "
     "triangulation, the paper's model"),
    (cov.ML, "Maximum likelihood", "Triangulation with known cameras, (J^T Lambda^-1 J)^-1; "
     "never larger than the linear one"),
    ("bundle", "Bundle adjustment", "Free-network bundle adjustment: target positions and camera "
     "poses estimated together, datum by inner constraints on the targets (what a real "
     "photogrammetric measurement gets)"),
)
SENSOR_FIT_ITEMS = (("AUTO", "Auto", "Fit to the larger image side (Blender's default)"),
                    ("HORIZONTAL", "Horizontal", "Sensor width fits the image width"),
                    ("VERTICAL", "Vertical", "Sensor height fits the image height"))

VARIANT_ITEMS = (("improved", "Improved", "Complementary aggregates from cached sums, context "
                  "fitness, clipped redistribution, sharing radius 1 (the default)"),
                 ("paper", "Paper", "The published procedure exactly (Fig. 4, Table 1, Fig. 6)"))
CRITERION_ITEMS = (("graded", "Graded", "A network that covers more always ranks higher; equal "
                    "to the paper's eq. 5-6 when every region is captured"),
                   ("paper", "Paper", "Exactly 1 for a network that misses a region"))

RIG_ITEMS = (
    ("sphere", "Sphere", "Free cameras on the viewing sphere (the paper's; a band of shells with "
     "a distance range)"),
    ("turntable", "Turntable", "The object turns, the camera stands still: K rings of evenly "
     "spaced turntable stops, every shot of a ring at one elevation"),
    ("candidates", "Candidates", "The user's own poses (a dome, a robot's reachable poses): the "
     "plan picks M of them, used as they are"),
)

FOCUS_ITEMS = (("auto", "Auto", "Each shot focuses where it keeps the most of its targets sharp"),
               ("centre", "Centre", "Each shot focuses on the plane through the viewing "
                "sphere's centre"),
               ("distance", "Distance", "Every shot focuses at the focus distance"))

# groups, in the order the command line's help lists them
GROUPS = ("engine", "targets", "sphere", "camera", "precision")


def setting(default, help, *, group, label=None, unit=None, min=None, max=None, soft_max=None,
            items=None, cli=True, exclusive_min=False, exclusive_max=False, ui_min=None,
            ui_max=None, digits=None):
    """A settings field. ``min``/``max`` are inclusive bounds checked by ``validate`` (with
    ``exclusive_min``/``exclusive_max`` that bound is excluded); ``soft_max`` only guides UI sliders; ``items``
    are (value, label, description) choices; ``cli``: the option's name when it is not the field's
    ("--retag"), False to keep the field off the command line; ``ui_min``/``ui_max``: the Blender
    property's hard bounds where an open bound needs a closed one; ``digits``: decimals shown."""
    meta = {"help": help, "group": group, "label": label, "unit": unit, "min": min, "max": max,
            "soft_max": soft_max, "items": items, "cli": cli, "exclusive_min": exclusive_min,
            "exclusive_max": exclusive_max, "ui_min": ui_min, "ui_max": ui_max, "digits": digits}
    return field(default=default, metadata=meta)


# seconds of each exact solve (``PlanSettings.exact_time_limit_s``)
DEFAULT_EXACT_TIME_LIMIT_S = 10.0

# the improved Parisian engine's elite step in one population, degrees (``elite_step_deg`` -1)
ELITE_STEP_DEG = 30.0

# perturbations of the refinement (``PlanSettings.refine_kicks``; also what the refinement of an
# ``EngineSettings`` gets): docs/design.md, section Engines, "Refinement"
REFINE_KICKS = 0
# islands of the improved Parisian engine when the setting is 0 and the refinement runs (and for
# an ``EngineSettings`` used on its own, whose refinement the caller decides), by the network's
# size: (largest M, islands), M increasing, and AUTO_ISLANDS_ABOVE for larger networks
# (docs/design.md, section Islands; measured with scripts/bench_islands.py)
AUTO_ISLANDS = ((6, 6), (9, 3), (36, 6))
AUTO_ISLANDS_ABOVE = 3


def auto_islands(cameras: int) -> int:
    """The islands ``AUTO_ISLANDS`` gives a network of ``cameras`` cameras."""
    return next((k for largest, k in AUTO_ISLANDS if cameras <= largest), AUTO_ISLANDS_ABOVE)


@dataclass
class EngineSettings:
    """What the optimisers read; the defaults are the paper's where it gives one."""

    cameras: int = setting(9, "M, cameras in the network; a multiple of N. Paper: 9 (and 12)",
                           group="engine", label="Cameras (M)", min=2, soft_max=60)
    subnet_size: int = setting(
        3, "N, cameras per subnetwork (Parisian individual); J = M / N subnetworks form the "
        "network. Paper: 3 (and 2, 4, 6 for M = 12)", group="engine", label="Subnetwork size (N)",
        min=2, soft_max=30)
    population: int = setting(30, "Individuals per generation; the Parisian engine needs at "
                              "least J = M / N. Paper: 30 (50 for M = 12)",
                              group="engine", min=2, soft_max=500)
    generations: int = setting(100, "Generations to run. Paper: 100", group="engine", min=1,
                               soft_max=2000)
    lambda1: float = setting(
        1.0, "Reward/punishment of the aggregate's members by the change of the global fitness "
        "(paper eq. 7, dimensionless). Paper: 1.0", group="engine", label="Lambda 1", min=0.0,
        soft_max=5.0)
    lambda2: float = setting(
        1.0, "Boost of individuals that capture a region the aggregate misses (dimensionless). "
        "Paper: 1.0", group="engine", label="Lambda 2", min=0.0, soft_max=5.0)
    sharing_radius: float = setting(
        0.0, "sigma_sh of fitness sharing and aggregation: Hausdorff distance between "
        "subnetworks on the unit sphere (0..2); 0: the variant's default (improved 1.0; "
        "Paper: 0.75)", group="engine", min=0.0, soft_max=2.0)
    crossover_probability: float = setting(
        0.95, "Probability that a pair of parents is crossed (SBX). Paper: 0.95", group="engine",
        min=0.0, max=1.0)
    mutation_probability: float = setting(
        0.05, "Probability that a gene is mutated (polynomial mutation). Paper: 0.05",
        group="engine", min=0.0, max=1.0)
    sbx_eta: float = setting(
        variation.SBX_ETA, f"Distribution index of SBX crossover (dimensionless; larger keeps "
        f"children closer to their parents). Default {variation.SBX_ETA:g} (pymoo)",
        group="engine", label="SBX eta", min=0.0, soft_max=100.0)
    mutation_eta: float = setting(
        variation.MUTATION_ETA, f"Distribution index of polynomial mutation (dimensionless). "
        f"Default {variation.MUTATION_ETA:g} (pymoo)", group="engine", min=0.0, soft_max=100.0)
    elite_step_deg: float = setting(
        -1.0, "Improved Parisian variant: each generation every member of the best aggregate "
        "gets one child that is a copy of it with one camera moved by a normal step of this "
        "standard deviation (azimuth and elevation, degrees); the context fitness scores it as "
        f"that move of the best network. -1 (default): {ELITE_STEP_DEG:g} when the engine runs "
        "as one population (without the refinement, or one island), off in islands (the "
        "refinement then does the local search: with the steps, M 12 plans ended 0.3-1.9 "
        "points lower); 0: off", group="engine", label="Elite step (-1: auto)", unit="deg",
        min=-1.0, max=180.0, digits=1, cli="--elite-step")
    elitism: bool = setting(
        True, "Carry the best network found so far into the next generation (the paper's "
        "heuristic provisions). Default on", group="engine")
    seed: int = setting(0, "Random seed: the same seed and settings give the same plan",
                        group="engine", min=0)
    parisian_variant: str = setting(
        "improved", "The Parisian engine: improved (complementary aggregates from cached sums, "
        "context fitness, clipped redistribution) or paper (the published procedure exactly)",
        group="engine", label="Variant", items=VARIANT_ITEMS)
    islands: int = setting(
        0, "Independent populations of the improved Parisian engine; the generations are shared "
        "among them (each runs generations / islands) and the refinement starts from the best "
        "network of each. 0 (default): with the refinement, by the number of cameras (" +
        ", ".join(f"{k} up to M {m}" for m, k in AUTO_ISLANDS) +
        f", {AUTO_ISLANDS_ABOVE} above), 1 without it (nothing then climbs the other "
        "islands' results, and one population of all the generations does better); "
        "the paper variant always runs one", group="engine", label="Islands (0: auto)", min=0,
        soft_max=10)
    criterion: str = setting(
        "graded", "Fitness of networks that miss a region: graded (ranked by coverage, then "
        "precision: the search never goes flat) or paper (exactly 1)", group="engine",
        items=CRITERION_ITEMS)
    min_camera_spacing_deg: float = setting(
        10.0, "No two cameras of a network closer than this angle seen from the centre (one "
        "mount per camera), degrees; 0: off", group="engine", label="Min camera spacing",
        unit="deg", min=0.0, max=90.0, exclusive_max=True, cli="--min-spacing")

    @property
    def paper(self) -> bool:
        """The paper's exact Parisian procedure."""
        return self.parisian_variant == "paper"

    @property
    def sharing_radius_in_use(self) -> float:
        """The sharing radius in use (0 means the variant's default)."""
        if self.sharing_radius > 0:
            return self.sharing_radius
        return 0.75 if self.paper else 1.0

    @property
    def islands_in_use(self) -> int:
        """The islands in use (0 means ``auto_islands`` of the cameras;
        ``PlanSettings.engine_settings`` resolves 0 by the refinement setting first)."""
        return self.islands or auto_islands(self.cameras)

    @property
    def elite_step_in_use(self) -> float:
        """The elite step in degrees: the setting, or for -1 ``ELITE_STEP_DEG`` in one
        population and 0 in islands (``islands_in_use`` > 1: the same for the ``Islands``
        engine and each of its islands)."""
        if self.elite_step_deg >= 0:
            return self.elite_step_deg
        return ELITE_STEP_DEG if self.islands_in_use == 1 else 0.0

    def engine_settings(self) -> "EngineSettings":
        """The optimiser's part of these settings, with ``islands`` 0 resolved by ``refine``."""
        es = EngineSettings(**{f.name: getattr(self, f.name) for f in fields(EngineSettings)})
        if not es.islands:
            es.islands = auto_islands(self.cameras) if self.refine else 1
        return es


@dataclass
class PlanSettings(EngineSettings):
    """Every parameter of a run (see the module text for units). ``radius = None`` picks the
    default that fits the object in the view; ``center = None`` is the bounding-box centre."""

    refine: bool = setting(
        True, "Refine the engine's network: a grid climb (then the kicks, if any), then a "
        "continuous polish with exact visibility (its own stage, timed apart)", group="engine")
    refine_kicks: int = setting(
        REFINE_KICKS, "Perturbations after the refinement's grid climb (iterated local search): "
        "each moves one or two cameras of the best network to random directions (drawn with "
        "the seed), climbs again and keeps the result when it is better; about 0.09 s each on "
        "the built-in object. They help where the climb ends far from the best network (a few "
        "per cent on an open terrain), not on the built-in object. Default 0",
        group="engine", label="Refinement Kicks", min=0, soft_max=50)
    method: str = setting("parisian", "Optimiser (none: evaluate --cameras-from). Paper: "
                          "Parisian, against the canonical GA", group="engine", items=METHOD_ITEMS)
    exact: bool = setting(
        True, "The exact stage after the refinement: the grid problem (M spaced grid directions "
        "reconstructing the most targets) solved with HiGHS under a time limit, warm-started "
        "from the refined network, then polished; the plan keeps the best of the networks it "
        "found by what the user measures (targets within the spec, then coverage, then the "
        "worst target's precision) and reports the proven bound (summary.optimality). Needs "
        "highspy (bundled); without it the plan runs without the stage and says so",
        group="engine", label="Exact stage")
    exact_time_limit_s: float = setting(
        DEFAULT_EXACT_TIME_LIMIT_S, f"Time limit of each exact solve, seconds (the network found "
        f"by then is used, with the bound proven by then). Default "
        f"{DEFAULT_EXACT_TIME_LIMIT_S:g}", group="engine", label="Exact time limit", min=0.0,
        exclusive_min=True, soft_max=600.0, ui_min=0.1, cli="--exact-time-limit")
    cameras_auto: bool = setting(
        False, "Choose M: the fewest cameras (a multiple of N) that reconstruct every target "
        "any network on this sphere can reconstruct (or --coverage-min of them), found by the "
        "exact solver with a proven lower bound (summary.cameras_lower_bound); then the plan "
        "at that M. Command line: --cameras auto", group="engine", label="Auto", cli=False)
    coverage_min: float = setting(
        1.0, "With --cameras auto: the share of the reconstructable targets the fewest cameras "
        "must reconstruct. Default 1 (all)", group="engine", label="Coverage min", min=0.0,
        max=1.0, exclusive_min=True, ui_min=0.01)
    # ------------------------------------------------------------ targets and regions
    regions: int = setting(
        6, "Number of regions R the faces are partitioned into; a network must capture every "
        "region (each target seen by two cameras). Paper: 6", group="targets",
        label="Regions (R)", min=1, soft_max=32)
    max_targets: int = setting(
        2000, "Largest number of target points (face centroids); above it an area-weighted "
        "sample of faces is taken with the seed. Default 2000", group="targets", min=1,
        soft_max=20000)
    min_targets: int = setting(
        500, "A mesh with fewer usable faces gets this many target points spread over its "
        "surface by area (instead of one per face centroid). Default 500", group="targets",
        min=1, soft_max=20000)
    retag_regions: bool = setting(
        False, "Tag regions automatically for every plan, even when the mesh carries "
        "(hand-painted) regions in its parisian_region face attribute", group="targets",
        label="Re-tag on plan", cli="--retag")
    max_incidence: float = setting(
        65.0, "Largest angle between a target's normal and its view ray that still counts as an "
        "observation (degrees); the paper's noise model grows steeply above about 70. Default 65",
        group="targets", unit="deg", min=0.0, max=90.0, exclusive_min=True, exclusive_max=True,
        ui_min=1.0, ui_max=89.0)
    capture_fraction: float = setting(
        1.0, "Share of a region's targets that must be reconstructable (seen by two cameras) for "
        "the region to count as captured. The paper: 1.0 (all)", group="targets", min=0.0,
        max=1.0, exclusive_min=True, ui_min=0.05)
    occluders: str = setting(
        "all", "Other meshes of the scene that block views: all (every other visible mesh), none, "
        "or the name of a collection", group="targets")
    # ------------------------------------------------------------ viewing sphere
    radius: float | None = setting(
        None, "Radius of the viewing sphere the cameras sit on (scene units); must be outside "
        "the object. Default: the whole object fits the field of view with a 15% margin",
        group="sphere", unit="scene", min=0.0, exclusive_min=True, soft_max=100.0, ui_min=1e-4)
    frame_margin: float = setting(
        1.15, "The automatic radius lets the object fill 1/margin of the image from every "
        "allowed direction (dimensionless, > 1). Default 1.15", group="sphere", min=1.0,
        exclusive_min=True, soft_max=3.0, ui_min=1.01)
    center: tuple | None = setting(
        None, "Centre of the viewing sphere x,y,z, world space (scene units); every camera "
        "looks at it. Default: the object's bounding-box centre", group="sphere", unit="scene")
    elevation_min: float = setting(
        0.0, "Lowest camera elevation above the sphere's equator (degrees; workspace limit). "
        "Default 0", group="sphere", unit="deg", min=-90.0, max=90.0)
    elevation_max: float = setting(
        80.0, "Highest camera elevation (degrees; workspace limit). Default 80", group="sphere",
        unit="deg", min=-90.0, max=90.0)
    grid_step: float = setting(
        5.0, "Step of the azimuth x elevation grid of the visibility database (degrees). "
        "Default 5", group="sphere", unit="deg", min=0.0, max=90.0, exclusive_min=True,
        ui_min=0.5)
    # ------------------------------------------------------------ the capture rig (core/rigs.py)
    rig: str = setting(
        "sphere", "The capture rig: sphere (free cameras on the viewing sphere, the paper's), "
        "turntable (the object turns, the camera stands on a tripod at K heights: rings of "
        "evenly spaced stops) or candidates (the user's own poses, --candidates: the plan picks "
        "M of them). Default sphere", group="sphere", items=RIG_ITEMS)
    rings: int = setting(
        2, "Turntable: the number of rings K (camera heights); their elevations are chosen "
        "within the elevation band unless --ring-elevations fixes them. Default 2",
        group="sphere", min=1, soft_max=8)
    ring_elevations: tuple | None = setting(
        None, "Turntable: fixed ring elevations E1,E2,... (degrees; their number sets --rings). "
        "Default: chosen by the plan", group="sphere", unit="deg")
    stops: int = setting(
        0, "Turntable: stops per ring (exactly evenly spaced; the shots are rings x stops). 0 "
        "(default): --cameras shots shared among the rings by the plan", group="sphere", min=0,
        soft_max=72)
    candidates: str = setting(
        "", "Candidates rig: the user's poses, a JSON file (a list of entries with name and "
        "matrix_world, location or azimuth_deg/elevation_deg/distance; or a plan JSON); in "
        "Blender the name of a collection of cameras and empties", group="sphere")
    radius_min: float | None = setting(
        None, "Sphere rig: the nearest camera distance of a band of shells (with --radius-max; "
        "scene units). Default: one radius", group="sphere", unit="scene", min=0.0,
        exclusive_min=True, soft_max=100.0, ui_min=1e-4)
    radius_max: float | None = setting(
        None, "Sphere rig: the farthest camera distance of the band (scene units)",
        group="sphere", unit="scene", min=0.0, exclusive_min=True, soft_max=100.0, ui_min=1e-4)
    shells: int = setting(
        3, "Sphere rig with a distance band: the number of shells (radii evenly spaced from "
        "--radius-min to --radius-max). Default 3", group="sphere", min=2, soft_max=8)
    # ------------------------------------------------------------ camera
    lens: float = setting(50.0, "Camera focal length, millimetres. Default 50", group="camera",
                          label="Focal length", unit="mm", min=0.0, exclusive_min=True,
                          soft_max=300.0, ui_min=1.0)
    sensor_width: float = setting(36.0, "Sensor width, millimetres (Blender's default 36)",
                                  group="camera", unit="mm", min=0.0, exclusive_min=True,
                                  soft_max=100.0, ui_min=1.0)
    sensor_height: float = setting(
        24.0, "Sensor height, millimetres (used with vertical fit). Default 24", group="camera",
        unit="mm", min=0.0, exclusive_min=True, soft_max=100.0, ui_min=1.0)
    sensor_fit: str = setting("AUTO", "Which image side the sensor size fits (Blender's meaning)",
                              group="camera", items=SENSOR_FIT_ITEMS)
    resolution: tuple = setting((1920, 1080), "Image size WxH, pixels. Default 1920x1080",
                                group="camera", unit="px")
    shift_x: float = setting(0.0, "Lens shift, in units of the larger image side (Blender's "
                             "meaning). Default 0", group="camera", label="Shift X")
    shift_y: float = setting(0.0, "Lens shift, in units of the larger image side (Blender's "
                             "meaning). Default 0", group="camera", label="Shift Y")
    # ------------------------------------------------------------ the lens (core/optics.py)
    f_number: float = setting(
        0.0, "Aperture f-number of every shot: an observation counts only when its target is "
        "within the shot's depth of field (blur at most --coc-px). 0 (default): a pinhole, "
        "everything sharp (the paper's model)", group="camera", label="F-stop", min=0.0,
        soft_max=32.0, digits=1)
    coc_px: float = setting(
        2.0, "Acceptable blur circle (diameter, pixels) of the depth of field. Default 2",
        group="camera", label="Blur limit", unit="px", min=0.0, exclusive_min=True,
        soft_max=10.0, ui_min=0.1, digits=2)
    focus: str = setting(
        "auto", "Where each shot focuses: auto (where it keeps the most of its targets sharp), "
        "centre (the plane through the viewing sphere's centre) or distance (Focus distance). "
        "Command line: --focus auto|centre|DISTANCE (scene units)", group="camera",
        items=FOCUS_ITEMS, cli=False)
    focus_distance: float = setting(
        0.0, "With focus distance: the focus distance of every shot, along its optical axis "
        "(scene units)", group="camera", unit="scene", min=0.0, soft_max=100.0, cli=False)
    gsd_max: float = setting(
        0.0, "Largest footprint of one pixel on the surface, incidence included (ground "
        "sampling distance, millimetres whatever the scene unit): coarser observations do not "
        "count. 0 (default): no limit", group="camera", label="GSD limit", unit="mm", min=0.0,
        soft_max=10.0, digits=4, cli="--gsd-max")
    # ------------------------------------------------------------ precision model
    covariance: str = setting(cov.LINEAR, "Reconstruction covariance model of the criterion. "
                              "Paper: linear", group="precision", items=COVARIANCE_ITEMS)
    bundle_search: str = setting(
        "surrogate", "With the bundle covariance, what the optimiser searches on: surrogate (the "
        "fixed-pose maximum-likelihood criterion, which adds up over cameras, with the chosen "
        "engine and the refinement; the report gives the bundle covariances of the network "
        "found) or direct (the bundle criterion in the engine: the paper's Parisian procedure, "
        "no refinement; much slower and, measured, far worse networks)", group="precision",
        items=BUNDLE_SEARCH_ITEMS)
    self_calibration: bool = setting(
        False, "With the bundle covariance, estimate each camera's focal length as well "
        "(self-calibration). Cameras on one sphere all aim at its centre, so a small network "
        "often cannot tell focal length from distance: its targets then get no covariance",
        group="precision")
    noise_a: float = setting(
        cov.PAPER_NOISE["a"], "a of the image-noise model sigma(x) = b (exp(a/(90-x)) + "
        "exp(a/(90+x))) + g, degrees. Paper: 79.74", group="precision", label="Noise a", min=0.0,
        digits=3)
    noise_b: float = setting(cov.PAPER_NOISE["b"], "b of the image-noise model, pixels. Paper: "
                             "1.31e-3", group="precision", label="Noise b", unit="px", min=0.0,
                             digits=6)
    noise_g: float = setting(cov.PAPER_NOISE["g"], "g of the image-noise model, pixels. Paper: "
                             "8e-3", group="precision", label="Noise g", unit="px", min=0.0,
                             digits=5)
    sigma_max: float = setting(
        0.0, "Precision spec, millimetres (whatever the scene unit): a target counts as measured "
        "when reconstructed with sigma (sqrt trace of its covariance) at most this; the report "
        "gives summary.coverage_at_spec, the share of the valid targets measured within it, and "
        "the plan keeps the network that measures the most within it (with automatic regions "
        "the engine and the refinement search on it too). 0 (default): no spec",
        group="precision", label="Precision spec", unit="mm", min=0.0, soft_max=10.0,
        digits=4, cli="--sigma-max")
    sigma_scale: float = setting(1.0, "Global factor on the image noise sigma(x) "
                                 "(dimensionless). Default 1", group="precision",
                                 label="Noise scale", min=0.0, exclusive_min=True,
                                 soft_max=100.0, ui_min=1e-6)

    # ------------------------------------------------------------ checks and views
    @property
    def islands_in_use(self) -> int:
        """The islands a plan's improved engine gets: ``engine_settings`` (1 without the
        refinement), not the bare ``EngineSettings`` reading."""
        return self.engine_settings().islands

    def validate(self):
        """Raise ValueError naming the first impossible setting (ranges from the schema, then
        the rules that tie fields together)."""
        for f in fields(self):
            value = getattr(self, f.name)
            meta = f.metadata
            if meta.get("items") and value not in [v for v, _, _ in meta["items"]]:
                names = ", ".join(v for v, _, _ in meta["items"])
                raise ValueError(f"unknown {f.name.replace('_', ' ')} {value!r} (one of {names})")
            if value is None or not isinstance(value, (int, float)) or isinstance(value, bool):
                continue
            lo, hi = meta.get("min"), meta.get("max")
            low = lo is not None and (value <= lo if meta.get("exclusive_min") else value < lo)
            high = hi is not None and (value >= hi if meta.get("exclusive_max") else value > hi)
            if low or high:
                raise ValueError(f"{describe(f.name)} must be {range_text(f)}, not {value:g}")
        # subnetworks are the sphere's engines' (a rig's shots are rings or the user's poses)
        if self.subnet_size < 2 or (self.cameras % self.subnet_size and self.rig == "sphere"):
            raise ValueError(f"the number of cameras M={self.cameras} must be a multiple of the "
                             f"subnetwork size N={self.subnet_size} (N >= 2)")
        if self.method == "parisian" and self.rig == "sphere" and \
                self.population < self.cameras // self.subnet_size:
            raise ValueError(f"the Parisian engine aggregates J = M / N = "
                             f"{self.cameras // self.subnet_size} subnetworks of its population: "
                             f"the population ({self.population}) must be at least that (or "
                             f"use fewer cameras or larger subnetworks)")
        if self.elevation_min > self.elevation_max:
            raise ValueError("elevation limits must satisfy -90 <= min <= max <= 90")
        w, h = self.resolution
        if int(w) < 1 or int(h) < 1:
            raise ValueError("resolution must be at least 1x1 pixels")
        if self.center is not None and len(self.center) != 3:
            raise ValueError("the sphere centre must have 3 coordinates")
        if self.focus == "distance" and not self.focus_distance > 0:
            raise ValueError("focus distance must be above 0 scene units (or focus auto or "
                             "centre)")
        from .rigs import validate_rig
        validate_rig(self)

    def intrinsics(self) -> Intrinsics:
        return Intrinsics(self.lens, self.sensor_width, self.sensor_height, self.sensor_fit,
                          int(self.resolution[0]), int(self.resolution[1]), self.shift_x,
                          self.shift_y)

    def noise(self):
        return {"a": self.noise_a, "b": self.noise_b, "g": self.noise_g}

    def optics(self, mm_per_unit, centre):
        """The lens of every shot (``optics.Optics``) in a scene of ``mm_per_unit`` millimetres
        per unit, for a viewing sphere centred at ``centre``."""
        return Optics(self.f_number, self.coc_px, self.focus, self.focus_distance, self.gsd_max,
                      self.lens, float(mm_per_unit), tuple(float(v) for v in centre))

    def to_dict(self):
        d = asdict(self)
        d["resolution"] = [int(v) for v in self.resolution]
        d["center"] = None if self.center is None else [float(v) for v in self.center]
        return d


def schema():
    """The fields of ``PlanSettings`` in declaration order."""
    return fields(PlanSettings)


def describe(name):
    """A field's name as words, for messages ("max_incidence" -> "max incidence")."""
    return name.replace("_", " ")


def range_text(f):
    """The allowed range of a field in words ("in (0, 90]", "at least 2")."""
    m = f.metadata
    lo, hi = m.get("min"), m.get("max")
    open_lo, open_hi = m.get("exclusive_min"), m.get("exclusive_max")
    unit = {"deg": " degrees", "px": " pixels", "mm": " mm", "scene": " scene units"}.get(
        m.get("unit"), "")
    if lo is not None and hi is not None:
        return f"in {'(' if open_lo else '['}{lo:g}, {hi:g}{')' if open_hi else ']'}{unit}"
    if lo is not None:
        return (f"above {lo:g}{unit}" if open_lo else f"at least {lo:g}{unit}")
    return f"at most {hi:g}{unit}"
