"""More fast tests of the bundle covariance (core/bundle.py): the moment maps against the blocks
they stand for, a scene away from the origin and at another scale against the dense reference of
tests/test_bundle.py, and the evaluator (chunks, self-calibration, a planner problem) against
``bundle_covariances`` network by network."""
import os
import sys

import numpy as np
import pytest

from parisian_addon.core import bundle, planner
from parisian_addon.core import camera as cam
from parisian_addon.core import covariance as cov
from parisian_addon.core import visibility as vis

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import core_problem  # noqa: E402
from test_bundle import INTR, Network  # noqa: E402


def test_moment_maps_are_the_camera_blocks():
    """U_j = A^T H A with A = [I, -[x]_x] from the moments sum a_m a_n H (a = (1, x)), and the
    focal column A^T b from the moments sum a_m b."""
    U_map, B_map = bundle._moment_maps()
    assert np.array_equal(U_map, bundle._U_MAP) and np.array_equal(B_map, bundle._B_MAP)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.normal(size=3)
        L = rng.normal(size=(3, 3))
        Hf = L @ L.T
        b = rng.normal(size=3)
        A = np.concatenate([np.eye(3), -bundle._skew(x)], axis=1)          # (3, 6)
        a = np.r_[1.0, x]
        H6 = np.array([Hf[0, 0], Hf[1, 1], Hf[2, 2], Hf[0, 1], Hf[0, 2], Hf[1, 2]])
        moments = (H6[:, None, None] * a[None, :, None] * a[None, None, :]).reshape(96)
        assert (moments @ U_map).reshape(6, 6) == pytest.approx(A.T @ Hf @ A, abs=1e-12)
        mb = (b[:, None] * a[None, :]).reshape(12)
        assert mb @ B_map == pytest.approx(A.T @ b, abs=1e-12)


def test_skew_target_terms_and_normalisation():
    x = np.array([[1.0, 2.0, 3.0], [-0.5, 0.25, 4.0]])
    S = bundle._skew(x)
    v = np.array([0.3, -0.7, 1.1])
    for i in range(2):
        assert S[i] @ v == pytest.approx(np.cross(x[i], v))
    aa, G = bundle.target_terms(x)
    a = np.concatenate([np.ones((2, 1)), x], axis=1)
    assert aa == pytest.approx(np.einsum("ti,tj->tij", a, a).reshape(2, 16))
    assert G.shape == (7, 3, 2)
    w, tau, s = np.array([0.1, 0.2, -0.3]), np.array([1.0, -1.0, 0.5]), 0.7
    motion = np.r_[tau, w, s]
    for i in range(2):   # G_t (tau, omega, s) = tau + omega x x_t + s x_t
        assert G[:, :, i].T @ motion == pytest.approx(tau + np.cross(w, x[i]) + s * x[i])
    X = np.array([[0.0, 0, 0], [2.0, 0, 0], [0, 2.0, 0], [0, 0, 2.0]])
    c, spread = bundle._normalisation(X)
    assert c == pytest.approx([0.5, 0.5, 0.5])
    assert spread == pytest.approx(np.sqrt(np.mean(np.sum((X - c) ** 2, axis=1))))
    assert bundle._normalisation(np.ones((3, 3)))[1] == 1e-12


def _moved(net, scale, shift, rot):
    """The network's scene moved by X -> scale rot X + shift (cameras with it): image points do
    not change, covariances scale by scale^2 and turn with rot."""
    T = np.eye(4)
    T[:3, :3] = scale * rot
    T[:3, 3] = shift
    P = np.einsum("mij,jk->mik", net.P, np.linalg.inv(T))
    P /= np.linalg.norm(P[:, 2, :3], axis=1)[:, None, None]
    X = scale * net.X @ rot.T + shift
    return P, X


@pytest.mark.parametrize("self_calibration", [False, True])
def test_a_scene_away_from_the_origin_and_at_another_scale(self_calibration):
    net = Network(5, 24, seed=3, self_calibration=self_calibration, unseen=(4,))
    keep = [t for t in range(net.T) if t != 4]
    dense = net.dense_covariances(keep)
    th = 0.4
    rot = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1.0]])
    P, X = _moved(net, 7.5, np.array([30.0, -12.0, 5.0]), rot)
    Q, used = bundle.bundle_adjustment(P, X, net.visible, net.sigma, net.K, self_calibration)
    assert used.all() and np.isnan(Q[4]).all()
    want = 7.5 ** 2 * np.einsum("ij,tjk,lk->til", rot, dense, rot)
    err = np.linalg.norm(Q[keep] - want, axis=(1, 2)) / np.linalg.norm(want, axis=(1, 2))
    assert err.max() < 1e-6
    ok, used2 = bundle.members(P, X, net.visible, net.sigma)
    assert ok.tolist() == [t != 4 for t in range(net.T)] and used2.all()
    assert np.array_equal(bundle.bundle_covariances(P, X, net.visible, net.sigma, net.K,
                                                    self_calibration), Q, equal_nan=True)


