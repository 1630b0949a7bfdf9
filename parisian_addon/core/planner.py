"""The planning pipeline without Blender: prepare -> optimise -> report (docs/design.md,
"Pipeline").

The Blender layer turns a mesh object into a ``MeshData`` (world-space faces and a ray caster;
core/problem.py), ``prepare`` makes it a ``Problem``; ``PlanPipeline`` does the rest one slice
of work per ``step()``, so the command line (a loop), the UI (a timer), Evaluate and the tests
share one code path and one report builder.
"""
from __future__ import annotations

import dataclasses
import hashlib
import time

import numpy as np

from . import camera as cam
from . import covariance as cov
from . import feasibility as feas
from . import geometry
from . import visibility as vis
from . import refine as refine_stage
from .bundle import BUNDLE, BundleEvaluator
from . import engines
from . import exact
from . import exact_stage
from . import rigs
from . import shots as shot_list
from . import turntable
from .engines import Network
from .fitness import NetworkEvaluator
from .network_cameras import PlanError, cameras_from_entries, cameras_from_network
from .report import build_report
from .problem import MeshData, Problem
from .settings import PlanSettings
from .tagging import (automatic_regions_steps, both_sides, choose_targets, painted_regions,
                      sides_kept)

_DATABASE_CACHE: dict = {}


def _database_key(X, n, sphere, intr, s: PlanSettings, geometry_key=None, optics=None):
    h = hashlib.sha1(repr((geometry_key, optics if optics is not None and optics.active
                           else None)).encode())
    for a in (X, n):
        h.update(np.ascontiguousarray(a, np.float64).tobytes())
    h.update(repr((sphere, intr, s.max_incidence, s.grid_step, s.covariance, s.noise(),
                   s.sigma_scale)).encode())
    return h.hexdigest()


def prepare(mesh: MeshData, s: PlanSettings, mm_per_unit=1000.0) -> Problem:
    """Targets, regions, sphere and the (cached) visibility database for a mesh in a scene of
    ``mm_per_unit`` millimetres per unit (the lens needs it)."""
    return vis.run_steps(prepare_steps(mesh, s, mm_per_unit=mm_per_unit))


