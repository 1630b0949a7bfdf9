"""The exact stage: the grid problem solved by a mixed-integer program (docs/design.md,
"The exact stage").

On the visibility database's grid (D directions, ``visible`` (D, T) bool over the targets that
count), a network is a set of grid directions no two closer than the minimum spacing, and a
target is reconstructed when two of them observe it. Two programs, solved with HiGHS
(``highspy``) under a time limit:

- ``max_coverage``: M directions reconstructing the most targets,
  max sum_g w_g y_g  s.t.  2 y_g <= sum_d V_dg x_d,  sum_d x_d = M,  x_d + x_e <= 1 for every
  pair closer than the spacing,  x, y binary;
- ``min_cameras``: the fewest directions reconstructing every target (or a share of them).

Targets seen from the same directions are one group ``g`` of weight ``w_g`` (the count of its
targets); targets seen from fewer than two directions never count and are left out. Each
result carries the solver's proven bound, so a network is known optimal, or within a stated
gap, on this grid. The module imports no Blender and needs ``highspy`` only when it solves:
``available()`` says whether it can.
"""
from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass

import numpy as np

from .engines import spacing_violations, too_close
from .visibility import run_steps

def available() -> bool:
    """True when HiGHS (``highspy``) can be imported."""
    try:
        import highspy  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class ExactResult:
    """A solve: ``directions`` the chosen grid indices (sorted); ``value`` the objective it
    reaches (targets reconstructed, or cameras); ``bound`` the solver's proven bound on the
    optimum (an upper bound for ``max_coverage``, a lower bound for ``min_cameras``; integer,
    rounded the safe way); ``optimal`` proven; ``status`` HiGHS's model status in words;
    ``seconds`` the solve's wall time; ``feasible`` False when no network satisfies the
    constraints (then ``directions`` is empty)."""

    directions: list
    value: int
    bound: int
    optimal: bool
    status: str
    seconds: float
    feasible: bool = True
    reachable: int | None = None      # min_cameras of exact_stage.count_cameras_steps: its goal
    reachable_proven: bool = True     # that goal is the proven most (or the share asked for)

    def to_dict(self):
        return {"value": self.value, "bound": self.bound, "optimal": self.optimal,
                "status": self.status, "solve_s": self.seconds, "feasible": self.feasible,
                **({"reachable_targets": self.reachable,
                    "reachable_proven": self.reachable_proven}
                   if self.reachable is not None else {})}


def target_groups(visible):
    """Targets with the same observing directions, as (columns (D, G) bool, weights (G,)):
    targets seen from fewer than two directions are left out (no network reconstructs them)."""
    V = np.asarray(visible, bool)
    V = V[:, V.sum(axis=0) >= 2]
    if V.shape[1] == 0:
        return V, np.zeros(0, np.int64)
    packed = np.packbits(V, axis=0)                       # (ceil(D/8), T) bytes per column
    _, first, counts = np.unique(packed.T, axis=0, return_index=True, return_counts=True)
    return V[:, first], counts.astype(np.int64)


def close_pairs(directions, min_separation_deg):
    """Pairs (P, 2) of direction indices closer than the spacing (``engines.too_close``)."""
    if min_separation_deg <= 0 or len(directions) < 2:
        return np.zeros((0, 2), np.int64)
    close = np.triu(too_close(directions @ directions.T, min_separation_deg), k=1)
    return np.argwhere(close)


def reconstructed(visible, chosen):
    """(T,) bool: targets seen at least twice from the ``chosen`` direction indices."""
    V = np.asarray(visible, bool)
    return V[list(chosen)].sum(axis=0) >= 2 if len(chosen) else np.zeros(V.shape[1], bool)


def keeps_spacing(chosen, directions, min_separation_deg):
    """True when no two ``chosen`` directions are closer than the spacing."""
    return spacing_violations(directions[list(chosen)][None], min_separation_deg)[0] == 0


def _chosen(x, D):
    """The chosen direction indices (sorted) of a solution ``x`` whose first D columns are x_d."""
    return sorted(int(d) for d in np.nonzero(x[:D] > 0.5)[0])


def _upper(dual, trivial):
    """An integer upper bound from the solver's dual bound (``trivial`` when it has none: a
    solve stopped in its root LP reports infinity)."""
    return min(trivial, int(math.floor(dual + 1e-6))) if math.isfinite(dual) else trivial


