"""Image noise model and first-order reconstruction covariance of triangulated points.

Per observation j of a point X by a camera with normalised projection P (rows p1, p2, p3) at image
point (u, v) and depth w = p3 . (X, 1), let a1 = u p3 - p1 and a2 = v p3 - p2 (first three
entries) and ``G = a1 a1^T + a2 a2^T`` (pixels squared per scene unit squared). With image noise
sigma (pixels, the same on u and v):

- linear triangulation (the paper's model, DESIGN 2):
  ``Lambda = S^-1 T S^-1`` with ``S = sum G_j`` and ``T = sum w_j^2 sigma_j^2 G_j``;
- maximum likelihood: ``Lambda = (sum G_j / (w_j^2 sigma_j^2))^-1``.

Both only need per-observation sums of 3x3 symmetric matrices, so a network's covariance is a sum
over its cameras of precomputed terms; symmetric 3x3 matrices are stored as 6-vectors
``(xx, yy, zz, xy, xz, yz)`` in the last axis. A point is "not reconstructable" (criterion = inf,
covariance None) when fewer than two observations see it or its rays are (near) parallel.
"""
from __future__ import annotations

import numpy as np

PAPER_NOISE = {"a": 79.74, "b": 1.31e-3, "g": 8e-3}
LINEAR, ML = "linear", "ml"
# relative determinant below which the normal matrix counts as singular (parallel rays)
DEGENERATE_REL_DET = 1e-9


def sigma_incidence(incidence_deg, a=PAPER_NOISE["a"], b=PAPER_NOISE["b"], g=PAPER_NOISE["g"],
                    scale=1.0):
    """Image noise (pixels) at an incidence angle x (degrees, |x| < 90), the paper's fitted model
    ``scale * (b (exp(a / (90 - x)) + exp(a / (90 + x))) + g)``."""
    x = np.asarray(incidence_deg, dtype=float)
    with np.errstate(over="ignore", divide="ignore"):
        return scale * (b * (np.exp(a / (90.0 - x)) + np.exp(a / (90.0 + x))) + g)


def sym6(M):
    """(..., 3, 3) symmetric -> (..., 6)."""
    return np.stack([M[..., 0, 0], M[..., 1, 1], M[..., 2, 2],
                     M[..., 0, 1], M[..., 0, 2], M[..., 1, 2]], axis=-1)


def full3(s):
    """(..., 6) -> (..., 3, 3) symmetric."""
    xx, yy, zz, xy, xz, yz = np.moveaxis(s, -1, 0)
    return np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1),
                     np.stack([xz, yz, zz], -1)], -2)


