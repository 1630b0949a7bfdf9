"""The batched evaluator on a hand-built database with several regions: per-region f1, capture
(strict and relaxed) and #V worked out by hand (ML terms diag(a) per observation, so a target
seen by cameras with weights a_j has f1 = 1 / sum a_j)."""
import numpy as np
import pytest

from parisian_addon.core import covariance as cov
from parisian_addon.core.fitness import NetworkEvaluator

# 3 directions x 5 targets; regions [0, 0, 1, 1, 2]
VISIBLE = np.array([[1, 1, 0, 0, 1],
                    [1, 1, 1, 1, 1],
                    [0, 1, 1, 1, 0]], bool)
WEIGHT = np.array([[1.0, 2.0, 0.0, 0.0, 4.0],
                   [3.0, 1.0, 5.0, 0.5, 1.0],
                   [0.0, 6.0, 2.0, 7.0, 0.0]])
REGION = np.array([1, 0, 2, 1, 0])      # deliberately not sorted: the evaluator sorts


def evaluator(fraction=1.0, term_scale=4.0):
    # the database stores terms divided by term_scale (its f1 comes out term_scale too large)
    terms = np.zeros((3, 5, 6))
    terms[..., :3] = (WEIGHT * VISIBLE)[..., None] / term_scale   # diag(a) as (xx, yy, zz, 0, 0, 0)
    return NetworkEvaluator(terms, VISIBLE, REGION, 3, cov.ML, term_scale, fraction)


def hand_f1(network):
    w = WEIGHT[list(network)].sum(0)
    n = VISIBLE[list(network)].sum(0)
    return np.where(n >= 2, 1.0 / np.where(w > 0, w, 1.0), np.inf)


@pytest.mark.parametrize("network", [(0, 1), (1, 2), (0, 2), (0, 1, 2)])
def test_per_region_f1_capture_and_count_match_the_hand_computation(network):
    ev = evaluator()
    got = ev.evaluate(np.array([network]))
    f1 = hand_f1(network)
    for r in range(3):
        m = REGION == r
        captured = bool(np.isfinite(f1[m]).all())
        assert got.captured[0, r] == captured, (network, r)
        if captured:
            assert got.region_f1[0, r] == pytest.approx(f1[m].max(), rel=1e-6)
        else:
            assert got.region_f1[0, r] == np.inf
    in_captured = np.isin(REGION, [r for r in range(3) if got.captured[0, r]])
    assert got.n_visible[0] == int((in_captured & np.isfinite(f1)).sum())


def test_complete_network_scores_the_papers_global_fitness():
    ev = evaluator()
    net = np.array([[0, 1, 2]])
    f1 = hand_f1((0, 1, 2))
    assert np.isfinite(f1).all()
    expected = 5 / f1.max()                  # #V / max f1 over every target
    assert ev.evaluate(net, penalise_incomplete=True).fitness[0] == pytest.approx(expected, rel=1e-6)
    assert ev.evaluate(net).fitness[0] == pytest.approx(expected, rel=1e-6)


def test_relaxed_capture_counts_only_the_reconstructable_targets():
    # (0, 1): targets 0, 1, 4 reconstructable, 2 and 3 seen once
    strict, relaxed = evaluator(1.0), evaluator(0.5)
    net = np.array([[0, 1]])
    assert strict.evaluate(net).captured[0].tolist() == [True, False, False]
    r = relaxed.evaluate(net)
    # region 1 = targets {0, 3}: one of two reconstructable is enough at 0.5; region 2 = {2}: none
    assert r.captured[0].tolist() == [True, True, False]
    f1 = hand_f1((0, 1))
    assert r.region_f1[0, 1] == pytest.approx(f1[0], rel=1e-6)
    assert r.n_visible[0] == 3


def test_a_batch_equals_its_networks_one_by_one_and_counts_its_work():
    nets = [(0, 1), (1, 2), (0, 2), (2, 1)]
    ev = evaluator()
    batch = ev.evaluate(np.array(nets), penalise_incomplete=True)
    assert ev.pairs_evaluated == len(nets) * 2 * 5
    local = evaluator().evaluate(np.array(nets))
    for i, net in enumerate(nets):
        one = evaluator().evaluate(np.array([net]), penalise_incomplete=True)
        alone = evaluator().evaluate(np.array([net]))
        assert local.fitness[i] == pytest.approx(alone.fitness[0], rel=1e-6)
        np.testing.assert_array_equal(batch.captured[i], one.captured[0])
        np.testing.assert_allclose(batch.region_f1[i], one.region_f1[0], rtol=1e-6)
        assert batch.fitness[i] == pytest.approx(one.fitness[0], rel=1e-6)
        assert batch.n_visible[i] == one.n_visible[0]
    assert len(set(np.round(local.fitness, 6))) >= 3     # the networks' local fitness differ
    # the paper's rule: an incomplete network scores exactly 1 (none of these is complete)
    assert not batch.captured.all(axis=1).any() and np.all(batch.fitness == 1.0)
