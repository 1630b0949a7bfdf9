"""Optimisers of camera networks, steppable one generation at a time (docs/design.md,
"Engines").

- ``ParisianEngine``: a population of N-camera subnetworks, J = M / N of them aggregated, in two
  variants: "paper" (the paper's procedure exactly, docs/design.md) and "improved" (the default: the aggregate
  is the best combination of sharing-separated leaders, evaluated from cached per-subnetwork
  sums, individuals scored by the context fitness, the lambda1 ratio clipped, the graded
  criterion; docs/design.md, section Engines);
- ``CanonicalGA``: each individual is a whole network of M cameras, fitness f_global;
- ``RingHeuristic``: one or two evenly spaced rings, the best over a grid of elevations;
- ``RandomSearch``: uniform random networks on the allowed band, with the GA's evaluation budget.

All of them look the criterion up in a ``NetworkEvaluator`` at the nearest grid direction of each
camera and keep continuous angles as genes; the networks they return stand at those grid
directions (the phenotype), so the exact report evaluates what the search evaluated. ``step()``
runs one generation and returns False once the run is finished; ``result()`` is the best network
so far, so a cancelled run still has one. Every engine but the paper variant keeps no two
cameras of its result closer than ``min_camera_spacing_deg`` (angle seen from the sphere's
centre) and ranks networks with the graded criterion (``fitness`` module) unless
``criterion == "paper"``.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from . import variation
from .camera import sphere_positions
from .fitness import NetworkEvaluator
from .settings import EngineSettings
from .visibility import DirectionGrid


# proportional selection weight of a network per pair of cameras closer than the minimum spacing
SPACING_PENALTY = 1e-3
# the improved variant: J + 1 leaders (their J + 1 leave-one-out combinations are candidate
# aggregates), the lambda1 ratio's bounds, the windowed selection's floor (share of the spread)
RATIO_CLIP = (0.5, 2.0)
WINDOW_FLOOR = 0.1


def too_close(cosines, min_deg):
    """Where two unit directions with these cosines are closer than ``min_deg`` degrees, or
    that far apart to rounding (1e-12 on the cosine): the spacing rule of every network, shared
    by the engines and the feasibility step."""
    return np.asarray(cosines) > np.cos(np.radians(min_deg)) - 1e-12


def spacing_violations(units, min_deg):
    """Pairs of cameras closer than ``min_deg`` (angle between unit directions) per network:
    units (B, n, 3) -> (B,) int."""
    if min_deg <= 0:
        return np.zeros(len(units), np.int64)
    close = too_close(units @ np.swapaxes(units, 1, 2), min_deg)
    return np.count_nonzero(np.triu(close, 1), axis=(1, 2))


@dataclass
class Network:
    """A camera network: angles in degrees, subnetwork membership (0..J-1), the optimiser's
    (grid) estimate of its global fitness."""

    azimuth_deg: np.ndarray
    elevation_deg: np.ndarray
    subnetwork: np.ndarray
    fitness: float


@dataclass
class _Record:
    history: list = field(default_factory=list)
    best: Network | None = None
    best_key: tuple = ()
    best_genes: np.ndarray | None = None


class _Engine:
    """Shared bookkeeping: generation counter, timing, history and best network."""

    def __init__(self, evaluator: NetworkEvaluator, grid: DirectionGrid, settings: EngineSettings):
        self.evaluator = evaluator
        self.grid = grid
        self.settings = settings
        self.limits = (grid.elevation_min_deg, grid.elevation_max_deg)
        self.rng = np.random.default_rng(settings.seed)
        self.grid_angles = grid.angles()
        self.grid_units = sphere_positions(*self.grid_angles, (0.0, 0.0, 0.0), 1.0)
        self.graded = settings.criterion == "graded"
        self.spacing = settings.min_camera_spacing_deg
        self.generation = 0
        self.elapsed_s = 0.0
        self.record = _Record()
        self.elite_slots = None     # rows of the population the elite went to

    @property
    def total_generations(self):
        return self.settings.generations

    @property
    def done(self):
        return self.generation >= self.total_generations

    @property
    def history(self):
        return self.record.history

    def result(self) -> Network | None:
        return self.record.best

    def candidates(self):
        """Networks the refinement starts from: the result (``Islands``: one per island)."""
        return [] if self.record.best is None else [self.record.best]

    def random_angles(self, shape):
        """Uniform on the allowed band of the sphere: (..., n) azimuths and elevations."""
        lo, hi = np.radians(self.limits)
        az = self.rng.uniform(0.0, 360.0, shape)
        el = np.degrees(np.arcsin(self.rng.uniform(np.sin(lo), np.sin(hi), shape)))
        return az, el

    def interleave(self, az, el):
        out = np.empty(az.shape[:-1] + (2 * az.shape[-1],))
        out[..., 0::2], out[..., 1::2] = az, el
        return out

    def directions(self, genes):
        """Grid directions (K, n) of individuals' genes (K, 2n)."""
        return self.grid.nearest(genes[:, 0::2], genes[:, 1::2])

    def violations(self, dirs):
        """Camera pairs closer than the minimum spacing in networks of grid directions (B, n)."""
        return spacing_violations(self.grid_units[dirs], self.spacing)

    def _keep(self, genes, subnetwork, fitness, n_captured, violations=0):
        """Keep the network if it is the best so far, at its grid directions: the cameras are
        placed where the criterion was evaluated, so the exact report agrees with the search.
        Networks that respect the spacing come first; ties (every incomplete network scores 1
        under the paper's criterion) go to the one capturing more targets."""
        best = self.record.best
        key = (-int(violations), float(fitness), int(n_captured))
        if best is None or key > self.record.best_key:
            self.record.best_key = key
            self.record.best_genes = np.array(genes, float)
            az, el = self.grid_angles
            d = self.grid.nearest(genes[0::2], genes[1::2])
            self.record.best = Network(az[d], el[d], np.asarray(subnetwork, int), float(fitness))

    def _whole_networks(self, genes):
        """Score whole networks (B, 2M) of genes by the global fitness at their grid directions
        (graded unless the paper's criterion) and keep the best: (fitness (B,), spacing
        violations (B,), index of the best)."""
        s = self.settings
        dirs = self.directions(genes)
        ev = self.evaluator.evaluate(dirs, penalise_incomplete=True, graded=self.graded)
        viol = self.violations(dirs)
        best = _best_index(ev, viol)
        self._keep(genes[best], np.arange(s.cameras) // s.subnet_size, ev.fitness[best],
                   ev.n_visible[best], viol[best])
        return ev.fitness, viol, best

    def _carry_elite(self, children, elite_rows):
        """Elitism (the paper's 4.6 "heuristic provisions"): the best network found so far
        replaces randomly chosen children, so selection can never lose it."""
        if self.settings.elitism and elite_rows is not None:
            slots = self.rng.choice(len(children), len(elite_rows), replace=False)
            children[slots] = elite_rows
            self.elite_slots = slots
        return children

    def _log(self, local, aggregate):
        self.record.history.append({
            "generation": self.generation, "best_local": float(np.max(local)),
            "mean_local": float(np.mean(local)), "worst_local": float(np.min(local)),
            "aggregate_global": float(aggregate),
            "evaluations": int(self.evaluator.pairs_evaluated),
            "elapsed_s": round(self.elapsed_s, 6)})

    def step(self) -> bool:
        """Run one generation; False when the run is (already) finished."""
        if self.done:
            return False
        t0 = time.perf_counter()
        self._generation()
        self.generation += 1
        self.elapsed_s += time.perf_counter() - t0
        return not self.done

    def run(self, callback=None):
        while self.step():
            if callback is not None and callback(self) is False:
                break
        return self.result()


