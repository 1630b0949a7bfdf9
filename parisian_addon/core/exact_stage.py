"""The plan's exact stage, its camera count and the choice of its network (docs/design.md,
"The exact stage" and "What the plan keeps").

``count_cameras_steps`` finds the fewest cameras for ``--cameras auto``; ``coverage_steps``
solves the grid problem at M from the refined network; ``measure`` evaluates a network the way
the report does (fresh ray casts) and ``choice_key`` ranks networks by what the user measures;
``optimality`` states the proven bound. Plain numpy and ``exact`` (HiGHS); no Blender.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import exact
from . import feasibility as feas
from .engines import Network
from .refine import refine_steps
from .report import evaluate_cameras, region_fitness


def grid_problem(problem):
    """The grid problem of a ``planner.Problem``: (visible (D, T') over the valid targets,
    direction vectors (D, 3), the networks' minimum spacing in degrees)."""
    db = problem.database
    return (db.visible[:, ~problem.excluded], feas.direction_vectors(db.grid),
            float(problem.settings.min_camera_spacing_deg))


def network_on_grid(problem, directions, subnet_size):
    """A ``Network`` at grid direction indices: subnetworks of ``subnet_size`` neighbours in
    azimuth order (the solver does not divide the network; the report's collections need it)."""
    az, el = problem.database.grid.angles()
    order = sorted(directions, key=lambda d: (az[d], el[d]))
    return Network(az[order].astype(float), el[order].astype(float),
                   np.arange(len(order)) // subnet_size, 0.0)


def snapped(problem, network):
    """The distinct grid direction indices nearest to a network's cameras."""
    grid = problem.database.grid
    idx = grid.nearest(np.asarray(network.azimuth_deg, float),
                       np.asarray(network.elevation_deg, float))
    return sorted(set(int(d) for d in idx))


def coverage_steps(problem, network):
    """The exact stage's solve at M, warm-started from ``network`` snapped to the grid (or
    none): a generator (``exact.max_coverage_steps``) returning (``ExactResult``, the solver's
    ``Network`` or None). The solve runs in HiGHS's own thread: the plan starts it before the
    engine (``started``) and collects it after the refinement."""
    s = problem.settings
    V, dirs, spacing = grid_problem(problem)
    start = snapped(problem, network) if network is not None else None
    result = yield from exact.max_coverage_steps(V, s.cameras, dirs, spacing,
                                                 s.exact_time_limit_s, start)
    net = network_on_grid(problem, result.directions, s.subnet_size) \
        if len(result.directions) == s.cameras else None
    return result, net


def started(steps):
    """A solve generator advanced to its first yield (the model built, the solver started), or
    one that returns the result at once when the solve ended before it."""
    try:
        next(steps)
    except StopIteration as stop:
        return _finished(stop.value)
    return steps


def _finished(value):
    """A generator that yields nothing and returns ``value``."""
    return value
    yield  # noqa: unreachable: makes this a generator


def count_cameras_steps(problem, share=None, most_reachable=True):
    """``--cameras auto``: the fewest spaced grid directions reconstructing every valid target
    (or ``share``, default ``coverage_min``, of them), warm-started from the feasibility step's
    greedy network. Where no spaced network reconstructs every valid target (the spacing keeps
    some of them apart), "every" means the most that any spaced network reconstructs, solved
    first (``max_coverage`` with any number of cameras; its share is then the goal; not with
    ``most_reachable`` False: the count of a fix, which must fit the plan's budget). A
    generator returning (``ExactResult``, M: that count rounded up to a multiple of N, at least
    N; None when no spaced network reaches the goal); the result's ``reachable`` is the goal in
    targets."""
    s = problem.settings
    V, dirs, spacing = grid_problem(problem)
    greedy = problem.greedy_directions
    start = greedy if exact.keeps_spacing(greedy, dirs, spacing) else None
    share = s.coverage_min if share is None else share
    result = yield from exact.min_cameras_steps(V, dirs, spacing, share, s.exact_time_limit_s,
                                                start)
    result.reachable = int(math.ceil(share * V.shape[1] - 1e-9))
    if most_reachable and not result.feasible and share >= 1 and \
            result.status == "Infeasible" and V.shape[1]:
        most = yield from exact.max_coverage_steps(V, None, dirs, spacing, s.exact_time_limit_s,
                                                   start)
        if most.feasible and most.value:
            result = yield from exact.min_cameras_steps(V, dirs, spacing,
                                                        most.value / V.shape[1],
                                                        s.exact_time_limit_s, most.directions)
            result.reachable = most.value
            result.reachable_proven = most.optimal
    if result.feasible and not result.directions:
        # stopped by the time limit before any network (a loaded machine): the shortest start
        # of the greedy sequence that reaches the goal, unproven, never an empty count
        prefix = _greedy_prefix(V, start, result.reachable)
        if prefix is None:
            return dataclasses.replace(result, feasible=False), None
        result = dataclasses.replace(result, directions=sorted(prefix), value=len(prefix),
                                     optimal=False, status=f"{result.status}: no network "
                                     f"found, the greedy network's count")
    if not result.feasible:
        return result, None
    n = s.subnet_size
    return result, max(n, int(math.ceil(result.value / n)) * n)


def _greedy_prefix(visible, sequence, need):
    """The shortest start of the spaced greedy ``sequence`` (direction indices, or None) whose
    directions see ``need`` targets of ``visible`` (D, T) twice, or None."""
    if sequence is None:
        return None
    counts = np.zeros(visible.shape[1], np.int64)
    for k, d in enumerate(sequence, 1):
        counts += visible[d]
        if int((counts >= 2).sum()) >= need:
            return list(sequence[:k])
    return None


def _goal_text(result, n_valid, coverage_min):
    """What a count reaches, in words: every valid target, a share, or the most reachable."""
    if coverage_min < 1:
        return f"{100 * coverage_min:g}% of the reconstructable targets"
    if result.reachable is not None and result.reachable < n_valid:
        proof = "proven the most" if result.reachable_proven else "the most found"
        return (f"the {result.reachable} of the {n_valid} reconstructable targets that a spaced "
                f"network can reconstruct together ({proof})")
    return "every reconstructable target"


def count_note(result, cameras, coverage_min, n_valid):
    """The report's note on a ``--cameras auto`` count."""
    proof = "proven the fewest" if result.optimal else f"at least {result.bound} needed"
    return (f"--cameras auto: {result.value} grid cameras reconstruct "
            f"{_goal_text(result, n_valid, coverage_min)} ({proof}); planned with {cameras} "
            f"(a multiple of N)")


def wants_more_cameras(feasibility):
    """True when the feasibility step suggests more cameras (a greedy count, not proven)."""
    return any(g.get("setting") == "cameras" for g in feasibility["suggestions"])


def prove_camera_suggestions(feasibility, result, cameras, settings, n_valid):
    """Replace the feasibility step's "use more cameras" suggestion (a greedy count) by the
    exact one: ``result`` of ``count_cameras_steps(problem, 1.0)`` and ``cameras`` its count
    rounded up to a multiple of N (None: the solve found no network). The greedy text is kept
    where the solve found no network; the suggestion goes where M is enough already."""
    if cameras is not None and cameras <= settings.cameras:   # enough already: no fix
        feasibility["suggestions"][:] = [g for g in feasibility["suggestions"]
                                         if g.get("setting") != "cameras"]
    for g in feasibility["suggestions"]:
        if g.get("setting") != "cameras":
            continue
        if cameras is None and result.status == "Infeasible":
            g.update(text=f"no number of cameras keeping the minimum spacing of "
                          f"{settings.min_camera_spacing_deg:g} degrees reconstructs every "
                          f"reconstructable target (proven): --cameras auto plans the fewest "
                          f"for the most that a spaced network can reconstruct", value=None,
                     proven=True)
            del g["setting"]
            continue
        if cameras is None:
            continue
        least = result.value if result.optimal else result.bound
        proof = (f"{result.value} cameras do it, proven the fewest" if result.optimal else
                 f"{result.value} cameras do it, at least {least} are needed (proven)")
        g.update(text=f"use more cameras: {cameras} reconstruct "
                      f"{_goal_text(result, n_valid, 1.0)} ({proof}; a multiple of N = "
                      f"{settings.subnet_size}; {settings.cameras} now)", value=cameras,
                 proven=True, cameras_lower_bound=least)


@dataclass
class Measures:
    """What the user measures with a network (exact, as the report): ``reconstructed`` valid
    targets seen by two cameras, ``within_spec`` those with sigma (sqrt trace, mm) at most the
    spec (all reconstructed ones without a spec), ``worst_f1`` the paper's criterion over the
    reconstructed targets (scene units^2, inf when none), ``regions_captured`` painted regions
    captured (0 with automatic regions); ``worst_sigma_mm``, ``p95_sigma_mm`` over the
    reconstructed targets (None when none)."""

    reconstructed: int
    within_spec: int
    worst_f1: float
    regions_captured: int
    worst_sigma_mm: float | None = None
    p95_sigma_mm: float | None = None
    missed_regions: tuple = ()     # painted regions with targets that it does not capture


def measure(problem, network, mm_per_unit):
    """``Measures`` of a network, from fresh ray casts (``report.evaluate_cameras``)."""
    s = problem.settings
    Mw, _ = problem.sphere.cameras(network.azimuth_deg, network.elevation_deg,
                                   problem.intrinsics.K())
    ev = evaluate_cameras(problem, [{"matrix_world": m} for m in Mw])
    valid = ~problem.excluded
    f1 = np.where(valid, ev["f1"], np.inf)
    ok = np.isfinite(f1)
    Q = ev["covariances"]
    with np.errstate(invalid="ignore"):
        sigma_mm = np.sqrt(np.trace(np.nan_to_num(Q, nan=np.inf), axis1=1, axis2=2)) * mm_per_unit
    within = ok & (sigma_mm <= s.sigma_max) if s.sigma_max > 0 else ok
    painted, missed = 0, ()
    if problem.regions_painted:
        regions = region_fitness(problem, f1)[0]
        painted = sum(g["captured"] for g in regions)
        missed = tuple(g["index"] for g in regions if g["n_targets"] and not g["captured"])
    sig = sigma_mm[ok]
    return Measures(int(ok.sum()), int(within.sum()), float(f1[ok].max()) if ok.any()
                    else math.inf, painted, float(sig.max()) if len(sig) else None,
                    float(np.percentile(sig, 95)) if len(sig) else None, missed)


def choice_key(m: Measures):
    """The order of networks (larger is better): painted regions captured (the user's hard
    requirements), then targets within the spec, then targets reconstructed, then the worst
    target's precision (docs/design.md, "What the plan keeps")."""
    return (m.regions_captured, m.within_spec, m.reconstructed, -m.worst_f1)


@dataclass
class StageResult:
    """What the exact stage leaves for the report: ``candidates`` (name, Network, Measures),
    the refined network first; ``coverage`` the solve at M (``ExactResult``) or None;
    ``regions`` the painted-regions solve (``ExactResult``) or None."""

    candidates: list
    coverage: exact.ExactResult | None = None
    regions: exact.ExactResult | None = None


def exact_steps(problem, search, refined, mm_per_unit, polish, solve, others=(), count=None):
    """The exact stage of a plan, after the refinement (docs/design.md, "The exact stage"):

    - ``solve`` (``started(coverage_steps(search, ...))``, running since the engine started) is
      collected unless the ``refined`` network already reconstructs every valid target (then it
      is cancelled); the solver's network, and with ``polish`` that network refined
      (``refine.refine_steps``), become candidates beside the refined one and ``others``
      ((name, Network): known networks such as the greedy one and the ring);
    - painted regions that the best candidate misses: the most regions a network can capture at
      M, solved (``exact.max_regions_steps``); its network is a candidate too;
    - a "use more cameras" fix of the feasibility step gets the exact count
      (``prove_camera_suggestions``): ``count``, ``started(count_cameras_steps(problem, 1.0))``
      running since the engine started too, or solved here.

    A generator returning a ``StageResult``."""
    out = StageResult([("refined", refined, measure(problem, refined, mm_per_unit))])
    for name, net in others:
        yield 0.0
        out.candidates.append((name, net, measure(problem, net, mm_per_unit)))
    if out.candidates[0][2].reconstructed >= int((~problem.excluded).sum()):
        solve.close()
    else:
        out.coverage, solver = yield from solve
        if solver is not None:
            nets = [("exact", solver)]
            if polish:
                nets.append(("exact, refined", (yield from refine_steps(
                    search, solver, search.settings, candidates=[solver]))))
            for name, net in nets:
                out.candidates.append((name, net, measure(problem, net, mm_per_unit)))
                yield 1.0
    best = out.candidates[choose(out.candidates)[0]]
    if best[2].missed_regions:
        out.regions, net = yield from regions_steps(problem, best[1])
        if net is not None:
            out.candidates.append(("exact regions", net, measure(problem, net, mm_per_unit)))
    if wants_more_cameras(problem.feasibility):
        result, cameras = yield from (count or count_cameras_steps(problem, 1.0, False))
        prove_camera_suggestions(problem.feasibility, result, cameras, problem.settings,
                                 int((~problem.excluded).sum()))
    return out


def regions_steps(problem, network):
    """The most painted regions a network of M spaced grid directions captures
    (``exact.max_regions_steps`` over the valid targets, ``capture_fraction`` of each region),
    warm-started from ``network``: a generator returning (``ExactResult``, its Network or
    None)."""
    s = problem.settings
    V, dirs, spacing = grid_problem(problem)
    region = problem.target_region[~problem.excluded]
    sizes = np.bincount(region, minlength=s.regions)
    needed = np.ceil(s.capture_fraction * sizes - 1e-9).astype(int)
    result = yield from exact.max_regions_steps(V, region, needed, s.cameras, dirs, spacing,
                                                s.exact_time_limit_s, snapped(problem, network))
    net = network_on_grid(problem, result.directions, s.subnet_size) \
        if len(result.directions) == s.cameras else None
    return result, net


def regions_summary(result, captured, required):
    """``summary.optimality.painted_regions``: the plan's captured painted regions against the
    proven most at this M, and a line for people."""
    bound = min(result.bound, required)
    proven = result.feasible and captured >= bound
    if proven and bound < required:
        text = (f"at most {bound} of the {required} painted regions can be captured by "
                f"a network of this size (proven); the plan captures {captured}")
    elif proven:
        text = f"the plan captures {captured} of {required} painted regions, the most possible"
    else:
        text = (f"the plan captures {captured} of {required} painted regions; no proof that "
                f"more cannot be (solver bound {bound}, {result.status})")
    return {"captured": int(captured), "required": int(required), "upper_bound": bound,
            "proven_most": bool(proven), "solver": result.to_dict(), "text": text}


def choose(candidates):
    """The index of the best candidate by ``choice_key`` (the first of equals) and the
    report's record of the comparison."""
    best = max(range(len(candidates)), key=lambda i: (choice_key(candidates[i][2]), -i))
    record = {"kept": candidates[best][0], "candidates": [
        {"name": n, "reconstructed": m.reconstructed, "within_spec": m.within_spec,
         "regions_captured": m.regions_captured,
         "worst_f1": m.worst_f1 if math.isfinite(m.worst_f1) else None}
        for n, _, m in candidates]}
    return best, record


def _row(name, network, m: Measures):
    """A network of ``pareto``: its figures and cameras (angles, degrees; subnetworks)."""
    return {"name": name, "reconstructed": m.reconstructed, "within_spec": m.within_spec,
            "worst_sigma_mm": m.worst_sigma_mm, "p95_sigma_mm": m.p95_sigma_mm,
            "cameras": [{"azimuth_deg": float(a) % 360.0, "elevation_deg": float(e),
                         "subnetwork": int(j)} for a, e, j in
                        zip(network.azimuth_deg, network.elevation_deg, network.subnetwork)]}


def pareto(candidates, kept):
    """The report's ``pareto``: the candidates no other beats on both targets reconstructed and
    p95 sigma (one of equals), best coverage first; ``kept`` (a name) marks the plan's."""
    def p95(m):
        return math.inf if m.p95_sigma_mm is None else m.p95_sigma_mm
    rows = []
    for i, (name, net, m) in enumerate(candidates):
        beaten = any((o.reconstructed >= m.reconstructed and p95(o) <= p95(m)) and
                     (o.reconstructed > m.reconstructed or p95(o) < p95(m) or j < i)
                     for j, (_, _, o) in enumerate(candidates) if j != i)
        if not beaten or name == kept:
            rows.append(dict(_row(name, net, m), kept=name == kept))
    return sorted(rows, key=lambda r: (-r["reconstructed"], r["p95_sigma_mm"] or math.inf))


def optimality(problem, result, reconstructed):
    """``summary.optimality``: the proven upper bound on the valid targets a network of M grid
    directions reconstructs (the solver's, else the feasibility step's Lagrangian bound, the
    smaller of the two), the plan's count, the gap and whether the plan is proven optimal.
    ``result``: the exact stage's ``ExactResult`` or None."""
    lagrangian = problem.feasibility["coverage_bound"]["targets"]
    bound, source = lagrangian, "lagrangian"
    if result is not None and result.feasible and result.bound <= lagrangian:
        bound, source = result.bound, "milp"
    n_valid = int((~problem.excluded).sum())
    gap = max(0, bound - reconstructed)
    return {"cameras": problem.settings.cameras, "upper_bound": int(bound),
            "bound_source": source, "reconstructed": int(reconstructed),
            "gap_targets": int(gap), "gap": gap / n_valid if n_valid else 0.0,
            "proven_optimal": reconstructed >= bound,
            "solver": None if result is None else result.to_dict(),
            "note": "the bound holds for networks of grid directions of the visibility "
                    "database with the minimum spacing; an off-grid polish may exceed it"}
