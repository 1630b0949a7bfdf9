"""The free-network bundle covariance against independent computations.

- dense: the full normal matrix from finite differences of a plain projection function (camera
  rotation vector, centre and focal length as parameters: not the parametrisation of
  ``core.bundle``), the inner-constraint inverse from the bordered system
  [[N, C], [C^T, 0]] with C the similarity motions of the targets, covariance Q N Q;
- Monte Carlo: noisy observations, a Gauss-Newton bundle adjustment from the truth, each solution
  aligned to the truth by a least-squares similarity (Helmert) fitted to the targets;
- PSD bounds against the fixed-pose ML covariance of ``covariance.point_covariance``;
- ``BundleEvaluator`` against ``bundle_covariances`` and ``NetworkEvaluator``.
"""
import copy

import numpy as np
import pytest

from parisian_addon.core import bundle
from parisian_addon.core import camera as cam
from parisian_addon.core import covariance as cov
from parisian_addon.core import fitness
from parisian_addon.core import visibility as vis

INTR = cam.Intrinsics(lens_mm=35.0, width=1200, height=900)


class Network:
    """Cameras (R0, C0, K) and targets X; the projection of every visible pair as a function of
    the parameter vector [X (3T), per camera (r 3, C 3[, focal 1])]."""

    def __init__(self, n_cams, n_targets, seed, self_calibration=False, unseen=()):
        rng = np.random.default_rng(seed)
        self.sc = self_calibration
        az = np.linspace(0, 360, n_cams, endpoint=False) + rng.uniform(-10, 10, n_cams)
        el = rng.uniform(5, 50, n_cams)
        sphere = cam.ViewingSphere((0.0, 0.0, 0.0), 4.5)
        self.K = INTR.K()
        Mw, self.P = sphere.cameras(az, el, self.K)
        self.R0 = np.array([cam.world_to_camera_cv(m)[0] for m in Mw])
        self.C0 = Mw[:, :3, 3]
        self.X = rng.uniform(-0.8, 0.8, (n_targets, 3))
        self.visible = rng.uniform(size=(n_targets, n_cams)) < 0.8
        self.visible[:, :2] = True  # every target seen by at least two cameras...
        for t in unseen:            # ...but these, seen by one camera only
            self.visible[t] = False
            self.visible[t, 0] = True
        self.sigma = rng.uniform(0.3, 1.2, (n_targets, n_cams))
        self.T, self.M = n_targets, n_cams
        self.p = 7 if self_calibration else 6

    def truth(self, targets):
        cams = np.concatenate([np.zeros((self.M, 3)), self.C0], axis=1)
        if self.sc:
            cams = np.concatenate([cams, np.full((self.M, 1), self.K[0, 0])], axis=1)
        return np.concatenate([self.X[targets].ravel(), cams.ravel()])

    def split(self, theta, targets):
        """Per visible pair of ``targets``: local parameters (..., n_obs, 9 or 10) = the target
        X, the camera's rotation vector r, centre C (and focal length f)."""
        nT = len(targets)
        X = theta[..., :3 * nT].reshape(theta.shape[:-1] + (nT, 3))
        c = theta[..., 3 * nT:].reshape(theta.shape[:-1] + (self.M, self.p))
        ti, ci = np.nonzero(self.visible[targets])
        return np.concatenate([X[..., ti, :], c[..., ci, :]], axis=-1), ti, ci

    def pixels(self, q, ci):
        """The projection (..., n_obs, 2) of local parameters q: u = f (R (X - C))_x / (.)_z + c_x,
        R = exp([r]_x) R0 (Rodrigues' formula on the vector R0 (X - C))."""
        y = np.sum(self.R0[ci] * (q[..., None, 0:3] - q[..., None, 6:9]), axis=-1)
        r = q[..., 3:6]
        theta = np.sqrt(np.sum(r * r, axis=-1, keepdims=True))
        k = r / np.where(theta > 0, theta, 1.0)
        xc = (y * np.cos(theta) + np.cross(k, y) * np.sin(theta)
              + k * np.sum(k * y, axis=-1, keepdims=True) * (1.0 - np.cos(theta)))
        f = q[..., 9] if self.sc else self.K[0, 0]
        return np.stack([f * xc[..., 0] / xc[..., 2] + self.K[0, 2],
                         f * xc[..., 1] / xc[..., 2] + self.K[1, 2]], axis=-1)

    def project(self, theta, targets):
        """Pixels (..., 2 n_obs) of the visible pairs of ``targets``, parameters theta (..., n)."""
        q, _, ci = self.split(theta, targets)
        return self.pixels(q, ci).reshape(theta.shape[:-1] + (-1,))

    def weights(self, targets):
        ti, ci = np.nonzero(self.visible[targets])
        return np.repeat(1.0 / self.sigma[targets][ti, ci] ** 2, 2)

    def jacobian(self, theta, targets, h=1e-4, points=5):
        """(..., 2 n_obs, n): five-point (or, ``points=3``, central) finite differences of each
        pixel in its own target's and camera's parameters, placed in the full matrix."""
        q, ti, ci = self.split(theta, targets)
        local = []
        for k in range(q.shape[-1]):
            e = np.zeros(q.shape[-1])
            e[k] = h
            if points == 5:
                f = [self.pixels(q + s * e, ci) for s in (-2, -1, 1, 2)]
                local.append((f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * h))
            else:
                local.append((self.pixels(q + e, ci) - self.pixels(q - e, ci)) / (2 * h))
        local = np.stack(local, axis=-1)  # (..., n_obs, 2, 9 or 10)
        nT, o = len(targets), len(ti)
        lead = theta.shape[:-1]
        local = local.reshape((-1, o, 2, q.shape[-1]))
        J = np.zeros((len(local), o, 2, theta.shape[-1]))
        obs = np.arange(o)
        cols = np.concatenate([3 * ti[:, None] + np.arange(3),
                               3 * nT + self.p * ci[:, None] + np.arange(self.p)], axis=1)
        for k in range(cols.shape[1]):  # indexing (batch, obs, :, col) puts obs first
            J[:, obs, :, cols[:, k]] = np.swapaxes(local[..., k], 0, 1)
        return J.reshape(lead + (2 * o, theta.shape[-1]))

    def constraints(self, targets):
        """C (n, 7): the similarity motions of the targets, zero on the camera rows."""
        X = self.X[targets]
        G = np.concatenate([np.broadcast_to(np.eye(3), (len(X), 3, 3)), -bundle._skew(X),
                            X[:, :, None]], axis=2).reshape(-1, 7)
        return np.concatenate([G, np.zeros((self.M * self.p, 7))])

    def dense_covariances(self, targets, weights=None):
        """Inner-constraint covariance blocks (len(targets), 3, 3), dense; ``weights`` (per
        target) weight the constraints: another datum unless they are all equal."""
        J = self.jacobian(self.truth(targets), targets)
        N = J.T @ (self.weights(targets)[:, None] * J)
        C = self.constraints(targets) * np.sqrt(np.trace(N) / len(N))  # scaled: well conditioned
        if weights is not None:
            C[:3 * len(targets)] *= np.repeat(weights, 3)[:, None]
        n = len(N)
        border = np.block([[N, C], [C.T, np.zeros((7, 7))]])
        Q = np.linalg.inv(border)[:n, :n]
        Q = Q @ N @ Q
        return np.stack([Q[3 * i:3 * i + 3, 3 * i:3 * i + 3] for i in range(len(targets))])

    def fast(self):
        return bundle.bundle_covariances(self.P, self.X, self.visible, self.sigma, self.K,
                                         self.sc)

    def adjustment(self):
        """``bundle.bundle_adjustment``: covariances and the cameras that took part."""
        return bundle.bundle_adjustment(self.P, self.X, self.visible, self.sigma, self.K, self.sc)

    def without_camera(self, j):
        """The same targets and observations with camera j removed from the network."""
        net = copy.copy(self)
        rest = np.arange(self.M) != j
        net.P, net.R0, net.C0 = self.P[rest], self.R0[rest], self.C0[rest]
        net.visible, net.sigma = self.visible[:, rest], self.sigma[:, rest]
        net.M = self.M - 1
        return net


