"""More fast tests of the bundle adjustment from approximate poses (core/adjust.py): every refusal
at its limit with its message, the result's bookkeeping (cost, degrees of freedom, residuals)
against a recount with a plain projection, and the validation section (``analyse_bundle``)
against the same steps done by hand."""
import math
import os
import sys

import numpy as np
import pytest

from parisian_addon.core import adjust, bundle, measure
from parisian_addon.core import covariance as cov

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from adjust_network import INTR, network, pixels  # noqa: E402

FIT = {"a": 79.74, "b": 1.31e-3, "g": 8e-3}


def _refused(match, *args, **kw):
    with pytest.raises(adjust.AdjustmentError, match=match):
        adjust.bundle_adjust(*args, **kw)


def test_every_refusal_with_its_message():
    rng, R, C, X, t, c, s = network(4, 12, seed=1)
    uv = pixels(R, C, X, t, c)
    K = INTR.K()
    shapes = "^bundle adjustment: inconsistent array shapes$"
    _refused(shapes, K, R, C, X, t, c[:-1], uv, s)
    _refused(shapes, K, R, C, X, t, c, uv[:-1], s)
    _refused(shapes, K, R, C, X, t, c, uv, s[:-1])
    _refused(shapes, K, R[:, :2], C, X, t, c, uv, s)
    _refused(shapes, K, R, C[:, :2], X, t, c, uv, s)
    _refused(shapes, K, R, C, X[:, :2], t, c, uv, s)
    rng_ = "^bundle adjustment: observation indices out of range$"
    _refused(rng_, K, R, C, X, t[:0], c[:0], uv[:0], s[:0])
    for bad_t, bad_c in ((-1, None), (12, None), (None, -1), (None, 4)):
        t2, c2 = t.copy(), c.copy()
        if bad_t is not None:
            t2[0] = bad_t
        else:
            c2[0] = bad_c
        _refused(rng_, K, R, C, X, t2, c2, uv, s)
    finite = ("^bundle adjustment: image points and sigmas must be finite, sigma > 0$")
    uv2 = uv.copy()
    uv2[3, 1] = np.nan
    _refused(finite, K, R, C, X, t, c, uv2, s)
    s2 = s.copy()
    s2[2] = np.inf
    _refused(finite, K, R, C, X, t, c, uv, s2)
    s2[2] = -0.5
    _refused(finite, K, R, C, X, t, c, uv, s2)
    # a camera that sees exactly 3 targets takes part, 2 are too few
    keep = (c != 3) | (t < 3)
    res = adjust.bundle_adjust(K, R, C, X, t[keep], c[keep], uv[keep], s[keep])
    assert res["converged"]
    keep = (c != 3) | (t < 2)
    _refused("^bundle adjustment: 1 cameras see fewer than 3 targets$", K, R, C, X, t[keep],
             c[keep], uv[keep], s[keep])
    keep = ((c != 3) | (t < 2)) & ((c != 2) | (t < 1))
    _refused("^bundle adjustment: 2 cameras see fewer than 3 targets$", K, R, C, X, t[keep],
             c[keep], uv[keep], s[keep])
    # exactly 3 targets are enough: camera 2 at 3, camera 3 at 2 is the one camera refused
    mine = np.nonzero(c == 2)[0]
    keep = ((c != 3) | (t < 2)) & ((c != 2) | np.isin(np.arange(len(t)), mine[:3]))
    assert np.bincount(c[keep]).tolist()[2:] == [3, 2]
    _refused("^bundle adjustment: 1 cameras see fewer than 3 targets$", K, R, C, X, t[keep],
             c[keep], uv[keep], s[keep])
    # the last camera or the last target not observed at all
    keep = c != 3
    _refused("^bundle adjustment: 1 cameras see fewer than 3 targets$", K, R, C, X, t[keep],
             c[keep], uv[keep], s[keep])
    keep = t != 11
    _refused("^bundle adjustment: 1 targets are observed fewer than twice$", K, R, C, X, t[keep],
             c[keep], uv[keep], s[keep])
    _refused("^bundle adjustment: 2 targets are observed fewer than twice$", K, R, C, X,
             t[2:][(t[2:] > 1) | (c[2:] < 1)], c[2:][(t[2:] > 1) | (c[2:] < 1)],
             uv[2:][(t[2:] > 1) | (c[2:] < 1)], s[2:][(t[2:] > 1) | (c[2:] < 1)])


