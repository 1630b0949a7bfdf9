"""The bundle adjustment from approximate poses (core/adjust.py) against independent checks:
finite differences of a plain projection (rotations by a matrix-exponential series, not
Rodrigues' formula), a known similarity, noise-free recovery of the truth from perturbed poses,
a Monte Carlo of noisy adjustments against ``bundle.bundle_covariances`` (a separate
implementation: Schur complement with the inner constraints in closed form), and the refusals
(networks not tied, far-off starts, too few observations)."""
import math
import os
import sys

import numpy as np
import pytest

from parisian_addon.core import adjust, bundle

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from adjust_network import INTR, network, pixels  # noqa: E402


def expm_skew(w, terms=30):
    """exp([w]_x) by its power series."""
    A = bundle._skew(np.asarray(w, float))
    out, term = np.eye(3), np.eye(3)
    for k in range(1, terms):
        term = term @ A / k
        out = out + term
    return out


def start(R, C, X, t, c, uv, rotation_deg, share, rng):
    R0, C0 = adjust.perturb_poses(R, C, X.mean(axis=0), rotation_deg, share, rng)
    return R0, C0, adjust.triangulate(adjust.projections(INTR.K(), R0, C0), t, c, uv, len(X))


def test_rotation_and_jacobians_against_finite_differences():
    rng, R, C, X, t, c, _ = network(4, 10, seed=1)
    for w in (rng.normal(size=3), 1e-9 * rng.normal(size=3), np.zeros(3)):
        assert np.allclose(adjust.rotation(w), expm_skew(w), atol=1e-14)
    K = np.broadcast_to(INTR.K(), (len(R), 3, 3))
    uv, depth, JX, Jc = adjust.linearise(K, R, C, X, t, c)
    assert np.allclose(uv, pixels(R, C, X, t, c), atol=1e-9)
    assert np.allclose(depth, np.einsum("nj,nj->n", R[c, 2], X[t] - C[c]))
    h = 1e-6
    for i in (0, 7, len(t) - 1):
        fd = []
        for k in range(3):  # the target
            e = np.zeros((len(X), 3))
            e[t[i], k] = h
            fd.append((pixels(R, C, X + e, t, c)[i] - pixels(R, C, X - e, t, c)[i]) / (2 * h))
        for k in range(6):  # the camera: rotation increment in its frame, then its centre
            d = np.zeros(6)
            d[k] = h
            Rp, Rm, Cp, Cm = R.copy(), R.copy(), C.copy(), C.copy()
            Rp[c[i]] = expm_skew(d[:3]) @ R[c[i]]
            Rm[c[i]] = expm_skew(-d[:3]) @ R[c[i]]
            Cp[c[i]] += d[3:]
            Cm[c[i]] -= d[3:]
            fd.append((pixels(Rp, Cp, X, t, c)[i] - pixels(Rm, Cm, X, t, c)[i]) / (2 * h))
        fd = np.array(fd).T
        J = np.concatenate([JX[i], Jc[i]], axis=1)
        assert np.abs(fd - J).max() < 1e-6 * np.abs(J).max()


def test_similarity_recovers_a_known_one():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(20, 3))
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))  # proper rotation
    s, shift = 1.7, np.array([0.3, -2.0, 5.0])
    B = s * A @ Q.T + shift
    s2, Q2, t2 = adjust.similarity(A, B)
    assert s2 == pytest.approx(s, rel=1e-12)
    assert np.allclose(Q2, Q, atol=1e-12) and np.allclose(t2, shift, atol=1e-12)
    assert adjust.rotation_angle_deg(adjust.rotation([0, 0, math.radians(30)]),
                                     np.eye(3)) == pytest.approx(30.0)


def test_noise_free_observations_give_the_truth_from_perturbed_poses():
    rng, R, C, X, t, c, sigma = network(6, 40, seed=3)
    uv = pixels(R, C, X, t, c)
    R0, C0, X0 = start(R, C, X, t, c, uv, 1.0, 0.02, rng)
    assert np.abs(X0 - X).max() > 1e-3          # the start is off
    res = adjust.bundle_adjust(INTR.K(), R0, C0, X0, t, c, uv, sigma)
    assert res["converged"] and res["iterations"] < 15 and res["message"] == ""
    assert res["chi2"] < 1e-16
    s, Q, shift = adjust.similarity(res["X"], X)
    assert np.abs(s * res["X"] @ Q.T + shift - X).max() < 1e-9
    assert np.abs(s * res["C"] @ Q.T + shift - C).max() < 1e-9
    assert adjust.rotation_angle_deg(res["R"] @ Q.T, R).max() < 1e-7  # degrees
    assert res["dof"] == 2 * len(t) - 3 * len(X) - 6 * len(R) + 7