@pytest.mark.parametrize("self_calibration", [False, True])
def test_matches_dense_numerical_jacobians(self_calibration):
    net = Network(5, 24, seed=3, self_calibration=self_calibration, unseen=(4, 17))
    fast = net.fast()
    # targets seen once are not adjusted; the others are as if they did not exist
    assert np.isnan(fast[[4, 17]]).all()
    keep = [t for t in range(net.T) if t not in (4, 17)]
    dense = net.dense_covariances(keep)
    err = np.linalg.norm(fast[keep] - dense, axis=(1, 2)) / np.linalg.norm(dense, axis=(1, 2))
    assert err.max() < 1e-6
    # the datum is the minimum-trace one: another datum (weighted constraints) has a larger trace
    other = net.dense_covariances(keep, np.random.default_rng(0).uniform(0.2, 2.0, len(keep)))
    assert np.trace(other, axis1=1, axis2=2).sum() > 1.001 * np.trace(fast[keep], axis1=1,
                                                                      axis2=2).sum()


def test_self_calibration_costs_precision():
    a = Network(4, 30, seed=5).fast()
    b = Network(4, 30, seed=5, self_calibration=True).fast()
    d = np.linalg.eigvalsh(b - a)
    assert d.min() > -1e-12 * np.abs(a).max()
    assert np.trace(b, axis1=1, axis2=2).sum() > 1.01 * np.trace(a, axis1=1, axis2=2).sum()