def test_redundancy_and_behind_the_camera():
    rng, R, C, X, t, c, s = network(2, 6, seed=2, share=1.0)
    K = INTR.K()
    # two cameras, T targets each seen by both: 2 n - 3 T - 6 M + 7 = T - 5 observations spare
    for T in (5, 4):
        m = t < T
        _refused("^bundle adjustment: no redundancy \\(as many unknowns as observations\\)$",
                 K, R, C, X[:T], t[m], c[m], pixels(R, C, X, t[m], c[m]), s[m])
    res = adjust.bundle_adjust(K, R, C, X, t, c, pixels(R, C, X, t, c), s)
    assert res["dof"] == 1
    # no iteration allowed: none done, said so
    res = adjust.bundle_adjust(K, R, C, X, t, c, pixels(R, C, X, t, c), s, max_iterations=0)
    assert res["iterations"] == 0 and not res["converged"]
    assert res["message"].startswith("not converged in 0 iterations")
    # a start with two targets behind camera 0 (mirrored through its centre)
    X0 = X.copy()
    X0[[1, 4]] = 2 * C[0] - X[[1, 4]]
    _refused("^bundle adjustment: at the start 2 observations are behind their camera \\(the "
             "approximate poses are too far off\\)$", K, R, C, X0, t, c, pixels(R, C, X, t, c), s)


def _start(R, C, X, t, c, uv, rotation_deg, share, rng):
    R0, C0 = adjust.perturb_poses(R, C, X.mean(axis=0), rotation_deg, share, rng)
    return R0, C0, adjust.triangulate(adjust.projections(INTR.K(), R0, C0), t, c, uv, len(X))


def test_the_result_against_a_recount():
    rng, R, C, X, t, c, s = network(5, 25, seed=3)
    uv = pixels(R, C, X, t, c) + rng.normal(0, 1, (len(t), 2)) * s[:, None]
    R0, C0, X0 = _start(R, C, X, t, c, uv, 1.0, 0.02, rng)
    K = np.broadcast_to(INTR.K(), (5, 3, 3))
    res = adjust.bundle_adjust(K, R0, C0, X0, t, c, uv, s)
    assert res["converged"] and res["message"] == ""
    n, T, M = len(t), 25, 5
    assert res["dof"] == 2 * n - 3 * T - 6 * M + 7
    r = (uv - pixels(res["R"], res["C"], res["X"], t, c)) / s[:, None]
    assert res["chi2"] == pytest.approx(float((r ** 2).sum()), rel=1e-9)
    assert res["chi2"] == res["cost"][-1]
    assert res["variance_factor"] == pytest.approx(res["chi2"] / res["dof"])
    raw = uv - pixels(res["R"], res["C"], res["X"], t, c)
    assert res["residual_rms_px"] == pytest.approx(math.sqrt(np.mean((raw ** 2).sum(1)) / 2))
    r0 = (uv - pixels(R0, C0, X0, t, c)) / s[:, None]
    assert res["cost"][0] == pytest.approx(float((r0 ** 2).sum()))
    assert all(b < a for a, b in zip(res["cost"], res["cost"][1:]))
    assert len(res["cost"]) in (res["iterations"], res["iterations"] + 1)
    assert 1 < res["iterations"] < adjust.MAX_ITERATIONS
    # the adjusted network is a similarity of the truth to within the noise
    sc, Q, sh = adjust.similarity(res["X"], X)
    assert np.abs(sc * res["X"] @ Q.T + sh - X).max() < 0.01
    # the rotations stay rotations, the first is a camera's pose in the start's frame
    assert np.allclose(res["R"] @ np.swapaxes(res["R"], 1, 2), np.eye(3), atol=1e-9)
    # a coarse tolerance: converged after the first undamped-enough step
    one = adjust.bundle_adjust(INTR.K(), R0, C0, X0, t, c, uv, s, step_tol=1e3)
    assert one["converged"] and one["iterations"] == 1 and len(one["cost"]) == 2
    # one iteration only: not converged, and the message gives the last step
    one = adjust.bundle_adjust(INTR.K(), R0, C0, X0, t, c, uv, s, max_iterations=1)
    assert not one["converged"] and one["iterations"] == 1
    assert one["message"] == (f"not converged in 1 iterations (last step "
                              f"{one['final_step']:.2g}, relative)")
    assert one["final_step"] > adjust.STEP_TOL
    assert np.isfinite(one["chi2"]) and one["chi2"] < res["cost"][0]


