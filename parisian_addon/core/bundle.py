"""Free-network bundle-adjustment covariance of the targets (docs/design.md, section "Bundle
covariance").

Model. Unknowns: every target position X_t (3 each) and, per camera, 6 pose parameters (and, with
``self_calibration``, its relative focal length). Observations: the pixel (u, v) of every visible
(target, camera) pair with isotropic noise sigma (pixels, the incidence-angle model of
``covariance.sigma_incidence``). Cameras follow ``camera``: P = K [R | t] (OpenCV, normalised).

Pose parameters. A camera's pose is perturbed by a small rigid motion of the world applied before
its projection: the camera sees X + tau + omega x x(X), with x(X) = (X - c) / L the targets
centred on their mean c and divided by their rms spread L (parameters in scene units, well
scaled). The relative focal delta scales f_x and f_y by (1 + delta): du/ddelta = u - c_x.
With J the 2x3 Jacobian of the pixel in X, an observation gives H = J^T J / sigma^2 (the
fixed-pose ML term of ``covariance``), W = H [I, -[x]_x] (+ J^T (u - c) / sigma^2) and the camera
block of the normal matrix J_c^T J_c / sigma^2.

Datum: inner constraints on the targets (minimum trace of their covariance; 7 parameters: 3
translations, 3 rotations, scale), over the targets of the adjustment.

Computation (``_solve_once``): the constraints are added to the normal matrix (N + k^2 C C^T, C the similarity motions G of the
targets), its target blocks are eliminated (a Schur complement over the 3x3 blocks V_t, with 7
auxiliary unknowns carrying the constraints) into a positive definite reduced camera system, and
each target's covariance is recovered from its own blocks; the inner-constraint covariance is the
inverse less k^-2 G (G^T G)^-2 G^T. The similarity motions of the cameras, E_c, are only needed
to diagnose a singular network (``_weakest_camera``).

Who takes part: a target is in the adjustment when at least two of the cameras that take part see
it with non-parallel rays (the test of ``covariance.criterion``); a camera takes part when it sees
at least ``MIN_RESECTION_POINTS`` such targets (fewer leave its pose undetermined and add nothing)
and when it is not cut off: cameras that share a target are joined, and where the cameras fall
apart into groups, with all of them or once any one camera r is removed, every group but the
heaviest leaves (a group tied to the rest through camera r alone can be scaled about r's centre
with its targets, a group not tied at all moved by any similarity: no image point changes). The
rules are applied until they agree. A network whose reduced system is still singular (a relative
Cholesky pivot below ``SINGULAR_REL_PIVOT``: a camera on collinear targets, nearly parallel rays,
...) loses the camera that its near-null direction points at and is solved again, until it solves
or fewer than two cameras are left. Targets left out get NaN covariances; the others are exactly
those of the network without the cameras left out.
"""
from __future__ import annotations

import numpy as np

from . import covariance as cov
from .fitness import Evaluation, RegionRule

BUNDLE = "bundle"   # the covariance setting that selects this criterion
DATUM = "inner constraints on the targets (minimum trace; 3 translations, 3 rotations, scale)"
MIN_RESECTION_POINTS = 3
# relative Cholesky pivot of the reduced camera system below which a network is singular
SINGULAR_REL_PIVOT = 1e-12
# elements of the largest per-chunk array (B x 3T x (camera parameters + 7)) the evaluator builds:
# small chunks (one 9-camera network, four 3-camera ones) run as fast per network as big batches
# (padding, cache) and no slower than one network at a time
CHUNK_ELEMENTS = 300_000
_FULL = np.array([[0, 3, 4], [3, 1, 5], [4, 5, 2]])  # covariance.sym6 index of entry (i, j)