def _best_index(evaluation, violations=None):
    """The best network of a batch: fewest spacing violations, then highest fitness, then most
    targets in captured regions."""
    keys = (evaluation.n_visible, evaluation.fitness)
    if violations is not None:
        keys += (-np.asarray(violations),)
    return int(np.lexsort(keys)[-1])


def _window(f):
    """Windowed selection weights: f - min f, plus WINDOW_FLOOR of the spread so that every
    individual keeps a chance (all equal when the spread is zero)."""
    f = np.asarray(f, float)
    spread = f.max() - f.min()
    if not spread > 0:
        return np.ones_like(f)
    return f - f.min() + WINDOW_FLOOR * spread


def _penalised(fitness, violations):
    """Selection weights: fitness x SPACING_PENALTY per violating pair of cameras."""
    return fitness * SPACING_PENALTY ** np.asarray(violations, float)


def hausdorff(points):
    """Symmetric Hausdorff distances (K, K) between point sets (K, n, 3)."""
    d = np.linalg.norm(points[:, None, :, None, :] - points[None, :, None, :, :], axis=-1)
    return np.maximum(d.min(axis=3).max(axis=2), d.min(axis=2).max(axis=2))


def hausdorff_unit(points):
    """``hausdorff`` for points on the unit sphere (K, n, 3), from one matrix product: the
    chord is sqrt(2 - 2 cos), and the nearest point is the one of largest cosine.
    ``one_way[a, b]`` is the cosine of the directed distance from set a to set b (the worst
    point of a to its nearest in b); the symmetric distance takes the worse of both ways."""
    K, n, _ = points.shape
    c = (points.reshape(K * n, 3) @ points.reshape(K * n, 3).T).reshape(K, n, K, n)
    one_way = c.max(axis=3).min(axis=1)                                   # (K, K)
    return np.sqrt(np.clip(2.0 - 2.0 * np.minimum(one_way, one_way.T), 0.0, None))