def prepare_steps(mesh: MeshData, s: PlanSettings, evaluator=True, mm_per_unit=1000.0):
    """``prepare`` as a generator: yields the fraction of the database built (then 1.0 between
    the later stages, so that a UI timer gets its slices), returns the ``Problem``. Bad input
    raises ``PlanError`` before the first yield. ``evaluator=False``: the regions and the
    feasibility section only (Tag Regions), ``Problem.evaluator`` None."""
    s.validate()
    if len(mesh.polygons) == 0:
        raise PlanError(f"mesh {mesh.name!r} has no faces")
    check = geometry.inspect(mesh.vertices, mesh.polygons, mesh.centroids, mesh.normals,
                             mesh.areas)
    if not check.usable.any():
        raise PlanError(f"mesh {mesh.name!r} has no usable face ({check.n_nonfinite} with "
                        f"non-finite vertices, {check.n_zero_area} of zero area)")
    if s.regions > int(check.usable.sum()):
        raise PlanError(f"{s.regions} regions asked for, but the mesh has only "
                        f"{int(check.usable.sum())} usable faces")
    normals = -mesh.normals if check.flipped else mesh.normals
    V = mesh.vertices[np.isfinite(mesh.vertices).all(axis=1)]
    lo, hi = V.min(0), V.max(0)
    center = np.asarray(s.center if s.center is not None else 0.5 * (lo + hi), float)
    intr = s.intrinsics()
    bound = float(np.max(np.linalg.norm(V - center, axis=1)))
    radius = s.radius if s.radius is not None else cam.default_radius(
        V, center, intr, s.frame_margin, (s.elevation_min, s.elevation_max))
    if radius <= bound:
        raise PlanError(f"sphere radius {radius:g} is inside the object (it reaches {bound:g} "
                        f"from the centre)")
    sphere = cam.ViewingSphere(tuple(center), float(radius), s.elevation_min, s.elevation_max)
    target_faces, X, n = choose_targets(mesh, check, normals, s)
    offset = 1e-5 * max(float(np.linalg.norm(hi - lo)), 1e-9)
    grid = vis.DirectionGrid(s.grid_step, s.elevation_min, s.elevation_max)
    # an open mesh has two surfaces (a wall's inside and outside): each side its own target,
    # seen from its own side only; a closed one with mixed windings keeps two-sided
    # observations, which the parity of crossings restricts to its outside (``enclosure``)
    split = check.two_sided and not check.closed_mod2
    sides_dropped = 0
    if split:
        target_faces, X, n, point = both_sides(target_faces, X, n,
                                               sphere.positions(*grid.angles()), s.max_incidence)
    two_sided = check.two_sided and not split
    optics = s.optics(mm_per_unit, center)
    key = _database_key(X, n, sphere, intr, s, (mesh.geometry_key, two_sided), optics)
    db = _DATABASE_CACHE.get(key)
    if db is None:
        # rays leaving a target on a plane that supports all the blocking geometry are not cast;
        # vertices up to a tenth of the offset over that plane still count as behind it, which
        # leaves the rest of the offset for the ray caster's single floats (relative to the
        # object's centre: about 1e-7 of its size)
        free = None if mesh.blocker_vertices is None else vis.free_sides(
            X, n, mesh.blocker_vertices, 0.1 * offset)
        # a closed object blocks the rays leaving the other side of a free one (parity; the
        # cameras are outside the ball of radius ``bound``)
        enclosure = (center, bound) if free is not None and check.closed_mod2 else None
        # the bundle criterion reads only visibility and incidence: the database keeps ML terms
        model = cov.ML if s.covariance == BUNDLE else s.covariance
        db = yield from vis.build_database_steps(grid, sphere, intr, X, n, s.max_incidence,
                                                 mesh.blocked, offset, model, s.noise(),
                                                 s.sigma_scale, target_faces=target_faces,
                                                 two_sided=two_sided, free=free,
                                                 enclosure=enclosure, optics=optics)
        _DATABASE_CACHE.clear()  # keep only the latest: the tables can be large
        _DATABASE_CACHE[key] = db
    yield 1.0   # the regions and the evaluator below take a slice of their own (UI timers)
    excluded = ~feas.spread_enough(db.visible, feas.direction_vectors(grid),
                                   s.min_camera_spacing_deg)
    if split:   # the better-seen side of each point, and the other where a network can see it
        keep = sides_kept(point, db.visible.sum(axis=0), excluded)
        sides_dropped = len(point) - len(keep)
        sub = (key, hashlib.sha1(keep.tobytes()).hexdigest())   # cached beside the full one
        if sub not in _DATABASE_CACHE:
            _DATABASE_CACHE[sub] = db.columns(keep)
        db, X, n, target_faces = _DATABASE_CACHE[sub], X[keep], n[keep], target_faces[keep]
        excluded = excluded[keep]
    greedy = feas.greedy_sequence(db.visible[:, ~excluded], s, grid)
    face_region = painted_regions(mesh, s)
    if face_region is not None:
        source, target_region = "attribute", face_region[target_faces]
    else:
        source = "automatic"
        face_region, target_region = yield from automatic_regions_steps(
            mesh, s, db, target_faces, X, n, excluded, greedy)
        yield 1.0
    keep = ~excluded
    network_evaluator = None
    if evaluator:
        network_evaluator = NetworkEvaluator(db.terms, db.visible, target_region[keep], s.regions,
                                             db.model, db.term_scale, s.capture_fraction,
                                             columns=np.nonzero(keep)[0], steps=True)
        for _ in network_evaluator.fill_steps():
            yield 1.0
    problem = Problem(mesh, s, face_region, target_faces, X, n, target_region, excluded, sphere,
                      intr, db, network_evaluator, offset, source, check,
                      sides_split=split, sides_dropped=sides_dropped,
                      greedy_directions=greedy, free_sides=db.free_sides,
                      enclosure=db.enclosure, optics=optics)
    yield 1.0
    if s.covariance == BUNDLE and evaluator:
        problem.surrogate = network_evaluator   # ML terms: the database keeps them for it
        problem.evaluator = BundleEvaluator.from_problem(problem, s.self_calibration)
    for ev in (problem.evaluator, problem.surrogate):   # automatic regions rank after coverage
        if ev is not None:
            ev.coverage_first = problem.regions_automatic
            if isinstance(ev, NetworkEvaluator) and s.sigma_max > 0:   # the spec ranks first
                ev.spec2 = (s.sigma_max / float(mm_per_unit)) ** 2
    problem.exclusion_reasons = feas.exclusion_reasons(problem)
    problem.feasibility = feas.analyse(problem)
    problem.leftover_region = problem.feasibility["leftover_region"]
    return problem