def test_noise_free_points_stop_where_no_step_lowers_the_cost():
    rng, R, C, X, t, c, s = network(4, 20, seed=4)
    uv = pixels(R, C, X, t, c)
    res = adjust.bundle_adjust(INTR.K(), R, C, X, t, c, uv, s, step_tol=0.0)
    # at the truth from the start: no step lowers a zero cost; converged by the stall rule
    assert res["converged"] and res["message"] == "" and res["final_step"] < adjust.STALL_TOL
    assert res["chi2"] < 1e-12 and res["iterations"] < 10
    assert len(res["cost"]) == res["iterations"]           # the last trial was not taken
    assert np.abs(res["X"] - X).max() < 1e-9


def test_linearise_and_project_against_a_plain_projection():
    rng, R, C, X, t, c, s = network(3, 6, seed=5)
    K = np.broadcast_to(INTR.K(), (3, 3, 3))
    uv, z, xc = adjust.project(K, R, C, X, t, c)
    assert uv == pytest.approx(pixels(R, C, X, t, c))
    assert z == pytest.approx([float((R[b] @ (X[a] - C[b]))[2]) for a, b in zip(t, c)])
    assert xc == pytest.approx(np.array([R[b] @ (X[a] - C[b]) for a, b in zip(t, c)]))
    uv2, z2, JX, Jc = adjust.linearise(K, R, C, X, t, c)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        d = (adjust.project(K, R, C, X + e, t, c)[0] - adjust.project(K, R, C, X - e, t, c)[0])
        assert JX[:, :, k] == pytest.approx(d / (2 * h), rel=1e-5, abs=1e-3)
        d = (adjust.project(K, R, C + e, X, t, c)[0] - adjust.project(K, R, C - e, X, t, c)[0])
        assert Jc[:, :, 3 + k] == pytest.approx(d / (2 * h), rel=1e-5, abs=1e-3)
        Rp = adjust.rotation(e) @ R
        Rm = adjust.rotation(-e) @ R
        d = (adjust.project(K, Rp, C, X, t, c)[0] - adjust.project(K, Rm, C, X, t, c)[0])
        assert Jc[:, :, k] == pytest.approx(d / (2 * h), rel=1e-5, abs=1e-2)