def _lower(dual):
    """An integer lower bound from the solver's dual bound (0 when it has none)."""
    return max(0, int(math.ceil(dual - 1e-6))) if math.isfinite(dual) else 0


class _Program:
    """Columns x_d (D, binary) then y_g (G, binary), rows built as lists of sparse rows."""

    def __init__(self, D, G):
        self.D, self.G = D, G
        self.rows = []           # (indices, values, lower, upper)

    def add(self, index, value, lower, upper):
        self.rows.append((np.asarray(index, np.int32), np.asarray(value, np.float64), lower,
                          upper))

    def add_cameras(self, cameras):
        """sum_d x_d = cameras (None: any number)."""
        if cameras is not None:
            self.add(np.arange(self.D), np.ones(self.D), cameras, cameras)

    def add_seen_twice(self, cols):
        """2 y_(D+g) - sum_d V_dg x_d <= 0 for every column g of ``cols`` (D, G) bool: y_g can
        be 1 only where two chosen directions see column g."""
        for g in range(cols.shape[1]):
            seen = np.nonzero(cols[:, g])[0]
            self.add(np.concatenate([[self.D + g], seen]),
                     np.concatenate([[2.0], -np.ones(len(seen))]), None, 0.0)

    def add_spacing(self, directions, min_separation_deg):
        """x_d + x_e <= 1 for every pair closer than the spacing."""
        for a, b in close_pairs(directions, min_separation_deg):
            self.add([a, b], [1.0, 1.0], None, 1.0)

    def start(self, directions, seen_twice=None):
        """A warm start: x at ``directions``, then ``seen_twice`` (the y and z values)."""
        x0 = np.zeros(self.D + self.G)
        x0[list(directions)] = 1.0
        if seen_twice is not None:
            x0[self.D:] = seen_twice
        return x0

    def _highs(self, cost, maximise, time_limit_s, start, threads):
        import highspy
        inf = highspy.kHighsInf
        n = self.D + self.G
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = n, len(self.rows)
        lp.col_cost_ = np.asarray(cost, np.float64)
        lp.col_lower_ = np.zeros(n)
        lp.col_upper_ = np.ones(n)
        lp.row_lower_ = np.array([-inf if r[2] is None else r[2] for r in self.rows], np.float64)
        lp.row_upper_ = np.array([inf if r[3] is None else r[3] for r in self.rows], np.float64)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
        lp.a_matrix_.start_ = np.concatenate(
            [[0], np.cumsum([len(r[0]) for r in self.rows])]).astype(np.int32)
        lp.a_matrix_.index_ = np.concatenate([r[0] for r in self.rows] + [np.zeros(0, np.int32)])
        lp.a_matrix_.value_ = np.concatenate([r[1] for r in self.rows] + [np.zeros(0)])
        lp.integrality_ = [highspy.HighsVarType.kInteger] * n
        lp.sense_ = highspy.ObjSense.kMaximize if maximise else highspy.ObjSense.kMinimize
        h = highspy.Highs()
        h.setOptionValue("output_flag", bool(os.environ.get("PARISIAN_HIGHS_LOG")))
        h.setOptionValue("time_limit", float(time_limit_s))
        h.setOptionValue("threads", int(threads))
        h.setOptionValue("mip_rel_gap", 0.0)
        h.setOptionValue("mip_abs_gap", 0.99)     # integer objective: a gap below 1 is proven
        # the root LP by the interior-point method, no analytic centre: on a 4k-face scan (1224
        # directions, 1935 targets) the first network in 2 s instead of 10 (docs/design.md)
        h.setOptionValue("mip_lp_solver", "ipm")
        h.setOptionValue("mip_find_analytic_centre", False)
        h.HandleUserInterrupt = True              # cancelSolve() stops it (a cancelled plan)
        h.passModel(lp)
        if start is not None:
            sol = highspy.HighsSolution()
            sol.col_value = list(np.asarray(start, np.float64))
            h.setSolution(sol)
        return h

    def solve_steps(self, cost, maximise, time_limit_s, start=None, threads=1, tick_s=0.05):
        """Solve in a thread of its own (HiGHS releases the GIL while it runs): a generator
        yielding the share of the time limit used about every ``tick_s`` seconds (UI timers);
        closing it asks the solve to stop and does not wait (HiGHS checks between its steps,
        which can be seconds apart in the root LP; the thread ends by itself, at the latest at
        the time limit). Not ``Highs.startSolve``: its locks are shared by every ``Highs``, so a
        solve still stopping would refuse the next one. Returns (x or None, dual bound, proven
        optimal, status in words, seconds, proven infeasible)."""
        import highspy
        h = self._highs(cost, maximise, time_limit_s, start, threads)
        finished = threading.Event()

        def work():
            try:
                h.run()
            finally:
                finished.set()
        t0 = time.perf_counter()
        threading.Thread(target=work, daemon=True, name="parisian-highs").start()
        try:
            while not finished.wait(tick_s):
                yield min(1.0, (time.perf_counter() - t0) / time_limit_s)
        except GeneratorExit:
            h.cancelSolve()
            raise
        seconds = time.perf_counter() - t0
        status = h.getModelStatus()
        info = h.getInfo()
        has_solution = info.primal_solution_status == 2     # kSolutionStatusFeasible
        x = np.asarray(h.getSolution().col_value) if has_solution else None
        if x is None and start is not None and status != highspy.HighsModelStatus.kInfeasible:
            x = np.asarray(start, np.float64)       # stopped before it took the warm start
        return (x, float(info.mip_dual_bound), status == highspy.HighsModelStatus.kOptimal,
                h.modelStatusToString(status), seconds,
                status == highspy.HighsModelStatus.kInfeasible)


