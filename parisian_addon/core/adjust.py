"""Bundle adjustment from approximate poses, and its comparison with the bundle criterion
(numpy only; docs/validation.md, section "Bundle adjustment from approximate poses").

Conventions (those of ``camera``): a camera is K (3x3, pixels, last row (0, 0, 1)), R (3x3,
world to camera, OpenCV axes: x right, y down, z forward) and its centre C (scene units); a world
point X projects to ``p = K R (X - C)``, pixel ``(p_0 / p_2, p_1 / p_2)`` with the origin at the
image's top-left corner; the depth is ``p_2`` (scene units). Observations are (target, camera,
measured pixel, sigma in pixels, the same on u and v).

Unknowns: every target position (3) and every camera pose (6: a rotation increment omega applied
as ``R <- exp([omega]_x) R``, radians in the camera frame, and the centre C); the intrinsics are
known. Gauss-Newton with Levenberg-Marquardt damping (Marquardt's scaling: lambda times the
diagonal of the normal matrix), analytic Jacobians and the Schur complement over the 3x3 target
blocks: the reduced camera system ``S dc = g_c - W^T V^-1 g_X`` is solved, then ``dX = V^-1 (g_X
- W dc)``. The problem has no datum (a similarity of the whole network leaves every image point
where it is): the 7 similarity motions of the cameras, E, are the null space of the undamped S,
and ``S + a E E^T`` is solved, which gives the step with no component along them; the result is
one solution among the similar ones, and ``similarity`` aligns it to a reference by the
least-squares similarity fitted to the targets. That alignment is, to first order, the datum of
``bundle.bundle_covariances`` (inner constraints on the targets: minimum trace), so the aligned
errors are compared with that covariance.
"""
from __future__ import annotations

import math

import numpy as np

from . import bundle
from . import covariance as cov
from . import measure

GAUGE = 7                  # the similarity: 3 translations, 3 rotations, the scale
MAX_ITERATIONS = 50
STEP_TOL = 1e-8            # converged when a step with at most the initial damping is below
                           # this: target and centre steps relative to the targets' rms spread,
                           # rotations in radians (the normal equations' round-off: about 1e-9)
STALL_TOL = 1e-6           # ... or the Gauss-Newton step below this where no step lowers the cost
NULL_REL_EIG = 1e-10       # eigenvalues of the Jacobi-scaled reduced system below this share of
                           # the largest are null directions
LAMBDA_START = 1e-3        # initial Marquardt damping
LAMBDA_MAX = 1e12          # damping beyond which no step lowers the cost: stop
LAMBDA_MIN = 1e-12
MEAN_E_SPREAD = 3.5        # the bundle's mean_e range: the issue's [2, 4.5], widened to 3 +- this
                           # many standard deviations of the mean of e under the model
START_ROTATION_DEG = 0.5   # default errors of the approximate poses (``perturb_poses``)
START_CENTRE_SHARE = 0.01


class AdjustmentError(ValueError):
    """The adjustment cannot be set up or started (a clear one-line message)."""


# ---------------------------------------------------------------- geometry

def rotation(omega):
    """Rotation matrices (..., 3, 3) exp([omega]_x) of rotation vectors (..., 3), radians
    (Rodrigues' formula)."""
    omega = np.asarray(omega, float)
    theta = np.linalg.norm(omega, axis=-1)[..., None, None]
    k = bundle._skew(omega)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(theta > 1e-8, np.sin(theta) / theta, 1.0 - theta ** 2 / 6)
        b = np.where(theta > 1e-8, (1.0 - np.cos(theta)) / theta ** 2, 0.5 - theta ** 2 / 24)
    return np.eye(3) + a * k + b * (k @ k)


def rotation_angle_deg(A, B):
    """Angles (degrees) of the rotations A B^T between two sets of rotation matrices (..., 3, 3):
    |A - B|_F = 2 sqrt(2) sin(angle / 2) (precise for small angles, unlike the trace's arccos)."""
    d = np.linalg.norm(np.asarray(A, float) - np.asarray(B, float), axis=(-2, -1))
    return np.degrees(2.0 * np.arcsin(np.clip(d / (2.0 * math.sqrt(2.0)), 0.0, 1.0)))


