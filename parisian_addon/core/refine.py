"""Refinement of a camera network after any engine (docs/design.md, section Engines).

Three stages; the climbs and the polish are coordinate searches that move one camera at a time
and keep a move only when it improves the network's key ``(-spacing violations, graded global
fitness)``:

1. grid climb, from each start (the engine's ``candidates()``: one per island of
   ``engines.Islands``): each camera tries the grid directions within ``GRID_REACH`` steps of its
   own in azimuth and elevation and ``RELOCATE_TOP`` screened directions anywhere on the sphere
   (``_relocations``), evaluated from the visibility database (per-camera sums: the network's
   sum minus the camera's terms plus the candidate's), the best of them found by branch and
   bound (``_best_move``);
2. kicks (iterated local search, ``refine_kicks`` of them, default ``REFINE_KICKS``): one or two
   cameras (``KICK_CAMERAS``, in turn) of the best climbed network move to random directions that
   keep the spacing (the engine's seed), the climb runs again, and the result replaces the best
   when it beats it (``_kicks``);
3. continuous polish of the best network: each camera tries azimuth and elevation steps
   of half a grid step, then a quarter and an eighth (``POLISH_LEVELS``), evaluated exactly:
   fresh ray casts (``visibility.observe`` with the mesh's ray caster) and float64 covariance
   terms at the new position, as ``report.evaluate_cameras`` does, unless the same bound
   (``_Exact.bound``) shows the trial could not be accepted.

Every stage yields once per camera trial, so a UI timer's slices stay short. The elevation band
of the viewing sphere is a hard limit (moves are clipped to it); the minimum
camera spacing is the first part of the key, so a network that respects it never gets a move
that breaks it, and a network that does not is repaired first (its fitness may then drop). The
result is never worse, by that key and evaluated exactly, than the network it started from.
"""
from __future__ import annotations

import numpy as np

from . import camera as cam
from . import covariance as cov
from . import optics as opt
from . import visibility as vis
from .engines import Network, spacing_violations, too_close
from .settings import REFINE_KICKS

GRID_REACH = 3          # grid steps a camera may move per trial in the grid climb
# caps of the grid climb, which stops once no camera moves: at least MAX_PASSES sweeps over the
# cameras, and as many as MAX_TRIALS camera trials allow (34 sweeps at M 9, 8 at M 60)
MAX_PASSES = 8
MAX_TRIALS = 300
POLISH_PASSES = 2       # sweeps over the cameras per step length in the polish
POLISH_LEVELS = 3       # step lengths grid_step / 2, / 4, / 8
RELOCATE_TOP = 8        # screened directions anywhere on the sphere a camera also tries per trial
RELOCATE_WORST = 32     # worst targets the relocations are screened on
RELOCATE_STRIDE = 4     # the relocations are screened on every this many grid azimuths, elevations
MIN_GAIN = 1e-9         # relative improvement a move needs (float32 noise of the grid stage)
KICK_CAMERAS = (1, 2)   # cameras the perturbations move to random directions, in turn


def _units(az, el):
    return cam.sphere_positions(np.asarray(az, float), np.asarray(el, float), (0.0, 0.0, 0.0), 1.0)


def _better(a, b):
    """Key a = (-violations, fitness) beats key b by more than rounding."""
    if a[0] != b[0]:
        return a[0] > b[0]
    return a[1] > b[1] * (1.0 + MIN_GAIN)