def observation_terms(P, X):
    """Per point-camera pair: G as a 6-vector and the depth w.

    P: (C, 3, 4) normalised projections; X: (T, 3) points. Returns G (T, C, 6), w (T, C).
    """
    P = np.asarray(P, float)
    Xh = np.concatenate([np.asarray(X, float), np.ones((len(X), 1))], axis=1)
    proj = np.einsum("cij,tj->tci", P, Xh)  # (T, C, 3)
    w = proj[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = proj[..., 0] / w
        v = proj[..., 1] / w
    p1, p2, p3 = P[None, :, 0, :3], P[None, :, 1, :3], P[None, :, 2, :3]
    a1 = u[..., None] * p3 - p1
    a2 = v[..., None] * p3 - p2
    G = np.stack([a1[..., 0] ** 2 + a2[..., 0] ** 2, a1[..., 1] ** 2 + a2[..., 1] ** 2,
                  a1[..., 2] ** 2 + a2[..., 2] ** 2, a1[..., 0] * a1[..., 1] + a2[..., 0] * a2[..., 1],
                  a1[..., 0] * a1[..., 2] + a2[..., 0] * a2[..., 2],
                  a1[..., 1] * a1[..., 2] + a2[..., 1] * a2[..., 2]], axis=-1)
    return G, w


def model_terms(G, w, sigma, model=LINEAR):
    """The terms a network sums over its observations, stacked in the last axis.

    linear: (G, w^2 sigma^2 G) -> 12 entries; ml: G / (w^2 sigma^2) -> 6 entries.
    """
    s = (np.asarray(w) * np.asarray(sigma)) ** 2
    if model == LINEAR:
        return np.concatenate([G, s[..., None] * G], axis=-1)
    if model == ML:
        return G / s[..., None]
    raise ValueError(f"unknown covariance model {model!r} (linear or ml)")


def _adjugate(s):
    """Adjugate (..., 6) and determinant of symmetric 3x3 matrices given as 6-vectors."""
    xx, yy, zz, xy, xz, yz = np.moveaxis(s, -1, 0)
    cxx = yy * zz - yz * yz
    cyy = xx * zz - xz * xz
    czz = xx * yy - xy * xy
    cxy = xz * yz - xy * zz
    cxz = xy * yz - xz * yy
    cyz = xy * xz - xx * yz
    det = xx * cxx + xy * cxy + xz * cxz
    return np.stack([cxx, cyy, czz, cxy, cxz, cyz], axis=-1), det


def _singular(s, det):
    tr = s[..., 0] + s[..., 1] + s[..., 2]
    return ~(det > DEGENERATE_REL_DET * (tr / 3.0) ** 3)


def _quad_rows(adj, T):
    """diag(adj T adj) for symmetric adj, T as 6-vectors -> (..., 3)."""
    rows = [(adj[..., 0], adj[..., 3], adj[..., 4]), (adj[..., 3], adj[..., 1], adj[..., 5]),
            (adj[..., 4], adj[..., 5], adj[..., 2])]
    out = []
    for b0, b1, b2 in rows:
        out.append(T[..., 0] * b0 * b0 + T[..., 1] * b1 * b1 + T[..., 2] * b2 * b2
                   + 2.0 * (T[..., 3] * b0 * b1 + T[..., 4] * b0 * b2 + T[..., 5] * b1 * b2))
    return np.stack(out, axis=-1)


def covariance_diagonal(sums, count, model=LINEAR):
    """Diagonal of Lambda_X (..., 3) from summed terms (..., 12 or 6) and observation counts;
    inf where the point is not reconstructable."""
    sums = np.asarray(sums, dtype=np.float64)
    if model == LINEAR:
        S, T = sums[..., :6], sums[..., 6:]
        adj, det = _adjugate(S)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            diag = _quad_rows(adj, T) / (det * det)[..., None]
    else:
        adj, det = _adjugate(sums[..., :6])
        S = sums[..., :6]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            diag = adj[..., :3] / det[..., None]
    bad = _singular(S, det) | (np.asarray(count) < 2)
    return np.where(bad[..., None], np.inf, diag)


def criterion(sums, count, model=LINEAR):
    """f1: the largest diagonal element of Lambda_X (scene units squared), inf when not
    reconstructable."""
    return covariance_diagonal(sums, count, model).max(axis=-1)


def covariance_matrix(sums, count, model=LINEAR):
    """Full Lambda_X (3, 3) for one point from its summed terms, or None if not reconstructable."""
    sums = np.asarray(sums, dtype=np.float64)
    S = full3(sums[:6])
    if count < 2 or _singular(sums[:6], _adjugate(sums[:6])[1]):
        return None
    if model == LINEAR:
        Sinv = np.linalg.inv(S)
        return Sinv @ full3(sums[6:]) @ Sinv
    return np.linalg.inv(S)


def point_covariance(P, X, sigma, model=LINEAR):
    """Lambda_X for one point X seen by cameras P (k,3,4) with noise sigma (k,) pixels."""
    G, w = observation_terms(P, np.asarray(X, float)[None])
    terms = model_terms(G[0], w[0], np.asarray(sigma, float), model)
    return covariance_matrix(terms.sum(axis=0), len(P), model)


def ellipsoid_semi_axes(cov):
    """Error-ellipsoid semi-axes (1 sigma, scene units), largest first."""
    return np.sqrt(np.clip(np.linalg.eigvalsh(cov), 0.0, None))[::-1]