def test_monte_carlo_of_the_adjustment_matches_the_bundle_covariance():
    """Noisy observations, a new perturbed start per trial, each solution aligned to the truth by
    the similarity fitted to the targets: the empirical covariance of the aligned errors is the
    inner-constraint covariance, and e = d^T Sigma^-1 d averages 3."""
    rng, R, C, X, t, c, sigma = network(4, 12, seed=11)
    P = adjust.projections(INTR.K(), R, C)
    vis = np.zeros((len(X), len(R)), bool)
    vis[t, c] = True
    smat = np.full(vis.shape, np.inf)
    smat[t, c] = sigma
    Sigma = bundle.bundle_covariances(P, X, vis, smat)
    clean = pixels(R, C, X, t, c)
    trials = 500
    errs, vf, joint = np.empty((trials, len(X), 3)), np.empty(trials), np.empty(trials)
    for k in range(trials):
        uv = clean + rng.normal(size=clean.shape) * sigma[:, None]
        R0, C0, X0 = start(R, C, X, t, c, uv, 0.5, 0.01, rng)
        res = adjust.bundle_adjust(INTR.K(), R0, C0, X0, t, c, uv, sigma)
        assert res["converged"], res["message"]
        s, Q, shift = adjust.similarity(res["X"], X)
        errs[k] = s * res["X"] @ Q.T + shift - X
        vf[k] = res["variance_factor"]
        joint[k], dof = adjust.joint_statistic(INTR.K(), R, C, X, t, c, sigma, errs[k])
    emp = np.einsum("kti,ktj->tij", errs, errs) / trials
    # per target, the trace of a 500-sample covariance has a relative sd below sqrt(2 / 500)
    # = 6 %; the targets' errors are correlated (common pose errors), so the mean over targets
    # varies more than for independent ones. Eight other seeds with 400 trials gave the largest
    # trace deviations 6 to 11 % and mean diagonal deviations up to 3 %.
    tr = np.trace(emp, axis1=1, axis2=2) / np.trace(Sigma, axis1=1, axis2=2)
    assert np.abs(tr - 1).max() < 0.12
    diag = np.diagonal(emp, axis1=1, axis2=2) / np.diagonal(Sigma, axis1=1, axis2=2)
    assert abs(diag.mean() - 1) < 0.04
    e = np.einsum("kti,kti->kt", errs, np.linalg.solve(Sigma[None], errs[..., None])[..., 0])
    assert e.mean() == pytest.approx(3.0, abs=0.15)
    # the spread of the per-trial mean of e is the model's (a 500-sample sd: about 5 % error)
    sd = adjust.covariance_spread(INTR.K(), R, C, X, t, c, sigma)[1]
    assert e.mean(axis=1).std() == pytest.approx(sd, rel=0.15)
    assert vf.mean() == pytest.approx(1.0, abs=0.05)  # chi2 / dof: sd of the mean about 0.01
    # all targets together: chi-square(3T - 7), mean 29 (sd of the mean 0.34), variance 58
    assert dof == 3 * len(X) - 7
    assert joint.mean() == pytest.approx(dof, abs=1.2)
    assert joint.var() == pytest.approx(2 * dof, rel=0.25)