def search_problem(problem: Problem) -> Problem:
    """The problem the engine and the refinement search on: ``problem`` itself, or with the
    bundle criterion and ``bundle_search`` "surrogate" the same problem on the fixed-pose ML
    criterion (``surrogate``: additive over cameras, its covariance never larger than the bundle
    one); the report is built from ``problem``."""
    if not problem.searches_surrogate:
        return problem
    return dataclasses.replace(problem, evaluator=problem.surrogate,
                               settings=dataclasses.replace(problem.settings, covariance=cov.ML))


def make_engine(problem: Problem, seed_angles=None):
    """The engine of a plan, on ``search_problem`` (the bundle criterion searched directly gets
    the paper's procedure: engines.build); the greedy method's engine evaluates
    ``greedy_start``."""
    search = search_problem(problem)
    s = search.settings
    if s.method == "greedy":    # the network is the feasibility step's, whatever was given
        start = greedy_start(problem)
        if not start:
            raise PlanError(f"no network of {s.cameras} cameras keeps the minimum spacing of "
                            f"{s.min_camera_spacing_deg:g} degrees in the elevation band: "
                            f"lower the spacing or use fewer cameras")
        seed_angles = list(zip(start[0].azimuth_deg, start[0].elevation_deg))
    return engines.build(s.method, search.evaluator, search.database.grid, s.engine_settings(),
                         seed_angles)