class _Exact:
    """Exact per-camera terms of one network, updated one camera at a time."""

    def __init__(self, problem):
        self.p = problem
        s = problem.settings
        self.K = problem.intrinsics.K()
        self.valid = ~problem.excluded
        self.order = problem.evaluator.order
        self.model = s.covariance
        self.rays = 0

    def pairs(self, az, el):
        """(P (1, 3, 4), C (1, 3), candidate pairs (mask (T, 1), incidence)) of one camera at
        azimuth/elevation (degrees): the geometric tests before occlusion."""
        p, s = self.p, self.p.settings
        intr = p.intrinsics
        _, P = p.sphere.cameras([az], [el], self.K)
        C = p.sphere.positions(np.array([az]), np.array([el]))
        return P, C, vis.candidate_pairs(P, C, p.X, p.n, intr.width, intr.height,
                                         s.max_incidence, p.two_sided)

    def camera(self, az, el, pairs=None, targets=None):
        """(terms (T, k) float64, mask (T,)) of one camera at azimuth/elevation (degrees), at
        every target or at the indices ``targets`` (with a lens on auto focus, there without
        the blur test: a superset of the whole shot's observations, for ``bound``); ``pairs``:
        its ``pairs`` when already computed."""
        p, s = self.p, self.p.settings
        intr = p.intrinsics
        P, C, (in_view, inc) = pairs or self.pairs(az, el)
        X, n, faces, free = p.X, p.n, p.target_faces, p.free_sides
        if targets is not None:
            X, n, in_view, inc = X[targets], n[targets], in_view[targets], inc[targets]
            faces = None if faces is None else np.asarray(faces)[targets]
            free = None if free is None else free[targets]
        mask, inc, nr = vis.observe(P, C, X, n, intr.width, intr.height, s.max_incidence,
                                    p.mesh.blocked, p.offset, faces, p.two_sided,
                                    candidates=(in_view, inc), free=free,
                                    enclosure=p.enclosure)
        self.rays += nr
        if p.optics is not None and p.optics.active:
            lens = opt.apply(p.optics, P, X, n, mask, self.K[0, 0])
            # auto focus follows every target the shot sees: at a few targets (a bound's) the
            # blur test is left out, so that they never have fewer observations than in the
            # whole shot (the bound stays an upper bound)
            few = targets is not None and p.optics.focus == "auto"
            mask = lens.observed & lens.fine if few else lens.mask
        sigma = cov.sigma_incidence(np.where(mask, inc, 0.0), scale=s.sigma_scale, **s.noise())
        G, w = cov.observation_terms(P, X)
        t = cov.model_terms(G, w, sigma, self.model)[:, 0]
        return np.where(mask[:, 0, None], t, 0.0), mask[:, 0]

    def fitness(self, sums, counts):
        """Graded global fitness (``NetworkEvaluator.evaluate_f1``) from exact sums."""
        sel = np.nonzero(self.valid)[0][self.order]
        if self.p.evaluator.spec2 is None:
            f1, sigma2 = cov.criterion(sums, counts, self.model), None
        else:   # a spec: the trace too, from the same inversion
            f1, tr = cov.criterion_and_trace(sums, counts, self.model)
            sigma2 = tr[sel][None]
        ev = self.p.evaluator.evaluate_f1(f1[sel][None], counts[sel][None],
                                          penalise_incomplete=True, graded=True, sigma2=sigma2)
        return float(ev.fitness[0])

    def bound(self, base_sums, base_counts, pairs):
        """Upper bound of the fitness of a complete network made of the network without one
        camera (``base_sums``, ``base_counts``) plus the camera of ``pairs`` (``pairs()``), as
        ``_move_bounds`` does on the grid: the targets it cannot observe keep their f1, the
        ``RELOCATE_WORST`` worst targets get their exact f1 (a few ray casts), and #V is at
        most the targets it could leave observed twice."""
        in_view = pairs[2][0][:, 0]
        f1 = cov.criterion(base_sums, base_counts, self.model)
        valid = self.valid & np.isfinite(f1)
        lower = np.where(valid & ~in_view, f1, 0.0).max(initial=0.0)
        worst = np.nonzero(valid)[0][_worst(f1[valid])]
        worst = worst[in_view[worst]]
        if len(worst):
            t, m = self.camera(None, None, pairs, worst)
            f1w = cov.criterion(base_sums[worst] + t, base_counts[worst] + m, self.model)
            lower = max(lower, np.where(np.isfinite(f1w), f1w, 0.0).max(initial=0.0))
        twice = (self.valid & (base_counts + in_view >= 2)).sum()
        return twice / lower if lower > 0 else np.inf