def test_joint_statistic_and_spread_against_the_dense_covariance():
    """Q: the targets' block of the dense inner-constraint inverse (bordered system, as
    tests/test_bundle.py). d^T Q^+ d against the reduced normal matrix of ``joint_statistic``;
    the blocks and the spread of the mean of e of ``covariance_spread`` against Q's."""
    rng, R, C, X, t, c, sigma = network(4, 9, seed=8)
    K = np.broadcast_to(INTR.K(), (len(R), 3, 3))
    _, _, JX, Jc = adjust.linearise(K, R, C, X, t, c)
    T, n = len(X), 3 * len(X) + 6 * len(R)
    J = np.zeros((len(t), 2, n))
    for k in range(len(t)):
        J[k, :, 3 * t[k]:3 * t[k] + 3] = JX[k] / sigma[k]
        J[k, :, 3 * T + 6 * c[k]:3 * T + 6 * c[k] + 6] = Jc[k] / sigma[k]
    N = J.reshape(-1, n).T @ J.reshape(-1, n)
    G = np.concatenate([np.broadcast_to(np.eye(3), (T, 3, 3)), -bundle._skew(X),
                        X[:, :, None]], axis=2).reshape(-1, 7)
    B = np.concatenate([G, np.zeros((n - 3 * T, 7))]) * np.sqrt(np.trace(N) / n)
    Qb = np.linalg.inv(np.block([[N, B], [B.T, np.zeros((7, 7))]]))[:n, :n]
    Q = (Qb @ N @ Qb)[:3 * T, :3 * T]
    d = rng.normal(size=(T, 3)) * 1e-3
    chi2, dof = adjust.joint_statistic(INTR.K(), R, C, X, t, c, sigma, d)
    dense = float(d.ravel() @ np.linalg.pinv(Q, rcond=1e-10, hermitian=True) @ d.ravel())
    assert dof == np.linalg.matrix_rank(Q, tol=1e-10 * np.abs(Q).max()) == 3 * T - 7
    # the dense d is first projected off the similarity motions (Q^+ has G as null space)
    assert chi2 == pytest.approx(dense, rel=1e-6)
    # a similarity motion added to d changes nothing
    motion = G @ rng.normal(size=7) * 1e-3
    assert adjust.joint_statistic(INTR.K(), R, C, X, t, c, sigma,
                                  d + motion.reshape(T, 3))[0] == pytest.approx(chi2, rel=1e-6)
    # the low-rank blocks and spread of the mean of e: Var(d^T B d) = 2 tr((B Q)^2)
    Sigma, sd = adjust.covariance_spread(INTR.K(), R, C, X, t, c, sigma)
    blocks = np.stack([Q[3 * i:3 * i + 3, 3 * i:3 * i + 3] for i in range(T)])
    assert np.abs(Sigma - blocks).max() < 1e-9 * np.abs(blocks).max()
    P = adjust.projections(INTR.K(), R, C)
    vis = np.zeros((T, len(R)), bool)
    vis[t, c] = True
    smat = np.full(vis.shape, np.inf)
    smat[t, c] = sigma
    fast = bundle.bundle_covariances(P, X, vis, smat)
    assert np.abs(Sigma - fast).max() < 1e-9 * np.abs(fast).max()
    Bd = np.zeros_like(Q)
    for i in range(T):
        Bd[3 * i:3 * i + 3, 3 * i:3 * i + 3] = np.linalg.inv(blocks[i])
    assert sd == pytest.approx(math.sqrt(2 * np.trace(Bd @ Q @ Bd @ Q)) / T, rel=1e-9)
    assert sd > math.sqrt(6 / T)  # the targets' errors are correlated


def test_far_off_starts_and_too_few_iterations_are_flagged():
    rng, R, C, X, t, c, sigma = network(5, 30, seed=4)
    uv = pixels(R, C, X, t, c)
    R0, C0, X0 = start(R, C, X, t, c, uv, 90.0, 0.8, rng)
    with pytest.raises(adjust.AdjustmentError, match="behind their camera"):
        adjust.bundle_adjust(INTR.K(), R0, C0, X0, t, c, uv, sigma)
    R0, C0, X0 = start(R, C, X, t, c, uv, 5.0, 0.1, rng)
    res = adjust.bundle_adjust(INTR.K(), R0, C0, X0, t, c, uv, sigma, max_iterations=2)
    assert not res["converged"] and "not converged in 2 iterations" in res["message"]


