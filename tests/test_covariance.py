"""The criterion against independent computations: Monte Carlo, a closed form, matrix algebra."""
import numpy as np
import pytest

from parisian_addon.core import camera as cam
from parisian_addon.core import covariance as cov


def _cameras(azimuths, elevations, radius=3.0, lens=50.0, res=(1000, 800)):
    intr = cam.Intrinsics(lens_mm=lens, width=res[0], height=res[1])
    sphere = cam.ViewingSphere((0.0, 0.0, 0.0), radius, -90, 90)
    _, P = sphere.cameras(azimuths, elevations, intr.K())
    return P, intr


def _project(P, X):
    x = P @ np.append(X, 1.0)
    return x[:2] / x[2]


def _triangulate_linear(P, uv):
    """Linear least squares: rows u p3 - p1, v p3 - p2."""
    rows = []
    for Pj, (u, v) in zip(P, uv):
        rows.append(u * Pj[2] - Pj[0])
        rows.append(v * Pj[2] - Pj[1])
    A = np.array(rows)
    return np.linalg.lstsq(A[:, :3], -A[:, 3], rcond=None)[0]


def _triangulate_ml(P, uv, sigma, X0, iterations=6):
    """Gauss-Newton on the weighted reprojection error (independent of covariance.py)."""
    X = X0.copy()
    for _ in range(iterations):
        J, r = [], []
        for Pj, (u, v), s in zip(P, uv, sigma):
            h = Pj @ np.append(X, 1.0)
            pu, pv = h[0] / h[2], h[1] / h[2]
            du = (Pj[0, :3] - pu * Pj[2, :3]) / h[2]
            dv = (Pj[1, :3] - pv * Pj[2, :3]) / h[2]
            J += [du / s, dv / s]
            r += [(u - pu) / s, (v - pv) / s]
        J, r = np.array(J), np.array(r)
        X = X + np.linalg.solve(J.T @ J, J.T @ r)
    return X


@pytest.mark.parametrize("model", ["linear", "ml"])
def test_covariance_matches_monte_carlo(model):
    rng = np.random.default_rng(1)
    P, _ = _cameras([10.0, 75.0, 160.0, 250.0], [20.0, 45.0, 5.0, 60.0])
    X = np.array([0.1, -0.05, 0.08])
    sigma = np.array([0.3, 0.6, 0.45, 0.9])  # different noise per camera: the weighting matters
    predicted = cov.point_covariance(P, X, sigma, model)
    uv0 = np.array([_project(Pj, X) for Pj in P])
    n = 20000
    samples = np.empty((n, 3))
    for i in range(n):
        uv = uv0 + rng.normal(size=uv0.shape) * sigma[:, None]
        if model == "linear":
            samples[i] = _triangulate_linear(P, uv)
        else:
            samples[i] = _triangulate_ml(P, uv, sigma, X, iterations=2)
    empirical = np.cov(samples.T)
    rel = np.abs(np.diag(empirical) / np.diag(predicted) - 1.0)
    assert rel.max() < 0.05, (np.diag(empirical), np.diag(predicted))
    # the off-diagonal structure agrees too (correlations within 0.03)
    d_e, d_p = np.sqrt(np.diag(empirical)), np.sqrt(np.diag(predicted))
    assert np.abs(empirical / np.outer(d_e, d_e) - predicted / np.outer(d_p, d_p)).max() < 0.03


def test_two_cameras_at_right_angles_closed_form():
    # cameras on the x and y axes at distance D looking at the origin; the point at the image
    # centre: each camera measures two coordinates with sigma * D / f
    D, sigma = 3.0, 0.5
    P, intr = _cameras([0.0, 90.0], [0.0, 0.0], radius=D)
    f = intr.K()[0, 0]
    expected = (sigma * D / f) ** 2 * np.array([1.0, 1.0, 0.5])
    for model in ("linear", "ml"):
        c = cov.point_covariance(P, np.zeros(3), [sigma, sigma], model)
        np.testing.assert_allclose(np.diag(c), expected, rtol=1e-9)
        np.testing.assert_allclose(c - np.diag(np.diag(c)), 0.0, atol=1e-15)