def projections(K, R, C):
    """P = K [R | -R C] (M, 3, 4), normalised as ``camera.projection_matrix`` (unit third row)."""
    K = np.broadcast_to(np.asarray(K, float), np.shape(R))
    P = K @ np.concatenate([R, -(R @ np.asarray(C, float)[..., None])], axis=-1)
    return P / np.linalg.norm(P[:, 2, :3], axis=1)[:, None, None]


def project(K, R, C, X, target, camera):
    """Pixels (n, 2), depths (n,) and camera-frame points (n, 3) of the observations: K (M, 3, 3),
    R (M, 3, 3), C (M, 3), X (T, 3); target, camera (n,) indices."""
    xc = np.einsum("nij,nj->ni", R[camera], X[target] - C[camera])
    p = np.einsum("nij,nj->ni", K[camera], xc)
    with np.errstate(divide="ignore", invalid="ignore"):
        return p[:, :2] / p[:, 2:], p[:, 2], xc


def linearise(K, R, C, X, target, camera):
    """Projections of the observations and their Jacobians (arguments of ``project``).

    Returns uv (n, 2) pixels, depth (n,) scene units, J_X (n, 2, 3) = d(u, v)/dX (pixels per
    scene unit) and J_c (n, 2, 6) = d(u, v)/d(omega, C) (pixels per radian, pixels per scene
    unit)."""
    Kc, Rc = K[camera], R[camera]
    uv, z, xc = project(K, R, C, X, target, camera)
    dudp = np.zeros((len(z), 2, 3))
    dudp[:, 0, 0] = dudp[:, 1, 1] = 1.0 / z
    dudp[:, :, 2] = -uv / z[:, None]
    A = dudp @ Kc                                     # d(u, v) / d x_camera
    JX = A @ Rc
    Jc = np.concatenate([-A @ bundle._skew(xc), -JX], axis=2)  # d x_c / d omega = -[x_c]_x
    return uv, z, JX, Jc