def observation_blocks(P, X, sigma, K=None):
    """Per (camera, target) terms of the normal equations.

    P: (M, 3, 4) normalised projections; X: (T, 3); sigma: (M, T) pixels (inf or nan where not
    observed gives zero terms). Returns H (M, T, 6) = J^T J / sigma^2 (scene units^-2, as
    ``covariance.sym6``) and, when K (3, 3) or (M, 3, 3) is given, the relative-focal terms
    b (M, T, 3) = J^T (u - c_x, v - c_y) / sigma^2 and c (M, T) = |(u - c_x, v - c_y)|^2 / sigma^2;
    else b = c = None.
    """
    P = np.asarray(P, float)
    X = np.asarray(X, float)
    Xh = np.concatenate([X, np.ones((len(X), 1))], axis=1)
    proj = np.einsum("mij,tj->mti", P, Xh)
    w = proj[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = proj[..., 0] / w, proj[..., 1] / w
        weight = 1.0 / np.asarray(sigma, float) ** 2
    weight = np.where(np.isfinite(weight), weight, 0.0)
    p3 = P[:, None, 2, :3]
    r1 = (P[:, None, 0, :3] - u[..., None] * p3) / w[..., None]  # du/dX
    r2 = (P[:, None, 1, :3] - v[..., None] * p3) / w[..., None]  # dv/dX
    r1 = np.where(weight[..., None] > 0, r1, 0.0)
    r2 = np.where(weight[..., None] > 0, r2, 0.0)
    H = cov.sym6(r1[..., :, None] * r1[..., None, :] + r2[..., :, None] * r2[..., None, :])
    H *= weight[..., None]
    if K is None:
        return H, None, None
    K = np.broadcast_to(np.asarray(K, float), (len(P), 3, 3))
    gu = np.where(weight > 0, u - K[:, None, 0, 2], 0.0)
    gv = np.where(weight > 0, v - K[:, None, 1, 2], 0.0)
    b = (r1 * gu[..., None] + r2 * gv[..., None]) * weight[..., None]
    c = (gu * gu + gv * gv) * weight
    return H, b, c


def _skew(x):
    """Cross-product matrices [x]_x (..., 3, 3)."""
    out = np.zeros(x.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -x[..., 2], x[..., 1]
    out[..., 1, 0], out[..., 1, 2] = x[..., 2], -x[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -x[..., 1], x[..., 0]
    return out


def _moment_maps():
    """The linear maps from per-camera moments to the camera blocks of the normal matrix.

    A_t = [I, -[x_t]_x] = sum_m a_m E_m with a = (1, x, y, z), so the camera block
    U_j = sum_t A_t^T H_tj A_t = sum_{m,n} E_m^T (sum_t a_m a_n H_tj) E_n is a fixed linear map of
    the moments sum_t a_m a_n H_tj (6 components x 16 products -> 36 entries), and the focal
    column sum_t A_t^T b_tj = sum_m E_m^T (sum_t a_m b_tj) one of the moments of b (3 x 4 -> 6).
    """
    E = np.zeros((4, 3, 6))
    E[0, :, :3] = np.eye(3)
    E[1:, :, 3:] = -_skew(np.eye(3))
    U = np.zeros((6, 4, 4, 6, 6))
    for a in range(3):
        for b in range(3):
            U[_FULL[a, b]] += np.einsum("mi,nl->mnil", E[:, a], E[:, b])
    return U.reshape(96, 36), E.transpose(1, 0, 2).reshape(12, 6)


_U_MAP, _B_MAP = _moment_maps()


def target_terms(x):
    """Per-target constants of ``solve`` for targets x (T, 3) (centred and scaled): the products
    a_m a_n of a = (1, x) (T, 16) and the targets' similarity motions G_t^T = [I, -[x]_x, x]^T
    (7, 3, T)."""
    x = np.asarray(x, float)
    a = np.concatenate([np.ones((len(x), 1)), x], axis=1)
    aa = (a[:, :, None] * a[:, None, :]).reshape(len(x), 16)
    G = np.concatenate([np.broadcast_to(np.eye(3), (len(x), 3, 3)), -_skew(x), x[..., None]],
                       axis=2)
    return aa, np.ascontiguousarray(G.transpose(2, 1, 0))


def _cut_off(obs, active):
    """Cameras (B, M) to leave out because their part of the network hinges on one camera or is
    not joined to the rest: obs (B, M, T) bool, the observations of the adjusted targets by the
    active cameras (B, M).

    Two cameras are joined when they see a common target. Where the cameras without camera r
    (r = none or any active camera) fall into several groups, each group but the heaviest (the
    most observations) can be moved on its own: scaled about camera r's centre, with the targets
    only it and r see (or, without r, moved by any similarity), which changes no image point. Those
    groups leave the adjustment."""
    B, M, _ = obs.shape
    f = obs.astype(np.float32)
    joined = np.matmul(f, f.transpose(0, 2, 1)) > 0                     # (B, M, M)
    joined &= active[:, :, None] & active[:, None, :]
    # r = 0..M-1 without camera r, r = M with all cameras; paths of up to M - 1 steps
    keep = ~np.eye(M + 1, M, dtype=bool)
    steps = joined[:, None] & keep[None, :, :, None] & keep[None, :, None, :]    # (B, R, M, M)
    steps |= np.eye(M, dtype=bool)
    reach = np.linalg.matrix_power(steps.astype(np.float32), max(M - 1, 1)) > 0
    size = np.matmul(reach.astype(np.float32), (f.sum(axis=2)[:, None, :] * keep)[..., None])
    kept = np.take_along_axis(reach, np.argmax(size, axis=2)[..., None], axis=2)[:, :, 0]
    return (active[:, None] & ~kept & keep[None]).any(axis=1)


def _two_rays(V, count):
    """The reconstructability test of ``covariance.criterion`` (at least two rays, not parallel:
    relative determinant above ``covariance.DEGENERATE_REL_DET``) on summed H (B, 6, T)."""
    xx, yy, zz, xy, xz, yz = np.moveaxis(V, 1, 0)
    det = xx * (yy * zz - yz * yz) - xy * (xy * zz - xz * yz) + xz * (xy * yz - xz * yy)
    tr = (xx + yy + zz) / 3.0
    return (det > cov.DEGENERATE_REL_DET * tr * tr * tr) & (count >= 2)


def _participants(H, visible, allowed):
    """Targets ok (B, T) and cameras active (B, M) of the adjustment (module docstring, "Who takes
    part"), starting from the allowed cameras (B, M), and the targets' sums V (B, 6, T) of the
    active cameras' H (B, M, 6, T)."""
    active = allowed.copy()
    while True:
        V = np.einsum("bmkt,bm->bkt", H, active.astype(float))
        seen = visible & active[:, :, None]
        ok = _two_rays(V, seen.sum(axis=1))
        obs = seen & ok[:, None, :]
        now = active & (obs.sum(axis=2) >= MIN_RESECTION_POINTS)
        now &= ~_cut_off(obs & now[:, :, None], now)
        if np.array_equal(now, active):
            return ok, active, V
        active = now


def members(P, X, visible, sigma_px):
    """The targets (T,) and cameras (M,) that take part in the adjustment (module docstring,
    "Who takes part"), as bool masks; arguments as ``bundle_covariances``."""
    Q, used = bundle_adjustment(P, X, visible, sigma_px)
    return np.isfinite(Q).all(axis=(1, 2)), used


def _cholesky(S):
    """Batched Cholesky factors and a mask of the networks whose system is singular."""
    bad = np.zeros(len(S), bool)
    try:
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        L = np.empty_like(S)
        for i in range(len(S)):
            try:
                L[i] = np.linalg.cholesky(S[i])
            except np.linalg.LinAlgError:
                L[i], bad[i] = np.eye(S.shape[1]), True
    pivots = np.diagonal(L, axis1=1, axis2=2) ** 2
    bad |= pivots.min(axis=1) < SINGULAR_REL_PIVOT * pivots.max(axis=1)
    return L, bad


def _whitening(V):
    """R (B, 3, 3, T), R[:, k, i] = R_ki, lower triangular with R R^T = V^-1, for the symmetric
    positive definite V (B, 6, T) (``covariance.sym6`` order in axis 1)."""
    adj, det = cov._adjugate(*np.moveaxis(V, 1, 0))
    i00, i11, i22, i01, i02, i12 = (a / det for a in adj)
    R = np.zeros((V.shape[0], 3, 3, V.shape[2]))
    R[:, 0, 0] = np.sqrt(i00)
    R[:, 1, 0] = i01 / R[:, 0, 0]
    R[:, 2, 0] = i02 / R[:, 0, 0]
    R[:, 1, 1] = np.sqrt(i11 - R[:, 1, 0] ** 2)
    R[:, 2, 1] = (i12 - R[:, 2, 0] * R[:, 1, 0]) / R[:, 1, 1]
    R[:, 2, 2] = np.sqrt(i22 - R[:, 2, 0] ** 2 - R[:, 2, 1] ** 2)
    return R


def _gram3(A):
    """Per target t the 3x3 Gram matrices sum_g A[:, i, t, g] A[:, k, t, g] (B, 3, 3, T) of the
    rows i of A (B, 3, T, m)."""
    out = np.empty(A.shape[:1] + (3, 3) + A.shape[2:3])
    for i in range(3):
        for k in range(i, 3):
            out[:, i, k] = out[:, k, i] = np.einsum("btg,btg->bt", A[:, i], A[:, k])
    return out


def _sandwich(R, S):
    """R S R^T per column t of (B, 3, 3, T) arrays."""
    RS = (R[:, :, :, None] * S[:, None, :, :]).sum(axis=2)
    return (RS[:, :, None, :] * R[:, None, :, :]).sum(axis=3)


def _weakest_camera(S, centres, active, p):
    """The camera (B,) whose removal best explains the near-null direction of the singular
    reduced systems S (B, n, n), -1 where no two cameras would stay: the null vector v, less the
    similarity motion of the other active cameras fitted to it (least squares), leaves the least
    behind when camera j is left out of the fit. centres (B, M, 3): normalised camera centres C_j;
    a similarity (tau, omega, s) of the targets moves camera j by tau_j = -tau - s C_j,
    omega_j = -omega (its focal length stays)."""
    B, M = active.shape
    E = np.zeros((B, M, p, 7))           # those motions: E_j (p, 7) maps (tau, omega, s) to them
    E[:, :, 0:3, 0:3] = -np.eye(3)
    E[:, :, 3:6, 3:6] = -np.eye(3)
    E[:, :, 0:3, 6] = -centres
    v = np.linalg.eigh(S)[1][:, :, 0].reshape(B, M, p)
    out = np.full(B, -1)
    for b in range(B):
        if active[b].sum() < 3:
            continue
        left = np.full(M, np.inf)
        for j in np.nonzero(active[b])[0]:
            rest = active[b].copy()
            rest[j] = False
            A, y = E[b, rest].reshape(-1, 7), v[b, rest].ravel()
            left[j] = np.sum((y - A @ np.linalg.lstsq(A, y, rcond=None)[0]) ** 2)
        out[b] = int(np.argmin(left))
    return out


def solve(H, visible, x, centres, b=None, c=None, terms=None):
    """Inner-constraint covariances (B, T, 6) (``covariance.sym6`` order, scene units^2) of a batch
    of networks, NaN for the targets not in the adjustment, and the cameras that took part
    (B, M) bool.

    H (B, M, 6, T), b (B, M, 3, T), c (B, M, T): ``observation_blocks`` of each network's cameras,
    components first; visible (B, M, T) bool; x (T, 3): targets centred and scaled, (X - c) / L;
    centres (B, M, 3): camera centres in the same normalisation; terms: ``target_terms(x)``
    (computed when not given). b, c given: self-calibration of the focal lengths.

    A network whose reduced system is singular once the participants are chosen loses the camera
    that ``_weakest_camera`` names and is solved again, until it solves or fewer than two cameras
    are left (then everything is NaN).
    """
    B, M = visible.shape[:2]
    terms = target_terms(x) if terms is None else terms
    out = np.full((B, visible.shape[2], 6), np.nan)
    used = np.zeros((B, M), bool)
    allowed = np.ones((B, M), bool)
    todo = np.arange(B)
    while len(todo):
        pick = slice(None) if len(todo) == B else todo
        sel = (lambda a: None if a is None else a[pick])
        q, active, weakest = _solve_once(H[pick], visible[pick], terms, centres[pick], sel(b),
                                         sel(c), allowed[todo])
        done = weakest < 0
        out[todo[done]], used[todo[done]] = q[done], active[done]
        allowed[todo[~done], weakest[~done]] = False
        todo = todo[~done]
    return out, used


def _gather(a, rows):
    """a[b, ..., rows[b]] for every network b: the entries (B, ..., T) of the targets rows (B, T)
    from a (B, ..., T_all)."""
    return np.stack([a[i][..., r] for i, r in enumerate(rows)])


def _solve_once(H, visible, terms, centres, b, c, allowed):
    """``solve`` for the cameras allowed (B, M): covariances (B, T, 6), the cameras that took part
    (B, M) and, per network, the camera to leave out before solving again (-1: done).

    Method (docs/design.md, "Bundle covariance", Computation). The inner-constraint covariance is
    Q = N~^-1 - k^-2 G Gamma^2 G^T on the targets, N~ = N + k^2 C C^T with C the targets' similarity
    motions G (on the target rows), Gamma = (G^T G)^-1 and k^2 a scale (the constrained inverse of
    a matrix with null space E: N~^-1 = Q + E (E^T C C^T E)^-1 E^T, and E's target rows are G).
    N~'s target block V + k^2 G G^T is eliminated with 7 auxiliary unknowns: the target-reduced
    system of [[V, W, kG], [W^T, U, 0], [kG^T, 0, -I]] is [[S, -Wh^T Gh], [-Gh^T Wh, -C7]] with the
    whitened blocks Wh_t = R_t^T W_t, Gh_t = k R_t^T G_t (V_t^-1 = R_t R_t^T), S = U - Wh^T Wh and
    C7 = I + Gh^T Gh; one product Y Y^T of Y = [Wh, Gh]^T gives all three. Eliminating the auxiliary
    unknowns leaves Sr = S + Wh^T Gh C7^-1 Gh^T Wh (positive definite, L L^T), and a target's block
    of N~^-1 is R_t (I + Z_t Z_t^T - Gc_t Gc_t^T) R_t^T with Z_t = (Wh_t - Gh_t K) L^-T,
    K = C7^-1 Gh^T Wh and Gc_t = Gh_t Lc^-T (Lc Lc^T = C7).
    """
    aa_all, G_all = terms
    B, M, _, T_all = H.shape
    p = 6 if b is None else 7
    n = M * p
    ok_all, active, V_all = _participants(H, visible, allowed)
    # each network's adjusted targets only, padded to the batch's largest count
    T = max(1, int(ok_all.sum(axis=1).max()))
    rows = np.argsort(~ok_all, axis=1, kind="stable")[:, :T]                       # (B, T)
    ok = _gather(ok_all, rows)
    use = _gather(visible, rows) & active[:, :, None] & ok[:, None, :]             # (B, M, T)
    h = _gather(H, rows)
    h *= use[:, :, None, :]
    V = _gather(V_all, rows)
    V[:, :3] = np.where(ok[:, None], V[:, :3], 1.0)
    V[:, 3:] *= ok[:, None]
    R = _whitening(V)
    R *= ok[:, None, None]
    aa = aa_all[rows]                                                              # (B, T, 16)
    Gt = G_all[:, :, rows].transpose(2, 0, 1, 3) * ok[:, None, None]              # (B, 7, 3, T)
    x0, x1, x2 = (aa[None, :, None, :, k] for k in (1, 2, 3))                     # (1, B, 1, T)
    # Y = [Gh, Wh]^T (B, 7 + n, 3, T): the datum's column g of target t's row i at [g, i, t],
    # camera j's column c at [7 + j p + c, i, t]
    Y = np.empty((B, 7 + n, 3, T))
    Yc = Y[:, 7:].reshape(B, M, p, 3, T).transpose(3, 0, 1, 2, 4)                 # (3, B, M, p, T)
    hf = h[:, :, _FULL]                                                            # (B, M, 3, 3, T)
    for i in range(3):                                            # (R^T H)_ij = sum_k R_ki H_kj
        np.multiply(R[:, None, i, i, None], hf[:, :, i], out=Yc[i, :, :, :3])
        for k in range(i + 1, 3):
            Yc[i, :, :, :3] += R[:, None, k, i, None] * hf[:, :, k]
    RH = Yc[:, :, :, :3].transpose(3, 0, 1, 2, 4)               # (3 j, 3 i, B, M, T): R^T H
    # the rotation columns -(R^T H) [x]_x: row g of R^T H gives x cross g
    np.subtract(x1 * RH[2], x2 * RH[1], out=Yc[:, :, :, 3])
    np.subtract(x2 * RH[0], x0 * RH[2], out=Yc[:, :, :, 4])
    np.subtract(x0 * RH[1], x1 * RH[0], out=Yc[:, :, :, 5])
    if p == 7:
        bu = _gather(b, rows) * use[:, :, None, :]
        c_used = _gather(c, rows)
        for i in range(3):
            np.multiply(R[:, None, i, i], bu[:, :, i], out=Yc[i, :, :, 6])
            for k in range(i + 1, 3):
                Yc[i, :, :, 6] += R[:, None, k, i] * bu[:, :, k]
    # the datum columns k R^T G, k^2 = V's trace over G's (Gh of order one)
    D = Y[:, :7]                                                                   # (B, 7, 3, T)
    for i in range(3):                                            # (R^T G)_ig = sum_k R_ki G_kg
        np.multiply(R[:, None, i, i], Gt[:, :, i], out=D[:, :, i])
        for k in range(i + 1, 3):
            D[:, :, i] += R[:, None, k, i] * Gt[:, :, k]
    trace_v = ((V[:, 0] + V[:, 1] + V[:, 2]) * ok).sum(axis=1)
    trace_g = ((3.0 + 3.0 * (aa[:, :, 5] + aa[:, :, 10] + aa[:, :, 15])) * ok).sum(axis=1)
    kappa = np.sqrt(np.where(trace_v > 0, trace_v, 1.0) / np.maximum(trace_g, 1e-300))
    D *= kappa[:, None, None, None]
    Yr = Y.reshape(B, 7 + n, 3 * T)
    YY = np.matmul(Yr, Yr.transpose(0, 2, 1))                     # [Gh, Wh]^T [Gh, Wh]: syrk
    # camera blocks U from the per-camera moments of H (and of b, c)
    U = np.matmul(np.matmul(h, aa[:, None]).reshape(B, M, 96), _U_MAP).reshape(B, M, 6, 6)
    C7 = YY[:, :7, :7] + np.eye(7)
    K = np.linalg.solve(C7, YY[:, :7, 7:])                                        # (B, 7, n)
    Sr = np.matmul(YY[:, 7:, :7], K)
    Sr -= YY[:, 7:, 7:]
    Sb = Sr.reshape(B, M, p, M, p)
    cams = np.arange(M)
    Sb[:, cams, :6, cams, :6] += U.transpose(1, 0, 2, 3)             # (M, B, 6, 6) blocks
    if p == 7:
        ub = np.matmul(np.matmul(bu, aa[:, None, :, :4]).reshape(B, M, 12), _B_MAP)  # (B, M, 6)
        Sb[:, cams, :6, cams, 6] += ub.transpose(1, 0, 2)  # indices apart: (M, B, 6)
        Sb[:, cams, 6, cams, :6] += ub                     # indices side by side: (B, M, 6)
        Sb[:, cams, 6, cams, 6] += (c_used * use).sum(axis=2)
    # cameras left out: a block of the system's own size on the diagonal (they see nothing)
    scale = np.trace(Sr, axis1=1, axis2=2) / np.maximum(active.sum(axis=1) * p, 1)
    Sb[:, cams, :, cams, :] += ((~active).T * scale)[:, :, None, None] * np.eye(p)
    L, bad = _cholesky(Sr)
    bad |= ok.sum(axis=1) < 3
    # Z = (Wh - Gh K) L^-T = Y^T F^T, F = [-L^-1 K^T, L^-1] (B, 3 T, n), rows (i, t); L^-1 is
    # lower triangular: Z's columns a..b need Y's first 7 + b rows only (a third less work)
    Li = np.linalg.inv(L)
    F = np.concatenate([-np.matmul(Li, K.transpose(0, 2, 1)), Li], axis=2)
    Z = np.empty((B, 3 * T, n))
    cut = [0, p * ((M + 2) // 3), p * ((2 * M + 2) // 3), n]
    for a, e in zip(cut[:-1], cut[1:]):
        if e > a:
            np.matmul(Yr[:, :7 + e].transpose(0, 2, 1), F[:, a:e, :7 + e].transpose(0, 2, 1),
                      out=Z[:, :, a:e])
    Gc = np.matmul(Yr[:, :7].transpose(0, 2, 1), np.linalg.inv(np.linalg.cholesky(C7))
                   .transpose(0, 2, 1))                                           # Gh Lc^-T
    Gr = Gt.reshape(B, 7, 3 * T)
    Gamma = np.linalg.inv(np.matmul(Gr, Gr.transpose(0, 2, 1)) + bad[:, None, None] * np.eye(7))
    Gg = np.matmul(Gr.transpose(0, 2, 1), Gamma) / kappa[:, None, None]        # G Gamma / k
    inner = _gram3(Z.reshape(B, 3, T, n)) - _gram3(Gc.reshape(B, 3, T, 7))
    inner[:, [0, 1, 2], [0, 1, 2]] += 1.0
    Q = _sandwich(R, inner)
    Q -= _gram3(Gg.reshape(B, 3, T, 7))
    q = np.stack([Q[:, 0, 0], Q[:, 1, 1], Q[:, 2, 2], Q[:, 0, 1], Q[:, 0, 2], Q[:, 1, 2]], axis=-1)
    q[~ok | bad[:, None]] = np.nan
    out = np.full((B, T_all, 6), np.nan)
    np.put_along_axis(out, rows[:, :, None], q, axis=1)  # rows past a network's count: NaN
    weakest = np.full(B, -1)
    if bad.any():
        retry = np.nonzero(bad & (ok.sum(axis=1) >= 3))[0]
        weakest[retry] = _weakest_camera(Sr[retry], centres[retry], active[retry], p)
    return out, active & ~bad[:, None], weakest


def _normalisation(X):
    """Centre (3,) and rms spread (scene units) of the targets."""
    centre = X.mean(axis=0)
    spread = float(np.sqrt(np.mean(np.sum((X - centre) ** 2, axis=1))))
    return centre, max(spread, 1e-12)


def bundle_adjustment(P, X, visible, sigma_px, K=None, self_calibration=False):
    """Free-network bundle covariance of every target, (T, 3, 3) scene units^2, NaN blocks for the
    targets not in the adjustment, and the cameras that took part (M,) bool.

    P: (M, 3, 4) normalised projections (``camera.projection_matrix``); X: (T, 3); visible: (T, M)
    bool; sigma_px: (T, M) image noise (pixels); K: (3, 3) or (M, 3, 3), needed only with
    ``self_calibration`` (one relative focal length per camera, principal point fixed).
    """
    P = np.asarray(P, float)
    X = np.asarray(X, float)
    visible = np.asarray(visible, bool)
    if self_calibration and K is None:
        raise ValueError("self-calibration needs the intrinsic matrix K")
    sigma = np.where(visible, np.asarray(sigma_px, float), np.inf).T
    H, b, c = observation_blocks(P, X, sigma, K if self_calibration else None)
    centre, spread = _normalisation(X)
    C = -np.linalg.solve(P[:, :, :3], P[:, :, 3])  # camera centres
    extra = {} if b is None else {"b": b.transpose(0, 2, 1)[None] * spread, "c": c[None]}
    # H in units of the normalised coordinates: dX = L dx
    q, used = solve(H.transpose(0, 2, 1)[None] * spread ** 2, visible.T[None],
                    (X - centre) / spread, ((C - centre) / spread)[None], **extra)
    return cov.full3(q[0] * spread ** 2), used[0]


def bundle_covariances(P, X, visible, sigma_px, K=None, self_calibration=False):
    """The covariances of ``bundle_adjustment`` alone (T, 3, 3)."""
    return bundle_adjustment(P, X, visible, sigma_px, K, self_calibration)[0]


class BundleEvaluator(RegionRule):
    """The bundle criterion over a visibility database, with ``fitness.NetworkEvaluator``'s
    interface: ``evaluate(networks (B, n) grid-direction indices, penalise_incomplete)``.

    database: ``visibility.VisibilityDatabase`` (visible, incidence_deg, grid); sphere:
    ``camera.ViewingSphere``; intrinsics: ``camera.Intrinsics``; X (T, 3) and target_region (T,):
    the database's targets; keep (T,) bool: the targets the criterion uses (default all; the
    planner drops its excluded ones); noise: the a, b, g of ``covariance.sigma_incidence``
    (default the paper's) and sigma_scale its scale. f1 = the largest diagonal element of a
    target's inner-constraint covariance (scene units^2), inf outside the adjustment.
    """

    def __init__(self, database, sphere, intrinsics, X, target_region, n_regions,
                 capture_fraction=1.0, noise=None, sigma_scale=1.0, self_calibration=False,
                 keep=None):
        keep = np.ones(len(X), bool) if keep is None else np.asarray(keep, bool)
        super().__init__(np.asarray(target_region)[keep], n_regions, capture_fraction)
        idx = np.nonzero(keep)[0][self.order]
        X = np.asarray(X, float)[idx]
        self.visible = np.ascontiguousarray(database.visible[:, idx])
        az, el = database.grid.angles()
        K = intrinsics.K()
        _, P = sphere.cameras(az, el, K)
        centre, self.spread = _normalisation(X)
        self.x = (X - centre) / self.spread
        self.centres = (sphere.positions(az, el) - centre) / self.spread
        inc = np.where(self.visible, database.incidence_deg[:, idx], 0.0)
        sigma = cov.sigma_incidence(inc, scale=sigma_scale, **(noise or cov.PAPER_NOISE))
        sigma = np.where(self.visible, sigma, np.inf)
        H, b, c = observation_blocks(P, X, sigma, K if self_calibration else None)
        # components first (direction, component, target): the layout ``solve`` works in
        self.H = np.ascontiguousarray(H.transpose(0, 2, 1)) * self.spread ** 2
        self.b = None if b is None else np.ascontiguousarray(b.transpose(0, 2, 1)) * self.spread
        self.c = c
        self.constants = target_terms(self.x)
        self.self_calibration = self_calibration

    @classmethod
    def from_problem(cls, problem, self_calibration=False):
        """The evaluator for a ``planner.Problem`` (its settings' noise, regions and capture)."""
        s = problem.settings
        ev = cls(problem.database, problem.sphere, problem.intrinsics, problem.X,
                 problem.target_region, s.regions, s.capture_fraction, s.noise(), s.sigma_scale,
                 self_calibration, keep=~problem.excluded)
        ev.set_reference(problem.evaluator.reference)   # the graded values' scale (fixed poses)
        return ev

    @property
    def n_targets(self):
        return len(self.x)

    def adjustment(self, networks):
        """Inner-constraint covariances (B, T, 6) of the networks' targets in this evaluator's
        (region-sorted) order, scene units^2, NaN outside the adjustment, and the cameras that
        took part (B, M) bool."""
        networks = np.asarray(networks, dtype=np.int64)
        B, M = networks.shape
        p = 7 if self.self_calibration else 6
        chunk = max(1, CHUNK_ELEMENTS // (3 * self.n_targets * (M * p + 7)))
        out = np.empty((B, self.n_targets, 6))
        used = np.empty((B, M), bool)
        for s in range(0, B, chunk):
            d = networks[s:s + chunk]
            extra = {} if self.b is None else {"b": self.b[d], "c": self.c[d]}
            out[s:s + chunk], used[s:s + chunk] = solve(self.H[d], self.visible[d], self.x,
                                                        self.centres[d], terms=self.constants,
                                                        **extra)
        return out * self.spread ** 2, used

    def covariances(self, networks):
        """The covariances of ``adjustment`` alone (B, T, 6)."""
        return self.adjustment(networks)[0]

    def target_f1(self, networks):
        """f1 of every target (B, T) (scene units^2, inf outside the adjustment)."""
        q = self.covariances(networks)
        self.pairs_evaluated += q.shape[0] * np.shape(networks)[1] * self.n_targets
        f1 = q[..., :3].max(axis=-1)
        return np.where(np.isnan(f1), np.inf, f1)

    def evaluate(self, networks, penalise_incomplete=False, graded=False) -> Evaluation:
        """Local fitness (eq. 5), or global fitness (eq. 6) with ``penalise_incomplete``;
        ``graded``: the criterion that never goes flat (``fitness`` module)."""
        networks = np.asarray(networks, dtype=np.int64)
        seen = self.visible[networks].sum(axis=1)
        return self.evaluate_f1(self.target_f1(networks), seen, penalise_incomplete, graded)