def test_rotation_helpers():
    w = np.array([0.3, -0.2, 0.5])
    Rw = adjust.rotation(w)
    th = np.linalg.norm(w)
    k = w / th
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    assert Rw == pytest.approx(np.eye(3) + math.sin(th) * Kx + (1 - math.cos(th)) * Kx @ Kx)
    tiny = np.array([1e-9, 2e-9, -1e-9])
    assert adjust.rotation(tiny) == pytest.approx(np.eye(3) + bundle._skew(tiny), abs=1e-15)
    assert adjust.rotation(np.zeros(3)) == pytest.approx(np.eye(3))
    assert adjust.rotation(np.stack([w, tiny])).shape == (2, 3, 3)
    assert adjust.rotation_angle_deg(Rw, np.eye(3)) == pytest.approx(math.degrees(th))
    assert adjust.rotation_angle_deg(np.eye(3), np.eye(3)) == 0.0
    flip = adjust.rotation(np.array([0.0, 0.0, math.pi]))
    assert adjust.rotation_angle_deg(flip, np.eye(3)) == pytest.approx(180.0)
    # half turns about many axes, A = (2 n n^T - I) B: 180 degrees, also where |A - B|_F rounds
    # above 2 sqrt(2)
    rng = np.random.default_rng(0)
    n = rng.normal(size=(2000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    B = adjust.rotation(rng.normal(size=(2000, 3)))
    A = (2 * n[:, :, None] * n[:, None, :] - np.eye(3)) @ B
    assert np.any(np.linalg.norm(A - B, axis=(1, 2)) / (2 * math.sqrt(2)) > 1)
    assert adjust.rotation_angle_deg(A, B) == pytest.approx(np.full(2000, 180.0))
    # a projection of its own: P = K [R | -R C], unit third row
    C = np.array([[1.0, 2.0, 3.0]])
    P = adjust.projections(INTR.K(), Rw[None], C)
    assert P[0] @ np.append(C[0], 1.0) == pytest.approx(np.zeros(3), abs=1e-12)
    assert np.linalg.norm(P[0, 2, :3]) == pytest.approx(1.0)
    X = np.array([0.5, -0.4, 0.2])
    x = INTR.K() @ Rw @ (X - C[0])
    p = P[0] @ np.append(X, 1.0)
    assert p[:2] / p[2] == pytest.approx(x[:2] / x[2])


def test_perturb_poses_has_the_sizes_asked_for():
    rng, R, C, X, t, c, s = network(6, 4, seed=6)
    centre = np.array([0.1, 0.2, -0.1])
    R0, C0 = adjust.perturb_poses(R, C, centre, 2.0, 0.05, np.random.default_rng(1))
    assert adjust.rotation_angle_deg(R0, R) == pytest.approx(np.full(6, 2.0))
    assert np.linalg.norm(C0 - C, axis=1) == pytest.approx(
        0.05 * np.linalg.norm(C - centre, axis=1))
    again = adjust.perturb_poses(R, C, centre, 2.0, 0.05, np.random.default_rng(1))
    assert np.array_equal(again[0], R0) and np.array_equal(again[1], C0)


def test_a_network_close_to_its_targets():
    """Targets spread wider than the cameras' distance to them (depths below the targets' rms
    spread, the unit the adjustment works in): adjusted like any other."""
    rng, R, C, X, t, c, s = network(5, 20, seed=12, share=1.0)
    X = X * 3.0                                        # a 4.8-unit cube, cameras at 4.5
    K = INTR.K()
    z = np.einsum("nij,nj->ni", R[c], X[t] - C[c])[:, 2]
    spread = math.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1)))
    assert z.min() > 0 and z.min() < spread
    uv = pixels(R, C, X, t, c) + rng.normal(0, 0.5, (len(t), 2))
    R0, C0 = adjust.perturb_poses(R, C, X.mean(axis=0), 0.3, 0.005, rng)
    X0 = adjust.triangulate(adjust.projections(K, R0, C0), t, c, uv, len(X))
    res = adjust.bundle_adjust(K, R0, C0, X0, t, c, uv, np.full(len(t), 0.5))
    assert res["converged"] and res["message"] == ""
    assert res["cost"][-1] < res["cost"][0]
    # the last step changed the cost by round-off only
    assert res["chi2"] == pytest.approx(res["cost"][-1])


def test_null_directions_of_hand_made_systems():
    """Null directions counted on the Jacobi-scaled system: a diagonal system has none but its
    zero, however small its other entries; rotated, an eigenvalue of 1e-10 against 2 is null."""
    assert adjust._null_directions(np.diag([1.0, 1e-11, 0.0])) == 1
    assert adjust._null_directions(np.diag([1e6, 1e-6, 1e-20, 0.0, 0.0])) == 2
    q = np.array([[1.0, 1.0], [1.0, -1.0]]) / math.sqrt(2)
    S = q @ np.diag([2.0, 1.5e-10]) @ q.T                # diagonal ~1: scaled eigenvalues ~2, 1.5e-10
    assert adjust._null_directions(S) == 1
    assert adjust._null_directions(q @ np.diag([2.0, 3e-10]) @ q.T) == 0


