"""The planning pipeline without Blender: settings, problem set-up, optimisation, exact report.

The Blender layer turns a mesh object into a ``MeshData`` (world-space faces and a ray caster);
everything else happens here, so the command line, the UI and the tests share one code path.
"""
from __future__ import annotations

import hashlib
import time
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from . import camera as cam
from . import covariance as cov
from . import regions as reg
from . import refine as refine_mod  # [engine branch]
from . import visibility as vis
from .engines import ENGINES, EngineSettings, Network
from .fitness import NetworkEvaluator

METHODS = ("parisian", "canonical", "ring", "random", "none")
FORMAT = "parisian-camera-plan"


@dataclass
class PlanSettings:
    """Every parameter of a run. Angles in degrees, lengths in scene units, lens and sensor in mm,
    noise in pixels. ``radius = None`` picks the default that fits the object in the view;
    ``center = None`` is the bounding-box centre."""

    method: str = "parisian"
    cameras: int = 9
    subnet_size: int = 3
    regions: int = 6
    population: int = 30
    generations: int = 100
    seed: int = 0
    lambda1: float = 1.0
    lambda2: float = 1.0
    sharing_radius: float = 0.0   # [engine branch] 0: the variant's (0.75 paper, 1.0 improved)
    crossover_probability: float = 0.95
    mutation_probability: float = 0.05
    sbx_eta: float = EngineSettings.sbx_eta
    mutation_eta: float = EngineSettings.mutation_eta
    elitism: bool = EngineSettings.elitism
    max_incidence: float = 65.0
    capture_fraction: float = 1.0      # share of a region's targets that must be reconstructable
    radius: float | None = None
    center: tuple | None = None
    elevation_min: float = 0.0
    elevation_max: float = 80.0
    grid_step: float = 5.0
    covariance: str = cov.LINEAR
    lens: float = 50.0
    sensor_width: float = 36.0
    sensor_height: float = 24.0
    sensor_fit: str = "AUTO"
    resolution: tuple = (1920, 1080)
    shift_x: float = 0.0
    shift_y: float = 0.0
    max_targets: int = 2000
    noise_a: float = cov.PAPER_NOISE["a"]
    noise_b: float = cov.PAPER_NOISE["b"]
    noise_g: float = cov.PAPER_NOISE["g"]
    sigma_scale: float = 1.0
    retag_regions: bool = False
    parisian_variant: str = EngineSettings.parisian_variant        # [engine branch]
    min_camera_spacing_deg: float = EngineSettings.min_camera_spacing_deg  # [engine branch]
    refine: bool = True                                             # [engine branch]

    def validate(self):
        """Raise ValueError naming the first impossible setting."""
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r} (one of {', '.join(METHODS)})")
        if self.covariance not in (cov.LINEAR, cov.ML):
            raise ValueError(f"unknown covariance model {self.covariance!r} (linear or ml)")
        if self.method != "none":
            self.engine_settings().validate()
        if self.regions < 1:
            raise ValueError("the number of regions must be at least 1")
        if not 0 < self.capture_fraction <= 1:
            raise ValueError("the capture fraction must be in (0, 1]")
        if not 0 < self.max_incidence < 90:
            raise ValueError("max incidence must be between 0 and 90 degrees")
        if not -90 <= self.elevation_min <= self.elevation_max <= 90:
            raise ValueError("elevation limits must satisfy -90 <= min <= max <= 90")
        if self.grid_step <= 0 or self.grid_step > 90:
            raise ValueError("grid step must be in (0, 90] degrees")
        if self.lens <= 0 or self.sensor_width <= 0 or self.sensor_height <= 0:
            raise ValueError("lens and sensor sizes must be positive")
        w, h = self.resolution
        if int(w) < 1 or int(h) < 1:
            raise ValueError("resolution must be at least 1x1 pixels")
        if self.sensor_fit not in ("AUTO", "HORIZONTAL", "VERTICAL"):
            raise ValueError("sensor fit must be AUTO, HORIZONTAL or VERTICAL")
        if self.max_targets < 1:
            raise ValueError("max targets must be at least 1")
        if self.radius is not None and self.radius <= 0:
            raise ValueError("the sphere radius must be positive")
        if self.sigma_scale <= 0:
            raise ValueError("the noise scale must be positive")

    def engine_settings(self) -> EngineSettings:
        names = {f.name for f in fields(EngineSettings)}
        return EngineSettings(**{k: v for k, v in asdict(self).items() if k in names})

    def intrinsics(self) -> cam.Intrinsics:
        return cam.Intrinsics(self.lens, self.sensor_width, self.sensor_height, self.sensor_fit,
                              int(self.resolution[0]), int(self.resolution[1]), self.shift_x,
                              self.shift_y)

    def noise(self):
        return {"a": self.noise_a, "b": self.noise_b, "g": self.noise_g}

    def to_dict(self):
        d = asdict(self)
        d["resolution"] = [int(v) for v in self.resolution]
        d["center"] = None if self.center is None else [float(v) for v in self.center]
        return d