def exact_key(problem, azimuth_deg, elevation_deg, min_spacing_deg):
    """(-violations, graded global fitness) of a network evaluated exactly."""
    ex = _Exact(problem)
    parts = [ex.camera(a, e) for a, e in zip(azimuth_deg, elevation_deg)]
    sums = sum(t for t, _ in parts)
    counts = sum(m.astype(np.int64) for _, m in parts)
    viol = int(spacing_violations(_units(azimuth_deg, elevation_deg)[None], min_spacing_deg)[0])
    return (-viol, ex.fitness(sums, counts))


def _worst(f1):
    """Indices of the ``RELOCATE_WORST`` worst targets by f1 (not reconstructable first)."""
    top = np.float32(np.finfo(np.float32).max)
    return np.argsort(-np.where(np.isfinite(f1), f1, top), kind="stable")[:RELOCATE_WORST]


def _few_targets(ev, directions, targets, base_acc, base_cnt):
    """f1 (len(directions), len(targets)) and counts of the network without one camera (sums
    ``base_acc``, counts ``base_cnt``) plus a camera at each of ``directions``, at a few
    ``targets`` only (``NetworkEvaluator.terms_at``: one gather of contiguous rows)."""
    c = ev.counts[np.ix_(directions, targets)] + base_cnt[None, targets]
    acc = ev.terms_at(directions, targets) + base_acc[:, targets].T[None]     # (n, W, k)
    ev.pairs_evaluated += c.size
    return ev.f1_from_sums(np.ascontiguousarray(np.transpose(acc, (0, 2, 1))), c), c


class _FewTargets:
    """``_few_targets`` of one camera trial for a pool of directions (its local moves and the
    coarse relocations), computed in one batch the first time any of them is asked for (one
    gather and one criterion call instead of one each for the relocations and the bounds; the
    values are the same, target by target)."""

    def __init__(self, ev, pool, targets, base_acc, base_cnt):
        self.pool = np.unique(pool)
        self.inputs = (ev, targets, base_acc, base_cnt)
        self.table = None      # (f1, counts) of the pool, once asked for

    def __call__(self, directions):
        if self.table is None:
            ev, targets, base_acc, base_cnt = self.inputs
            self.table = _few_targets(ev, self.pool, targets, base_acc, base_cnt)
        i = np.searchsorted(self.pool, directions)
        return self.table[0][i], self.table[1][i]


def _relocations(ev, units, coarse, dirs, j, base_acc, base_cnt, worst, cos_sep, few=None):
    """Up to ``RELOCATE_TOP`` of the ``coarse`` grid directions (every ``RELOCATE_STRIDE``-th
    azimuth and elevation: the local moves then refine them) anywhere on the sphere for camera j of
    ``dirs``: screened by what they do to the ``worst`` targets of the network without camera j
    (``base_*``: its sums and counts; most of them reconstructed, then the smallest worst f1
    among them), at least the minimum spacing from the other cameras. ``few``: a
    ``_FewTargets`` of the trial whose pool holds ``coarse``, else computed here."""
    if ev.n_targets == 0:
        return np.zeros(0, np.int64)
    cand = coarse[(units[coarse] @ units[np.delete(dirs, j)].T < cos_sep).all(axis=1)]
    f, c = few(cand) if few is not None else _few_targets(ev, cand, worst, base_acc, base_cnt)
    order = np.lexsort((f.max(axis=1), -(c >= 2).sum(axis=1)))[:RELOCATE_TOP]
    return cand[order]


def _move_bounds(ev, cand, base_acc, base_cnt, base_f1, worst, few=None):
    """Upper bounds of the fitness of the networks that put one camera at grid directions
    ``cand``, valid for the networks that capture every region: their worst f1 is at least that
    of the targets the candidate does not observe (unchanged from ``base_f1``) and of the
    ``worst`` targets (computed exactly), and #V at most their targets observed twice.
    ``few``: a ``_FewTargets`` whose pool holds ``cand``, else computed here."""
    counts = ev.counts[cand]
    kept = np.where(np.isfinite(base_f1), base_f1, np.float32(0.0))
    lower = np.where(counts > 0, np.float32(0.0), kept[None]).max(axis=1)
    f, _ = few(cand) if few is not None else _few_targets(ev, cand, worst, base_acc, base_cnt)
    lower = np.maximum(lower, np.where(np.isfinite(f), f, np.float32(0.0)).max(axis=1))
    twice = ((base_cnt[None] + counts) >= 2).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):   # 0 / 0 where lower is 0
        return np.where(lower > 0, twice / lower.astype(np.float64), np.inf)