def test_networks_not_tied_are_refused():
    rng, R, C, X, t, c, sigma = network(4, 24, seed=5, share=1.0)
    # cameras 0 and 1 see targets 0..11, cameras 2 and 3 the others: two separate networks
    keep = np.where(t < 12, c < 2, c >= 2)
    t2, c2, s2 = t[keep], c[keep], sigma[keep]
    uv = pixels(R, C, X, t2, c2)
    with pytest.raises(adjust.AdjustmentError, match=r"not tied .* 14 null directions"):
        adjust.bundle_adjust(INTR.K(), R, C, X, t2, c2, uv, s2)
    # a hinge: targets seen by cameras 0 and 1, or 0 and 2, never all three: one more null
    # direction (the scale of one pair against the other's)
    keep = (c < 3) & np.where(t < 12, c != 2, c != 1)
    t3, c3, s3 = t[keep], c[keep], sigma[keep]
    R3, C3 = R[:3], C[:3]
    with pytest.raises(adjust.AdjustmentError, match="8 null directions"):
        adjust.bundle_adjust(INTR.K(), R3, C3, X, t3, c3, pixels(R3, C3, X, t3, c3), s3)
    # one target seen by all three ties them
    keep[(t == 5) & (c == 2)] = True
    t3, c3, s3 = t[keep], c[keep], sigma[keep]
    res = adjust.bundle_adjust(INTR.K(), R3, C3, X, t3, c3, pixels(R3, C3, X, t3, c3), s3)
    assert res["converged"]


def test_bad_input_is_refused_with_a_message():
    rng, R, C, X, t, c, sigma = network(4, 10, seed=6)
    uv = pixels(R, C, X, t, c)
    one = ~((t == 3) & (c != 0))  # target 3 seen by camera 0 only
    with pytest.raises(adjust.AdjustmentError, match="1 targets are observed fewer than twice"):
        adjust.bundle_adjust(INTR.K(), R, C, X, t[one], c[one], uv[one], sigma[one])
    twice = np.r_[np.arange(len(t)), 0]
    with pytest.raises(adjust.AdjustmentError, match="observed twice by one camera"):
        adjust.bundle_adjust(INTR.K(), R, C, X, t[twice], c[twice], uv[twice], sigma[twice])
    with pytest.raises(adjust.AdjustmentError, match="sigma > 0"):
        adjust.bundle_adjust(INTR.K(), R, C, X, t, c, uv, 0 * sigma)


def _measurements(R, C, X, t, c, uv, incidence):
    return [{"target": int(a), "camera": int(b), "uv": list(p), "incidence_deg": float(x),
             "status": "ok"} for a, b, p, x in zip(t, c, uv, incidence)]


def test_analyse_bundle_bookkeeping_on_noise_free_measurements():
    """The validation's section: noise-free points give zero errors; the start's errors are the
    ones asked for; a target measured once and a failed measurement are left out."""
    rng, R, C, X, t, c, _ = network(5, 30, seed=7)
    uv = pixels(R, C, X, t, c)
    inc = rng.uniform(10, 60, len(t))
    ms = _measurements(R, C, X, t, c, uv, inc)
    for m in ms:
        if m["target"] == 4 and m["camera"] != 0:
            m["status"] = "partial"
    ms.append({"target": 9, "camera": 2, "status": "no_blob", "uv": None, "incidence_deg": 20.0})
    fit = {"a": 79.74, "b": 1.31e-3, "g": 8e-3}
    K = np.broadcast_to(INTR.K(), (len(R), 3, 3))
    b = adjust.analyse_bundle(K, R, C, ms, X, fit, 1000.0, 0.8, 0.02, rng)
    assert b["converged"] and b["status"] == "ok"
    assert b["n_targets"] == len(X) - 1 and 4 not in [x["target"] for x in b["targets"]]
    assert b["n_observations"] == np.sum(t != 4)
    assert b["worst_error_mm"] < 1e-6 and b["normalised_error"]["max"] < 1e-6
    dist = np.linalg.norm(C - X[np.arange(len(X)) != 4].mean(axis=0), axis=1)
    assert b["start"]["centre_error_mm"]["max"] == pytest.approx(0.02 * dist.max() * 1000)
    assert b["poses"]["rotation_error_deg"]["max"] < 1e-6
    assert b["variance_factor"]["value"] < 1e-12
    assert not b["decision"]["checks"]["mean_e"]["pass"]  # e = 0 is not chi-square(3) either
    # a plan whose cameras share no target across two pairs cannot be adjusted
    ms2 = [m for m in ms if (m["target"] < 15) == (m["camera"] < 2) or m["camera"] == 4]
    for m in ms2:
        if m["camera"] == 4:
            m["status"] = "far"
    with pytest.raises(adjust.AdjustmentError, match="do not tie the cameras"):
        adjust.analyse_bundle(K, R, C, ms2, X, fit)