@dataclass
class MeshData:
    """World-space faces of the object: polygons as vertex index lists, per-face centroid, unit
    normal and area; ``face_region`` the stored region attribute or None; ``blocked`` a ray caster
    (see ``visibility.RayBlocked``)."""

    name: str
    vertices: np.ndarray
    polygons: list
    centroids: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    face_region: np.ndarray | None
    blocked: object = field(repr=False, default=None)


class PlanError(ValueError):
    """Bad input for a plan: a one-line message for the user."""


@dataclass
class Problem:
    """A mesh prepared for planning: targets, regions, viewing sphere and visibility database."""

    mesh: MeshData
    settings: PlanSettings
    face_region: np.ndarray      # (F,) region of every face, 0..R-1
    target_faces: np.ndarray     # (T,) face index of each target
    X: np.ndarray                # (T, 3)
    n: np.ndarray                # (T, 3)
    target_region: np.ndarray    # (T,)
    excluded: np.ndarray         # (T,) bool: fewer than two allowed positions observe it
    sphere: cam.ViewingSphere
    intrinsics: cam.Intrinsics
    database: vis.VisibilityDatabase
    evaluator: NetworkEvaluator
    offset: float
    regions_source: str          # "attribute" or "automatic"

    @property
    def n_regions(self):
        return self.settings.regions


_DATABASE_CACHE: dict = {}


def _database_key(X, n, sphere, intr, s: PlanSettings):
    h = hashlib.sha1()
    for a in (X, n):
        h.update(np.ascontiguousarray(a, np.float64).tobytes())
    h.update(repr((sphere, intr, s.max_incidence, s.grid_step, s.covariance, s.noise(),
                   s.sigma_scale)).encode())
    return h.hexdigest()


def resolve_regions(mesh: MeshData, s: PlanSettings):
    """Face regions 0..R-1: the stored attribute when it has R values (hand-painted regions are
    respected) and no re-tag is asked for, else automatic tagging."""
    F = len(mesh.polygons)
    if s.regions > F:
        raise PlanError(f"{s.regions} regions asked for, but the mesh has only {F} faces")
    if mesh.face_region is not None and not s.retag_regions:
        labels, values = reg.compact_regions(mesh.face_region)
        if len(values) == s.regions:
            return labels, "attribute"
    return reg.tag_regions(mesh.centroids, mesh.normals, mesh.areas, s.regions, s.seed), "automatic"


def prepare(mesh: MeshData, s: PlanSettings) -> Problem:
    """Targets, regions, sphere and the (cached) visibility database for a mesh."""
    return vis.run_steps(prepare_steps(mesh, s))