def test_damped_step_against_the_dense_system():
    """The step solves [[V + lam diag V, W], [W^T, U + lam diag U + a E E^T]] [dX, dc] = [gX, gc]
    with a = trace(S) / |E|^2, S the dense Schur complement."""
    rng = np.random.default_rng(13)
    T, M = 4, 2
    A = rng.normal(size=(T, 3, 3))
    V = A @ np.swapaxes(A, 1, 2) + np.eye(3)
    B = rng.normal(size=(M, 6, 6))
    U = B @ np.swapaxes(B, 1, 2) + 5 * np.eye(6)
    W = rng.normal(size=(T, 3, 6 * M)) * 0.3
    gX, gc = rng.normal(size=(T, 3)), rng.normal(size=6 * M)
    E = rng.normal(size=(6 * M, 2)) * 0.1                # |E|^2 below 1
    assert np.sum(E * E) < 1
    for lam in (0.0, 0.5):
        Vd = np.zeros((3 * T, 3 * T))
        Ud = np.zeros((6 * M, 6 * M))
        for k in range(T):
            Vd[3 * k:3 * k + 3, 3 * k:3 * k + 3] = V[k] + lam * np.diag(np.diag(V[k]))
        for j in range(M):
            Ud[6 * j:6 * j + 6, 6 * j:6 * j + 6] = U[j] + lam * np.diag(np.diag(U[j]))
        Wd = W.reshape(3 * T, 6 * M)
        S = Ud - Wd.T @ np.linalg.inv(Vd) @ Wd
        a = np.trace(S) / np.sum(E * E)
        big = np.block([[Vd, Wd], [Wd.T, Ud + a * E @ E.T]])
        want = np.linalg.solve(big, np.concatenate([gX.ravel(), gc]))
        dX, dc = adjust._step(V, U, W, gX, gc, E, lam)
        assert dX.ravel() == pytest.approx(want[:3 * T], rel=1e-8, abs=1e-12)
        assert dc == pytest.approx(want[3 * T:], rel=1e-8, abs=1e-12)


def test_triangulate_against_the_linear_least_squares():
    rng, R, C, X, t, c, s = network(4, 8, seed=7)
    P = adjust.projections(INTR.K(), R, C)
    uv = pixels(R, C, X, t, c) + rng.normal(0, 0.5, (len(t), 2))
    m = ~((t == 5) & (c > 0))                       # target 5 seen once
    out = adjust.triangulate(P, t[m], c[m], uv[m], 8)
    for k in range(8):
        rows = np.nonzero(t[m] == k)[0]
        if k == 5:
            assert np.isnan(out[k]).all()
            continue
        want = measure.triangulate_linear(P[c[m][rows]], uv[m][rows])
        assert out[k] == pytest.approx(want, rel=1e-8, abs=1e-10)
    # the last target not observed at all: NaN, the others as before
    m2 = m & (t != 7)
    out2 = adjust.triangulate(P, t[m2], c[m2], uv[m2], 8)
    assert np.isnan(out2[7]).all() and np.array_equal(out2[:7], out[:7], equal_nan=True)


def test_similarity_with_a_reflection_in_the_data():
    rng = np.random.default_rng(8)
    A = rng.normal(size=(10, 3))
    Q = adjust.rotation(np.array([0.2, 0.4, -0.1]))
    B = 1.7 * A @ Q.T + [1.0, 2.0, 3.0]
    s, Q2, t = adjust.similarity(A, B)
    assert s == pytest.approx(1.7) and Q2 == pytest.approx(Q) and t == pytest.approx([1, 2, 3])
    # mirrored data: the best proper rotation, not the reflection
    Bm = B * [1, 1, -1]
    s, Q3, t = adjust.similarity(A, Bm)
    assert np.linalg.det(Q3) == pytest.approx(1.0)
    assert s < 1.7