def helmert(A, B):
    """A aligned by the least-squares similarity onto B, batched (..., T, 3) (Umeyama)."""
    ma, mb = A.mean(-2, keepdims=True), B.mean(-2, keepdims=True)
    a, b = A - ma, B - mb
    U, s, Vt = np.linalg.svd(np.swapaxes(b, -1, -2) @ a)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones(s.shape)
    D[..., -1] = d
    R = (U * D[..., None, :]) @ Vt
    scale = (s * D).sum(-1) / (a * a).sum((-1, -2))
    return scale[..., None, None] * a @ np.swapaxes(R, -1, -2) + mb


def test_monte_carlo_bundle_adjustment():
    net = Network(4, 9, seed=11)
    targets = np.arange(net.T)
    pred = net.fast()
    truth = net.truth(targets)
    clean = net.project(truth, targets)
    rng = np.random.default_rng(7)
    trials = 2000
    noise = rng.standard_normal((trials, len(clean))) / np.sqrt(net.weights(targets))
    obs = clean + noise
    w = net.weights(targets)
    n = len(truth)
    theta = np.tile(truth, (trials, 1))
    for _ in range(6):  # Gauss-Newton; the datum fixed by the inner constraints at the truth
        J = net.jacobian(theta, targets, h=1e-6, points=3)
        r = obs - net.project(theta, targets)
        Jw = J * w[:, None]
        N = np.matmul(np.swapaxes(Jw, 1, 2), J)
        g = np.einsum("kon,ko->kn", Jw, r)
        C = net.constraints(targets) * np.sqrt(np.trace(N[0]) / n)
        border = np.zeros((trials, n + 7, n + 7))
        border[:, :n, :n], border[:, :n, n:], border[:, n:, :n] = N, C, C.T
        rhs = np.concatenate([g, -(theta - truth) @ C], axis=1)
        step = np.linalg.solve(border, rhs[..., None])[..., :n, 0]
        theta = theta + step
    assert np.abs(step).max() < 1e-8  # converged
    X_hat = theta[:, :3 * net.T].reshape(trials, net.T, 3)
    err = helmert(X_hat, net.X) - net.X
    emp = np.einsum("kti,ktj->tij", err, err) / trials
    ratio = np.diagonal(emp, axis1=1, axis2=2) / np.diagonal(pred, axis1=1, axis2=2)
    assert np.abs(ratio - 1).max() < 0.10
    assert np.abs(ratio.mean() - 1) < 0.02