def test_ml_never_larger_than_linear():
    rng = np.random.default_rng(7)
    for _ in range(200):
        k = rng.integers(2, 7)
        P, _ = _cameras(rng.uniform(0, 360, k), rng.uniform(-60, 80, k))
        X = rng.uniform(-0.3, 0.3, 3)
        sigma = rng.uniform(0.01, 2.0, k)
        lin = cov.point_covariance(P, X, sigma, "linear")
        ml = cov.point_covariance(P, X, sigma, "ml")
        if lin is None:
            continue
        # linear - ML is positive semi-definite (Gauss-Markov)
        assert np.linalg.eigvalsh(lin - ml).min() > -1e-9 * np.abs(lin).max()


def test_not_reconstructable_is_inf_never_nan():
    P, _ = _cameras([30.0, 30.0, 120.0], [10.0, 10.0, 40.0])
    X = np.zeros(3)
    G, w = cov.observation_terms(P, X[None])
    sigma = np.full(3, 0.1)
    for model in ("linear", "ml"):
        t = cov.model_terms(G[0], w[0], sigma, model)
        once = cov.criterion(t[:1].sum(0), 1, model)
        parallel = cov.criterion(t[:2].sum(0), 2, model)     # two cameras at the same place
        good = cov.criterion(t[[0, 2]].sum(0), 2, model)
        nothing = cov.criterion(np.zeros_like(t[0]), 0, model)
        assert once == np.inf and parallel == np.inf and nothing == np.inf
        assert np.isfinite(good) and good > 0
        assert cov.covariance_matrix(t[:2].sum(0), 2, model) is None


def test_batched_criterion_equals_single_point_covariance():
    rng = np.random.default_rng(3)
    P, _ = _cameras(rng.uniform(0, 360, 5), rng.uniform(0, 70, 5))
    X = rng.uniform(-0.3, 0.3, (40, 3))
    sigma = rng.uniform(0.05, 0.5, (40, 5))
    G, w = cov.observation_terms(P, X)
    for model in ("linear", "ml"):
        terms = cov.model_terms(G, w, sigma, model)
        f1 = cov.criterion(terms.sum(1), np.full(40, 5), model)
        ref = [np.diag(cov.point_covariance(P, X[i], sigma[i], model)).max() for i in range(40)]
        np.testing.assert_allclose(f1, ref, rtol=1e-9)