def test_joint_statistic_against_the_dense_normal_matrix():
    rng, R, C, X, t, c, s = network(4, 10, seed=9)
    K = INTR.K()
    # the dense Jacobian of all pixels in (X, omega, C), whitened, and the targets' reduced matrix
    def pix(params):
        Xp = params[:30].reshape(10, 3)
        w = params[30:42].reshape(4, 3)
        Cp = params[42:].reshape(4, 3)
        Rp = adjust.rotation(w) @ R
        return (pixels(Rp, Cp, Xp, t, c, K) / s[:, None]).ravel()
    x0 = np.concatenate([X.ravel(), np.zeros(12), C.ravel()])
    J = np.zeros((2 * len(t), len(x0)))
    for i in range(len(x0)):
        e = np.zeros(len(x0))
        e[i] = 1e-6
        J[:, i] = (pix(x0 + e) - pix(x0 - e)) / 2e-6
    N = J.T @ J
    Nxx, Nxc, Ncc = N[:30, :30], N[:30, 30:], N[30:, 30:]
    # cameras eliminated one by one (block diagonal U): the blocks of each camera's 6 unknowns
    idx = [np.r_[30 + 3 * j:33 + 3 * j, 42 + 3 * j:45 + 3 * j] - 30 for j in range(4)]
    Nr = Nxx.copy()
    for ids in idx:
        Nr -= Nxc[:, ids] @ np.linalg.solve(Ncc[np.ix_(ids, ids)], Nxc[:, ids].T)
    d = rng.normal(size=(10, 3)) * 1e-3
    chi2, dof = adjust.joint_statistic(K, R, C, X, t, c, s, d)
    assert dof == 3 * 10 - 7
    assert chi2 == pytest.approx(float(d.ravel() @ Nr @ d.ravel()), rel=1e-4)


def _measurements(t, c, uv, incidence, status="ok"):
    return [{"target": int(a), "camera": int(b), "uv": list(p), "incidence_deg": float(x),
             "status": status} for a, b, p, x in zip(t, c, uv, incidence)]