def _best_move(ev, cand, violations, base_acc, base_cnt, base_f1, worst, current, chunk=8,
               few=None):
    """The best (key, direction) among grid directions ``cand`` for one camera, whose removal
    leaves sums ``base_acc``, counts ``base_cnt`` and f1 ``base_f1``; ``violations``: each
    candidate network's -spacing violations; ``current``: the network's key; ties go to the
    larger direction index; ``best_key`` is None when no candidate is evaluated.

    Branch and bound, when the current network is complete (its fitness is above every graded
    value): a candidate's key is at most (its -violations, its ``_move_bounds``); only the
    candidates whose bound beats the current key as ``_better`` asks are evaluated exactly,
    ``chunk`` at a time in decreasing order of it, until no bound reaches the best key found.
    The others could not be accepted or beat it, so the move chosen is the one a full
    evaluation would choose. Otherwise every candidate is evaluated."""
    left = np.arange(len(cand))
    bound = np.full(len(cand), np.inf)
    if current[1] > ev.floor:
        same = violations == current[0]
        bound[same] = _move_bounds(ev, cand[same], base_acc, base_cnt, base_f1, worst, few)
        left = np.nonzero((violations > current[0])
                          | (same & (bound > current[1] * (1.0 + MIN_GAIN))))[0]
        left = left[np.lexsort((-bound[left], -violations[left]))]
    else:
        chunk = 256
    best_key, best_c = None, None
    while len(left):
        i, left = left[:chunk], left[chunk:]
        c = cand[i]
        f = ev.evaluate_sums(base_acc[None] + ev.terms[c], base_cnt[None] + ev.counts[c],
                             penalise_incomplete=True, graded=True).fitness
        ev.pairs_evaluated += len(c) * ev.n_targets
        b = int(np.lexsort((c, f, violations[i]))[-1])
        k = (int(violations[i][b]), float(f[b]))
        if best_key is None or (k, c[b]) > (best_key, best_c):
            best_key, best_c = k, int(c[b])
        v = violations[left]
        left = left[(v > best_key[0]) | ((v == best_key[0]) & (bound[left] >= best_key[1]))]
    return best_key, best_c