def prepare_steps(mesh: MeshData, s: PlanSettings):
    """``prepare`` as a generator: yields the fraction of the database built, returns the
    ``Problem``. Bad input raises ``PlanError`` before the first yield."""
    s.validate()
    if len(mesh.polygons) == 0:
        raise PlanError(f"mesh {mesh.name!r} has no faces")
    if not np.all(np.isfinite(mesh.vertices)):
        raise PlanError(f"mesh {mesh.name!r} has non-finite vertex coordinates")
    good = np.isfinite(mesh.normals).all(1) & (np.linalg.norm(mesh.normals, axis=1) > 0.5)
    if not good.any():
        raise PlanError(f"mesh {mesh.name!r} has only degenerate faces (zero area)")
    face_region, source = resolve_regions(mesh, s)
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    center = np.asarray(s.center if s.center is not None else 0.5 * (lo + hi), float)
    intr = s.intrinsics()
    bound = float(np.max(np.linalg.norm(mesh.vertices - center, axis=1)))
    radius = s.radius if s.radius is not None else cam.default_radius(mesh.vertices, center, intr)
    if radius <= bound:
        raise PlanError(f"sphere radius {radius:g} is inside the object (it reaches {bound:g} "
                        f"from the centre)")
    sphere = cam.ViewingSphere(tuple(center), float(radius), s.elevation_min, s.elevation_max)
    areas = np.where(good, mesh.areas, 0.0)
    target_faces = reg.sample_targets(areas, s.max_targets, s.seed)
    target_faces = target_faces[good[target_faces]]
    X, n = mesh.centroids[target_faces], mesh.normals[target_faces]
    offset = 1e-5 * max(float(np.linalg.norm(hi - lo)), 1e-9)
    grid = vis.DirectionGrid(s.grid_step, s.elevation_min, s.elevation_max)
    key = _database_key(X, n, sphere, intr, s)
    db = _DATABASE_CACHE.get(key)
    if db is None:
        db = yield from vis.build_database_steps(grid, sphere, intr, X, n, s.max_incidence,
                                                 mesh.blocked, offset, s.covariance, s.noise(),
                                                 s.sigma_scale, target_faces=target_faces)
        _DATABASE_CACHE.clear()  # keep only the latest: the tables can be large
        _DATABASE_CACHE[key] = db
    excluded = db.visible.sum(axis=0) < 2
    target_region = face_region[target_faces]
    keep = ~excluded
    evaluator = NetworkEvaluator(db.terms[:, keep], db.visible[:, keep], target_region[keep],
                                 s.regions, s.covariance, db.term_scale, s.capture_fraction)
    return Problem(mesh, s, face_region, target_faces, X, n, target_region, excluded, sphere,
                   intr, db, evaluator, offset, source)


def make_engine(problem: Problem, seed_angles=None):
    s = problem.settings
    cls = ENGINES[s.method]
    kwargs = {"seed_angles": seed_angles} if s.method in ("parisian", "canonical") else {}
    return cls(problem.evaluator, problem.database.grid, s.engine_settings(), **kwargs)


# ---------------------------------------------------------------- cameras and the exact report

def cameras_from_network(problem: Problem, network: Network):
    """Camera dicts (name, subnetwork, angles, location, matrix_world) of an optimised network."""
    sphere = problem.sphere
    Mw, _ = sphere.cameras(network.azimuth_deg, network.elevation_deg, problem.intrinsics.K())
    out = []
    for i in range(len(network.azimuth_deg)):
        out.append({"name": f"Cam_{int(network.subnetwork[i]):02d}_{i:02d}",
                    "subnetwork": int(network.subnetwork[i]),
                    "azimuth_deg": float(np.mod(network.azimuth_deg[i], 360.0)),
                    "elevation_deg": float(network.elevation_deg[i]), "matrix_world": Mw[i]})
    return out


def cameras_from_entries(problem: Problem, entries):
    """Camera dicts from a plan JSON's ``cameras`` list: each entry gives azimuth/elevation (on
    the sphere), a location (it then looks at the centre) or a matrix_world."""
    sphere = problem.sphere
    out = []
    for i, e in enumerate(entries):
        name = str(e.get("name", f"Cam_user_{i:02d}"))
        sub = int(e.get("subnetwork", -1))
        if "matrix_world" in e:
            Mw = np.asarray(e["matrix_world"], float)
            if Mw.shape != (4, 4) or not np.all(np.isfinite(Mw)):
                raise PlanError(f"camera {i}: matrix_world must be 4 rows of 4 numbers")
        elif "location" in e:
            loc = np.asarray(e["location"], float)
            if loc.shape != (3,) or np.linalg.norm(loc - sphere.center) < 1e-12:
                raise PlanError(f"camera {i}: location must be 3 numbers away from the centre")
            Mw = cam.matrix_world(loc, *cam.look_at_rotation(loc, sphere.center))
        elif "azimuth_deg" in e and "elevation_deg" in e:
            Mw, _ = sphere.cameras([float(e["azimuth_deg"])], [float(e["elevation_deg"])],
                                   problem.intrinsics.K())
            Mw = Mw[0]
        else:
            raise PlanError(f"camera {i} needs azimuth_deg/elevation_deg, location or matrix_world")
        az, el, _ = cam.angles_from_location(Mw[:3, 3], sphere.center)
        out.append({"name": name, "subnetwork": sub, "azimuth_deg": az, "elevation_deg": el,
                    "matrix_world": Mw})
    return out


