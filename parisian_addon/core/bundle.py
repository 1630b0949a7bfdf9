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
translations, 3 rotations, scale), over the targets of the adjustment. Computation: the reduced
camera system S = U - sum_t W_t^T V_t^-1 W_t (Schur complement over the 3x3 target blocks V_t) has
the similarity motions of the cameras, E_c, as null space; (S + a E_c E_c^T)^-1 is a generalised
inverse of S, its back-substituted target covariance Q_tt = V_t^-1 + Y_t S^- Y_t^T
(Y_t = V_t^-1 W_t) is that of one solution of the normal equations, and the inner-constraint
covariance is its projection P Q P with P = I - G (G^T G)^-1 G^T, G the similarity motions of the
targets; only each target's own 3x3 block of P Q P is formed (from per-target 3x7 products).

Who takes part: a target is in the adjustment when at least two of the cameras that take part see
it with non-parallel rays (the test of ``covariance.criterion``); a camera takes part when it sees
at least ``MIN_RESECTION_POINTS`` such targets (fewer leave its pose undetermined and add nothing);
both rules are applied until they agree. Targets left out get NaN covariances. A network whose
reduced system is still singular (its cameras split into groups sharing no target, so there is no
common datum) gets NaN everywhere.
"""
from __future__ import annotations

import numpy as np

from . import covariance as cov
from .fitness import Evaluation, RegionRule

BUNDLE = "bundle"   # the covariance setting that selects this criterion
DATUM = "inner constraints on the targets (minimum trace; 3 translations, 3 rotations, scale)"
MIN_RESECTION_POINTS = 3
# relative Cholesky pivot of the regularised reduced system below which a network is singular
SINGULAR_REL_PIVOT = 1e-12
# elements of the largest per-chunk array (B x 3T x camera parameters) the evaluator builds:
# small chunks (one 9-camera network) run faster than big batches (padding, cache)
CHUNK_ELEMENTS = 300_000
_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))  # the order of covariance.sym6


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


def _inverse3(s):
    """Inverses (..., 3, 3) of symmetric 3x3 matrices given as 6-vectors (..., 6)."""
    adj, det = cov._adjugate(*np.moveaxis(s, -1, 0))
    return cov.full3(np.stack(adj, axis=-1) / det[..., None])


def _skew(x):
    """Cross-product matrices [x]_x (..., 3, 3)."""
    out = np.zeros(x.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -x[..., 2], x[..., 1]
    out[..., 1, 0], out[..., 1, 2] = x[..., 2], -x[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -x[..., 1], x[..., 0]
    return out


def _participants(H, visible):
    """Targets (B, T) and cameras (B, M) that take part in the adjustment (module docstring)."""
    B, M, T = visible.shape
    active = np.ones((B, M), bool)
    for _ in range(M + 1):
        seen = visible & active[:, :, None]
        sums = np.einsum("bmts,bm->bts", H, active.astype(float))
        ok = np.isfinite(cov.criterion(sums, seen.sum(axis=1), cov.ML))
        enough = (seen & ok[:, None, :]).sum(axis=2) >= MIN_RESECTION_POINTS
        if np.array_equal(enough, active):
            break
        active &= enough
    return ok, active


def members(P, X, visible, sigma_px):
    """The targets (T,) and cameras (M,) that take part in the adjustment (module docstring,
    "Who takes part"), as bool masks; arguments as ``bundle_covariances``."""
    visible = np.asarray(visible, bool)
    sigma = np.where(visible, np.asarray(sigma_px, float), np.inf).T
    H, _, _ = observation_blocks(P, X, sigma)
    ok, active = _participants(H[None], visible.T[None])
    return ok[0], active[0]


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


def _mul3(a, b):
    """Batched products a @ b of (..., 3, 3) and (..., 3, k) matrices (numpy's matmul is slow
    on many tiny matrices)."""
    return (a[..., :, :, None] * b[..., None, :, :]).sum(axis=-2)


def _times_skew(out, x):
    """out[..., 3:6] = -out[..., :3] [x]_x in place: out (..., 3, >= 6), its first three columns
    a 3x3 matrix; x (..., 3): x[..., k] broadcasts against out[..., 0] (one column)."""
    h0, h1, h2 = out[..., 0], out[..., 1], out[..., 2]
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    out[..., 3] = h2 * x1 - h1 * x2
    out[..., 4] = h0 * x2 - h2 * x0
    out[..., 5] = h1 * x0 - h0 * x1


def _cholesky3(Vi):
    """Lower-triangular R (..., 3, 3) with R R^T = Vi for symmetric positive definite Vi."""
    R = np.zeros_like(Vi)
    R[..., 0, 0] = np.sqrt(Vi[..., 0, 0])
    R[..., 1, 0] = Vi[..., 1, 0] / R[..., 0, 0]
    R[..., 2, 0] = Vi[..., 2, 0] / R[..., 0, 0]
    R[..., 1, 1] = np.sqrt(Vi[..., 1, 1] - R[..., 1, 0] ** 2)
    R[..., 2, 1] = (Vi[..., 2, 1] - R[..., 2, 0] * R[..., 1, 0]) / R[..., 1, 1]
    R[..., 2, 2] = np.sqrt(Vi[..., 2, 2] - R[..., 2, 0] ** 2 - R[..., 2, 1] ** 2)
    return R


def solve(H, visible, x, centres, b=None, c=None):
    """Inner-constraint covariances (B, T, 6) (``covariance.sym6`` order, scene units^2) of a batch
    of networks, NaN for the targets not in the adjustment.

    H (B, M, T, 6), b (B, M, T, 3), c (B, M, T): ``observation_blocks`` of each network's cameras;
    visible (B, M, T) bool; x (T, 3): targets centred and scaled, (X - c) / L; centres (B, M, 3):
    camera centres in the same normalisation. b, c given: self-calibration of the focal lengths.

    With V_t^-1 = R_t R_t^T (Cholesky), the whitened blocks Wh_t = R_t^T W_t give
    S = U - Wh^T Wh and Y_t S^- Y_t^T = R_t Z_t Z_t^T R_t^T with Z = Wh L^-T, L L^T the
    regularised S.
    """
    B, M, T_all, _ = H.shape
    p = 6 if b is None else 7
    n = M * p
    ok_all, active = _participants(H, visible)
    # keep each network's adjusted targets only, padded to the batch's largest count
    T = max(1, int(ok_all.sum(axis=1).max()))
    rows = np.argsort(~ok_all, axis=1, kind="stable")[:, :T]                      # (B, T)
    ok = np.take_along_axis(ok_all, rows, axis=1)
    H = np.take_along_axis(H, rows[:, None, :, None], axis=2)
    visible = np.take_along_axis(visible, rows[:, None, :], axis=2)
    if b is not None:
        b = np.take_along_axis(b, rows[:, None, :, None], axis=2)
        c = np.take_along_axis(c, rows[:, None, :], axis=2)
    x = x[rows]                                                                    # (B, T, 3)
    use = visible & active[:, :, None] & ok[:, None, :]
    Hm = H * use[..., None]
    V = Hm.sum(axis=1)
    V[~ok] = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    R = _cholesky3(_inverse3(V))                                    # V_t^-1 = R_t R_t^T
    R[~ok] = 0.0
    # HA_tj = H_tj [A_t, b_tj] (B, T, 3, M, p), A_t = [I, -[x_t]_x]: rows of the normal matrix
    HA = np.empty((B, T, 3, M, p))
    Ht = Hm.transpose(0, 2, 1, 3)                                   # (B, T, M, 6)
    for k, (i, j) in enumerate(_PAIRS):
        HA[:, :, i, :, j] = Ht[..., k]
        HA[:, :, j, :, i] = Ht[..., k]
    _times_skew(HA, x[:, :, None, None, :])
    if b is not None:
        HA[..., 6] = (b * use[..., None]).transpose(0, 2, 3, 1)
    A = np.concatenate([np.broadcast_to(np.eye(3), (B, T, 3, 3)), -_skew(x)], axis=3)
    # rows 0..5 of every camera block U_j = [A_t, b]^T H [A_t, b] summed over the targets
    U = np.matmul(A.reshape(B, 3 * T, 6).transpose(0, 2, 1), HA.reshape(B, 3 * T, n))
    # whitened Wh_t = R_t^T HA_t: S = U - Wh^T Wh
    Wh = np.empty_like(HA)
    for i in range(3):
        np.multiply(R[:, :, i, i, None, None], HA[:, :, i], out=Wh[:, :, i])
        for l in range(i + 1, 3):
            Wh[:, :, i] += R[:, :, l, i, None, None] * HA[:, :, l]
    Wr = Wh.reshape(B, 3 * T, n)
    S = np.matmul(Wr.transpose(0, 2, 1), Wr)  # A^T A: numpy's syrk path
    np.negative(S, out=S)
    inactive = ~active
    for j in range(M):
        o = j * p
        S[:, o:o + 6, o:o + p] += U[:, :, o:o + p]
        if p == 7:
            S[:, o + 6, o:o + 6] += U[:, :, o + 6]
            S[:, o + 6, o + 6] += (c * use)[:, j].sum(axis=1)
        S[inactive[:, j], o:o + p, o:o + p] += np.eye(p)  # cameras left out: an identity block
    # null space of S: the similarity motions of the cameras (tau, omega, scale)
    Ec = np.zeros((B, M, p, 7))
    Ec[:, :, 0:3, 0:3] = -np.eye(3)
    Ec[:, :, 3:6, 3:6] = -np.eye(3)
    Ec[:, :, 0:3, 6] = -centres
    Ec *= active[:, :, None, None]
    Ec = Ec.reshape(B, n, 7)
    EEt = np.matmul(Ec, Ec.transpose(0, 2, 1))
    scale = np.trace(S, axis1=1, axis2=2) / np.maximum(np.trace(EEt, axis1=1, axis2=2), 1e-300)
    L, bad = _cholesky(S + scale[:, None, None] * EEt)
    Z = np.matmul(Wr, np.linalg.inv(L).transpose(0, 2, 1))
    Zf = Z.reshape(B, T, 3, n)
    # the datum: targets' similarity motions G_t = [I, -[x]_x, x], over the adjusted targets
    G = np.concatenate([np.broadcast_to(np.eye(3), (B, T, 3, 3)), -_skew(x), x[..., None]], axis=3)
    Gm = G * ok[:, :, None, None]                                       # (B, T, 3, 7)
    Gh = _mul3(R.transpose(0, 1, 3, 2), Gm)                             # R_t^T G_t
    F = np.matmul(Z.transpose(0, 2, 1), Gh.reshape(B, 3 * T, 7))        # sum_s Z_s^T Gh_s
    ZF = np.matmul(Z, F).reshape(B, T, 3, 7)
    Kt = _mul3(R, Gh + ZF)                                  # (Q G)_t = Vi G_t + R_t Z_t F
    Gr = Gm.reshape(B, 3 * T, 7)
    Kr = Kt.reshape(B, 3 * T, 7)
    omega = np.matmul(Gr.transpose(0, 2, 1), Kr)
    gtg = np.matmul(Gr.transpose(0, 2, 1), Gr)
    bad |= ok.sum(axis=1) < 3
    gtg[bad] = np.eye(7)
    M1 = np.matmul(Gr, np.linalg.inv(gtg))                              # G_t (G^T G)^-1
    N1 = 0.5 * np.matmul(M1, omega) - Kr
    M1, N1 = M1.reshape(B, T, 3, 7), N1.reshape(B, T, 3, 7)
    IZZ = np.empty((B, T, 3, 3))  # I + Z_t Z_t^T, and Q_t = R_t (I + Z_t Z_t^T) R_t^T
    for i, j in _PAIRS:
        IZZ[..., i, j] = IZZ[..., j, i] = np.einsum("btq,btq->bt", Zf[:, :, i], Zf[:, :, j])
    IZZ[..., [0, 1, 2], [0, 1, 2]] += 1.0
    Q = _mul3(_mul3(R, IZZ), R.transpose(0, 1, 3, 2))
    Q += np.einsum("btiq,btjq->btij", N1, M1)
    Q += np.einsum("btiq,btjq->btij", M1, N1)
    out = np.full((B, T_all, 6), np.nan)
    q = cov.sym6(Q)
    q[~ok | bad[:, None]] = np.nan
    np.put_along_axis(out, rows[:, :, None], q, axis=1)  # rows past a network's count: NaN
    return out


def _normalisation(X):
    """Centre (3,) and rms spread (scene units) of the targets."""
    centre = X.mean(axis=0)
    spread = float(np.sqrt(np.mean(np.sum((X - centre) ** 2, axis=1))))
    return centre, max(spread, 1e-12)


def bundle_covariances(P, X, visible, sigma_px, K=None, self_calibration=False):
    """Free-network bundle covariance of every target, (T, 3, 3) scene units^2, NaN blocks for the
    targets not in the adjustment.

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
    extra = {} if b is None else {"b": b[None] * spread, "c": c[None]}
    # H in units of the normalised coordinates: dX = L dx
    q = solve(H[None] * spread ** 2, visible.T[None], (X - centre) / spread,
              ((C - centre) / spread)[None], **extra)[0]
    return cov.full3(q * spread ** 2)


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
        self.H = H * self.spread ** 2
        self.b = None if b is None else b * self.spread
        self.c = c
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

    def covariances(self, networks):
        """Inner-constraint covariances (B, T, 6) of the networks' targets in this evaluator's
        (region-sorted) order, scene units^2, NaN outside the adjustment."""
        networks = np.asarray(networks, dtype=np.int64)
        B, M = networks.shape
        p = 7 if self.self_calibration else 6
        chunk = max(1, CHUNK_ELEMENTS // (3 * self.n_targets * M * p))
        out = np.empty((B, self.n_targets, 6))
        for s in range(0, B, chunk):
            d = networks[s:s + chunk]
            extra = {} if self.b is None else {"b": self.b[d], "c": self.c[d]}
            out[s:s + chunk] = solve(self.H[d], self.visible[d], self.x, self.centres[d], **extra)
        return out * self.spread ** 2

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
