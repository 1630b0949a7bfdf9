"""The graded criterion: eq. 5-6 unchanged where they are defined, coverage first elsewhere
(hand-computed case), the same ranking at any scene scale, and on the built-in object every
complete network above every incomplete one."""
import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import covariance as cov
from parisian_addon.core import default_object, planner
from parisian_addon.core.fitness import GUARD, NetworkEvaluator


def _diag(a, b, c):
    return [a, b, c, 0.0, 0.0, 0.0]


@pytest.fixture(scope="module")
def tiny():
    """4 targets (regions 0, 0, 1, 1), 4 directions, ML terms diagonal so that every f1 is
    1 / (the smallest summed diagonal entry)."""
    T, D = 4, 4
    terms = np.zeros((D, T, 6), np.float32)
    vis = np.zeros((D, T), bool)
    for d, targets, diag in [(0, (0, 1), (1, 2, 4)), (1, (0, 1), (3, 2, 1)),
                             (2, (2, 3), (2, 2, 2)), (3, (0, 2, 3), (1, 1, 1))]:
        for t in targets:
            terms[d, t] = _diag(*diag)
            vis[d, t] = True
    return NetworkEvaluator(terms, vis, np.array([0, 0, 1, 1]), 2, cov.ML, 1.0)


def test_hand_computed_case(tiny):
    # every direction: t0 diag(5,5,6) -> f1 0.2, t1 diag(4,4,5) -> 0.25, t2 = t3 diag(3,3,3) -> 1/3
    assert tiny.reference == pytest.approx(4 / (1 / 3), rel=1e-6)
    floor = GUARD * 12.0

    def both(nets, glob):
        nets = np.array(nets)
        return (tiny.evaluate(nets, penalise_incomplete=glob).fitness,
                tiny.evaluate(nets, penalise_incomplete=glob, graded=True).fitness)

    # complete: eq. 6 = #V / max f1 = 4 / (1/3) = 12, bit for bit the paper's value
    paper, graded = both([[0, 1, 2, 3]], True)
    assert graded[0] == paper[0] == pytest.approx(12.0, rel=1e-6)
    # incomplete: the paper's 1; graded (n_captured + (credit + x / (1 + x) + 1) / (2T + 2)) / (R + 1)
    # with x = eq. 5 / reference. [0, 1]: region 0 (f1 0.25 on t0, t1), credit 2 + 2, x = 8 / 12;
    # [2, 3]: region 1 (f1 1/3), t0 seen once: credit 2 + 2 + 1, x = 6 / 12
    paper, graded = both([[0, 1], [2, 3]], True)
    np.testing.assert_array_equal(paper, 1.0)
    r = lambda n, c, x: floor * (n + (c + x / (1 + x) + 1) / 10) / 3
    np.testing.assert_allclose(graded, [r(1, 4, 8 / 12), r(1, 5, 6 / 12)], rtol=1e-6)
    assert graded[1] > graded[0]   # seeing t0 once counts, although [0, 1] is more precise
    # local fitness (eq. 5): unchanged wherever a region is captured ...
    paper, graded = both([[0, 1], [2, 3]], False)
    np.testing.assert_array_equal(graded, paper)
    np.testing.assert_allclose(paper, [8.0, 6.0], rtol=1e-6)
    # ... graded where none is: [0] sees t0, t1 once (credit 2), [3] sees t0, t2, t3 (credit 3)
    paper, graded = both([[0], [3]], False)
    np.testing.assert_array_equal(paper, 0.0)
    np.testing.assert_allclose(graded, [r(0, 2, 0), r(0, 3, 0)], rtol=1e-6)


def test_same_ranking_at_any_scene_scale(tiny):
    """A millimetre scene has f1 1e6 times a metre scene's: every value scales by 1e-6."""
    terms = np.transpose(tiny.terms, (0, 2, 1))[:, np.argsort(tiny.order)]
    mm = NetworkEvaluator(terms, tiny.counts[:, np.argsort(tiny.order)] > 0, np.array([0, 0, 1, 1]),
                          2, cov.ML, 1e-6)
    for nets in ([[0, 1, 2, 3]], [[0, 1], [2, 3], [0, 3]], [[0], [3], [2]]):
        for glob in (False, True):
            a = tiny.evaluate(np.array(nets), penalise_incomplete=glob, graded=True).fitness
            b = mm.evaluate(np.array(nets), penalise_incomplete=glob, graded=True).fitness
            np.testing.assert_allclose(b, a * 1e-6, rtol=1e-6)