def _grid_climb(problem, dirs, min_spacing, start, share, reach):
    """Stage 1 on grid directions (M,); yields progress in [start, start + share], returns the
    climbed directions and their key (-violations, graded fitness). Camera j's candidates are
    the directions within ``reach`` grid steps and the screened relocations anywhere
    (``_relocations``), the best of them found by ``_best_move``."""
    ev, grid = problem.evaluator, problem.database.grid
    units = _units(*grid.angles())
    na, ne = grid.n_azimuth, grid.n_elevation
    row, column = np.divmod(np.arange(na * ne), na)
    coarse = np.nonzero((row % RELOCATE_STRIDE == 0) & (column % RELOCATE_STRIDE == 0))[0]
    M = len(dirs)
    dirs = np.array(dirs, np.int64)
    acc, cnt = ev.sums(dirs[None])
    cos_sep = np.cos(np.radians(min_spacing)) if min_spacing > 0 else 2.0
    f = ev.evaluate_sums(acc, cnt, penalise_incomplete=True, graded=True).fitness
    current = (-int(spacing_violations(units[dirs][None], min_spacing)[0]), float(f[0]))
    steps = np.arange(-reach, reach + 1)
    unmoved = 0   # trials since the last move: after M of them every camera has failed
    for sweep in range(max(MAX_PASSES, -(-MAX_TRIALS // max(M, 1)))):
        for j in range(M):
            if unmoved >= M:
                break
            ie, ia = divmod(int(dirs[j]), na)
            rows = np.clip(ie + steps, 0, ne - 1)[:, None] * na
            base_acc = acc[0] - ev.terms[dirs[j]]
            base_cnt = cnt[0] - ev.counts[dirs[j]]
            base_f1 = ev.f1_from_sums(base_acc[None], base_cnt[None])[0]
            worst = _worst(base_f1)
            local = (rows + (ia + steps[None, :]) % na).ravel()
            few = _FewTargets(ev, np.concatenate([local, coarse]), worst, base_acc, base_cnt)
            cand = np.concatenate([local, _relocations(ev, units, coarse, dirs, j, base_acc,
                                                       base_cnt, worst, cos_sep, few)])
            cand = np.unique(cand[cand != dirs[j]])
            nets = np.repeat(dirs[None], len(cand), axis=0)
            nets[:, j] = cand
            violations = -spacing_violations(units[nets], min_spacing)
            best_key, best_c = _best_move(ev, cand, violations, base_acc, base_cnt, base_f1,
                                          worst, current, few=few)
            unmoved += 1
            if best_key is not None and _better(best_key, current):
                dirs[j], current, unmoved = best_c, best_key, 0
                acc, cnt = ev.sums(dirs[None])   # afresh: no float32 drift over many moves
            # the climb's length is not known: half the share every two sweeps, never all of it
            yield start + share * (1.0 - 0.5 ** ((sweep + (j + 1) / M) / 2.0))
        if unmoved >= M:
            break
    return dirs, current


def _kicked(rng, dirs, units, min_spacing, n_move):
    """``dirs`` with ``n_move`` random cameras moved to other random grid directions that keep
    the minimum spacing (degrees; ``engines.too_close``) from the other cameras, where there is
    one."""
    dirs = np.array(dirs, np.int64)
    for j in rng.choice(len(dirs), min(n_move, len(dirs)), replace=False):
        free = np.ones(len(units), bool) if min_spacing <= 0 else \
            ~too_close(units @ units[np.delete(dirs, j)].T, min_spacing).any(axis=1)
        free = np.nonzero(free)[0]
        free = free[free != dirs[j]]
        if len(free):
            dirs[j] = rng.choice(free)
    return dirs


def _kicks(problem, dirs, key, min_spacing, rng, kicks, start, share, reach):
    """Stage 2, iterated local search on the grid: ``kicks`` times, move ``KICK_CAMERAS`` cameras
    (in turn) of the best network so far to random directions (``_kicked``), climb again
    (``_grid_climb``) and keep the result when its key beats the best. Yields progress in
    [start, start + share], returns the best directions and key."""
    units = _units(*problem.database.grid.angles())
    part = share / max(kicks, 1)
    for k in range(kicks):
        trial = _kicked(rng, dirs, units, min_spacing, KICK_CAMERAS[k % len(KICK_CAMERAS)])
        trial, trial_key = yield from _grid_climb(problem, trial, min_spacing, start + part * k,
                                                  part, reach)
        if _better(trial_key, key):
            dirs, key = trial, trial_key
    return dirs, key


def _polish(problem, az, el, min_spacing, start, share):
    """Stage 3 on continuous angles; yields progress in [start, start + share]."""
    ex = _Exact(problem)
    lo, hi = problem.sphere.elevation_min_deg, problem.sphere.elevation_max_deg
    az, el = np.array(az, float), np.array(el, float)
    M = len(az)
    parts = [ex.camera(a, e) for a, e in zip(az, el)]
    terms = [t for t, _ in parts]
    masks = [m.astype(np.int64) for _, m in parts]
    sums, counts = sum(terms), sum(masks)

    def viol(a, e):
        return -int(spacing_violations(_units(a, e)[None], min_spacing)[0])

    current = (viol(az, el), ex.fitness(sums, counts))
    step0 = problem.database.grid.step_deg / 2.0
    for level in range(POLISH_LEVELS):
        h = step0 / 2 ** level
        for sweep in range(POLISH_PASSES):
            moved = False
            for j in range(M):
                # a slice per camera: up to four ray casts of one camera (UI timers)
                yield start + share * (level + (sweep + j / M) / POLISH_PASSES) / POLISH_LEVELS
                slow = h / max(np.cos(np.radians(el[j])), 0.25)   # about h of arc in azimuth
                for da, de in ((slow, 0.0), (-slow, 0.0), (0.0, h), (0.0, -h)):
                    a2, e2 = az.copy(), el.copy()
                    a2[j] = np.mod(az[j] + da, 360.0)
                    e2[j] = np.clip(el[j] + de, lo, hi)
                    if e2[j] == el[j] and da == 0.0:
                        continue
                    v = viol(a2, e2)
                    if v < current[0]:
                        continue
                    pairs = ex.pairs(a2[j], e2[j])
                    if v == current[0] and current[1] > problem.evaluator.floor and not (
                            ex.bound(sums - terms[j], counts - masks[j], pairs)
                            > current[1] * (1.0 + MIN_GAIN)):
                        continue   # no exact evaluation could be accepted (ray casts saved)
                    t, m = ex.camera(a2[j], e2[j], pairs)
                    s2, c2 = sums - terms[j] + t, counts - masks[j] + m
                    key = (v, ex.fitness(s2, c2))
                    if _better(key, current):
                        az, el, current, moved = a2, e2, key, True
                        terms[j], masks[j] = t, m.astype(np.int64)
                        sums, counts = sum(terms), sum(masks)
                        break
            if not moved:
                break
        yield start + share * (level + 1) / POLISH_LEVELS
    return az, el, current


def refine_steps(problem, network: Network, settings, grid_reach=GRID_REACH, candidates=None):
    """Refine ``network`` for ``problem`` (a ``planner.Problem``): a generator yielding the
    fraction done in [0, 1], returning the refined ``Network`` (continuous angles in degrees, the
    subnetwork membership of the start it came from, ``fitness`` the exact graded global
    fitness). ``settings``: any object with ``min_camera_spacing_deg`` (``EngineSettings`` or
    ``PlanSettings``); ``grid_reach``: grid steps a camera may move per trial (a large value
    tries every direction: the best-known search of scripts/reproduce_paper.py);
    ``candidates``: networks to start from (default ``[network]``, e.g. the best of each island
    of ``engines.Islands``): each is climbed on the grid, the best climbed one is kicked
    ``settings.refine_kicks`` times (default ``REFINE_KICKS``; random with ``settings.seed``) and
    the best network then is polished."""
    spacing = float(settings.min_camera_spacing_deg)
    kicks = int(getattr(settings, "refine_kicks", REFINE_KICKS))
    grid = problem.database.grid
    starts = list(candidates) if candidates else [network]
    az0 = np.asarray(network.azimuth_deg, float)
    el0 = np.asarray(network.elevation_deg, float)
    start = exact_key(problem, az0, el0, spacing)
    weight = 0.3 * len(starts) + 0.15 * kicks + 0.7
    climb_share, kick_share = 0.3 * len(starts) / weight, 0.15 * kicks / weight
    part = climb_share / len(starts)
    best = None
    for k, cand in enumerate(starts):
        dirs0 = grid.nearest(np.asarray(cand.azimuth_deg, float),
                             np.asarray(cand.elevation_deg, float))
        dirs, key = yield from _grid_climb(problem, dirs0, spacing, part * k, part, grid_reach)
        if best is None or _better(key, best[0]):
            best = (key, dirs, np.asarray(cand.subnetwork, int))
    key, dirs, subnetwork = best
    rng = np.random.default_rng([getattr(settings, "seed", 0), 1])   # apart from the engine's
    dirs, key = yield from _kicks(problem, dirs, key, spacing, rng, kicks, climb_share,
                                  kick_share, grid_reach)
    gaz, gel = grid.angles()
    done = climb_share + kick_share
    az, el, key = yield from _polish(problem, gaz[dirs], gel[dirs], spacing, done, 1.0 - done)
    if not key > start:   # never worse than the start, evaluated the same exact way
        az, el, key, subnetwork = az0, el0, start, np.asarray(network.subnetwork, int)
    yield 1.0
    return Network(az, el, subnetwork, key[1])