def max_coverage_steps(visible, cameras, directions, min_separation_deg, time_limit_s,
                       start=None, threads=1):
    """``cameras`` grid directions (spaced; None: any number) reconstructing the most of the
    targets ``visible`` (D, T); ``start``: direction indices of a known network (a warm start,
    used when it keeps the spacing). A generator (``_Program.solve_steps``) returning an
    ``ExactResult`` whose ``bound`` is the solver's upper bound on the targets any spaced
    network of that many grid directions reconstructs."""
    V = np.asarray(visible, bool)
    D = V.shape[0]
    cols, weights = target_groups(V)
    G = len(weights)
    prog = _Program(D, G)
    prog.add_cameras(cameras)
    prog.add_seen_twice(cols)
    prog.add_spacing(directions, min_separation_deg)
    x0 = None
    if start is not None and len(set(start)) == len(start) and \
            (cameras is None or len(start) == cameras) and \
            keeps_spacing(start, directions, min_separation_deg):
        x0 = prog.start(start, cols[list(start)].sum(axis=0) >= 2)
    cost = np.concatenate([np.zeros(D), weights.astype(np.float64)])
    x, dual, optimal, words, seconds, infeasible = yield from prog.solve_steps(
        cost, True, time_limit_s, x0, threads)
    total = int(weights.sum())
    if x is None:
        return ExactResult([], 0, 0 if infeasible else total, infeasible, words, seconds,
                           feasible=not infeasible)
    chosen = _chosen(x, D)
    value = int(reconstructed(V, chosen).sum())
    bound = value if optimal else _upper(dual, total)
    return ExactResult(chosen, value, max(bound, value), optimal or value >= bound, words,
                       seconds)