@pytest.fixture(scope="module")
def problem():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return planner.prepare(bm.mesh_data(bm.create_default_object()), planner.PlanSettings(radius=default_object.REPRODUCTION_RADIUS))


def test_coverage_always_ranks_first_on_the_builtin_object(problem):
    ev = problem.evaluator
    rng = np.random.default_rng(4)
    D = problem.database.visible.shape[0]
    nets = np.concatenate([rng.integers(0, D, (400, 9)), rng.integers(0, D, (400, 3))[:, [0, 1, 2] * 3]])
    g = ev.evaluate(nets, penalise_incomplete=True, graded=True)
    assert np.all(g.fitness > 0) and np.all(np.isfinite(g.fitness))
    # coverage counted independently: from the database's visibility and f1 of each network
    keep = ~problem.excluded
    seen = problem.database.visible[:, keep][nets].sum(axis=1)             # (B, T) original order
    f1 = ev.target_f1(nets)[:, np.argsort(ev.order)]
    region = problem.target_region[keep]
    recon = np.isfinite(f1)
    regions = np.array([[recon[b, region == r].all() for r in range(6)] for b in range(len(nets))])
    n_regions = regions.sum(axis=1)
    credit = (seen > 0).sum(axis=1) + recon.sum(axis=1)
    complete = n_regions == 6
    assert 0 < complete.sum() < len(nets)
    assert g.fitness[complete].min() > g.fitness[~complete].max()
    # among incomplete networks: more regions, or as many and more credit, is higher
    inc = np.nonzero(~complete)[0]
    key = n_regions[inc] * 10 ** 6 + credit[inc]
    more = key[:, None] > key[None, :]
    assert np.all(g.fitness[inc][:, None] > g.fitness[inc][None, :], where=more)
    # complete networks keep eq. 6 exactly
    paper = ev.evaluate(nets, penalise_incomplete=True)
    np.testing.assert_array_equal(g.fitness[complete], paper.fitness[complete])


def _diagonal_instance(rng, seen_share, first_terms=None, T=12, D=9, R=3):
    """A random coverage-first instance with diagonal ML terms: (terms, visibility, evaluator);
    the network (0, 1, 2) reconstructs every target (with ``first_terms`` as its terms)."""
    vis = rng.random((D, T)) < seen_share
    vis[:3] = True
    terms = np.zeros((D, T, 6), np.float32)
    terms[..., :3] = rng.uniform(0.5, 3.0, (D, T, 3)) * vis[..., None]
    if first_terms is not None:
        terms[:3, :, :3] = first_terms
    ev = NetworkEvaluator(terms, vis, rng.integers(0, R, T), R, cov.ML, 1.0)
    ev.coverage_first = True
    return terms, vis, ev


def _assert_ordered_by(fit, keys):
    """Every pair of networks whose keys differ clearly (the count, or the precision by more
    than float32 noise) is ordered by its key."""
    for i, ki in enumerate(keys):
        for j, kj in enumerate(keys):
            if ki[0] != kj[0] or abs(ki[1] - kj[1]) > 1e-5 * max(ki[1], kj[1]):
                assert (fit[i] > fit[j]) == (ki > kj), (ki, kj, fit[i], fit[j])


