"""GA variation operators against their definitions: DEAP's reference formulas, counting, hand cases."""
import random

import numpy as np
import pytest
from deap import tools

from parisian_addon.core import engines
from parisian_addon.core import variation as ops

N = 20000


def _ks(a, b):
    """Two-sample Kolmogorov-Smirnov statistic and its 0.1 % critical value."""
    a, b = np.sort(a), np.sort(b)
    grid = np.concatenate([a, b])
    d = np.abs(np.searchsorted(a, grid, "right") / len(a) - np.searchsorted(b, grid, "right") / len(b))
    return d.max(), 1.95 * np.sqrt((len(a) + len(b)) / (len(a) * len(b)))


def test_sbx_elevation_matches_deap_bounded():
    random.seed(0)
    rng = np.random.default_rng(0)
    lo, hi, eta = 0.0, 80.0, 15.0
    deap_children = []
    for _ in range(N):
        c1, c2 = tools.cxSimulatedBinaryBounded([20.0], [70.0], eta, lo, hi)
        deap_children.append(c1[0])
    pa = np.tile([100.0, 20.0], (N, 1))  # azimuth gene, elevation gene
    pb = np.tile([100.0, 70.0], (N, 1))
    ours, _ = ops.sbx(pa, pb, (lo, hi), eta, rng)
    d, crit = _ks(ours[:, 1], np.array(deap_children))
    assert d < crit
    assert ours[:, 1].min() >= lo and ours[:, 1].max() <= hi
    # about half the genes are crossed: the rest keep the parent's value
    assert np.mean(ours[:, 1] == 20.0) == pytest.approx(0.5, abs=0.02)


def test_sbx_azimuth_wraps_like_unbounded_deap_on_the_circle():
    random.seed(1)
    rng = np.random.default_rng(1)
    eta = 15.0
    ref = []
    for _ in range(N):
        if random.random() < 0.5:
            ref.append(350.0)
        else:
            c1, _ = tools.cxSimulatedBinary([350.0], [370.0], eta)  # 10 deg is 370 unwrapped
            ref.append(c1[0] % 360.0)
    pa = np.tile([350.0, 30.0], (N, 1))
    pb = np.tile([10.0, 30.0], (N, 1))
    ours, _ = ops.sbx(pa, pb, (0.0, 80.0), eta, rng)
    # compare on the circle, centred on 0 deg: children stay near the parents, never near 180
    wrap = lambda a: np.mod(np.asarray(a) + 180.0, 360.0) - 180.0
    d, crit = _ks(wrap(ours[:, 0]), wrap(ref))
    assert d < crit
    assert np.all((ours[:, 0] >= 0) & (ours[:, 0] < 360))
    assert np.abs(wrap(ours[:, 0])).max() < 90


def test_polynomial_mutation_matches_deap_bounded():
    random.seed(2)
    rng = np.random.default_rng(2)
    lo, hi, eta = 0.0, 80.0, 20.0
    ref = [tools.mutPolynomialBounded([70.0], eta, lo, hi, 1.0)[0][0] for _ in range(N)]
    pop = np.tile([200.0, 70.0], (N, 1))
    ours = ops.mutate(pop, (lo, hi), eta, 1.0, rng)
    d, crit = _ks(ours[:, 1], np.array(ref))
    assert d < crit
    # azimuth: DEAP's bounded formula with bounds +-180 around the gene, then wrapped
    random.seed(3)
    ref_az = [tools.mutPolynomialBounded([200.0], eta, 20.0, 380.0, 1.0)[0][0] % 360 for _ in range(N)]
    d, crit = _ks(ours[:, 0], np.array(ref_az))
    assert d < crit


def test_mutation_probability_is_per_gene():
    rng = np.random.default_rng(4)
    pop = np.tile([100.0, 40.0, 200.0, 10.0], (5000, 1))
    out = ops.mutate(pop, (0.0, 80.0), 20.0, 0.05, rng)
    assert np.mean(out != pop) == pytest.approx(0.05, abs=0.005)