def test_batched_covariances_match_the_formula_and_mark_the_degenerate():
    """covariance_matrices against S^-1 T S^-1 (linear) and S^-1 (ML) built here from the
    observation matrices, on points seen by several cameras, by one, and by two coincident ones
    (NaN there, as covariance_matrix gives None)."""
    rng = np.random.default_rng(11)
    az = np.concatenate([rng.uniform(0, 360, 4), [200.0, 200.0]])
    P, _ = _cameras(az, np.concatenate([rng.uniform(0, 70, 4), [30.0, 30.0]]))
    X = rng.uniform(-0.3, 0.3, (12, 3))
    sigma = rng.uniform(0.05, 0.5, (12, 6))
    G, w = cov.observation_terms(P, X)
    seen = np.zeros((12, 6), bool)
    seen[:9, :4] = True          # four cameras
    seen[9, 0] = True            # one camera
    seen[10:, 4:] = True         # the two coincident cameras
    for model in ("linear", "ml"):
        terms = np.where(seen[..., None], cov.model_terms(G, w, sigma, model), 0.0)
        Q = cov.covariance_matrices(terms.sum(1), seen.sum(1), model)
        for i in range(12):
            if i >= 9:
                assert np.isnan(Q[i]).all()
                assert cov.covariance_matrix(terms[i].sum(0), seen[i].sum(), model) is None
                continue
            Gi = cov.full3(G[i, :4])                                  # (4, 3, 3)
            if model == "linear":
                S = Gi.sum(0)
                T = (w[i, :4, None, None] ** 2 * sigma[i, :4, None, None] ** 2 * Gi).sum(0)
                ref = np.linalg.inv(S) @ T @ np.linalg.inv(S)
            else:
                ref = np.linalg.inv((Gi / (w[i, :4, None, None] * sigma[i, :4, None, None])
                                     ** 2).sum(0))
            np.testing.assert_allclose(Q[i], ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
            # the semi-axes of the stack: squares summing to the trace, multiplying to the det
            axes = cov.ellipsoid_semi_axes(Q[:9])[i]
            assert np.all(np.diff(axes) <= 0)
            np.testing.assert_allclose((axes ** 2).sum(), np.trace(ref), rtol=1e-9)
            np.testing.assert_allclose(np.prod(axes ** 2), np.linalg.det(ref), rtol=1e-6)


def test_noise_model_values():
    a, b, g = 79.74, 1.31e-3, 8e-3
    assert cov.sigma_incidence(0.0) == pytest.approx(2 * b * np.exp(a / 90) + g, rel=1e-12)
    x = 60.0
    assert cov.sigma_incidence(x) == pytest.approx(b * (np.exp(a / 30) + np.exp(a / 150)) + g)
    assert cov.sigma_incidence(x, scale=2.0) == pytest.approx(2 * cov.sigma_incidence(x))
    # symmetric in the angle, growing towards grazing views
    assert cov.sigma_incidence(-40.0) == pytest.approx(cov.sigma_incidence(40.0))
    s = cov.sigma_incidence(np.arange(0, 89, 1.0))
    assert np.all(np.diff(s) > 0)


def test_relaxed_capture_fraction_on_a_hand_built_database():
    from parisian_addon.core.fitness import NetworkEvaluator
    P, _ = _cameras([0.0, 90.0, 200.0], [10.0, 20.0, 30.0])
    X = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.05], [0.05, 0.05, 0.05]])
    visible = np.ones((3, 4), bool)
    visible[1, 3] = False                     # target 3 is seen by direction 0 only
    sigma = 0.2
    G, w = cov.observation_terms(P, X)        # (T, D, 6)
    terms = cov.model_terms(G, w, np.full(w.shape, sigma)).transpose(1, 0, 2).copy()
    terms[~visible] = 0.0
    region = np.zeros(4, int)
    strict = NetworkEvaluator(terms, visible, region, 1, "linear", 1.0)
    relaxed = NetworkEvaluator(terms, visible, region, 1, "linear", 1.0, capture_fraction=0.75)
    net = np.array([[0, 1]])
    worst = max(np.diag(cov.point_covariance(P[:2], X[i], [sigma, sigma])).max() for i in range(3))
    assert strict.evaluate(net).fitness[0] == 0.0 and not strict.evaluate(net).captured[0, 0]
    ev = relaxed.evaluate(net)
    assert ev.captured[0, 0] and ev.n_visible[0] == 3
    assert ev.fitness[0] == pytest.approx(3 / worst, rel=1e-5)
    # with all three directions every target is reconstructable: both rules agree
    full = np.array([[0, 1, 2]])
    assert strict.evaluate(full).fitness[0] == pytest.approx(relaxed.evaluate(full).fitness[0])
    assert strict.evaluate(full, penalise_incomplete=True).fitness[0] > 1.0


def test_diagonal_and_semi_axes_against_numpy():
    rng = np.random.default_rng(9)
    for model, k in ((cov.LINEAR, 12), (cov.ML, 6)):
        A = rng.normal(size=(20, 3, 3))
        S = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(3)
        B = rng.normal(size=(20, 3, 3))
        T = B @ np.swapaxes(B, 1, 2)
        sums = np.concatenate([cov.sym6(S), cov.sym6(T)], axis=1)[:, :k]
        diag = cov.covariance_diagonal(sums, np.full(20, 3), model)
        for i in range(20):
            Si = np.linalg.inv(S[i])
            full = Si @ T[i] @ Si if model == cov.LINEAR else Si
            np.testing.assert_allclose(diag[i], np.diag(full), rtol=1e-8)
        assert np.all(np.isinf(cov.covariance_diagonal(sums, np.full(20, 1), model)))
    Q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    C = Q @ np.diag([4.0, 1.0, 9.0]) @ Q.T
    np.testing.assert_allclose(cov.ellipsoid_semi_axes(C), [3.0, 2.0, 1.0], rtol=1e-12)
