"""Image noise model and first-order reconstruction covariance of triangulated points.

Per observation j of a point X by a camera with normalised projection P (rows p1, p2, p3) at image
point (u, v) and depth w = p3 . (X, 1), let a1 = u p3 - p1 and a2 = v p3 - p2 (first three
entries) and ``G = a1 a1^T + a2 a2^T`` (pixels squared per scene unit squared). With image noise
sigma (pixels, the same on u and v):

- linear triangulation (the paper's model, docs/design.md):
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


def _adjugate(xx, yy, zz, xy, xz, yz):
    """Adjugate entries (cxx, cyy, czz, cxy, cxz, cyz) and determinant of symmetric 3x3
    matrices given by their entries (arrays of any shape)."""
    cxx = yy * zz
    cxx -= yz * yz
    cyy = xx * zz
    cyy -= xz * xz
    czz = xx * yy
    czz -= xy * xy
    cxy = xz * yz
    cxy -= xy * zz
    cxz = xy * yz
    cxz -= xz * yy
    cyz = xy * xz
    cyz -= xx * yz
    det = xx * cxx
    det += xy * cxy
    det += xz * cxz
    return (cxx, cyy, czz, cxy, cxz, cyz), det


def _quadratic(T, b0, b1, b2):
    """b^T T b for symmetric T given by its 6 entries."""
    txx, tyy, tzz, txy, txz, tyz = T
    q = txy * b1
    q += txz * b2
    q *= 2.0
    q += txx * b0
    q *= b0
    r = tyz * b2
    r *= 2.0
    r += tyy * b1
    r *= b1
    q += r
    r = tzz * b2
    r *= b2
    q += r
    return q


def _diagonal(sums, count, model, axis):
    """The three diagonal elements of Lambda_X, unscaled, their common scale and a mask of the
    points not reconstructable: Lambda_X's diagonal is ``scale`` times ``d`` (scale > 0 where
    the point is reconstructable, so the largest element is the largest d times it).

    ``sums`` holds the summed terms along ``axis`` (12 for linear, 6 for ML). Works in the
    dtype of ``sums`` (float32 in the optimiser, float64 for reports); the singularity threshold
    follows the precision.
    """
    c = np.moveaxis(np.asarray(sums), axis, 0)
    if c.ndim == 1:  # a single point: keep array semantics
        c = c[:, None]
        count = np.reshape(count, (1,))
    S = c[:6]
    adj, det = _adjugate(*S)
    tr = S[0] + S[1] + S[2]
    tr *= 1.0 / 3.0
    rel = DEGENERATE_REL_DET if c.dtype == np.float64 else 1e-6
    bad = ~(det > rel * tr * tr * tr)
    bad |= np.asarray(count) < 2
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if model == LINEAR:
            T = c[6:12]
            scale = det * det
            np.divide(1.0, scale, out=scale)
            cxx, cyy, czz, cxy, cxz, cyz = adj
            d = (_quadratic(T, cxx, cxy, cxz), _quadratic(T, cxy, cyy, cyz),
                 _quadratic(T, cxz, cyz, czz))
        elif model == ML:
            scale = 1.0 / det
            d = adj[:3]
        else:
            raise ValueError(f"unknown covariance model {model!r} (linear or ml)")
    return d, scale, bad


def covariance_diagonal(sums, count, model=LINEAR, axis=-1):
    """Diagonal of Lambda_X (..., 3) from summed terms (12 entries for linear, 6 for ML, along
    ``axis``) and observation counts; inf where the point is not reconstructable."""
    d, scale, bad = _diagonal(sums, count, model, axis)
    with np.errstate(invalid="ignore", over="ignore"):
        out = np.where(bad[..., None], np.inf, np.stack([di * scale for di in d], axis=-1))
    return out[0] if np.ndim(sums) == 1 else out


def criterion(sums, count, model=LINEAR, axis=-1):
    """f1: the largest diagonal element of Lambda_X (scene units squared), inf when not
    reconstructable."""
    (d0, d1, d2), scale, bad = _diagonal(sums, count, model, axis)
    f1 = np.maximum(d0, d1)
    np.maximum(f1, d2, out=f1)
    with np.errstate(invalid="ignore", over="ignore"):
        f1 *= scale
    np.copyto(f1, np.inf, where=bad)
    return f1[0] if np.ndim(sums) == 1 else f1


def criterion_and_trace(sums, count, model=LINEAR, axis=-1):
    """(f1, the trace of Lambda_X: sigma total squared), both in scene units squared and inf
    when not reconstructable, from one inversion (``criterion`` and ``covariance_diagonal``)."""
    (d0, d1, d2), scale, bad = _diagonal(sums, count, model, axis)
    f1 = np.maximum(np.maximum(d0, d1), d2)
    tr = d0 + d1 + d2
    with np.errstate(invalid="ignore", over="ignore"):
        f1 *= scale
        tr *= scale
    np.copyto(f1, np.inf, where=bad)
    np.copyto(tr, np.inf, where=bad)
    return (f1[0], tr[0]) if np.ndim(sums) == 1 else (f1, tr)


def covariance_matrices(sums, count, model=LINEAR):
    """Full Lambda_X (T, 3, 3) of T points from their summed terms (T, 12 linear or 6 ML) and
    observation counts (T,), NaN where a point is not reconstructable (the criterion's own test:
    fewer than 2 rays or parallel ones); the 3x3 inverses are taken together."""
    sums = np.asarray(sums, dtype=np.float64)
    good = ~_diagonal(sums, count, model, -1)[2]
    out = np.full((len(sums), 3, 3), np.nan)
    Sinv = np.linalg.inv(full3(sums[good, :6]))
    out[good] = Sinv @ full3(sums[good, 6:12]) @ Sinv if model == LINEAR else Sinv
    return out


def covariance_matrix(sums, count, model=LINEAR):
    """Full Lambda_X (3, 3) for one point from its summed terms, or None if not reconstructable."""
    Q = covariance_matrices(np.asarray(sums, float)[None], np.reshape(count, (1,)), model)[0]
    return None if np.isnan(Q[0, 0]) else Q


def point_covariance(P, X, sigma, model=LINEAR):
    """Lambda_X for one point X seen by cameras P (k,3,4) with noise sigma (k,) pixels."""
    G, w = observation_terms(P, np.asarray(X, float)[None])
    terms = model_terms(G[0], w[0], np.asarray(sigma, float), model)
    return covariance_matrix(terms.sum(axis=0), len(P), model)


def ellipsoid_semi_axes(cov):
    """Error-ellipsoid semi-axes (1 sigma, scene units), largest first: (3,) for one (3, 3)
    covariance, (..., 3) for a stack of them."""
    return np.sqrt(np.clip(np.linalg.eigvalsh(cov), 0.0, None))[..., ::-1]
