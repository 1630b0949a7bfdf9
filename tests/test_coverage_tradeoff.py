"""scripts/coverage_tradeoff.py: its scores are counted again by brute force on a small random
visibility table, and each climb ends where no single move of one camera gains."""
import itertools
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "scripts"))
import coverage_tradeoff as ct  # noqa: E402


def _case(seed=0, D=24, T=40, R=3, M=3):
    rng = np.random.default_rng(seed)
    V = rng.random((D, T)) < 0.35
    region = rng.integers(0, R, T)
    need = np.array([max(1, int(0.8 * (region == r).sum())) for r in range(R)])
    a = rng.uniform(0, 2 * np.pi, D)
    e = rng.uniform(0, 0.5 * np.pi, D)
    dirs = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], 1)
    return ct.Climb(V, region, need, dirs, 10.0, M), V, region, need, dirs


def _brute(V, region, need, net):
    seen = [sum(int(V[d, t]) for d in net) >= 2 for t in range(V.shape[1])]
    regions = sum(sum(s for s, g in zip(seen, region) if g == r) >= need[r] for r in range(len(need)))
    return sum(seen), regions


def _spaced(dirs, net, cos_min):
    return all(dirs[i] @ dirs[j] < cos_min - 1e-12 for i, j in itertools.combinations(net, 2))


def test_scores_match_a_brute_force_count():
    climb, V, region, need, _ = _case()
    for net in itertools.combinations(range(len(V)), 3):
        covered, regions = _brute(V, region, need, net)
        assert climb.score(list(net), False) == (covered, regions)
        assert climb.score(list(net), True)[0] == regions * ct.SCALE + covered


def test_each_climb_ends_where_no_single_move_gains():
    for seed in range(3):
        climb, V, region, need, dirs = _case(seed)
        start = climb.random_network(np.random.default_rng(seed))
        assert _spaced(dirs, start, np.cos(np.radians(climb.spacing_deg)))
        for first in (False, True):
            net, covered, regions = climb.run(start, first)
            assert _spaced(dirs, net, np.cos(np.radians(climb.spacing_deg)))
            assert (covered, regions) == _brute(V, region, need, net)
            end = climb.score(net, first)[0]
            assert end >= climb.score(start, first)[0]
            for i, d in itertools.product(range(len(net)), range(len(V))):
                moved = list(net)
                moved[i] = d
                if d not in net and _spaced(dirs, moved, np.cos(np.radians(climb.spacing_deg))):
                    assert climb.score(moved, first)[0] <= end
