"""Feasibility figures against brute force on small random instances (core/feasibility.py)."""
import itertools

import numpy as np
import pytest

from parisian_addon.core import feasibility as fe


def _best_twice_seen(V, M):
    """The most targets any M of the D directions observe at least twice (every subset)."""
    best = 0
    for S in itertools.combinations(range(len(V)), M):
        best = max(best, int((V[list(S)].sum(axis=0) >= 2).sum()))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_coverage_bound_is_never_below_the_best_network(seed):
    rng = np.random.default_rng(seed)
    D, T, M = 12, 60, 4
    # directions see overlapping patches of targets: no network of 4 sees every target twice
    centre = rng.uniform(0, T, D)
    width = rng.uniform(6, 16, D)
    idx = np.arange(T)
    V = np.abs((idx[None, :] - centre[:, None] + T / 2) % T - T / 2) < width[:, None] / 2
    best = _best_twice_seen(V, M)
    dirs = np.eye(D)     # orthogonal: no spacing rule in the greedy
    _, greedy = fe.greedy_network(V, M, dirs)
    bound = fe.coverage_bound(V, M, lower=greedy)
    assert greedy <= best <= bound + 1e-6
    assert bound < T                 # informative: it proves that not every target is reachable
    assert bound <= 1.5 * best + 2   # and not far above the truth on these instances


def test_coverage_bound_equals_the_relaxations_optimum_on_closed_form_cases():
    V = np.zeros((6, 10), bool)
    V[0] = V[1] = True               # two directions see everything: every target is reachable
    assert fe.coverage_bound(V, 2) == pytest.approx(10.0)
    # one camera: the relaxation's optimum is y_t = 1/2 for every target (x split over the two
    # directions), T / 2, although no target can be seen twice; the bound is that value
    assert fe.coverage_bound(V, 1) == pytest.approx(5.0, abs=0.05)
    assert fe.coverage_bound(V[2:], 3) == pytest.approx(0.0, abs=1e-6)   # nothing is seen


def test_spread_enough_against_all_pairs():
    """A target counts when some two of its observing directions are the spacing apart: checked
    against every pair of every target on random directions and visibility."""
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(40, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    # targets seen from small caps around random axes, some narrower than the spacing
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    half = rng.uniform(5, 60, 300)
    V = (dirs @ axes.T) > np.cos(np.radians(half))[None, :]
    for spacing in (0.0, 10.0, 35.0):
        got = fe.spread_enough(V, dirs, spacing)
        for t in range(V.shape[1]):
            d = dirs[V[:, t]]
            ang = np.degrees(np.arccos(np.clip(d @ d.T, -1, 1)))
            want = len(d) >= 2 and (ang.max() >= spacing if spacing > 0 else True)
            assert got[t] == want, (spacing, t)
        assert 0 < got.sum() < V.shape[1] or spacing == 0.0


def test_spread_enough_agrees_with_the_engines_spacing_at_the_boundary():
    """Two directions the spacing apart (to rounding) cannot both be cameras of a network by
    engines.spacing_violations, so a target seen only from them is not reconstructable."""
    from parisian_addon.core import engines
    for a, b in [(160.0, 170.0), (0.0, 10.0), (75.0, 85.0)]:
        ang = np.radians([a, b])
        dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros(2)], axis=1)
        allowed = engines.spacing_violations(dirs[None], 10.0)[0] == 0
        V = np.ones((2, 1), bool)
        assert bool(fe.spread_enough(V, dirs, 10.0)[0]) == allowed
        assert bool(fe.spread_enough(V, dirs, 9.9)[0])