def evaluate_cameras(problem: Problem, cameras):
    """Exact observations and covariances of every target for cameras (fresh ray casts)."""
    s = problem.settings
    intr = problem.intrinsics
    K = intr.K()
    Mw = np.stack([c["matrix_world"] for c in cameras])
    P = np.stack([cam.projection_matrix(K, m) for m in Mw])
    C = Mw[:, :3, 3]
    mask, incidence, rays = vis.observe(P, C, problem.X, problem.n, intr.width, intr.height,
                                        s.max_incidence, problem.mesh.blocked, problem.offset,
                                        problem.target_faces)
    sigma = cov.sigma_incidence(np.where(mask, incidence, 0.0), scale=s.sigma_scale, **s.noise())
    G, w = cov.observation_terms(P, problem.X)
    terms = cov.model_terms(G, w, sigma, s.covariance)
    terms = np.where(mask[..., None], terms, 0.0)
    sums, counts = terms.sum(axis=1), mask.sum(axis=1)
    f1 = cov.criterion(sums, counts, s.covariance)
    return {"P": P, "K": K, "mask": mask, "incidence": incidence, "sigma": sigma, "sums": sums,
            "counts": counts, "f1": f1, "rays": rays}


def region_fitness(problem: Problem, f1):
    """Per-region capture and f1, and the global fitness, from exact per-target f1 (the rule of
    ``fitness.NetworkEvaluator``, with the capture fraction)."""
    R = problem.n_regions
    valid = ~problem.excluded
    fraction = problem.settings.capture_fraction
    regions = []
    for r in range(R):
        m = valid & (problem.target_region == r)
        nt = int(m.sum())
        ok = m & np.isfinite(f1)
        n_ok = int(ok.sum())
        captured = bool(nt and n_ok >= max(1, int(np.ceil(fraction * nt - 1e-9))))
        regions.append({"index": r, "n_targets": nt, "captured": captured,
                        "n_reconstructable": n_ok,
                        "f1": float(f1[ok].max()) if captured else None})
    required = [g for g in regions if g["n_targets"] > 0]
    captured = [g for g in required if g["captured"]]
    if required and len(captured) == len(required):
        glob = sum(g["n_reconstructable"] for g in captured) / max(g["f1"] for g in captured)
    else:
        glob = 1.0
    return regions, float(glob)