def sharing_divisor(distances, radius):
    """sum_j sh(d_ij), sh(d) = 1 - d / radius for d < radius (self included: sh(0) = 1)."""
    return np.where(distances < radius, 1.0 - distances / radius, 0.0).sum(axis=1)


def aggregate(local_fitness, distances, J, radius):
    """Indices of J individuals: repeatedly the best remaining one, then every individual within
    the sharing radius of it is removed. When fewer than J remain, the rest is filled with the best
    individuals not chosen yet, whatever their distance."""
    order = np.argsort(-np.asarray(local_fitness), kind="stable")
    available = np.ones(len(order), bool)
    chosen = []
    for i in order:
        if len(chosen) == J:
            break
        if available[i]:
            chosen.append(i)
            available &= distances[i] >= radius
    for i in order:
        if len(chosen) == J:
            break
        if i not in chosen:
            chosen.append(i)
    return np.array(chosen, dtype=np.int64)


def redistribute(local, members, misses_uncovered, ratio, lambda1, lambda2):
    """Paper 4.4: members get f += lambda1 f (ratio - 1); individuals that capture a region the
    aggregate misses get f += lambda2 (f_best - f)."""
    f = np.asarray(local, float).copy()
    best = f.max()
    f[members] += lambda1 * f[members] * (ratio - 1.0)
    helper = np.asarray(misses_uncovered, bool).copy()
    helper[members] = False
    f[helper] += lambda2 * (best - f[helper])
    return f


