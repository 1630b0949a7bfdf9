"""Region capture, f1 and the paper's fitness (eq. 5-6; docs/design.md), batched.

A network is a set of grid directions from the visibility database. For a batch of networks
(B, n) the per-target terms of their cameras are summed in one gather per camera slot, then each
target's f1 is computed in closed form (``covariance``). Targets are stored sorted by region so
that per-region reductions are ``reduceat`` calls.

A region is captured when each of its targets is reconstructable (observed by at least two of the
network's cameras with non-parallel rays), or at least ``capture_fraction`` of them (a relaxed
rule, default 1.0: the paper's). ``fitness = #V / max f1`` over the captured regions, where #V
counts the reconstructable targets of the captured regions and f1 is taken over those targets;
0 when none is captured. The global fitness
is the same expression for a whole network, and exactly 1 when it misses a region.

``graded=True`` replaces the flat values (0 for a subnetwork capturing nothing, 1 for an
incomplete network) by a positive value below every network that captures more, ordered first by
the number of captured regions, then by target credit (1 per target seen once, 2 per
reconstructable target), then by precision; the values of eq. 5-6 themselves are unchanged
(docs/design.md, section Engines, "A criterion that never goes flat"). With ``coverage_first``
(automatic regions: the optimiser's division of the surface, not the user's requirement) a
global network that does not reconstruct every target ranks by the targets it reconstructs,
then by precision (its targets / worst f1), regions aside; one that reconstructs all keeps
eq. 6 (docs/design.md, "Coverage first for automatic regions"). With a precision spec as well
(``spec2``) the targets within it count instead of the targets reconstructed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import covariance as cov
from .tables import table

# graded values live below GUARD x reference, where reference = #targets / (worst f1 when every
# grid direction observes the targets): a network whose worst f1 is 1e9 times that (sigma 3e4
# times worse) would be the first complete network to fall below an incomplete one
GUARD = 1e-9


@dataclass
class Evaluation:
    fitness: np.ndarray        # (B,)
    captured: np.ndarray       # (B, R) bool
    region_f1: np.ndarray      # (B, R) scene units^2, inf where not captured
    n_visible: np.ndarray      # (B,) targets in captured regions
    complete: np.ndarray | None = None  # (B,) bool: every required region captured


class RegionRule:
    """Targets sorted by region and the capture rule of the module docstring, shared by the
    criteria (``NetworkEvaluator`` here, ``bundle.BundleEvaluator``): ``evaluate_f1`` turns
    per-target f1 (B, T) in this sorted order (inf where not reconstructable) into an
    ``Evaluation``. ``reference`` (1/units^2) sets the scale of the graded values (see GUARD)."""

    def __init__(self, target_region, n_regions, capture_fraction=1.0):
        order = np.argsort(target_region, kind="stable")
        self.order = order
        region = np.asarray(target_region)[order]
        self.n_regions = n_regions
        self.region_sizes = np.bincount(region, minlength=n_regions)
        # regions without any target are not required (their targets were all excluded)
        self.required = self.region_sizes > 0
        self.starts = np.concatenate([[0], np.cumsum(self.region_sizes)[:-1]])[self.required]
        # reconstructable targets a region needs to count as captured
        self.needed = np.ceil(capture_fraction * self.region_sizes - 1e-9).astype(np.int64)
        self.needed = np.maximum(self.needed, 1)
        self.pairs_evaluated = 0
        self.coverage_first = False   # rank incomplete global networks by coverage (see above)
        self.spec2 = None   # with coverage_first: the spec squared (scene units^2, sigma total)
        self.set_reference(1.0)

    def set_reference(self, reference):
        """The fitness scale of the object (1/units^2): graded values stay below GUARD x it."""
        self.reference = float(reference)
        self.floor = GUARD * self.reference

    def evaluate_f1(self, f1, seen, penalise_incomplete=False, graded=False,
                    sigma2=None) -> Evaluation:
        """``evaluate`` from per-target f1 (B, T) and observation counts (B, T), targets in the
        evaluator's order (``order``): also used on exact f1 at off-grid cameras. ``sigma2``
        (B, T): each target's sigma total squared (the trace, scene units^2), read with
        ``coverage_first`` and a spec (``spec2``): then the targets within it count, not the
        targets reconstructed."""
        f1 = np.atleast_2d(f1)
        B, R = len(f1), self.n_regions
        region_f1 = np.full((B, R), np.inf)
        n_ok = np.zeros((B, R), np.int64)
        ok = np.isfinite(f1)
        if len(self.starts):
            n_ok[:, self.required] = np.add.reduceat(ok, self.starts, axis=1)
            region_f1[:, self.required] = np.maximum.reduceat(np.where(ok, f1, 0.0), self.starts,
                                                              axis=1)
        captured = (n_ok >= self.needed[None, :]) & self.required[None, :]
        region_f1 = np.where(captured, region_f1, np.inf)
        n_visible = (captured * n_ok).sum(axis=1)
        worst = np.where(captured, region_f1, 0.0).max(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            fitness = np.where(n_visible > 0, n_visible / worst, 0.0)
        complete = captured[:, self.required].all(axis=1)
        if graded and penalise_incomplete and self.coverage_first:
            if self.spec2 is not None and sigma2 is not None:   # measured: within the spec
                ok = ok & (np.atleast_2d(sigma2) <= self.spec2)
                n_ok_all = ok.sum(axis=1)
            else:
                n_ok_all = n_ok.sum(axis=1)      # every target is in a required region
            with np.errstate(divide="ignore", invalid="ignore"):
                x = np.where(n_ok_all > 0, n_ok_all / np.where(ok, f1, 0.0).max(axis=1), 0.0)
            x = x / self.reference
            rank = (n_ok_all + x / (1.0 + x)) / (self.n_targets + 1.0)
            fitness = np.where(n_ok_all < self.n_targets, self.floor * rank, fitness)
        elif graded:
            n_cap = captured.sum(axis=1)
            credit = np.count_nonzero(np.atleast_2d(seen), axis=1) + np.count_nonzero(ok, axis=1)
            x = fitness / self.reference
            precision = x / (1.0 + x)
            rank = (n_cap + (credit + precision + 1.0) / (2.0 * self.n_targets + 2.0)) / (
                self.required.sum() + 1.0)
            flat = ~complete if penalise_incomplete else n_cap == 0
            fitness = np.where(flat, self.floor * rank, fitness)
        elif penalise_incomplete:
            fitness = np.where(complete, fitness, 1.0)
        return Evaluation(fitness, captured, region_f1, n_visible, complete)


class NetworkEvaluator(RegionRule):
    """Fast criterion over a visibility database for batches of networks.

    terms: (D, T_all, k) float32 from the database; visible: (D, T_all) bool; columns: the
    database's targets the evaluator uses (default all), target_region: (T,) region index of
    each of them (any order; the evaluator sorts); n_regions: R; term_scale: see database.
    ``steps=True`` leaves the tables to ``fill_steps`` (a generator, for UI timers: copying the
    tables of a large database takes a while); otherwise they are filled at once.
    """

    def __init__(self, terms, visible, target_region, n_regions, model, term_scale,
                 capture_fraction=1.0, columns=None, steps=False):
        super().__init__(target_region, n_regions, capture_fraction)
        self.model = model
        self.term_scale = term_scale
        D, T_all, k = terms.shape
        cols = np.arange(T_all) if columns is None else np.asarray(columns, np.int64)
        # (D, k, T): each term is a contiguous row over the targets, sorted by region
        self.terms = table((D, k, len(cols)), np.float32, zeroed=False)
        self.counts = table((D, len(cols)), np.uint8, zeroed=False)
        self._source, self._columns = terms, cols[self.order]
        self._fill = self._fill_tables(terms, visible, self._columns)
        if not steps:
            for _ in self._fill:
                pass

    def fill_steps(self):
        """Fill the tables (``steps=True``): yields the fraction done."""
        yield from self._fill

    def _fill_tables(self, terms, visible, cols, chunk=64):
        D = len(terms)
        for d in range(0, D, chunk):
            sel = terms[d:d + chunk][:, cols]
            self.terms[d:d + chunk] = np.transpose(sel, (0, 2, 1))
            self.counts[d:d + chunk] = visible[d:d + chunk][:, cols]
            yield min(1.0, (d + chunk) / D)
        every = np.asarray(self.terms.sum(axis=0, dtype=np.float64))
        f1_all = cov.criterion(every, self.counts.sum(axis=0, dtype=np.int64), self.model, axis=0)
        f1_all = f1_all[np.isfinite(f1_all)] / self.term_scale
        self.set_reference(self.n_targets / f1_all.max() if len(f1_all) else 1.0)

    def terms_at(self, directions, targets):
        """Terms (len(directions), len(targets), k) float32 of grid directions at a few of the
        evaluator's targets, gathered from the database's table (a contiguous row per pair:
        cheaper than from ``terms`` when the targets are few)."""
        rows = self._source[np.ix_(np.asarray(directions), self._columns[np.asarray(targets)])]
        return rows.astype(np.float32, copy=False)   # as ``terms``: the same float32 criterion

    @property
    def n_targets(self):
        return self.terms.shape[2]

    def sums(self, networks):
        """Summed terms (B, k, T) float32 and observation counts (B, T) of networks (B, n) of grid
        directions: what a network adds up over its cameras, reusable for unions of networks."""
        networks = np.asarray(networks, dtype=np.int64)
        acc = self.terms[networks[:, 0]]     # fancy indexing: a new array
        cnt = self.counts[networks[:, 0]]
        for j in range(1, networks.shape[1]):
            acc += self.terms[networks[:, j]]
            cnt += self.counts[networks[:, j]]
        self.pairs_evaluated += networks.size * self.n_targets
        return acc, cnt

    def f1_from_sums(self, acc, cnt):
        """f1 (B, T) in scene units^2 (inf when not reconstructable) from ``sums``."""
        f1 = cov.criterion(acc, cnt, self.model, axis=1)
        f1 *= np.float32(1.0 / self.term_scale)
        return f1

    def target_f1(self, networks):
        """f1 of every target (B, T) (scene units^2, inf when not reconstructable)."""
        return self.f1_from_sums(*self.sums(networks))

    def evaluate(self, networks, penalise_incomplete=False, graded=False) -> Evaluation:
        """Local fitness (eq. 5), or global fitness (eq. 6) with ``penalise_incomplete``;
        ``graded``: the criterion that never goes flat (module docstring)."""
        acc, cnt = self.sums(networks)
        return self.evaluate_sums(acc, cnt, penalise_incomplete, graded)

    def evaluate_sums(self, acc, cnt, penalise_incomplete=False, graded=False) -> Evaluation:
        """``evaluate`` from summed terms and counts (``sums``, or sums of them)."""
        if graded and penalise_incomplete and self.coverage_first and self.spec2 is not None:
            f1, tr = cov.criterion_and_trace(acc, cnt, self.model, axis=1)
            scale = np.float32(1.0 / self.term_scale)
            return self.evaluate_f1(f1 * scale, cnt, True, True, sigma2=tr * scale)
        return self.evaluate_f1(self.f1_from_sums(acc, cnt), cnt, penalise_incomplete, graded)