def test_a_camera_on_collinear_targets_away_from_the_origin():
    """tests/test_bundle.py's collinear case, the scene moved off the origin: the camera the
    singular system points at is found from the camera centres in that frame."""
    net = Network(6, 24, seed=3)
    line = np.array([0.1, -0.2, 0.05]) + np.linspace(-0.4, 0.4, 4)[:, None] * [0.6, 0.3, -0.74]
    net.X[20:] = line
    net.visible[:, 5] = False
    net.visible[20:, 5] = True
    P, X = _moved(net, 3.0, np.array([-20.0, 40.0, 8.0]), np.eye(3))
    Q, used = bundle.bundle_adjustment(P, X, net.visible, net.sigma)
    assert used.tolist() == [True] * 5 + [False]
    rest = net.without_camera(5)
    want = 9.0 * rest.dense_covariances(np.arange(net.T))
    err = np.linalg.norm(Q - want, axis=(1, 2)) / np.linalg.norm(want, axis=(1, 2))
    assert err.max() < 1e-6


def test_self_calibration_needs_k():
    net = Network(4, 10, seed=1)
    with pytest.raises(ValueError, match="^self-calibration needs the intrinsic matrix K$"):
        bundle.bundle_adjustment(net.P, net.X, net.visible, net.sigma, None, True)
    # without self-calibration K is not needed, and not used
    a = bundle.bundle_adjustment(net.P, net.X, net.visible, net.sigma)[0]
    b = bundle.bundle_adjustment(net.P, net.X, net.visible, net.sigma, 2 * net.K)[0]
    assert np.array_equal(a, b, equal_nan=True)


def test_observation_blocks_against_a_numerical_jacobian():
    net = Network(3, 5, seed=2)
    sigma = net.sigma.T.copy()
    sigma[1, 2] = np.inf                                   # not observed
    H, b, c = bundle.observation_blocks(net.P, net.X, sigma, net.K)
    assert np.all(H[1, 2] == 0) and np.all(b[1, 2] == 0) and c[1, 2] == 0
    for m in range(3):
        for t in range(5):
            if not np.isfinite(sigma[m, t]):
                continue
            def uv(X):
                x = net.P[m] @ np.append(X, 1.0)
                return x[:2] / x[2]
            J = np.array([(uv(net.X[t] + 1e-6 * e) - uv(net.X[t] - 1e-6 * e)) / 2e-6
                          for e in np.eye(3)]).T
            Hf = J.T @ J / sigma[m, t] ** 2
            assert H[m, t] == pytest.approx([Hf[0, 0], Hf[1, 1], Hf[2, 2], Hf[0, 1], Hf[0, 2],
                                             Hf[1, 2]], rel=1e-5)
            g = uv(net.X[t]) - net.K[:2, 2]
            assert b[m, t] == pytest.approx(J.T @ g / sigma[m, t] ** 2, rel=1e-5)
            assert c[m, t] == pytest.approx(g @ g / sigma[m, t] ** 2)
    H2, b2, c2 = bundle.observation_blocks(net.P, net.X, sigma)
    assert np.array_equal(H2, H) and b2 is None and c2 is None
    # a per-camera K
    Ks = np.stack([net.K, net.K, net.K])
    assert np.array_equal(bundle.observation_blocks(net.P, net.X, sigma, Ks)[1], b)