def test_never_below_fixed_pose_ml_in_the_same_datum():
    """Bundle >= fixed pose, PSD, for every target, once the fixed-pose covariance is expressed in
    the same datum (P V^-1 P, P the projector removing the targets' similarity motions). The raw
    fixed-pose ML blocks V_t^-1 are not a lower bound: the inner datum removes from every target
    the similarity fitted to all of them, O(7 / T) of its variance (8 % for 30 targets here)."""
    net = Network(6, 150, seed=2)
    Qb = net.fast()
    ml = [cov.point_covariance(net.P[net.visible[t]], net.X[t], net.sigma[t, net.visible[t]],
                               cov.ML) for t in range(net.T)]
    G = net.constraints(np.arange(net.T))[:3 * net.T]
    Vinv = np.zeros((3 * net.T, 3 * net.T))
    for t in range(net.T):
        Vinv[3 * t:3 * t + 3, 3 * t:3 * t + 3] = ml[t]
    Pg = np.eye(3 * net.T) - G @ np.linalg.solve(G.T @ G, G.T)
    fixed = Pg @ Vinv @ Pg
    for t in range(net.T):
        d = np.linalg.eigvalsh(Qb[t] - fixed[3 * t:3 * t + 3, 3 * t:3 * t + 3])
        assert d.min() > -1e-9 * np.trace(ml[t]), t
    # the raw blocks: below the bundle's on average, above it by at most the datum's share
    ratio = np.array([np.trace(Qb[t]) / np.trace(ml[t]) for t in range(net.T)])
    assert ratio.mean() > 1.0 and ratio.min() > 1 - 7.0 / net.T


def nullity(net, targets):
    """Rank deficiency of the dense numerical normal matrix."""
    J = net.jacobian(net.truth(targets), targets)
    sv = np.linalg.svd(J * np.sqrt(net.weights(targets))[:, None], compute_uv=False)
    return int(np.sum(sv < 1e-7 * sv[0]))


def relative_error(fast, dense):
    return (np.linalg.norm(fast - dense, axis=(1, 2)) / np.linalg.norm(dense, axis=(1, 2))).max()


def participants(net):
    """The cameras that the participation rules (before any solve) keep."""
    H = bundle.observation_blocks(net.P, net.X, np.where(net.visible, net.sigma, np.inf).T)[0]
    return bundle._participants(H.transpose(0, 2, 1)[None], net.visible.T[None],
                                np.ones((1, net.M), bool))[1][0]


def test_a_camera_hinged_on_another_is_left_out():
    """Three cameras hinged on camera 0 (16 targets seen by cameras 0 and 1, 8 by 0 and 2, none by
    all three): camera 2 and its targets can be scaled about camera 0 without changing an image
    point, so the dense normal matrix has 8 null directions, not 7. The lighter side (camera 2)
    leaves the adjustment; the rest equals the dense covariances of the network without it. One
    target seen by all three ties them: every camera takes part."""
    net = Network(3, 24, seed=9)
    net.visible[:] = False
    net.visible[:16, :2] = True
    net.visible[16:, 0] = net.visible[16:, 2] = True
    every = np.arange(net.T)
    assert nullity(net, every) == 8
    assert participants(net).tolist() == [True, True, False]   # the rules see it: no solve needed
    fast, used = net.adjustment()
    assert used.tolist() == [True, True, False]
    assert np.isnan(fast[16:]).all()             # seen by camera 0 alone once camera 2 is out
    pair = net.without_camera(2)
    assert nullity(pair, every[:16]) == 7
    assert relative_error(fast[:16], pair.dense_covariances(every[:16])) < 1e-6
    net.visible[5, 2] = True
    assert nullity(net, every) == 7
    fast, used = net.adjustment()
    assert used.all()
    assert relative_error(fast, net.dense_covariances(every)) < 1e-6


@pytest.mark.parametrize("self_calibration", [False, True])
def test_a_camera_on_collinear_targets_is_left_out(self_calibration):
    """Camera 5 sees only four targets, on one line (each also seen by cameras 0 and 1): it can
    turn about that line without changing an image point, so its pose is undetermined (the dense
    normal matrix has 8 null directions, 9 when its focal length is estimated too: moving along
    its axis trades against the focal length) although it passes the participation rules. Its
    pivot fails, it is dropped and the network solved again: the result equals the dense
    covariances of the network without camera 5, within 1e-6."""
    net = Network(6, 24, seed=3, self_calibration=self_calibration)
    line = np.array([0.1, -0.2, 0.05]) + np.linspace(-0.4, 0.4, 4)[:, None] * [0.6, 0.3, -0.74]
    net.X[20:] = line
    net.visible[:, 5] = False
    net.visible[20:, 5] = True
    every = np.arange(net.T)
    assert nullity(net, every) == (9 if self_calibration else 8)
    assert participants(net).all()
    fast, used = net.adjustment()
    assert used.tolist() == [True] * 5 + [False]
    rest = net.without_camera(5)
    assert nullity(rest, every) == 7
    assert relative_error(fast, rest.dense_covariances(every)) < 1e-6