def greedy_start(problem: Problem, directions=None):
    """[the feasibility step's greedy network of M cameras as a ``Network``]: a start of the
    refinement beside the engine's, for every method, so a refined plan captures at least the
    regions that network captures together. A greedy network that stops before M cameras
    (every target seen twice, or no allowed direction adds one) is completed by
    ``feasibility.padded``; [] if even that cannot place M cameras. ``directions``: other grid
    directions to complete instead (the fewest cameras of --cameras auto)."""
    s = problem.settings
    grid = problem.database.grid
    start = problem.greedy_directions[:s.cameras] if directions is None else directions
    dirs = feas.padded(list(start), feas.direction_vectors(grid), s.cameras,
                       feas.network_spacing(s, grid))
    if len(dirs) != s.cameras:
        return []
    az, el = grid.angles()
    return [Network(az[dirs], el[dirs], np.arange(s.cameras) // s.subnet_size, 0.0)]


# ---------------------------------------------------------------- the steppable pipeline

class PlanPipeline:
    """One plan, a slice of work per ``step()``: ``prepare`` (the visibility database, a chunk of
    directions per step), ``optimise`` (one generation per step; skipped by method "none", which
    evaluates ``seed_cameras``), ``refine`` (``refine.refine_steps``: a grid climb and an exact
    polish, one camera trial per step; with the ``refine`` setting, not for the bundle
    criterion searched directly, whose terms do not add up per camera), ``report`` (the exact
    report). Engine and refinement run on ``search_problem``. ``seed_cameras``: camera entries
    of a plan JSON, evaluated with method "none" or seeding the optimiser; ``mm_per_unit``:
    millimetres per scene unit. ``cancel()`` keeps the best network so far and reports it.
    Bad input raises ``PlanError`` (or ValueError) from the constructor or the first step."""

    def __init__(self, mesh: MeshData, settings: PlanSettings, seed_cameras=None,
                 mm_per_unit=1000.0, candidates=None):
        settings.validate()
        # a rig evaluates its routine (the turntable's rings, every candidate) with method none
        if settings.method == "none" and not seed_cameras and settings.rig == "sphere":
            raise PlanError("method 'none' needs cameras to evaluate (--cameras-from)")
        self.settings = settings
        self.seed_cameras = seed_cameras
        self.mm_per_unit = float(mm_per_unit)
        self.phase = "prepare"
        self.db_fraction = 0.0
        self.problem = None
        self.engine = None
        self.cameras = None          # camera dicts once chosen (method none: at once)
        self.report = None
        self.cancelled = False
        self.timing = {"visibility_s": 0.0, "optimise_s": 0.0, "refine_s": 0.0}
        self.notes = []              # what the run decided for the user (in the report)
        self._refine = None
        self.refine_fraction = 0.0
        self.network = None          # the engine's best network, refined once refined
        self.mesh = mesh
        self.count_result = None     # --cameras auto: the exact count (``exact.ExactResult``)
        self.exact_result = None     # the exact stage's solve at M, None where it did not run
        self.choice = None           # the networks the exact stage compared (``_choose``)
        self.pareto = None           # the non-dominated ones (report ``pareto``)
        self.regions_result = None   # painted regions missed: the most capturable, solved
        self._stage = None           # the count's or the exact stage's generator
        self._solve = None           # the exact solve, running in HiGHS's thread meanwhile
        self._count_proof = None     # the count a "use more cameras" fix quotes, meanwhile
        self.candidates = candidates  # the candidates rig's pose entries (None: the file)
        self.rig_info = None         # the rig's report section (core/rigs.py), None: sphere
        self.rig_fraction = 0.0
        self._steps = prepare_steps(mesh, settings, mm_per_unit=self.mm_per_unit)

    @property
    def done(self):
        return self.phase == "done"

    @property
    def generation(self):
        return self.engine.generation if self.engine is not None else 0

    @property
    def total_generations(self):
        return self.engine.total_generations if self.engine is not None else self.settings.generations

    @property
    def history(self):
        return self.engine.history if self.engine is not None else []

    @property
    def progress(self):
        """Fraction of the work done: the database 30 %, the generations 60 %, refinement 10 %."""
        if self.phase == "prepare":
            return 0.3 * self.db_fraction
        if self.phase == "optimise":
            return 0.3 + 0.6 * self.generation / max(self.total_generations, 1)
        if self.phase == "refine":
            return 0.9 + 0.05 * self.refine_fraction
        if self.phase == "exact":
            return 0.95
        if self.phase == "rig":
            return 0.3 + 0.65 * self.rig_fraction
        return 0.3 if self.phase == "count" else 1.0

    def best_network(self) -> Network | None:
        return self.engine.result() if self.engine is not None else None

    def step(self) -> bool:
        """Do one slice of work; False once the report is built."""
        t0 = time.perf_counter()
        if self.phase == "prepare":
            try:
                self.db_fraction = next(self._steps)
            except StopIteration as stop:
                self.problem = stop.value
                self._start_optimise()
            self.timing["visibility_s"] += time.perf_counter() - t0
        elif self.phase == "optimise":
            if not self.engine.step():
                self._start_refine()
            self.timing["optimise_s"] += time.perf_counter() - t0
        elif self.phase == "refine":
            try:
                self.refine_fraction = next(self._refine)
            except StopIteration as stop:
                self.network = stop.value
                self._start_exact()
            self.timing["refine_s"] += time.perf_counter() - t0
        elif self.phase in ("count", "exact"):
            phase = self.phase
            try:
                next(self._stage)
            except StopIteration as stop:
                (self._counted if phase == "count" else self._choose)(*stop.value)
            key = f"{phase}_s"
            self.timing[key] = self.timing.get(key, 0.0) + time.perf_counter() - t0
        elif self.phase == "rig":   # a rig's plan (core/rigs.py), timed as the optimiser
            try:
                self.rig_fraction = next(self._stage)
            except StopIteration as stop:
                self.cameras, self.rig_info = stop.value
                self.phase = "report"
            self.timing["optimise_s"] += time.perf_counter() - t0
        elif self.phase == "report":
            self._build_report()
        return not self.done

    def _start_optimise(self):
        s = self.settings
        if rigs.uses_rig(s):    # the turntable, the candidates, a band of shells
            entries = self.candidates
            if s.rig == "candidates" and entries is None:
                entries = rigs.read_candidates(s.candidates)
            evaluate = self.seed_cameras if s.method == "none" else None
            self._stage = (turntable.plan_steps(self.problem, evaluate, self.mm_per_unit)
                           if s.rig == "turntable" else
                           rigs.plan_steps(self.problem, entries, evaluate, self.mm_per_unit))
            self.phase = "rig"
            return
        if s.method == "none":
            self.cameras = cameras_from_entries(self.problem, self.seed_cameras)
            self.phase = "report"
            return
        if s.cameras_auto and self.count_result is None:
            if exact.available():
                self._stage = exact_stage.count_cameras_steps(self.problem)
                self.phase = "count"
                return
            self.notes.append(f"--cameras auto needs highspy, which cannot be imported: "
                              f"planned with {s.cameras} cameras")
        seed_angles = None
        if self.seed_cameras and s.method == "greedy":
            self.notes.append("the greedy method starts from the feasibility step's network: "
                              "the given cameras were not used")
        elif self.seed_cameras:
            given = cameras_from_entries(self.problem, self.seed_cameras)
            seed_angles = [(c["azimuth_deg"], c["elevation_deg"]) for c in given]
        self.engine = make_engine(self.problem, seed_angles)
        if s.exact and exact.available():   # solved while the engine and refinement run
            # warm start: the fewest cameras of --cameras auto completed to M, else the greedy
            greedy = self._auto_start() or greedy_start(self.problem)
            self._solve = exact_stage.started(exact_stage.coverage_steps(
                search_problem(self.problem), greedy[0] if greedy else None))
            if exact_stage.wants_more_cameras(self.problem.feasibility):   # the fix's count
                self._count_proof = exact_stage.started(
                    exact_stage.count_cameras_steps(self.problem, 1.0, most_reachable=False))
        if self.problem.searches_surrogate:
            self.notes.append("the bundle criterion does not add up over cameras: the network "
                              "was searched on the fixed-pose ML criterion (whose covariance is "
                              "never larger), with the engine and the refinement; the report "
                              "gives the bundle covariances of that network")
        elif s.method == "parisian" and s.parisian_variant == "improved" and s.covariance == BUNDLE:
            self.notes.append("the improved Parisian variant adds per-camera terms, which the "
                              "bundle criterion has not: the paper's procedure was run; with "
                              "this criterion it ends far below the canonical GA (about 8 % of "
                              "its fitness at M 9, docs/design.md): --method canonical plans "
                              "better")
        self.phase = "optimise"

    def _auto_start(self):
        """[--cameras auto: the count's network completed to M as a ``Network``], or []."""
        if self.count_result is None or not self.count_result.directions:
            return []
        return greedy_start(self.problem, self.count_result.directions)

    def _counted(self, result, cameras):
        """--cameras auto: plan at the count found (the database is cached: a fresh prepare at
        the new M re-tags the regions and the feasibility step for it)."""
        s = self.settings
        self.count_result = result
        if cameras is None:
            share = ("every reconstructable target" if s.coverage_min >= 1 else
                     f"{100 * s.coverage_min:g}% of the reconstructable targets")
            if result.status == "Infeasible":
                raise PlanError(f"no network keeping the minimum spacing of "
                                f"{s.min_camera_spacing_deg:g} degrees reconstructs {share} "
                                f"(proven): lower --coverage-min or --min-spacing")
            raise PlanError(f"--cameras auto found no network that reconstructs {share} within "
                            f"the exact time limit ({s.exact_time_limit_s:g} s): raise "
                            f"--exact-time-limit or give --cameras")
        self.notes.append(exact_stage.count_note(result, cameras, s.coverage_min,
                                                 int((~self.problem.excluded).sum())))
        self.settings = dataclasses.replace(
            s, cameras=cameras, population=max(s.population, cameras // s.subnet_size))
        self._steps = prepare_steps(self.mesh, self.settings, mm_per_unit=self.mm_per_unit)
        self.phase = "prepare"

    def _start_exact(self):
        """The exact stage after the refinement (``exact_stage``), or the report."""
        self.phase = "report"
        s = self.settings
        if not s.exact:
            return
        if self._solve is None:
            self.notes.append("the exact stage needs highspy, which cannot be imported: the plan "
                              "ran without it (summary.optimality gives the Lagrangian bound)")
            return
        self._stage = self._exact_steps()
        self.phase = "exact"

    def _exact_steps(self):
        """``exact_stage.exact_steps`` on this plan, beside the greedy network and the ring;
        returns (candidates,) for ``_choose``."""
        search = search_problem(self.problem)
        ring = engines.build("ring", search.evaluator, search.database.grid,
                             search.settings.engine_settings()).run()
        others = ([("greedy", net) for net in greedy_start(self.problem)] +
                  [("fewest cameras", net) for net in self._auto_start()] + [("ring", ring)])
        out = yield from exact_stage.exact_steps(
            self.problem, search, self.network, self.mm_per_unit,
            self.settings.refine and search.settings.covariance != BUNDLE, self._solve, others,
            self._count_proof)
        self.exact_result, self.regions_result = out.coverage, out.regions
        return (out.candidates,)

    def _choose(self, candidates):
        """Keep the best candidate (``exact_stage.choose``)."""
        best, self.choice = exact_stage.choose(candidates)
        self.network = candidates[best][1]
        self.pareto = exact_stage.pareto(candidates, candidates[best][0])
        if best:
            self.notes.append(f"the {candidates[best][0]} network measures more than the "
                              f"refined one (exact stage): it is the plan")
        self.phase = "report"

    def _start_refine(self):
        self.network = self.engine.result()
        if not self.settings.refine:
            self._start_exact()
            return
        search = search_problem(self.problem)
        if search.settings.covariance == BUNDLE:
            self.notes.append("no refinement with the bundle criterion (its terms do not add "
                              "up per camera)")
            self._start_exact()
            return
        greedy = [] if self.settings.method == "greedy" else greedy_start(self.problem)
        self._refine = refine_stage.refine_steps(search, self.network, self.settings,
                                                 candidates=self.engine.candidates() + greedy)
        self.phase = "refine"

    def _build_report(self):
        if self.cameras is None:
            self.cameras = cameras_from_network(self.problem,
                                                self.network or self.engine.result())
        t0 = time.perf_counter()
        report = build_report(self.problem, self.cameras, self.history, dict(self.timing),
                              mm_per_unit=self.mm_per_unit)
        report["timing"]["report_s"] = time.perf_counter() - t0
        report["timing"]["total_s"] = sum(report["timing"].values())
        report["cancelled"] = self.cancelled
        report["notes"] = list(self.notes)
        # what the setting islands (0: automatic) came to: None where no Parisian engine ran
        report["settings"]["islands_in_use"] = (
            len(self.engine.islands) if isinstance(self.engine, engines.Islands)
            else 1 if isinstance(self.engine, engines.ParisianEngine) else None)
        # what the elite step (-1: automatic) came to in the improved engine, degrees
        improved = isinstance(self.engine, (engines.Islands, engines.ParisianEngine)) \
            and not self.engine.settings.paper
        report["settings"]["elite_step_in_use"] = (
            self.engine.settings.elite_step_in_use if improved else None)
        summary = report["summary"]
        if self.engine is not None:   # a plan (Evaluate has no search to bound)
            summary["optimality"] = exact_stage.optimality(self.problem, self.exact_result,
                                                           summary["n_reconstructable"])
        if self.choice is not None:
            summary["optimality"]["networks_compared"] = self.choice
        summary["cameras_lower_bound"] = (self.count_result.bound if self.count_result
                                          is not None else None)
        if self.pareto is not None:
            report["pareto"] = self.pareto
        if self.regions_result is not None:
            summary["optimality"]["painted_regions"] = exact_stage.regions_summary(
                self.regions_result, summary["regions_captured"], summary["regions_required"])
        if self.count_result is not None:
            summary["cameras_auto"] = {"coverage_min": self.settings.coverage_min,
                                       **self.count_result.to_dict()}
        if self.rig_info is not None:   # the rig's section and its bound (core/rigs.py)
            report["rig"] = self.rig_info
            bound = (self.rig_info.get("feasibility") or {}).get("coverage_bound")
            if bound and self.settings.method != "none":
                ub = min(bound["targets"], self.rig_info.get("upper_bound") or bound["targets"])
                n_valid = summary["n_valid_targets"]
                gap = max(0, ub - summary["n_reconstructable"])
                summary["optimality"] = {
                    "cameras": len(self.cameras), "upper_bound": int(ub),
                    "bound_source": "milp" if ub == self.rig_info.get("upper_bound")
                    else "lagrangian", "reconstructed": summary["n_reconstructable"],
                    "gap_targets": int(gap), "gap": gap / n_valid if n_valid else 0.0,
                    "proven_optimal": summary["n_reconstructable"] >= ub,
                    "solver": self.rig_info.get("solver"),
                    "note": f"the bound holds for {len(self.cameras)} of the rig's poses"}
        report["shots"] = shot_list.shots(report, self.cameras, self.rig_info)
        self.report = report
        self.phase = "done"
        self._steps.close()
        self._close_stages()

    def _close_stages(self):
        """Close the refinement, the count or exact stage and the exact solve (cancelled)."""
        for stage in (self._refine, self._stage, self._solve, self._count_proof):
            if stage is not None:
                stage.close()

    def can_keep_result(self):
        """True when a cancel now would still give a network (after the first generation)."""
        return self.cameras is not None or self.best_network() is not None

    def cancel(self):
        """Stop the search: report the best network so far (``report`` is then set) and return
        True, or return False when there is none yet (before the first generation)."""
        if self.done:
            return True
        self._steps.close()
        if self.phase == "refine":   # the engine's network, unrefined
            self._refine.close()
            self.network = self.engine.result()
            self.notes.append("cancelled during refinement: the engine's network, unrefined")
        if self.phase in ("count", "exact"):   # the refined network (exact), or nothing (count)
            self._close_stages()
            self.exact_result = None
            if self.phase == "exact":
                self.notes.append("cancelled during the exact stage: the refined network")
        if not self.can_keep_result():
            self._close_stages()
            self.phase = "done"
            return False
        self.cancelled = True
        self._build_report()
        return True

    def close(self):
        """Release the database build and the exact solve (an aborted plan)."""
        self._steps.close()
        self._close_stages()
        if not self.done:
            self.phase = "done"

    def run(self, callback=None):
        """Run to the end (the headless path); ``callback(pipeline)`` after every step, returning
        False cancels. Returns the report (None when cancelled before the first generation)."""
        while self.step():
            if callback is not None and callback(self) is False:
                self.cancel()
                break
        return self.report


def plan(mesh: MeshData, s: PlanSettings, seed_cameras=None, progress=None, mm_per_unit=1000.0,
         candidates=None):
    """Prepare, optimise and report in one call; returns (problem, report). ``progress``: called
    with the pipeline after every step, returning False cancels; ``candidates``: the candidates
    rig's pose entries (default: read from the ``candidates`` setting's file)."""
    pipeline = PlanPipeline(mesh, s, seed_cameras, mm_per_unit, candidates)
    pipeline.run(progress)
    return pipeline.problem, pipeline.report