@pytest.fixture(scope="module")
def database():
    rng = np.random.default_rng(4)
    T = 60
    n = rng.normal(size=(T, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    X = 0.7 * n + 0.05 * rng.normal(size=(T, 3)) + [2.0, -1.0, 0.5]
    grid = vis.DirectionGrid(30.0, 0.0, 60.0)
    sphere = cam.ViewingSphere((2.0, -1.0, 0.5), 5.0, 0.0, 60.0)

    def blocked(o, d, dist, own=None):
        return np.zeros(len(o), bool)
    db = vis.build_database(grid, sphere, INTR, X, n, 70.0, blocked, 1e-6, cov.LINEAR)
    region = rng.integers(0, 3, T)
    return db, sphere, X, region


def _reference(db, sphere, X, nets, order, noise=None, scale=1.0, sc=False):
    az, el = db.grid.angles()
    out = []
    for d in nets:
        _, P = sphere.cameras(az[d], el[d], INTR.K())
        visible = db.visible[d].T
        sigma = cov.sigma_incidence(np.where(visible, db.incidence_deg[d].T, 0.0), scale=scale,
                                    **(noise or cov.PAPER_NOISE))
        Q = bundle.bundle_covariances(P, X, visible, sigma, INTR.K(), sc)[order]
        out.append(np.stack([Q[:, 0, 0], Q[:, 1, 1], Q[:, 2, 2], Q[:, 0, 1], Q[:, 0, 2],
                             Q[:, 1, 2]], axis=-1))
    return np.array(out)


@pytest.mark.parametrize("sc", [False, True])
def test_evaluator_in_chunks_with_and_without_self_calibration(database, sc):
    db, sphere, X, region = database
    noise = {"a": 70.0, "b": 2e-3, "g": 0.01}
    ev = bundle.BundleEvaluator(db, sphere, INTR, X, region, 3, noise=noise, sigma_scale=1.5,
                                self_calibration=sc)
    M = 6
    p = 7 if sc else 6
    chunk = max(1, bundle.CHUNK_ELEMENTS // (3 * len(X) * (M * p + 7)))
    rng = np.random.default_rng(0)
    nets = np.array([rng.permutation(db.visible.shape[0])[:M] for _ in range(2 * chunk + 1)])
    q, used = ev.adjustment(nets)
    assert q.shape == (len(nets), len(X), 6) and used.dtype == bool
    # the first networks and the last ones (the last chunk)
    pick = [0, 1, 2, 3, len(nets) - 2, len(nets) - 1]
    q, used, nets = q[pick], used[pick], nets[pick]
    want = _reference(db, sphere, X, nets, ev.order, noise, 1.5, sc)
    fin = np.isfinite(want)
    assert np.array_equal(np.isfinite(q), fin) and fin.any(axis=(1, 2)).all()
    np.testing.assert_allclose(q[fin], want[fin], rtol=1e-7, atol=1e-15)
    np.testing.assert_allclose(ev.covariances(nets[:2]), q[:2], rtol=1e-7, atol=1e-15)
    f1 = ev.target_f1(nets[:4])
    ref = np.nanmax(want[:4, :, :3], axis=-1)
    assert np.array_equal(np.isinf(f1), np.isnan(want[:4, :, 0]))
    np.testing.assert_allclose(f1[np.isfinite(f1)], ref[np.isfinite(f1)], rtol=1e-8)
    e = ev.evaluate(nets[:4], penalise_incomplete=True, graded=True)
    seen = db.visible[:, ev.order][nets[:4]].sum(axis=1)
    e2 = ev.evaluate_f1(f1, seen, True, True)
    assert np.array_equal(e.fitness, e2.fitness)
    e = ev.evaluate(nets[:4])
    assert np.array_equal(e.fitness, ev.evaluate_f1(f1, seen, False, False).fitness)


def test_evaluator_of_a_kept_subset(database):
    db, sphere, X, region = database
    keep = np.arange(len(X)) % 4 != 0
    ev = bundle.BundleEvaluator(db, sphere, INTR, X, region, 3, keep=keep)
    assert ev.n_targets == keep.sum()
    nets = np.array([[0, 3, 6, 9, 14, 20]])
    idx = np.nonzero(keep)[0][ev.order]
    az, el = db.grid.angles()
    _, P = sphere.cameras(az[nets[0]], el[nets[0]], INTR.K())
    vis_ = db.visible[nets[0]][:, idx].T
    sigma = cov.sigma_incidence(np.where(vis_, db.incidence_deg[nets[0]][:, idx].T, 0.0))
    Q = bundle.bundle_covariances(P, X[idx], vis_, sigma)
    got = ev.covariances(nets)[0]
    fin = np.isfinite(Q[:, 0, 0])
    assert fin.sum() > 10
    np.testing.assert_allclose(got[fin, 0], Q[fin, 0, 0], rtol=1e-8)
    np.testing.assert_allclose(got[fin, 5], Q[fin, 1, 2], rtol=1e-7, atol=1e-20)


def test_evaluator_from_a_planner_problem():
    p = core_problem.small_problem(covariance="bundle", noise_b=2e-3, sigma_scale=1.2,
                                   min_camera_spacing_deg=80.0, cameras=3)
    ev = p.evaluator
    assert isinstance(ev, bundle.BundleEvaluator)
    assert ev.n_targets == int((~p.excluded).sum()) < len(p.X)
    assert ev.reference == p.surrogate.reference and ev.floor == p.surrogate.floor
    assert ev.n_regions == 6 and not ev.self_calibration
    s = p.settings
    nets = np.array([p.greedy_directions[:3], [0, 5, 10]])
    idx = np.nonzero(~p.excluded)[0][ev.order]
    az, el = p.database.grid.angles()
    for b, d in enumerate(nets):
        _, P = p.sphere.cameras(az[d], el[d], p.intrinsics.K())
        v = p.database.visible[d][:, idx].T
        sigma = cov.sigma_incidence(np.where(v, p.database.incidence_deg[d][:, idx].T, 0.0),
                                    scale=1.2, **s.noise())
        Q = bundle.bundle_covariances(P, p.X[idx], v, sigma)
        got = ev.covariances(nets[b:b + 1])[0]
        assert np.array_equal(np.isnan(got[:, 0]), np.isnan(Q[:, 0, 0]))
        fin = ~np.isnan(Q[:, 0, 0])
        np.testing.assert_allclose(got[fin, :3], np.diagonal(Q[fin], axis1=1, axis2=2),
                                   rtol=1e-8)
    sc = bundle.BundleEvaluator.from_problem(p, self_calibration=True)
    assert sc.self_calibration and sc.b is not None and sc.reference == ev.reference
    assert planner.search_problem(p).evaluator is p.surrogate