def test_stochastic_remainder_counts():
    rng = np.random.default_rng(5)
    f = np.array([3.5, 1.2, 0.3, 2.0, 0.0])
    n = 10
    expected = n * f / f.sum()          # 5.0, 1.714, 0.4286, 2.857, 0
    floor = np.floor(expected)
    frac = expected - floor
    extra = np.zeros(len(f))
    trials = 4000
    for _ in range(trials):
        counts = np.bincount(ops.stochastic_remainder(f, n, rng), minlength=len(f))
        assert counts.sum() == n
        assert np.all(counts >= floor)   # the whole part of the expectation is always given
        assert counts[4] == 0            # zero fitness is never selected
        extra += counts - floor
    # the remaining slots are drawn in proportion to the fractional parts
    remaining = n - floor.sum()
    np.testing.assert_allclose(extra / trials, remaining * frac / frac.sum(), atol=0.04)


def test_stochastic_remainder_all_zero_is_uniform():
    rng = np.random.default_rng(6)
    idx = ops.stochastic_remainder(np.zeros(4), 4000, rng)
    assert np.bincount(idx, minlength=4).min() > 850


def test_hausdorff_and_sharing_hand_cases():
    a = np.array([[0, 0, 0], [1, 0, 0]], float)
    b = np.array([[0, 0, 0], [0, 3, 0]], float)
    c = np.array([[1, 0, 0], [0, 0, 0]], float)   # the same set as a, in another order
    d = engines.hausdorff(np.stack([a, b, c]))
    # a->b: max(min(0, 3), min(1, sqrt(10))) = 1; b->a: max(0, min(3, sqrt(10))) = 3
    assert d[0, 1] == pytest.approx(3.0) and d[1, 0] == pytest.approx(3.0)
    assert d[0, 2] == pytest.approx(0.0)
    assert d[1, 2] == pytest.approx(3.0)
    dist = np.array([[0.0, 0.25, 1.0], [0.25, 0.0, 0.5], [1.0, 0.5, 0.0]])
    div = engines.sharing_divisor(dist, 0.75)
    np.testing.assert_allclose(div, [1 + (1 - 0.25 / 0.75), 1 + (1 - 0.25 / 0.75) + (1 - 0.5 / 0.75),
                                     1 + (1 - 0.5 / 0.75)])


def _hausdorff_brute_force(a, b):
    """max over both ways of (max over one set of the distance to the nearest of the other)."""
    def one_way(p, q):
        return max(min(float(np.linalg.norm(x - y)) for y in q) for x in p)
    return max(one_way(a, b), one_way(b, a))


@pytest.mark.parametrize("n", [1, 3, 5])
def test_hausdorff_on_the_unit_sphere_equals_brute_force(n):
    rng = np.random.default_rng(40 + n)
    points = rng.normal(size=(7, n, 3))
    points /= np.linalg.norm(points, axis=-1, keepdims=True)
    expected = np.array([[_hausdorff_brute_force(a, b) for b in points] for a in points])
    np.testing.assert_allclose(engines.hausdorff(points), expected, atol=1e-12)
    unit = engines.hausdorff_unit(points)
    np.testing.assert_allclose(unit, expected, atol=1e-6)   # sqrt(2 - 2 cos) near 0
    np.testing.assert_array_equal(unit, unit.T)


def test_hausdorff_unit_is_not_the_one_way_distance():
    # a is inside b, so a -> b is 0 while b -> a is the chord to b's far point
    a = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    b = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    d = engines.hausdorff_unit(np.stack([a, b]))
    assert d[0, 1] == pytest.approx(np.sqrt(2.0)) and d[1, 0] == pytest.approx(np.sqrt(2.0))


def test_aggregation_skips_individuals_within_the_sharing_radius():
    f = np.array([5.0, 4.0, 3.0, 2.0, 1.0])
    dist = np.full((5, 5), 2.0)
    np.fill_diagonal(dist, 0.0)
    dist[0, 1] = dist[1, 0] = 0.2          # 1 is a near copy of 0
    dist[2, 3] = dist[3, 2] = 0.5
    assert list(engines.aggregate(f, dist, 3, 0.75)) == [0, 2, 4]
    # not enough distinct individuals: the rest is filled with the best not chosen
    assert list(engines.aggregate(f[:4], dist[:4, :4], 3, 0.75)) == [0, 2, 1]


def test_redistribution_hand_case():
    f = np.array([10.0, 6.0, 4.0, 2.0])
    out = engines.redistribute(f, members=np.array([0, 1]), misses_uncovered=[True, False, True, False],
                               ratio=1.5, lambda1=1.0, lambda2=0.5)
    # members: f + 1.0 * f * 0.5; 2 covers a missed region: 4 + 0.5 * (10 - 4); 3 unchanged;
    # 0 is a member, so it is not boosted as well
    np.testing.assert_allclose(out, [15.0, 9.0, 7.0, 2.0])