def test_analyse_bundle_against_the_steps_done_by_hand():
    rng, R, C, X, t, c, _ = network(5, 30, seed=10)
    inc = rng.uniform(10, 60, len(t))
    sig = cov.sigma_incidence(inc, FIT["a"], FIT["b"], FIT["g"]) * 30
    fit = {"a": FIT["a"], "b": FIT["b"] * 30, "g": FIT["g"] * 30}
    uv = pixels(R, C, X, t, c) + rng.normal(0, 1, (len(t), 2)) * sig[:, None]
    ms = _measurements(t, c, uv, inc)
    ms[0]["status"] = "far"                                # one failed measurement
    K = np.broadcast_to(INTR.K(), (5, 3, 3)).copy()
    out = adjust.analyse_bundle(K, R, C, ms, X, fit, 10.0, 0.7, 0.015,
                                np.random.default_rng(3))
    # the same steps by hand
    keep = np.arange(len(t)) != 0
    t1, c1, uv1, s1 = t[keep], c[keep], uv[keep], sig[keep]
    P = adjust.projections(K, R, C)
    visible = np.zeros((30, 5), bool)
    visible[t1, c1] = True
    sigma = np.full((30, 5), np.inf)
    sigma[t1, c1] = s1
    Sigma = bundle.bundle_covariances(P, X, visible, sigma)
    assert np.isfinite(Sigma).all()                        # every target and camera takes part
    R0, C0 = adjust.perturb_poses(R, C, X.mean(axis=0), 0.7, 0.015, np.random.default_rng(3))
    X0 = adjust.triangulate(adjust.projections(K, R0, C0), t1, c1, uv1, 30)
    ba = adjust.bundle_adjust(K, R0, C0, X0, t1, c1, uv1, s1)
    sc, Q, sh = adjust.similarity(ba["X"], X)
    d = sc * ba["X"] @ Q.T + sh - X
    e = np.array([d[k] @ np.linalg.solve(Sigma[k], d[k]) for k in range(30)])
    err = np.linalg.norm(d, axis=1)
    tr = np.trace(Sigma, axis1=1, axis2=2)
    rms, pred = math.sqrt(np.mean(err ** 2)), math.sqrt(np.mean(tr))
    assert out["method"].startswith("Levenberg-Marquardt bundle adjustment from approximate poses")
    assert out["datum"] == bundle.DATUM
    assert out["status"] == "ok" and out["converged"] and out["message"] == ""
    assert out["start"]["rotation_deg"] == 0.7 and out["start"]["centre_share"] == 0.015
    cerr = np.linalg.norm(C0 - C, axis=1) * 10
    assert out["start"]["centre_error_mm"] == {"median": pytest.approx(np.median(cerr)),
                                               "max": pytest.approx(cerr.max())}
    assert out["start"]["target_rms_error_mm"] == pytest.approx(
        10 * math.sqrt(np.mean(np.sum((X0 - X) ** 2, axis=1))))
    assert (out["n_targets"], out["n_cameras"], out["n_observations"]) == (30, 5, len(t1))
    assert out["iterations"] == ba["iterations"]
    assert out["variance_factor"] == {"value": pytest.approx(ba["variance_factor"]),
                                      "dof": ba["dof"]}
    assert out["residual_rms_px"] == pytest.approx(ba["residual_rms_px"])
    assert out["alignment"]["scale"] == pytest.approx(sc)
    assert out["alignment"]["rotation_deg"] == pytest.approx(
        math.degrees(math.acos((np.trace(Q) - 1) / 2)), abs=1e-6)
    assert out["alignment"]["translation_mm"] == pytest.approx(10 * np.linalg.norm(sh))
    rot = [math.degrees(math.acos(np.clip((np.trace(ba["R"][j] @ Q.T @ R[j].T) - 1) / 2, -1, 1)))
           for j in range(5)]
    assert out["poses"]["rotation_error_deg"]["max"] == pytest.approx(max(rot), abs=1e-5)
    assert out["poses"]["rotation_error_deg"]["median"] == pytest.approx(np.median(rot),
                                                                        abs=1e-5)
    cpos = np.linalg.norm(sc * ba["C"] @ Q.T + sh - C, axis=1) * 10
    assert out["poses"]["centre_error_mm"] == {"median": pytest.approx(np.median(cpos)),
                                               "max": pytest.approx(cpos.max())}
    assert out["rms_error"] == pytest.approx(rms) and out["rms_error_mm"] == pytest.approx(10 * rms)
    assert out["worst_error"] == pytest.approx(err.max())
    assert out["worst_error_mm"] == pytest.approx(10 * err.max())
    assert out["predicted_rms"] == pytest.approx(pred)
    assert out["predicted_rms_mm"] == pytest.approx(10 * pred)
    assert out["rms_ratio"] == pytest.approx(rms / pred)
    st = out["normalised_error"]
    assert st["n"] == 30 and st["mean"] == pytest.approx(e.mean(), rel=1e-6)
    assert st["max"] == pytest.approx(e.max(), rel=1e-6)
    sd = adjust.covariance_spread(K, R, C, X, t1, c1, s1)[1]
    assert st["mean_sd"] == pytest.approx(sd)
    chi2, dof = adjust.joint_statistic(K, R, C, X, t1, c1, s1, d)
    assert out["joint_error"] == {"chi2": pytest.approx(chi2, rel=1e-6), "dof": dof,
                                  "ratio": pytest.approx(chi2 / dof, rel=1e-6),
                                  "sd_ratio": pytest.approx(math.sqrt(2 / dof))}
    assert [x["target"] for x in out["targets"]] == list(range(30))
    assert [x["error"] for x in out["targets"]] == pytest.approx(err)
    assert [x["e"] for x in out["targets"]] == pytest.approx(e, rel=1e-6)
    assert [x["sigma_predicted"] for x in out["targets"]] == pytest.approx(np.sqrt(tr))
    ch = out["decision"]["checks"]
    assert set(ch) == {"converged", "mean_e", "rms_ratio", "max_e", "joint_e",
                       "variance_factor"}
    assert ch["converged"] == {"value": True, "pass": True}
    lo, hi = min(2.0, 3 - 3.5 * sd), max(4.5, 3 + 3.5 * sd)
    assert ch["mean_e"]["range"] == [pytest.approx(lo), pytest.approx(hi)]
    assert ch["rms_ratio"]["range"] == [pytest.approx(1 / 1.5), 1.5]
    assert ch["rms_ratio"]["value"] == pytest.approx(rms / pred)
    assert ch["mean_e"]["value"] == pytest.approx(e.mean(), rel=1e-6)
    assert ch["max_e"]["value"] == pytest.approx(e.max(), rel=1e-6)
    assert ch["variance_factor"]["value"] == pytest.approx(ba["variance_factor"])
    assert ch["max_e"]["range"] == [0.0, pytest.approx(measure.max_e_limit(st))]
    assert ch["joint_e"] == {"value": pytest.approx(chi2 / dof, rel=1e-6),
                             "range": [pytest.approx(2 / 3), 1.5],
                             "pass": bool(2 / 3 <= chi2 / dof <= 1.5)}
    assert ch["variance_factor"]["range"] == [0.5, 2.0]
    for k in ("mean_e", "rms_ratio", "max_e", "variance_factor"):
        assert ch[k]["pass"] == (ch[k]["range"][0] <= ch[k]["value"] <= ch[k]["range"][1])
    assert ch["variance_factor"]["pass"]         # the noise is the model's
    assert out["decision"]["pass"] == all(c["pass"] for c in ch.values())