@pytest.fixture(scope="module")
def database():
    rng = np.random.default_rng(4)
    T = 120
    n = rng.normal(size=(T, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    X = 0.7 * n + 0.05 * rng.normal(size=(T, 3))
    grid = vis.DirectionGrid(30.0, 0.0, 60.0)
    sphere = cam.ViewingSphere((0.0, 0.0, 0.0), 5.0, 0.0, 60.0)

    def blocked(o, d, dist, own=None):
        return np.zeros(len(o), bool)
    db = vis.build_database(grid, sphere, INTR, X, n, 70.0, blocked, 1e-6, cov.LINEAR)
    region = rng.integers(0, 4, T)
    return db, sphere, X, region


def test_evaluator_matches_bundle_covariances(database):
    db, sphere, X, region = database
    ev = bundle.BundleEvaluator(db, sphere, INTR, X, region, 4)
    rng = np.random.default_rng(0)
    D = db.visible.shape[0]
    nets = rng.integers(0, D, (5, 6))
    nets[1, 1] = nets[1, 0]  # a camera twice: parallel rays
    f1 = ev.target_f1(nets)
    az, el = db.grid.angles()
    for b, d in enumerate(nets):
        _, P = sphere.cameras(az[d], el[d], INTR.K())
        visible = db.visible[d].T
        sigma = cov.sigma_incidence(np.where(visible, db.incidence_deg[d].T, 0.0))
        Q = bundle.bundle_covariances(P, X, visible, sigma)[ev.order]
        ref = np.diagonal(Q, axis1=1, axis2=2).max(axis=1)
        ref = np.where(np.isnan(ref), np.inf, ref)
        assert np.array_equal(np.isinf(ref), np.isinf(f1[b]))
        fin = np.isfinite(ref)
        assert fin.sum() > 20
        np.testing.assert_allclose(f1[b, fin], ref[fin], rtol=1e-9)
    assert ev.pairs_evaluated == nets.size * len(X)


def test_evaluator_capture_rule_agrees_with_fixed_pose(database):
    """The bundle adjusts a subset of the fixed-pose reconstructable targets (it also needs every
    camera resected and a common datum); where the sets agree, so do capture and fitness counts."""
    db, sphere, X, region = database
    bev = bundle.BundleEvaluator(db, sphere, INTR, X, region, 4, capture_fraction=0.3)
    nev = fitness.NetworkEvaluator(db.terms, db.visible, region, 4, cov.LINEAR, db.term_scale,
                                   capture_fraction=0.3)
    rng = np.random.default_rng(1)
    nets = rng.integers(0, db.visible.shape[0], (40, 4))
    nets[0, 1] = nets[0, 0]
    fb, fn = bev.target_f1(nets), nev.target_f1(nets)
    fb_ok, fn_ok = np.isfinite(fb), np.isfinite(fn)
    assert not (fb_ok & ~fn_ok).any()
    same = (fb_ok == fn_ok).all(axis=1)
    assert 10 < same.sum() < len(nets)
    eb, en = bev.evaluate(nets, True), nev.evaluate(nets, True)
    assert np.array_equal(eb.captured[same], en.captured[same])
    assert np.array_equal(eb.n_visible[same], en.n_visible[same])
    assert 0 < eb.captured[same].mean() < 1
    # the regions' f1 is the largest target f1 of the region (by brute force)
    for b in np.nonzero(same)[0][:5]:
        for r in range(4):
            if eb.captured[b, r]:
                m = (region[bev.order] == r) & fb_ok[b]
                assert eb.region_f1[b, r] == fb[b, m].max()