def _orders_differ(a, b):
    """Whether two fitness vectors order some pair of networks differently."""
    return bool((np.sign(np.subtract.outer(a, a)) != np.sign(np.subtract.outer(b, b))).any())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_coverage_first_orders_by_targets_reconstructed_then_precision(seed):
    """Automatic regions (``coverage_first``): on random instances, every pair of networks is
    ordered as the lexicographic key (targets reconstructed, then targets / worst f1 over them)
    recounted here with the closed-form f1 of each target, regions aside; a network that
    reconstructs every target keeps eq. 6 and ranks above all others."""
    rng = np.random.default_rng(seed)
    terms, vis, ev = _diagonal_instance(rng, 0.45)
    T, D = vis.shape[1], vis.shape[0]
    nets = np.array([rng.choice(D, 3, replace=False) for _ in range(60)] + [np.arange(3)])
    fit = ev.evaluate(nets, penalise_incomplete=True, graded=True).fitness

    def key(net):
        summed = terms[net].astype(np.float64).sum(axis=0)
        count = vis[net].sum(axis=0)
        f1 = np.where(count >= 2, 1.0 / summed[:, :3].min(axis=1), np.inf)  # diagonal ML terms
        ok = np.isfinite(f1)
        return ok.sum(), (ok.sum() / f1[ok].max()) if ok.any() else 0.0

    keys = [key(n) for n in nets]
    _assert_ordered_by(fit, keys)
    full = [i for i, k in enumerate(keys) if k[0] == T]
    assert full
    for i in full:   # eq. 6 itself (float32 terms)
        assert fit[i] == pytest.approx(keys[i][1], rel=1e-5)
        assert fit[i] > GUARD * ev.reference
    # regions first (painted regions) orders some pair the other way: the rule is not idle
    ev.coverage_first = False
    assert _orders_differ(fit, ev.evaluate(nets, penalise_incomplete=True, graded=True).fitness)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_with_a_spec_coverage_first_orders_by_targets_within_it_then_their_precision(seed):
    """A precision spec (``spec2``, sigma total squared) with coverage first: every pair of
    networks is ordered as (targets whose trace of Lambda_X is within the spec, then their
    number / the worst f1 among them), recounted with the closed form of diagonal ML terms (the
    trace is the sum of the inverses); a network that measures every target within the spec keeps
    eq. 6. Without the spec the same networks order some pair the other way."""
    rng = np.random.default_rng(10 + seed)
    # the network (0, 1, 2): terms 4 each, trace 3 / 12 for every target
    terms, vis, ev = _diagonal_instance(rng, 0.5, first_terms=4.0)
    T, D = vis.shape[1], vis.shape[0]
    ev.spec2 = 1.0
    nets = np.array([rng.choice(D, 3, replace=False) for _ in range(80)] + [np.arange(3)])
    fit = ev.evaluate(nets, penalise_incomplete=True, graded=True).fitness

    def key(net):
        summed = terms[net].astype(np.float64).sum(axis=0)[:, :3]
        count = vis[net].sum(axis=0)
        with np.errstate(divide="ignore"):     # a target no camera sees: zero terms
            f1 = np.where(count >= 2, 1.0 / summed.min(axis=1), np.inf)
            trace = np.where(count >= 2, (1.0 / summed).sum(axis=1), np.inf)
        good = np.isfinite(f1) & (trace <= 1.0)
        return good.sum(), (good.sum() / f1[good].max()) if good.any() else 0.0

    keys = [key(n) for n in nets]
    assert len({k[0] for k in keys}) > 3             # the spec splits the networks finely
    _assert_ordered_by(fit, keys)
    assert keys[-1][0] == T and fit[-1] == pytest.approx(keys[-1][1], rel=1e-5)
    ev.spec2 = None
    assert _orders_differ(fit, ev.evaluate(nets, penalise_incomplete=True, graded=True).fitness)


def test_criterion_and_trace_against_the_inverted_matrices():
    """f1 and the trace from one inversion equal the largest diagonal element and the trace of
    the covariance matrices inverted by numpy (linear and ML terms of random cameras), inf where
    a point is seen once."""
    rng = np.random.default_rng(4)
    X = rng.normal(size=(6, 3))
    for model in (cov.LINEAR, cov.ML):
        P = []
        for _ in range(4):
            c = rng.normal(size=3) * 6.0
            R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
            P.append(np.hstack([R, -R @ c[:, None]]))
        P = np.array(P)
        G, w = cov.observation_terms(P, X)
        t = cov.model_terms(G, w, np.full(w.shape, 0.01), model)     # (T, C, k)
        sums = t.sum(axis=1).astype(np.float64)
        count = np.array([4, 4, 4, 4, 4, 1])
        f1, tr = cov.criterion_and_trace(sums, count, model)
        Q = cov.covariance_matrices(sums[:5], count[:5], model)
        np.testing.assert_allclose(f1[:5], np.diagonal(Q, axis1=1, axis2=2).max(axis=1),
                                   rtol=1e-9)
        np.testing.assert_allclose(tr[:5], np.trace(Q, axis1=1, axis2=2), rtol=1e-9)
        assert np.isinf(f1[5]) and np.isinf(tr[5])
        np.testing.assert_array_equal(f1, cov.criterion(sums, count, model))