def test_best_network_ties_go_to_more_captured_targets():
    from parisian_addon.core.fitness import Evaluation
    ev = lambda f, n: Evaluation(np.array(f, float), None, None, np.array(n))
    assert engines._best_index(ev([1.0, 1.0, 5.0, 1.0], [10, 50, 3, 20])) == 2
    # every network incomplete (fitness 1): the one capturing the most targets
    assert engines._best_index(ev([1.0, 1.0, 1.0], [10, 50, 20])) == 1


@pytest.mark.parametrize("pc", [0.95, 0.3])
def test_crossover_probability_is_the_share_of_pairs_crossed(pc):
    # equal fitness, no mutation: a pair is unchanged unless it is crossed and at least one of its
    # 6 genes is crossed (probability 1 - 0.5^6), so the share of children that are not copies of
    # a parent is pc (1 - 1/64)
    rng = np.random.default_rng(4)
    K = 4000
    pop = np.column_stack([rng.uniform(0, 360, K), rng.uniform(5, 75, K)] * 3)
    children = ops.reproduce(pop, np.ones(K), (0.0, 80.0), rng, crossover_probability=pc,
                             mutation_probability=0.0)
    copies = {tuple(r) for r in pop}
    new = np.mean([tuple(r) not in copies for r in children])
    assert new == pytest.approx(pc * (1 - 0.5 ** 6), abs=0.03)


class _Scripted:
    """An rng whose ``random(shape)`` hands out preset uniforms, in order."""

    def __init__(self, values):
        self.values = list(values)

    def random(self, shape):
        n = int(np.prod(shape)) if shape != () else 1
        out, self.values = np.array(self.values[:n]), self.values[n:]
        return out.reshape(shape) if shape != () else out[0]


def _deap_with(monkeypatch, values):
    it = iter(values)
    monkeypatch.setattr(random, "random", lambda: next(it))


def test_operators_equal_deap_for_the_same_random_numbers(monkeypatch):
    """Exact agreement, gene by gene, when both draw the same uniforms (DEAP draws them from
    ``random.random``: crossover choice, spread, swap per gene; choice, spread per mutation)."""
    u = np.random.default_rng(5).random((300, 2))
    parents = np.random.default_rng(6).uniform([0, 0], [80, 80], (300, 2))
    for (r, s), (p1, p2) in zip(u, parents):
        eta = 15.0
        _deap_with(monkeypatch, [0.0, r, s])            # cross this gene, spread r, swap s
        d1, d2 = tools.cxSimulatedBinaryBounded([p1], [p2], eta, 0.0, 80.0)
        o1, o2 = ops.sbx_bounded(np.array([p1]), np.array([p2]), eta, 0.0, 80.0, _Scripted([r, s]))
        np.testing.assert_allclose([o1[0], o2[0]], [d1[0], d2[0]], rtol=1e-12, atol=1e-12)
        _deap_with(monkeypatch, [r])
        d1, d2 = tools.cxSimulatedBinary([p1 * 4.0], [p2 * 4.0], eta)
        o1, o2 = ops.sbx_unbounded(np.array([p1 * 4.0]), np.array([p2 * 4.0]), eta, _Scripted([r]))
        np.testing.assert_allclose([o1[0], o2[0]], [d1[0], d2[0]], rtol=1e-12, atol=1e-12)
        _deap_with(monkeypatch, [0.0, r])               # mutate this gene, then the draw r
        d = tools.mutPolynomialBounded([p1], 20.0, 0.0, 80.0, 1.0)[0]
        o = ops.polynomial_bounded(np.array([p1]), 20.0, 0.0, 80.0, _Scripted([r]))
        np.testing.assert_allclose(o[0], d[0], rtol=1e-12, atol=1e-12)


def test_symmetric_storage_round_trips_on_batches():
    from parisian_addon.core import covariance as cov
    A = np.random.default_rng(7).normal(size=(4, 5, 3, 3))
    S = A + np.swapaxes(A, -1, -2)
    s6 = cov.sym6(S)
    assert s6.shape == (4, 5, 6)
    np.testing.assert_array_equal(cov.full3(s6), S)