def build_report(problem: Problem, cameras, history=(), timing=None, units_to_mm=1000.0):
    """The report JSON of DESIGN 4 (a dict of plain Python values)."""
    s = problem.settings
    ev = evaluate_cameras(problem, cameras)
    intr = problem.intrinsics
    cams = []
    for i, c in enumerate(cameras):
        cams.append({"name": c["name"], "subnetwork": int(c["subnetwork"]),
                     "azimuth_deg": float(c["azimuth_deg"]), "elevation_deg": float(c["elevation_deg"]),
                     "location": [float(v) for v in c["matrix_world"][:3, 3]],
                     "matrix_world": np.asarray(c["matrix_world"]).tolist(),
                     "K": ev["K"].tolist(), "width": intr.width, "height": intr.height,
                     "P": ev["P"][i].tolist()})
    targets = []
    sig_total = []
    for t in range(len(problem.X)):
        obs_idx = np.nonzero(ev["mask"][t])[0]
        covm = None if problem.excluded[t] else cov.covariance_matrix(ev["sums"][t], len(obs_idx), s.covariance)
        entry = {"face": int(problem.target_faces[t]),
                 "position": problem.X[t].tolist(), "normal": problem.n[t].tolist(),
                 "region": int(problem.target_region[t]), "excluded": bool(problem.excluded[t]),
                 "observations": [{"camera": int(j), "incidence_deg": float(ev["incidence"][t, j]),
                                   "sigma_px": float(ev["sigma"][t, j])} for j in obs_idx],
                 "covariance": None if covm is None else covm.tolist()}
        if covm is not None:
            entry["sigma_total"] = float(np.sqrt(np.trace(covm)))
            entry["semi_axes"] = cov.ellipsoid_semi_axes(covm).tolist()
            sig_total.append(entry["sigma_total"])
        targets.append(entry)
    f1_exact = np.where(problem.excluded, np.inf, ev["f1"])
    regions, glob = region_fitness(problem, f1_exact)
    valid = ~problem.excluded
    n_recon = int(np.sum(np.isfinite(f1_exact) & valid))
    size = float(np.linalg.norm(problem.mesh.vertices.max(0) - problem.mesh.vertices.min(0)))
    st = np.array(sig_total) if sig_total else np.array([np.inf])
    # a valid target that is not reconstructable makes the worst sigma infinite (null in JSON)
    worst = float(st.max()) if n_recon == int(valid.sum()) else float("inf")
    rms = float(np.sqrt(np.mean(st ** 2)))
    summary = {"n_reconstructable": n_recon, "n_valid_targets": int(valid.sum()),
               "coverage": n_recon / max(int(valid.sum()), 1),
               "all_regions_captured": all(g["captured"] for g in regions if g["n_targets"]),
               "worst_sigma_total": worst, "rms_sigma_total": rms,
               "worst_sigma_total_mm": worst * units_to_mm, "rms_sigma_total_mm": rms * units_to_mm,
               "worst_sigma_reconstructed_mm": float(st.max() * units_to_mm),
               "mm_per_unit": units_to_mm,
               "worst_f1": float(np.max(f1_exact[valid])) if valid.any() else None,
               "relative_precision": float(size / worst) if np.isfinite(worst) else 0.0,
               "mean_rays_per_target": float(ev["counts"][valid].mean()) if valid.any() else 0.0,
               "rays_cast_for_report": int(ev["rays"])}
    mesh = problem.mesh
    return {
        "format": FORMAT, "version": 1,
        "settings": s.to_dict(),
        "object": {"name": mesh.name, "center": list(problem.sphere.center),
                   "sphere_radius": problem.sphere.radius, "n_faces": len(mesh.polygons),
                   "n_targets": int(len(problem.X)), "n_excluded": int(problem.excluded.sum()),
                   "n_regions": problem.n_regions, "regions_source": problem.regions_source,
                   "size": size},
        "cameras": cams,
        "targets": targets,
        "regions": regions,
        "fitness": {"global": glob, "criterion": "max_diagonal_covariance",
                    "covariance_model": s.covariance},
        "summary": summary,
        "visibility": {"grid_step_deg": s.grid_step, "directions": int(problem.database.visible.shape[0]),
                       "rays": int(problem.database.rays), "build_s": problem.database.build_s},
        "history": list(history),
        "timing": dict(timing or {}),
    }


def plan(mesh: MeshData, s: PlanSettings, seed_cameras=None, progress=None):
    """Prepare, optimise and report in one call (the headless path). ``seed_cameras``: camera
    entries (plan JSON) evaluated with method 'none' or seeding the optimiser; ``progress``:
    called with the engine after every generation, returning False cancels."""
    t0 = time.perf_counter()
    problem = prepare(mesh, s)
    t_vis = time.perf_counter() - t0
    history = []
    t1 = time.perf_counter()
    t_ref = 0.0                             # [engine branch]
    if s.method == "none":
        if not seed_cameras:
            raise PlanError("method 'none' needs cameras to evaluate (--cameras-from)")
        cameras = cameras_from_entries(problem, seed_cameras)
    else:
        seed_angles = None
        if seed_cameras:
            given = cameras_from_entries(problem, seed_cameras)
            seed_angles = [(c["azimuth_deg"], c["elevation_deg"]) for c in given]
        engine = make_engine(problem, seed_angles)
        engine.run(progress)
        history = engine.history
        network = engine.result()
        if s.refine:                        # [engine branch] refinement, timed on its own
            t2 = time.perf_counter()
            network = vis.run_steps(refine_mod.refine_steps(problem, network, s))
            t_ref = time.perf_counter() - t2
        cameras = cameras_from_network(problem, network)
    t_opt = time.perf_counter() - t1 - t_ref  # [engine branch] the engine alone
    report = build_report(problem, cameras, history,
                          {"visibility_s": t_vis, "optimise_s": t_opt, "refine_s": t_ref})
    report["timing"]["total_s"] = time.perf_counter() - t0
    return problem, report