class ParisianEngine(_Engine):
    """The Parisian optimiser (docs/design.md, "Engines")."""

    def __init__(self, evaluator, grid, settings: EngineSettings, seed_angles=None):
        super().__init__(evaluator, grid, settings)
        N, K = settings.subnet_size, settings.population
        self.J = settings.cameras // N
        if K < self.J:   # PlanSettings.validate says so first for a plan
            raise ValueError(f"a population of {K} cannot hold an aggregate of J = {self.J} "
                             f"subnetworks")
        az, el = self.random_angles((K, N))
        self.population = self.interleave(az, el)
        if seed_angles is not None:
            seeds = np.asarray(seed_angles, float).reshape(-1, 2)
            rows = seeds[: (len(seeds) // N) * N].reshape(-1, 2 * N)[:K]
            self.population[: len(rows)] = rows
        self.previous_global = None

    def unit_positions(self, genes):
        return sphere_positions(genes[:, 0::2], genes[:, 1::2], (0.0, 0.0, 0.0), 1.0)

    def _generation(self):
        if self.settings.paper:
            self._generation_paper()
        else:
            self._generation_improved()

    def _generation_improved(self):
        """One generation of the improved variant (docs/design.md, section Engines)."""
        s = self.settings
        ev = self.evaluator
        pop = self.population
        dirs = self.directions(pop)
        acc, cnt = ev.sums(dirs)
        local = ev.evaluate_sums(acc, cnt, graded=self.graded)
        f_loc = _penalised(local.fitness, self.violations(dirs))
        distances = hausdorff_unit(self.unit_positions(pop))
        lead = aggregate(f_loc, distances, min(len(pop), self.J + 1), s.sharing_radius_in_use)
        combos = np.array([np.delete(lead, i) for i in range(len(lead))]) if len(lead) > self.J \
            else lead[None]                                                 # (C, J)
        if self.elite_slots is not None:   # the best aggregate so far is always a candidate
            combos = np.concatenate([combos, self.elite_slots[None]])
        glob = ev.evaluate_sums(acc[combos].sum(axis=1), cnt[combos].sum(axis=1),
                                penalise_incomplete=True, graded=self.graded)
        ev.pairs_evaluated += combos.size * s.subnet_size * ev.n_targets  # the unions' sums
        viol = self.violations(dirs[combos].reshape(len(combos), -1))
        b = _best_index(glob, viol)
        members = combos[b]
        best = (-int(viol[b]), float(glob.fitness[b]), int(glob.n_visible[b]), glob.captured[b])
        context, (i, j, sub) = self._context(acc, cnt, dirs, members, distances)
        f_global = best[1]
        ratio = 1.0 if not self.previous_global else np.clip(f_global / self.previous_global,
                                                              *RATIO_CLIP)
        missing = ~best[3] & ev.required
        helps = (local.captured & missing[None, :]).any(axis=1)
        adjusted = redistribute(context, members, helps, ratio, s.lambda1, s.lambda2)
        shared = adjusted / sharing_divisor(distances, s.sharing_radius_in_use)
        subnetwork = np.repeat(np.arange(self.J), s.subnet_size)
        self._keep(pop[members].ravel(), subnetwork, f_global, best[2], -best[0])
        # the best substitution is an aggregate of J individuals too: a candidate for the result
        # (it enters the next generation's combinations through elitism; adopting it at once
        # for the redistribution measured worse: 0.74 against 0.82 of the best known, 20 seeds)
        swapped = members.copy()
        swapped[j] = i
        self._keep(pop[swapped].ravel(), subnetwork, sub[1], sub[2], -sub[0])
        self.previous_global = f_global
        self._log(f_loc, max(best[:3], sub[:3])[1])  # the better aggregate, by the same key
        children = variation.reproduce(pop, _window(shared), self.limits, self.rng,
                                 s.crossover_probability, s.mutation_probability, s.sbx_eta,
                                 s.mutation_eta)
        elite = self.record.best_genes.reshape(self.J, -1)
        self.population = self._carry_elite(children, elite)
        self._elite_steps(elite)

    def _elite_steps(self, elite):
        """One child per member of the best aggregate (``elite``, (J, 2N) genes) in place of a
        child that holds no elite row (members drawn at random when fewer such children are
        left): a copy of the member with one camera, drawn at random, moved by a normal step of
        ``elite_step_in_use`` degrees in azimuth and elevation (clipped to the band). Its
        nearest member is almost always the one it came from, so its context fitness is almost
        always the global fitness of the best network with that one camera moved: a local
        search inside the population, at no extra evaluation (docs/design.md, section
        Engines)."""
        step = self.settings.elite_step_in_use
        taken = () if self.elite_slots is None else self.elite_slots
        free = np.setdiff1d(np.arange(len(self.population)), taken)
        J = len(elite)
        k = min(J, len(free))
        if step <= 0 or k == 0:
            return
        rows = self.rng.choice(free, k, replace=False)
        member = np.arange(J) if k == J else np.sort(self.rng.choice(J, k, replace=False))
        moved = elite[member]
        i, camera = np.arange(k), 2 * self.rng.integers(0, elite.shape[1] // 2, k)
        moved[i, camera] = np.mod(moved[i, camera] + self.rng.normal(0.0, step, k), 360.0)
        moved[i, camera + 1] = np.clip(moved[i, camera + 1] + self.rng.normal(0.0, step, k),
                                       *self.limits)
        self.population[rows] = moved

    def _context(self, acc, cnt, dirs, members, distances):
        """Context fitness (K,): the global fitness of the aggregate with the individual in place
        of the member nearest to it (Hausdorff distance), from the cached sums (scoring every
        slot measured no better at twice the cost); also the best such substitution
        (individual, slot, key (-violations, fitness, targets in captured regions, captured)),
        a candidate aggregate."""
        ev = self.evaluator
        J = len(members)
        slot = np.argmin(distances[:, members], axis=1)                      # (K,)
        base_acc = acc[members].sum(axis=0)[None] - acc[members]             # (J, k, T)
        base_cnt = cnt[members].sum(axis=0)[None] - cnt[members]
        g = ev.evaluate_sums(base_acc[slot] + acc, base_cnt[slot] + cnt,
                             penalise_incomplete=True, graded=self.graded)
        ev.pairs_evaluated += 2 * len(acc) * ev.n_targets
        others = np.stack([np.delete(dirs[members], j, axis=0).ravel() for j in range(J)])
        viol = self.violations(np.concatenate([others[slot], dirs], axis=1))
        b = _best_index(g, viol)
        key = (-int(viol[b]), float(g.fitness[b]), int(g.n_visible[b]), g.captured[b])
        return _penalised(g.fitness, viol), (b, int(slot[b]), key)

    def _generation_paper(self):
        """One generation exactly as the paper (and the code that produced docs/results.md)."""
        s = self.settings
        pop = self.population
        dirs = self.directions(pop)
        local = self.evaluator.evaluate(dirs)
        f_loc = local.fitness
        distances = hausdorff(self.unit_positions(pop))
        members = aggregate(f_loc, distances, self.J, s.sharing_radius_in_use)
        glob = self.evaluator.evaluate(dirs[members].reshape(1, -1), penalise_incomplete=True)
        f_global = float(glob.fitness[0])
        ratio = 1.0 if not self.previous_global else f_global / self.previous_global
        missing = ~glob.captured[0] & self.evaluator.required
        helps = (local.captured & missing[None, :]).any(axis=1)
        adjusted = redistribute(f_loc, members, helps, ratio, s.lambda1, s.lambda2)
        shared = adjusted / sharing_divisor(distances, s.sharing_radius_in_use)
        self._keep(pop[members].ravel(), np.repeat(np.arange(self.J), s.subnet_size), f_global,
                   glob.n_visible[0])
        self.previous_global = f_global
        self._log(f_loc, f_global)
        children = variation.reproduce(pop, shared, self.limits, self.rng, s.crossover_probability,
                                 s.mutation_probability, s.sbx_eta, s.mutation_eta)
        best = self.record.best
        elite = self.interleave(best.azimuth_deg, best.elevation_deg).reshape(self.J, -1)
        self.population = self._carry_elite(children, elite)


class Islands(_Engine):
    """The improved Parisian engine as ``islands_in_use`` independent populations (docs/design.md,
    section Engines, "Islands"): each has its own random stream and an even share of the
    ``generations`` (together exactly that many); one step runs one generation of one island, in
    turn. ``result()`` is the best network of all islands by the engines' key, ``candidates()``
    the best of each (the starts of the refinement). The seed angles go to the first island."""

    def __init__(self, evaluator, grid, settings: EngineSettings, seed_angles=None):
        super().__init__(evaluator, grid, settings)
        k = min(settings.islands_in_use, settings.generations)
        shares = [settings.generations // k + (i < settings.generations % k) for i in range(k)]
        streams = np.random.SeedSequence(settings.seed).generate_state(k)
        self.islands = [ParisianEngine(evaluator, grid, dataclasses.replace(
            settings, generations=g, seed=int(st)), seed_angles if i == 0 else None)
            for i, (g, st) in enumerate(zip(shares, streams))]
        self.turns = [i for r in range(shares[0]) for i in range(k) if r < shares[i]]

    def candidates(self):
        """The best network of each island that has run."""
        return [i.result() for i in self.islands if i.result() is not None]

    def _generation(self):
        island = self.islands[self.turns[self.generation]]
        island.step()
        if self.record.best is None or island.record.best_key > self.record.best_key:
            self.record.best = island.record.best
            self.record.best_key = island.record.best_key
            self.record.best_genes = island.record.best_genes
        entry = dict(island.history[-1])
        entry.update(generation=self.generation, aggregate_global=float(self.record.best.fitness),
                     evaluations=int(self.evaluator.pairs_evaluated),
                     elapsed_s=round(self.elapsed_s, 6))
        self.record.history.append(entry)


class CanonicalGA(_Engine):
    """The canonical GA: an individual is the whole network, fitness f_global."""

    def __init__(self, evaluator, grid, settings: EngineSettings, seed_angles=None):
        super().__init__(evaluator, grid, settings)
        az, el = self.random_angles((settings.population, settings.cameras))
        self.population = self.interleave(az, el)
        if seed_angles is not None:
            seeds = np.asarray(seed_angles, float).reshape(-1)
            if len(seeds) == 2 * settings.cameras:
                self.population[0] = seeds

    def _generation(self):
        s = self.settings
        pop = self.population
        f, viol, best = self._whole_networks(pop)
        self._log(f, f[best])
        children = variation.reproduce(pop, _penalised(f, viol), self.limits, self.rng,
                                 s.crossover_probability, s.mutation_probability, s.sbx_eta,
                                 s.mutation_eta)
        best = self.record.best
        elite = self.interleave(best.azimuth_deg, best.elevation_deg)[None]
        self.population = self._carry_elite(children, elite)


class RandomSearch(_Engine):
    """Uniform random networks, ``population`` per generation: the GA's budget, no evolution."""

    def _generation(self):
        s = self.settings
        az, el = self.random_angles((s.population, s.cameras))
        f, _, _ = self._whole_networks(self.interleave(az, el))
        self._log(f, self.record.best.fitness)


def ring_networks(M, elevations, limits):
    """Candidate ring networks (n, 2M) genes: one ring of M at each elevation, and two rings of
    ceil(M/2) and floor(M/2) cameras (the upper one rotated by half a step) for every pair."""
    candidates = []
    lo, hi = limits
    els = [e for e in elevations if lo <= e <= hi]
    for e in els:
        az = np.arange(M) * 360.0 / M
        candidates.append((az, np.full(M, e)))
    m1 = (M + 1) // 2
    m2 = M - m1
    if m2 >= 2:
        for i, e1 in enumerate(els):
            for e2 in els[i + 1:]:
                az = np.concatenate([np.arange(m1) * 360.0 / m1, (np.arange(m2) + 0.5) * 360.0 / m2])
                candidates.append((az, np.concatenate([np.full(m1, e1), np.full(m2, e2)])))
    genes = np.zeros((len(candidates), 2 * M))
    for k, (az, el) in enumerate(candidates):
        genes[k, 0::2], genes[k, 1::2] = az, el
    return genes


class RingHeuristic(_Engine):
    """What people place by hand: evenly spaced rings, the best over an elevation grid (10 deg)."""

    @property
    def total_generations(self):
        return 1

    def _generation(self):
        s = self.settings
        lo, hi = self.limits
        els = np.arange(np.ceil(lo / 10.0) * 10.0, hi + 1e-9, 10.0)
        if len(els) == 0:
            els = np.array([0.5 * (lo + hi)])
        f, _, best = self._whole_networks(ring_networks(s.cameras, els, self.limits))
        self._log(f, f[best])


class GivenNetwork(_Engine):
    """No search: the network it is given (``seed_angles``, (M, 2) degrees) evaluated once. The
    ``greedy`` method: the planner gives it the feasibility step's greedy network
    (``planner.greedy_start``), and the refinement alone then moves the cameras."""

    def __init__(self, evaluator, grid, settings: EngineSettings, seed_angles=None):
        super().__init__(evaluator, grid, settings)
        if seed_angles is None:
            raise ValueError("the greedy method evaluates a given network: no seed_angles")
        self.given = np.asarray(seed_angles, float).reshape(-1, 2)

    @property
    def total_generations(self):
        return 1

    def _generation(self):
        f, _, _ = self._whole_networks(
            self.interleave(self.given[:, 0], self.given[:, 1])[None])
        self._log(f, f[0])


ENGINES = {"parisian": ParisianEngine, "canonical": CanonicalGA, "ring": RingHeuristic,
           "random": RandomSearch, "greedy": GivenNetwork}


def build(method, evaluator, grid, settings: EngineSettings, seed_angles=None):
    """The engine ``method`` as a plan runs it: the improved Parisian variant with more than one
    island is ``Islands``; an evaluator without per-camera sums (``bundle.BundleEvaluator``: its
    criterion does not add up over cameras) gets the paper's procedure, which needs none;
    ``seed_angles`` ((M, 2) degrees) start the GAs' populations, and are the greedy method's
    network."""
    if not isinstance(evaluator, NetworkEvaluator):
        settings = dataclasses.replace(settings, parisian_variant="paper")
    cls = ENGINES[method]
    if method == "parisian" and not settings.paper and settings.islands_in_use > 1:
        cls = Islands
    kwargs = {"seed_angles": seed_angles} if method in ("parisian", "canonical", "greedy") else {}
    return cls(evaluator, grid, settings, **kwargs)