def similarity(A, B):
    """The least-squares similarity (s, Q, t) with B ~ s Q A + t over points A, B (n, 3) (Umeyama:
    equal weights; the scale multiplies lengths, Q is a proper rotation)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    ma, mb = A.mean(axis=0), B.mean(axis=0)
    a, b = A - ma, B - mb
    U, sv, Vt = np.linalg.svd(b.T @ a)
    D = np.ones(3)
    D[2] = np.sign(np.linalg.det(U @ Vt))
    Q = (U * D) @ Vt
    s = float((sv * D).sum() / (a * a).sum())
    return s, Q, mb - s * Q @ ma


def triangulate(P, target, camera, uv, n_targets):
    """Linear triangulation of every target (``measure.triangulate_linear``'s least squares, in
    one batch through its 3x3 normal equations): P (M, 3, 4), per observation target, camera and
    uv (n, 2). Returns (n_targets, 3), NaN for targets observed fewer than twice."""
    P = np.asarray(P, float)
    uv = np.asarray(uv, float)
    Pc = P[camera]
    rows = np.stack([uv[:, :1] * Pc[:, 2] - Pc[:, 0], uv[:, 1:] * Pc[:, 2] - Pc[:, 1]], axis=1)
    N = np.zeros((n_targets, 3, 3))
    np.add.at(N, target, np.einsum("nki,nkj->nij", rows[..., :3], rows[..., :3]))
    b = np.zeros((n_targets, 3))
    np.add.at(b, target, -np.einsum("nki,nk->ni", rows[..., :3], rows[..., 3]))
    out = np.full((n_targets, 3), np.nan)
    ok = np.bincount(target, minlength=n_targets) >= 2
    out[ok] = np.linalg.solve(N[ok], b[ok][..., None])[..., 0]
    return out


def perturb_poses(R, C, centre, rotation_deg, centre_share, rng):
    """Approximate poses: each camera turned by ``rotation_deg`` about a random axis and its centre
    moved by ``centre_share`` times its distance to ``centre`` (3,) in a random direction (the
    sizes exact, the directions drawn from ``rng``). Returns R (M, 3, 3), C (M, 3)."""
    R, C = np.asarray(R, float), np.asarray(C, float)
    axis = rng.normal(size=(len(R), 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    move = rng.normal(size=(len(R), 3))
    move /= np.linalg.norm(move, axis=1, keepdims=True)
    dist = np.linalg.norm(C - np.asarray(centre, float), axis=1)
    return (rotation(math.radians(rotation_deg) * axis) @ R,
            C + centre_share * dist[:, None] * move)


# ---------------------------------------------------------------- the adjustment

def _null_motions(R, C):
    """The similarity motions of the cameras (6M, 7): per camera (omega, dC) for a translation,
    a rotation w (omega = -R w, dC = w x C) and a scale (dC = C)."""
    M = len(R)
    E = np.zeros((M, 6, GAUGE))
    E[:, 3:, 0:3] = np.eye(3)
    E[:, :3, 3:6] = -R
    E[:, 3:, 3:6] = -bundle._skew(C)
    E[:, 3:, 6] = C
    return E.reshape(6 * M, GAUGE)


def _normal_equations(JX, Jc, r, target, camera, T, M):
    """V (T, 3, 3), U (M, 6, 6), the per-target camera blocks W (T, 3, 6M) and the gradients
    g_X (T, 3), g_c (6M,) of the whitened problem (J and r divided by sigma)."""
    V = np.zeros((T, 3, 3))
    np.add.at(V, target, np.einsum("nki,nkj->nij", JX, JX))
    U = np.zeros((M, 6, 6))
    np.add.at(U, camera, np.einsum("nki,nkj->nij", Jc, Jc))
    W = np.zeros((T, 3, M, 6))
    W[target, :, camera, :] = np.einsum("nki,nkj->nij", JX, Jc)
    gX = np.zeros((T, 3))
    np.add.at(gX, target, np.einsum("nki,nk->ni", JX, r))
    gc = np.zeros((M, 6))
    np.add.at(gc, camera, np.einsum("nki,nk->ni", Jc, r))
    return V, U, W.reshape(T, 3, 6 * M), gX, gc.ravel()


def _inverse3(s):
    """Inverses (..., 3, 3) of symmetric 3x3 matrices given as 6-vectors (..., 6)."""
    adj, det = cov._adjugate(*np.moveaxis(s, -1, 0))
    return cov.full3(np.stack(adj, axis=-1) / det[..., None])


def _reduced(V, U, W):
    """The reduced camera system S = U - W^T V^-1 W (6M, 6M), V^-1 (T, 3, 3) and Y = V^-1 W
    (T, 3, 6M)."""
    T, _, n = W.shape
    Vi = _inverse3(cov.sym6(V))   # closed form: LAPACK is slow on many tiny matrices
    Y = Vi @ W
    S = -(W.reshape(3 * T, n).T @ Y.reshape(3 * T, n))
    for j in range(len(U)):
        S[6 * j:6 * j + 6, 6 * j:6 * j + 6] += U[j]
    return S, Vi, Y


def _null_directions(S):
    """Null directions of the reduced system (Jacobi-scaled eigenvalues, ``NULL_REL_EIG``)."""
    d = np.sqrt(np.maximum(np.diag(S), 1e-300))
    ev = np.linalg.eigvalsh(S / np.outer(d, d))
    return int(np.sum(ev < NULL_REL_EIG * ev.max()))


def _step(V, U, W, gX, gc, E, lam):
    """The damped Gauss-Newton step (dX (T, 3), dc (6M,)) with no component along E."""
    Vd = V + lam * np.einsum("tii->ti", V)[:, :, None] * np.eye(3)
    Ud = U + lam * np.einsum("mii->mi", U)[:, :, None] * np.eye(6)
    S, Vi, Y = _reduced(Vd, Ud, W)
    T, _, n = W.shape
    rhs = gc - Y.reshape(3 * T, n).T @ gX.ravel()
    a = np.trace(S) / max(float(np.sum(E * E)), 1e-300)
    dc = np.linalg.solve(S + a * E @ E.T, rhs)
    dX = np.einsum("tij,tj->ti", Vi, gX) - Y @ dc
    return dX, dc


def bundle_adjust(K, R, C, X, target, camera, uv, sigma, max_iterations=MAX_ITERATIONS,
                  step_tol=STEP_TOL):
    """Levenberg-Marquardt bundle adjustment of targets and camera poses from a start.

    K (3, 3) or (M, 3, 3) the known intrinsics; R (M, 3, 3), C (M, 3) the approximate poses;
    X (T, 3) the approximate targets; per observation: ``target``, ``camera`` (indices; each pair
    once), ``uv`` (n, 2) measured pixels and ``sigma`` (n,) their noise (pixels). Every target
    needs two observations and every camera ``bundle.MIN_RESECTION_POINTS`` targets.

    Returns a dict: X, R, C (the adjusted network in the start's frame: similar to the truth, not
    aligned), iterations, converged (the last step, taken with at most the initial damping, below
    ``step_tol`` relative to the targets' spread; or, where no step lowers the cost any more,
    the Gauss-Newton step below ``STALL_TOL``), final_step (the last step's largest entry),
    chi2 (the sum of squared residuals over sigma^2), dof (2n - 3T - 6M + 7), variance_factor
    (chi2 / dof), residual_rms_px (sqrt of the mean of |r|^2 / 2, pixels), cost (chi2 after
    each accepted step) and message ("" when converged). Raises
    ``AdjustmentError`` when the input cannot be adjusted: too few observations, cameras not tied
    into one network (more null directions than the 7 of a similarity), targets behind cameras at
    the start."""
    R = np.array(R, float)
    C = np.array(C, float)
    X = np.array(X, float)
    M, T = len(R), len(X)
    K = np.array(np.broadcast_to(np.asarray(K, float), (M, 3, 3)))
    target = np.asarray(target, np.int64)
    camera = np.asarray(camera, np.int64)
    uv = np.asarray(uv, float).reshape(-1, 2)
    sigma = np.asarray(sigma, float)
    n = len(target)
    if not (len(camera) == len(uv) == len(sigma) == n) or R.shape != (M, 3, 3) or \
            C.shape != (M, 3) or X.shape != (T, 3):
        raise AdjustmentError("bundle adjustment: inconsistent array shapes")
    if n == 0 or target.min() < 0 or target.max() >= T or camera.min() < 0 or camera.max() >= M:
        raise AdjustmentError("bundle adjustment: observation indices out of range")
    if not (np.all(np.isfinite(uv)) and np.all(sigma > 0) and np.all(np.isfinite(sigma))):
        raise AdjustmentError("bundle adjustment: image points and sigmas must be finite, "
                              "sigma > 0")
    if len(np.unique(target * M + camera)) != n:
        raise AdjustmentError("bundle adjustment: a target is observed twice by one camera")
    per_target = np.bincount(target, minlength=T)
    if per_target.min() < 2:
        raise AdjustmentError(f"bundle adjustment: {int(np.sum(per_target < 2))} targets are "
                              "observed fewer than twice")
    per_camera = np.bincount(camera, minlength=M)
    if per_camera.min() < bundle.MIN_RESECTION_POINTS:
        few = int(np.sum(per_camera < bundle.MIN_RESECTION_POINTS))
        raise AdjustmentError(f"bundle adjustment: {few} cameras see "
                              f"fewer than {bundle.MIN_RESECTION_POINTS} targets")
    if 2 * n - 3 * T - 6 * M + GAUGE <= 0:
        raise AdjustmentError("bundle adjustment: no redundancy (as many unknowns as observations)")
    # work with the targets centred and scaled to unit rms spread (image points do not change)
    centre, spread = bundle._normalisation(X)
    x, Cn = (X - centre) / spread, (C - centre) / spread
    w = 1.0 / sigma

    p, z, JX, Jc = linearise(K, R, Cn, x, target, camera)
    if np.any(z <= 0):
        raise AdjustmentError(f"bundle adjustment: at the start {int(np.sum(z <= 0))} "
                              "observations are behind their camera (the approximate poses are "
                              "too far off)")
    r = (uv - p) * w[:, None]
    cost = float(np.sum(r * r))
    costs = [cost]
    lam, it, converged, last, message = LAMBDA_START, 0, False, np.inf, ""

    def trial(dX, dc):
        """The network moved by a step and its cost (inf when a point goes behind a camera)."""
        dc6 = dc.reshape(M, 6)
        new = (rotation(dc6[:, :3]) @ R, Cn + dc6[:, 3:], x + dX)
        p_new, z_new, _ = project(K, *new, target, camera)
        r_new = (uv - p_new) * w[:, None]
        return new, (float(np.sum(r_new * r_new)) if np.all(z_new > 0) else np.inf)

    for it in range(1, max_iterations + 1):
        V, U, W, gX, gc = _normal_equations(JX * w[:, None, None], Jc * w[:, None, None], r,
                                            target, camera, T, M)
        E = _null_motions(R, Cn)
        if it == 1:
            null = _null_directions(_reduced(V, U, W)[0])
            if null > GAUGE:
                raise AdjustmentError(
                    f"bundle adjustment: the cameras are not tied into one network (the normal "
                    f"equations have {null} null directions, {GAUGE} expected: a similarity); "
                    "they need targets in common that fix their relative orientation and scale")
        while lam <= LAMBDA_MAX:
            dX, dc = _step(V, U, W, gX, gc, E, lam)
            new, cost_new = trial(dX, dc)
            if cost_new < cost:
                break
            lam *= 10.0
        else:   # no step lowers the cost: at its minimum to round-off, or stuck
            dX, dc = _step(V, U, W, gX, gc, E, 0.0)
            last = max(float(np.abs(dX).max()), float(np.abs(dc).max()))
            converged = last < STALL_TOL
            if not converged:
                message = ("no step lowers the cost any more, but the Gauss-Newton step is "
                           f"still {last:.2g} (relative): not converged")
            break
        last = max(float(np.abs(dX).max()), float(np.abs(dc).max()))
        (R, Cn, x), cost = new, cost_new
        costs.append(cost)
        p, z, JX, Jc = linearise(K, R, Cn, x, target, camera)
        r = (uv - p) * w[:, None]
        if last < step_tol and lam <= LAMBDA_START:   # a (nearly) undamped step this small
            converged = True
            break
        lam = max(lam / 10.0, LAMBDA_MIN)
    else:
        message = f"not converged in {max_iterations} iterations (last step {last:.2g}, relative)"
    dof = 2 * n - 3 * T - 6 * M + GAUGE
    return {"X": centre + spread * x, "R": R, "C": centre + spread * Cn, "iterations": it,
            "converged": converged, "final_step": last, "chi2": cost, "dof": dof,
            "variance_factor": cost / dof,
            "residual_rms_px": math.sqrt(float(np.mean(np.sum((r / w[:, None]) ** 2, axis=1))) / 2),
            "cost": costs, "message": message}


def joint_statistic(K, R, C, X, target, camera, sigma, d):
    """The normalised error of all targets together, d^T Q^+ d, and its degrees of freedom.

    K, R, C, X: the network (``bundle_adjust``'s conventions) at which the covariance is taken;
    target, camera, sigma (n,): the observations and their noise (pixels); d (T, 3): the targets'
    errors (scene units). Q is the inner-constraint covariance of all the targets (the blocks of
    ``bundle.bundle_covariances`` and the cross terms between them); its pseudo-inverse is the
    targets' reduced normal matrix N_r = V - W U^-1 W^T (the cameras eliminated; U is block
    diagonal), whose null space is the similarity motions of the targets: the statistic does not
    depend on how d was aligned. Under the noise model it follows chi-square with 3T - 7 degrees
    of freedom, a far tighter test than the mean of the per-target e, whose terms share the pose
    errors. Returns (chi2, dof)."""
    M, T = len(R), len(X)
    K = np.broadcast_to(np.asarray(K, float), (M, 3, 3))
    target, camera = np.asarray(target), np.asarray(camera)
    _, _, JX, Jc = linearise(K, np.asarray(R, float), np.asarray(C, float),
                             np.asarray(X, float), target, camera)
    w = 1.0 / np.asarray(sigma, float)[:, None, None]
    V, U, W, _, _ = _normal_equations(JX * w, Jc * w, np.zeros((len(target), 2)), target, camera,
                                      T, M)
    d = np.asarray(d, float)
    g = np.einsum("tia,ti->a", W, d).reshape(M, 6)
    chi2 = float(np.einsum("ti,tij,tj->", d, V, d) - np.einsum(
        "mi,mi->", g, np.linalg.solve(U, g[..., None])[..., 0]))
    return chi2, 3 * T - GAUGE


def covariance_spread(K, R, C, X, target, camera, sigma):
    """The inner-constraint covariance blocks of the targets and the spread of the mean of e.

    Arguments as ``joint_statistic``. The covariance of all the targets is Q = P (D + Y S^- Y^T)
    P (D = blockdiag V_t^-1, Y = D W, S^- = (S + a E E^T)^-1 a generalised inverse of the reduced
    camera system, P = I - G (G^T G)^-1 G^T removing the targets' similarity motions G), written
    as D + Z Phi Z^T with Z = [G, D G, P Y] (3T x (14 + 6M)), so that nothing 3T x 3T is formed.
    Its diagonal blocks Sigma_t are ``bundle.bundle_covariances``' (computed here in another
    parametrisation). With B = blockdiag Sigma_t^-1 and d ~ N(0, Q), sum_t e_t = d^T B d has
    variance 2 tr((B Q)^2): the targets share the pose errors, so the mean of e varies far more
    than sqrt(6 / T) on a weakly tied network. Returns (Sigma (T, 3, 3) scene units^2, the
    standard deviation of the mean of e under the model)."""
    M, T = len(R), len(X)
    K = np.broadcast_to(np.asarray(K, float), (M, 3, 3))
    X = np.asarray(X, float)
    centre, spread = bundle._normalisation(X)
    x, Cn = (X - centre) / spread, (np.asarray(C, float) - centre) / spread
    _, _, JX, Jc = linearise(K, np.asarray(R, float), Cn, x, target, camera)
    w = 1.0 / np.asarray(sigma, float)[:, None, None]
    V, U, W, _, _ = _normal_equations(JX * w, Jc * w, np.zeros((len(target), 2)), target, camera,
                                      T, M)
    S, D, Y = _reduced(V, U, W)
    E = _null_motions(R, Cn)
    Sg = np.linalg.inv(S + np.trace(S) / float(np.sum(E * E)) * E @ E.T)
    G = np.concatenate([np.broadcast_to(np.eye(3), (T, 3, 3)), -bundle._skew(x), x[..., None]],
                       axis=2)                                                # (T, 3, 7)
    Gf = G.reshape(3 * T, GAUGE)
    gam = np.linalg.inv(Gf.T @ Gf)
    DG = D @ G
    F = Y.reshape(3 * T, -1) - Gf @ (gam @ (Gf.T @ Y.reshape(3 * T, -1)))
    Z = np.concatenate([Gf, DG.reshape(3 * T, GAUGE), F], axis=1)
    k = Z.shape[1]
    Phi = np.zeros((k, k))
    Phi[:7, :7] = gam @ (Gf.T @ DG.reshape(3 * T, GAUGE)) @ gam
    Phi[:7, 7:14] = Phi[7:14, :7] = -gam
    Phi[14:, 14:] = Sg
    Zt = Z.reshape(T, 3, k)
    Sigma = D + np.einsum("tia,ab,tjb->tij", Zt, Phi, Zt)
    Bi = np.linalg.inv(Sigma)
    BZ = (Bi @ Zt).reshape(3 * T, k)
    BD = Bi @ D
    ZBZ = Z.T @ BZ
    ZBDBZ = np.einsum("tia,tij,tjb->ab", Zt, (BD @ Bi), Zt)
    tr = (np.einsum("tij,tji->", BD, BD) + 2.0 * np.sum(Phi * ZBDBZ)
          + np.sum((Phi @ ZBZ) * (Phi @ ZBZ).T))
    return Sigma * spread ** 2, math.sqrt(2.0 * tr) / T


# ---------------------------------------------------------------- validation of a plan

def _spread(values, mm):
    v = np.asarray(values, float) * mm
    return {"median": float(np.median(v)), "max": float(np.max(v))}


def analyse_bundle(K, R, C, measurements, reference, fit, mm_per_unit=1000.0,
                   rotation_deg=START_ROTATION_DEG, centre_share=START_CENTRE_SHARE, rng=None,
                   max_iterations=MAX_ITERATIONS):
    """The validation's bundle-adjustment path (docs/validation.md): the measured image points
    adjusted from approximate poses, aligned to the truth, compared with the bundle criterion.

    K (M, 3, 3), R (M, 3, 3), C (M, 3): the cameras as the validator knows them (intrinsics and
    true poses); ``measurements`` as ``measure.analyse`` (the "ok" ones are used); ``reference``
    (T, 3) the true target positions; ``fit`` the fitted noise model (a, b, g of
    ``measure.fit_noise_model``), which weights the observations and gives the predicted
    covariance. The targets and cameras are those of the bundle criterion
    (``bundle.members``); the start is the true poses moved by ``perturb_poses`` (``rng``,
    default seed 0) and the targets triangulated with them; after ``bundle_adjust`` the network
    is aligned to the truth by the similarity fitted to the targets, and per target d = aligned
    - true, e = d^T Sigma^-1 d with Sigma the inner-constraint covariance of
    ``bundle.bundle_covariances`` at the truth, and the joint statistic of all targets
    (``joint_statistic``: chi2 over its dof, expected 1). Returns the "bundle" section of the
    result: figures in scene units and mm, e statistics (with ``mean_sd``, the spread of the mean
    of e under the model, ``covariance_spread``), a decision with the checks of
    ``measure.decide`` (mean_e, its range widened to 3 +- MEAN_E_SPREAD mean_sd where that is
    wider; rms_ratio, max_e, variance_factor), "joint_e" (the joint ratio in mean_e's range
    divided by 3) and "converged". Raises ``AdjustmentError`` when there is no adjustment to
    make."""
    K = np.asarray(K, float)
    R, C = np.asarray(R, float), np.asarray(C, float)
    ref = np.asarray(reference, float)
    rng = np.random.default_rng(0) if rng is None else rng
    ok, t_all, c_all, uv_all, inc_all = measure.measured(measurements)
    if not ok:
        raise AdjustmentError("bundle adjustment: no target was measured")
    sig_all = cov.sigma_incidence(inc_all, fit["a"], fit["b"], fit["g"])
    P = projections(K, R, C)
    visible = np.zeros((len(ref), len(R)), bool)
    visible[t_all, c_all] = True
    sigma = np.full(visible.shape, np.inf)
    sigma[t_all, c_all] = sig_all
    tok, cok = bundle.members(P, ref, visible, sigma)
    Sigma = bundle.bundle_covariances(P, ref, visible & tok[:, None] & cok[None], sigma)
    tok &= np.all(np.isfinite(Sigma), axis=(1, 2))
    if tok.sum() < 3:
        raise AdjustmentError("bundle adjustment: the measured targets do not tie the cameras "
                              "into one network (no common datum)")
    sel = tok[t_all] & cok[c_all]
    tmap = np.cumsum(tok) - 1
    cmap = np.cumsum(cok) - 1
    ti, ci, uv, sig = tmap[t_all[sel]], cmap[c_all[sel]], uv_all[sel], sig_all[sel]
    targets = np.nonzero(tok)[0]
    truth = ref[tok]
    R_true, C_true, K_used = R[cok], C[cok], K[cok]
    R0, C0 = perturb_poses(R_true, C_true, truth.mean(axis=0), rotation_deg, centre_share, rng)
    X0 = triangulate(projections(K_used, R0, C0), ti, ci, uv, len(truth))
    ba = bundle_adjust(K_used, R0, C0, X0, ti, ci, uv, sig, max_iterations=max_iterations)
    s, Q, shift = similarity(ba["X"], truth)
    d = s * ba["X"] @ Q.T + shift - truth
    L = Sigma[tok]
    e = np.einsum("ti,ti->t", d, np.linalg.solve(L, d[..., None])[..., 0])
    err = np.linalg.norm(d, axis=1)
    tr = np.trace(L, axis1=1, axis2=2)
    mm = mm_per_unit
    rms, rms_pred = math.sqrt(float(np.mean(err ** 2))), math.sqrt(float(np.mean(tr)))
    stats = measure.e_statistics(e)
    stats["mean_sd"] = covariance_spread(K_used, R_true, C_true, truth, ti, ci, sig)[1]
    chi2, dof = joint_statistic(K_used, R_true, C_true, truth, ti, ci, sig, d)
    lo, hi = measure.MEAN_E_RANGE
    mean_range = [min(lo, 3.0 - MEAN_E_SPREAD * stats["mean_sd"]),
                  max(hi, 3.0 + MEAN_E_SPREAD * stats["mean_sd"])]
    vf = ba["variance_factor"]
    checks = {
        "converged": {"value": bool(ba["converged"]), "pass": bool(ba["converged"])},
        "mean_e": {"value": stats["mean"], "range": mean_range},
        "rms_ratio": {"value": rms / rms_pred, "range": list(measure.RMS_RATIO_RANGE)},
        "max_e": {"value": stats["max"], "range": [0.0, measure.max_e_limit(stats)]},
        "joint_e": {"value": chi2 / dof,
                    "range": [r / 3.0 for r in measure.MEAN_E_RANGE]},
        "variance_factor": {"value": vf, "range": list(measure.VARIANCE_FACTOR_RANGE)},
    }
    for k, c in checks.items():
        if k != "converged":
            c["pass"] = bool(c["range"][0] <= c["value"] <= c["range"][1])
    message = ba["message"]
    if ba["converged"] and not checks["variance_factor"]["pass"]:
        message = (f"the adjusted network does not fit the measurements as the noise model "
                   f"expects (variance factor {vf:.3g}); with a variance factor far above 1 the "
                   "approximate poses may have been too far off (a local minimum)")
    return {
        "method": "Levenberg-Marquardt bundle adjustment from approximate poses (poses and "
                  "targets; known intrinsics), aligned to the truth by the least-squares "
                  "similarity fitted to the targets",
        "datum": bundle.DATUM,
        "status": "ok" if ba["converged"] else "not converged",
        "message": message,
        "start": {"rotation_deg": float(rotation_deg), "centre_share": float(centre_share),
                  "centre_error_mm": _spread(np.linalg.norm(C0 - C_true, axis=1), mm),
                  "target_rms_error_mm": math.sqrt(float(np.mean(np.sum(
                      (X0 - truth) ** 2, axis=1)))) * mm},
        "n_targets": int(len(truth)), "n_cameras": int(cok.sum()), "n_observations": int(len(ti)),
        "iterations": int(ba["iterations"]), "converged": bool(ba["converged"]),
        "variance_factor": {"value": vf, "dof": int(ba["dof"])},
        "residual_rms_px": ba["residual_rms_px"],
        "alignment": {"scale": s, "rotation_deg": float(rotation_angle_deg(Q, np.eye(3))),
                      "translation_mm": float(np.linalg.norm(shift)) * mm},
        "poses": {"rotation_error_deg": _spread(rotation_angle_deg(ba["R"] @ Q.T, R_true), 1.0),
                  "centre_error_mm": _spread(np.linalg.norm(
                      s * ba["C"] @ Q.T + shift - C_true, axis=1), mm)},
        "rms_error": rms, "rms_error_mm": rms * mm,
        "worst_error": float(err.max()), "worst_error_mm": float(err.max()) * mm,
        "predicted_rms": rms_pred, "predicted_rms_mm": rms_pred * mm,
        "rms_ratio": rms / rms_pred,
        "normalised_error": stats,
        "joint_error": {"chi2": chi2, "dof": int(dof), "ratio": chi2 / dof,
                        "sd_ratio": math.sqrt(2.0 / dof)},
        "decision": {"pass": all(c["pass"] for c in checks.values()), "checks": checks},
        "targets": [{"target": int(t), "error": float(a), "e": float(b),
                     "sigma_predicted": math.sqrt(float(c))}
                    for t, a, b, c in zip(targets, err, e, tr)],
    }