def test_analyse_bundle_flags_a_poor_fit_and_refuses_without_measurements():
    rng, R, C, X, t, c, _ = network(5, 30, seed=11)
    inc = rng.uniform(10, 60, len(t))
    # the noise is ten times the model's: the variance factor is far above its range
    sig = cov.sigma_incidence(inc, FIT["a"], FIT["b"], FIT["g"]) * 30
    uv = pixels(R, C, X, t, c) + rng.normal(0, 1, (len(t), 2)) * sig[:, None] * 10
    fit = {"a": FIT["a"], "b": FIT["b"] * 30, "g": FIT["g"] * 30}
    K = np.broadcast_to(INTR.K(), (5, 3, 3))
    out = adjust.analyse_bundle(K, R, C, _measurements(t, c, uv, inc), X, fit)
    vf = out["variance_factor"]["value"]
    assert vf > 2 and not out["decision"]["checks"]["variance_factor"]["pass"]
    assert not out["decision"]["pass"]
    assert out["message"] == (
        f"the adjusted network does not fit the measurements as the noise model expects "
        f"(variance factor {vf:.3g}); with a variance factor far above 1 the approximate poses "
        f"may have been too far off (a local minimum)")
    # defaults: 0.5 degrees, 1 % of the distance, seed 0, mm per unit 1000
    assert out["start"]["rotation_deg"] == 0.5 and out["start"]["centre_share"] == 0.01
    R0, C0 = adjust.perturb_poses(R, C, X.mean(axis=0), 0.5, 0.01, np.random.default_rng(0))
    cerr = np.linalg.norm(C0 - C, axis=1) * 1000
    assert out["start"]["centre_error_mm"]["max"] == pytest.approx(cerr.max())
    # the centres' errors have the sizes asked for whatever the seed; the start's targets, from
    # the drawn directions, tell seed 0
    X0 = adjust.triangulate(adjust.projections(K, R0, C0), t, c, uv, len(X))
    assert out["start"]["target_rms_error_mm"] == pytest.approx(
        1000 * math.sqrt(np.mean(np.sum((X0 - X) ** 2, axis=1))))
    # too few iterations: not converged, said so
    few = adjust.analyse_bundle(K, R, C, _measurements(t, c, uv, inc), X, fit, max_iterations=1)
    assert few["status"] == "not converged" and not few["converged"]
    assert few["message"].startswith("not converged in 1 iterations")
    assert few["decision"]["checks"]["converged"] == {"value": False, "pass": False}
    assert not few["decision"]["pass"]
    with pytest.raises(adjust.AdjustmentError, match="^bundle adjustment: no target was "
                                                     "measured$"):
        adjust.analyse_bundle(K, R, C, _measurements(t, c, uv, inc, "far"), X, fit)
    # three targets do not give a datum: refused
    m = t < 2
    with pytest.raises(adjust.AdjustmentError, match="do not tie the cameras into one network"):
        adjust.analyse_bundle(K, R, C, _measurements(t[m], c[m], uv[m], inc[m]), X, fit)