def min_cameras_steps(visible, directions, min_separation_deg, share, time_limit_s, start=None,
                      threads=1):
    """The fewest grid directions (spaced) reconstructing every target of ``visible`` (D, T),
    or ``ceil(share x T)`` of them; targets seen from fewer than two directions count against
    the share (leave them out first: ``feasibility.spread_enough``). ``start``: direction
    indices of a network that reaches the goal (a warm start). A generator returning an
    ``ExactResult`` whose ``bound`` is the solver's lower bound on the count."""
    V = np.asarray(visible, bool)
    D, T = V.shape
    need = int(math.ceil(share * T - 1e-9))
    if (V.sum(axis=0) < 2).sum() > T - need:
        return ExactResult([], 0, 0, True, "Infeasible", 0.0, feasible=False)
    cols, weights = target_groups(V)
    G = len(weights)
    partial = need < T
    prog = _Program(D, G if partial else 0)
    if partial:         # y_g for the groups, and their weights reach the share
        prog.add_seen_twice(cols)
        prog.add(D + np.arange(G), weights.astype(np.float64), float(need), None)
    else:               # sum_d V_dg x_d >= 2 for every group
        for g in range(G):
            seen = np.nonzero(cols[:, g])[0]
            prog.add(seen, np.ones(len(seen)), 2.0, None)
    prog.add_spacing(directions, min_separation_deg)
    x0 = None
    if start is not None and len(start) and keeps_spacing(start, directions,
                                                          min_separation_deg) and \
            reconstructed(V, start).sum() >= need:
        x0 = prog.start(start, cols[list(start)].sum(axis=0) >= 2 if partial else None)
    cost = np.concatenate([np.ones(D), np.zeros(prog.G)])
    x, dual, optimal, words, seconds, infeasible = yield from prog.solve_steps(
        cost, False, time_limit_s, x0, threads)
    # any target reconstructed needs two cameras: the least bound worth stating
    floor = 2 if need > 0 else 0
    if x is None:   # proven infeasible, or no network found within the limit
        return ExactResult([], 0, floor, infeasible, words, seconds, feasible=not infeasible)
    chosen = _chosen(x, D)
    bound = len(chosen) if optimal else max(floor, _lower(dual))
    return ExactResult(chosen, len(chosen), min(bound, len(chosen)),
                       optimal or bound >= len(chosen), words, seconds)


def max_regions_steps(visible, region, needed, cameras, directions, min_separation_deg,
                      time_limit_s, start=None, threads=1):
    """``cameras`` grid directions (spaced) capturing the most regions: region r (``region``
    (T,) of each target of ``visible`` (D, T), 0..R-1) is captured when ``needed[r]`` of its
    targets are reconstructed. A generator returning an ``ExactResult`` whose ``value`` is the
    regions that network captures and ``bound`` the solver's upper bound on any network's:

        max sum_r z_r  s.t.  2 y_t <= sum_d V_dt x_d,  sum_(t in r) y_t >= needed_r z_r,
                             sum_d x_d = M,  spacing,  x, y, z binary."""
    V = np.asarray(visible, bool)
    region = np.asarray(region)
    D, T = V.shape
    R = len(needed)
    prog = _Program(D, T + R)
    prog.add_cameras(cameras)
    prog.add_seen_twice(V)
    for r in range(R):
        members = D + np.nonzero(region == r)[0]
        if len(members) == 0:            # a region without targets is never captured
            prog.add([D + T + r], [1.0], None, 0.0)
            continue
        prog.add(np.concatenate([members, [D + T + r]]),
                 np.concatenate([np.ones(len(members)), [-float(max(1, needed[r]))]]), 0.0,
                 None)
    prog.add_spacing(directions, min_separation_deg)

    def captured(chosen):
        twice = reconstructed(V, chosen)
        return np.array([(region == r).any() and twice[region == r].sum() >= max(1, needed[r])
                         for r in range(R)])
    x0 = None
    if start is not None and len(start) == cameras and len(set(start)) == cameras and \
            keeps_spacing(start, directions, min_separation_deg):
        x0 = prog.start(start, np.concatenate([reconstructed(V, start), captured(start)]))
    cost = np.concatenate([np.zeros(D + T), np.ones(R)])
    x, dual, optimal, words, seconds, infeasible = yield from prog.solve_steps(
        cost, True, time_limit_s, x0, threads)
    if x is None:
        return ExactResult([], 0, 0 if infeasible else R, infeasible, words, seconds,
                           feasible=not infeasible)
    chosen = _chosen(x, D)
    value = int(captured(chosen).sum())
    bound = value if optimal else _upper(dual, R)
    return ExactResult(chosen, value, max(bound, value), optimal or value >= bound, words,
                       seconds)


def max_coverage(*args, **kwargs) -> ExactResult:
    """``max_coverage_steps`` run to its end."""
    return run_steps(max_coverage_steps(*args, **kwargs))


def min_cameras(*args, **kwargs) -> ExactResult:
    """``min_cameras_steps`` run to its end."""
    return run_steps(min_cameras_steps(*args, **kwargs))


def max_regions(*args, **kwargs) -> ExactResult:
    """``max_regions_steps`` run to its end."""
    return run_steps(max_regions_steps(*args, **kwargs))
