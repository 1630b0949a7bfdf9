"""Validation of a plan against targets measured in images (numpy only; docs/validation.md).

Conventions:
- images are 2D float arrays (rows top-down), intensity in [0, 1]; pixel (row i, column j) covers
  [j, j+1] x [i, i+1] in image coordinates, so its centre is (j + 0.5, i + 0.5), the convention
  of the plan's P (pixel origin at the top-left corner of the image, x right, y down);
- P are the plan's normalised 3x4 projections (world to pixels), positions are world space in
  scene units, angles in degrees, image noise sigma in pixels (the same on u and v);
- the noise model is the paper's ``sigma(x) = b (exp(a / (90 - x)) + exp(a / (90 + x))) + g``
  (``covariance.sigma_incidence``).

The chain: ``project`` (predicted image points), ``measure_target`` (blob near the prediction,
sub-pixel centroid), ``noise_by_incidence`` and ``fit_noise_model`` (the image noise seen in the
residuals to the true projections), ``triangulate_linear`` / ``triangulate_ml``, the predicted
covariance under the fitted model (``predicted_covariances``, the planner's own functions) and
``analyse``, which combines them into the result dict and the pass/fail decision (``decide``).
"""
from __future__ import annotations

import math

import numpy as np

from . import covariance as cov

LN2 = math.log(2.0)
# pass/fail rules (docs/validation.md, "Pass/fail decision")
MEAN_E_RANGE = (2.0, 4.5)          # mean of e = d^T Sigma^-1 d (chi-square(3) has mean 3)
RMS_RATIO_RANGE = (1 / 1.5, 1.5)   # measured RMS 3D error / predicted RMS
VARIANCE_FACTOR_RANGE = (0.5, 2.0)  # reprojection chi-square / its degrees of freedom
MIN_DETECTED = 0.95                # share of the plan's observations that must be measured
OUTLIER_FAMILY_RATE = 0.001        # max e tested at the chi-square(3) quantile 1 - rate / n
PAPER_A = cov.PAPER_NOISE["a"]


# ---------------------------------------------------------------- projections and images

def project(P, X):
    """Image points (T, C, 2) and depths (T, C) of points X (T, 3) in cameras P (C, 3, 4)."""
    Xh = np.concatenate([np.asarray(X, float), np.ones((len(X), 1))], axis=1)
    x = np.einsum("cij,tj->tci", np.asarray(P, float), Xh)
    with np.errstate(divide="ignore", invalid="ignore"):
        return x[..., :2] / x[..., 2:3], x[..., 2]


def scaled_intrinsics(report, resolution=None, focal_scale=1.0):
    """The plan's K (C, 3, 3) (pixels) for images of ``resolution`` (W, H) (default: the plan's;
    the aspect ratio must be the plan's, K then scales with the width), with the focal lengths
    multiplied by ``focal_scale`` (a deliberate intrinsics error for testing the check)."""
    out = []
    for c in report["cameras"]:
        K = np.array(c["K"], float)
        w, h = int(c["width"]), int(c["height"])
        W, H = (w, h) if resolution is None else (int(resolution[0]), int(resolution[1]))
        if W * h != H * w:
            raise ValueError(f"resolution {W}x{H} does not have the plan's aspect ratio {w}x{h}")
        s = W / w
        K = np.diag([s, s, 1.0]) @ K
        K[0, 0] *= focal_scale
        K[1, 1] *= focal_scale
        out.append(K)
    return np.stack(out)


def scaled_projections(report, resolution=None, focal_scale=1.0):
    """The plan's P (C, 3, 4) with the intrinsics of ``scaled_intrinsics`` (same arguments)."""
    from .camera import projection_matrix
    K = scaled_intrinsics(report, resolution, focal_scale)
    return np.stack([projection_matrix(k, c["matrix_world"]) for k, c in zip(K, report["cameras"])])


def degrade(image, noise=0.0, blur=0.0, rng=None):
    """A copy of ``image`` blurred by a Gaussian of ``blur`` pixels (standard deviation) and with
    white Gaussian noise of standard deviation ``noise`` (intensity units) added."""
    img = np.asarray(image, float).copy()
    if blur > 0:
        r = int(math.ceil(3 * blur))
        k = np.exp(-0.5 * (np.arange(-r, r + 1) / blur) ** 2)
        k /= k.sum()
        pad = np.pad(img, r, mode="edge")
        img = np.apply_along_axis(lambda v: np.convolve(v, k, "valid"), 1, pad)
        img = np.apply_along_axis(lambda v: np.convolve(v, k, "valid"), 0, img)
    if noise > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        img = img + rng.normal(0.0, noise, img.shape)
    return img


def label_components(mask):
    """8-connected components of a boolean image: labels (same shape, 0 = background, 1..n) and n.

    Minimum-label propagation over the set pixels only (fast for sparse masks)."""
    mask = np.asarray(mask, bool)
    h, w = mask.shape
    idx = np.flatnonzero(mask)
    labels = np.zeros(mask.size, np.int64)
    if not len(idx):
        return labels.reshape(h, w), 0
    rows, cols = np.divmod(idx, w)
    neigh = []
    for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
        r2, c2 = rows + dr, cols + dc
        ok = (r2 < h) & (c2 >= 0) & (c2 < w)
        lin = r2 * w + c2
        ok[ok] &= mask.ravel()[lin[ok]]
        a = np.nonzero(ok)[0]
        b = np.searchsorted(idx, lin[ok])
        neigh.append((a, b))
    a = np.concatenate([n[0] for n in neigh])
    b = np.concatenate([n[1] for n in neigh])
    lab = np.arange(len(idx))
    while True:  # propagate the smallest label along the edges, with pointer jumping
        m = np.minimum(lab[a], lab[b])
        new = lab.copy()
        np.minimum.at(new, a, m)
        np.minimum.at(new, b, m)
        new = new[new]
        if np.array_equal(new, lab):
            break
        lab = new
    _, compact = np.unique(lab, return_inverse=True)
    labels[idx] = compact + 1
    return labels.reshape(h, w), int(compact.max()) + 1


def _dilate(mask, r):
    out = mask.copy()
    for _ in range(r):
        m = out.copy()
        m[1:] |= out[:-1]
        m[:-1] |= out[1:]
        m[:, 1:] |= out[:, :-1]
        m[:, :-1] |= out[:, 1:]
        out = m
    return out


def measure_target(image, uv, half_window, min_contrast=0.1, max_offset=np.inf):
    """Measure the bright blob nearest the predicted image point ``uv`` (pixels).

    In the square window of half-size ``half_window`` pixels around ``uv``: background = the
    window's median, threshold halfway between it and the window's peak; the 8-connected blob
    whose centroid is nearest ``uv`` is taken, grown by two pixels (the anti-aliased rim), and its
    intensity-weighted centroid (weights: intensity above the background) is the measurement.
    Returns a dict: ``status`` ("ok", "no_blob", "truncated": the blob touches the window edge,
    "far": its centroid is more than ``max_offset`` px from ``uv``, another target's), ``uv`` (measured, or None), ``area`` (px, the weight sum over the contrast), ``n_blobs`` (in
    the window)."""
    img = np.asarray(image, float)
    h, w = img.shape
    u, v = float(uv[0]), float(uv[1])
    res = {"status": "no_blob", "uv": None, "area": 0.0, "n_blobs": 0}
    if not (np.isfinite(u) and np.isfinite(v)):
        return res
    c0, c1 = max(int(math.floor(u - half_window)), 0), min(int(math.ceil(u + half_window)), w)
    r0, r1 = max(int(math.floor(v - half_window)), 0), min(int(math.ceil(v + half_window)), h)
    if c1 - c0 < 3 or r1 - r0 < 3:
        return res
    win = img[r0:r1, c0:c1]
    bg, peak = float(np.median(win)), float(win.max())
    if peak - bg < min_contrast:
        return res
    labels, n = label_components(win > bg + 0.5 * (peak - bg))
    res["n_blobs"] = n
    jj, ii = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
    best, best_d = 0, np.inf
    for k in range(1, n + 1):
        m = labels == k
        d = math.hypot(jj[m].mean() - u, ii[m].mean() - v)
        if d < best_d:
            best, best_d = k, d
    blob = labels == best
    others = _dilate((labels > 0) & ~blob, 1)
    grown = _dilate(blob, 2) & ~others
    wts = np.where(grown, np.clip(win - bg, 0.0, None), 0.0)
    total = wts.sum()
    res["uv"] = [float((wts * jj).sum() / total), float((wts * ii).sum() / total)]
    res["area"] = float(total / (peak - bg))
    edge = np.zeros_like(blob)
    edge[0] = edge[-1] = True
    edge[:, 0] = edge[:, -1] = True
    far = math.hypot(res["uv"][0] - u, res["uv"][1] - v) > max_offset
    res["status"] = "truncated" if (grown & edge).any() else "far" if far else "ok"
    return res


def _flag_by_area(measurements, status, outlier):
    """Mark as ``status`` the "ok" measurements with an expected area (``area_expected``: the
    disc's projected area, px) whose ratio of blob area to it is an ``outlier(ratio, median of
    the ratios)``; returns the number flagged."""
    ok = [m for m in measurements if m["status"] == "ok" and m.get("area_expected")]
    if not ok:
        return 0
    ratio = np.array([m["area"] / m["area_expected"] for m in ok])
    hit = outlier(ratio, float(np.median(ratio)))
    for m, h in zip(ok, hit):
        if h:
            m["status"] = status
    return int(np.sum(hit))


def flag_partial(measurements, share=0.85):
    """Mark as "partial" the "ok" measurements whose blob area over its expected area is below
    ``share`` times the median of that ratio: a disc partly hidden or sunk into a curved surface
    has a biased centroid (the rim ray test misses some). Returns the number flagged."""
    return _flag_by_area(measurements, "partial", lambda q, med: q < share * med)


def flag_merged(measurements, share=1.5):
    """Mark as "merged" the "ok" measurements whose blob area over its expected area is above
    ``share`` times the median of that ratio: the disc's blob ran into a neighbour's (targets
    closer in that image than the validation's disc size), so its centroid lies between the two
    (measured: 1.2 px off on the scan at a 62 degree view). Like "crowded", a limit of the
    validation's discs, not of the plan. Returns the number flagged."""
    return _flag_by_area(measurements, "merged", lambda q, med: q > share * med)


def bright_blobs(image, threshold, min_area=3):
    """Centroids (n, 2) and areas (n,) of the 8-connected blobs above ``threshold`` in a whole
    image (pixel centres at +0.5), keeping blobs of at least ``min_area`` pixels."""
    img = np.asarray(image, float)
    labels, n = label_components(img > threshold)
    if n == 0:
        return np.zeros((0, 2)), np.zeros(0)
    ii, jj = np.nonzero(labels)
    lab = labels[ii, jj] - 1
    area = np.bincount(lab, minlength=n).astype(float)
    cu = np.bincount(lab, jj + 0.5, n) / area
    cv = np.bincount(lab, ii + 0.5, n) / area
    keep = area >= min_area
    return np.stack([cu, cv], axis=1)[keep], area[keep]


def edge_distance(vertices, polygon, point):
    """Smallest distance (scene units) from ``point`` to the edges of a polygon (vertex indices)."""
    V = np.asarray(vertices, float)[list(polygon)]
    A, B = V, np.roll(V, -1, axis=0)
    AB = B - A
    t = np.clip(np.einsum("ij,ij->i", np.asarray(point) - A, AB)
                / np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-300), 0.0, 1.0)
    return float(np.min(np.linalg.norm(A + t[:, None] * AB - point, axis=1)))


def nearest_distance(X, chunk=512):
    """Distance (T,) from each point of X (T, 3) to its nearest other point (inf when alone)."""
    X = np.asarray(X, float)
    out = np.full(len(X), np.inf)
    for s in range(0, len(X), chunk):
        d = np.linalg.norm(X[s:s + chunk, None] - X[None], axis=2)
        d[np.arange(len(d)), np.arange(s, s + len(d))] = np.inf
        out[s:s + chunk] = d.min(axis=1)
    return out


def disc_radii(report, P, target_px=10.0, limit=None):
    """Target disc radii (T,) in scene units so that a disc facing a camera at the median depth of
    the cameras that observe it spans ``target_px`` pixels in diameter: r = target_px / 2 * depth /
    f. ``limit`` (T,) caps them (e.g. a share of the distance to the face's edges)."""
    X = np.array([t["position"] for t in report["targets"]], float)
    _, depth = project(P, X)
    f = np.sqrt(np.abs(np.linalg.det(P[:, :, :3])))  # sqrt(fx fy): det R = 1, third row of K unit
    r = np.full(len(X), np.nan)
    for i, t in enumerate(report["targets"]):
        cams = [o["camera"] for o in t.get("observations", [])]
        if cams:
            r[i] = 0.5 * target_px * float(np.median(depth[i, cams] / f[cams]))
    if limit is not None:
        r = np.minimum(r, np.asarray(limit, float))
    return r


# ---------------------------------------------------------------- image noise

def noise_by_incidence(incidence, residual, bin_width=5.0, min_count=5):
    """Image noise per incidence-angle bin from residuals (n, 2) to the true projections (px).

    Per bin of ``bin_width`` degrees with at least ``min_count`` residuals: ``x`` (mean angle),
    ``n``, ``sigma`` (robust: |r|^2 / sigma^2 follows chi-square(2), whose median is 2 ln 2, so
    sigma = sqrt(median |r|^2 / (2 ln 2)); insensitive to a few gross errors), ``sigma_rms``
    (sqrt(mean |r|^2 / 2)) and ``se`` (standard error of the robust sigma, 0.72 sigma / sqrt(n):
    the sample median of an exponential variable has relative error 1 / (ln 2 sqrt(n)))."""
    x = np.asarray(incidence, float)
    r2 = np.sum(np.asarray(residual, float) ** 2, axis=1)
    out = []
    if not len(x):
        return out
    edges = np.arange(0.0, float(x.max()) + bin_width, bin_width)
    for lo in edges:
        m = (x >= lo) & (x < lo + bin_width)
        k = int(m.sum())
        if k < min_count:
            continue
        s = math.sqrt(float(np.median(r2[m])) / (2 * LN2))
        out.append({"lo": float(lo), "hi": float(lo + bin_width), "x": float(x[m].mean()),
                    "n": k, "sigma": s, "sigma_rms": math.sqrt(float(r2[m].mean()) / 2),
                    "se": 0.72 * s / math.sqrt(k)})
    return out


def _basis(x, a):
    with np.errstate(over="ignore"):
        return np.exp(a / (90.0 - x)) + np.exp(a / (90.0 + x))


def _fit_bg(x, s, se, a):
    """Weighted least squares of (b, g) >= 0 for a given a; returns (b, g, chi2)."""
    f = _basis(x, a)
    wt = 1.0 / se
    best = None
    for cols in ((0, 1), (0,), (1,)):  # unconstrained, else g = 0, else b = 0
        A = np.stack([f, np.ones_like(f)], axis=1)[:, cols] * wt[:, None]
        coef, *_ = np.linalg.lstsq(A, s * wt, rcond=None)
        if np.any(coef < 0):
            continue
        full = np.zeros(2)
        full[list(cols)] = coef
        chi2 = float(np.sum(((s - full[0] * f - full[1]) * wt) ** 2))
        if best is None or chi2 < best[2]:
            best = (float(full[0]), float(full[1]), chi2)
        if cols == (0, 1):
            break
    return best


def fit_noise_model(bins, a_grid=None):
    """Fit sigma(x) = b (exp(a/(90-x)) + exp(a/(90+x))) + g to per-bin noise (``noise_by_incidence``).

    (b, g) >= 0 are linear given a and solved by weighted least squares (weights 1 / se^2); a is
    profiled over ``a_grid`` (default 1..300). Its 1-sigma interval is where the chi-square is
    within max(1, reduced chi-square) of the minimum. a is *free* when that interval is closed
    inside the grid; otherwise it is ill-determined by the data and fixed at the paper's value
    79.74 (b and g refitted). Returns a, b, g, a_free, a_interval, chi2, dof, reduced_chi2,
    r2 (coefficient of determination of sigma) and the profile's a_best."""
    x = np.array([b["x"] for b in bins], float)
    s = np.array([b["sigma"] for b in bins], float)
    se = np.array([b["se"] for b in bins], float)
    if len(x) < 2:
        raise ValueError("the noise model needs residuals in at least two incidence bins")
    a_grid = np.linspace(1.0, 300.0, 300) if a_grid is None else np.asarray(a_grid, float)
    prof = np.array([_fit_bg(x, s, se, a)[2] for a in a_grid])
    k = int(np.argmin(prof))
    dof = max(len(x) - 3, 1)
    red = prof[k] / dof
    inside = prof <= prof[k] + max(1.0, red)
    lo, hi = int(np.argmax(inside)), len(inside) - 1 - int(np.argmax(inside[::-1]))
    free = len(x) >= 4 and lo > 0 and hi < len(a_grid) - 1 and bool(inside[lo:hi + 1].all())
    a = float(a_grid[k]) if free else PAPER_A
    b, g, chi2 = _fit_bg(x, s, se, a)
    dof = max(len(x) - (3 if free else 2), 1)
    model = b * _basis(x, a) + g
    ss_tot = float(np.sum((s - s.mean()) ** 2))
    r2 = 1.0 - float(np.sum((s - model) ** 2)) / ss_tot if ss_tot > 0 else 1.0
    return {"a": a, "b": b, "g": g, "a_free": bool(free), "a_best": float(a_grid[k]),
            "a_interval": [float(a_grid[lo]), float(a_grid[hi])], "chi2": chi2, "dof": dof,
            "reduced_chi2": chi2 / dof, "r2": r2}


# ---------------------------------------------------------------- triangulation

def triangulate_linear(P, uv):
    """The planner's linear triangulation: least squares of (u p3 - p1).(X,1) = 0,
    (v p3 - p2).(X,1) = 0 over the k cameras P (k, 3, 4) and image points uv (k, 2)."""
    P = np.asarray(P, float)
    uv = np.asarray(uv, float)
    rows = np.concatenate([uv[:, :1] * P[:, 2] - P[:, 0], uv[:, 1:] * P[:, 2] - P[:, 1]])
    X, *_ = np.linalg.lstsq(rows[:, :3], -rows[:, 3], rcond=None)
    return X


def reprojection(P, X, uv):
    """Residuals (k, 2) measured minus projected, pixels."""
    p, _ = project(P, np.asarray(X, float)[None])
    return np.asarray(uv, float) - p[0]


def triangulate_ml(P, uv, sigma, X0=None, iterations=10):
    """Maximum-likelihood triangulation: Gauss-Newton on the reprojection errors weighted by
    1 / sigma (k,) pixels, from ``X0`` (default: the linear solution)."""
    P = np.asarray(P, float)
    sig = np.asarray(sigma, float)
    X = triangulate_linear(P, uv) if X0 is None else np.asarray(X0, float)
    for _ in range(iterations):
        xh = P @ np.append(X, 1.0)                      # (k, 3)
        w = xh[:, 2:3]
        J = (P[:, :2, :3] * w[:, :, None] - xh[:, :2, None] * P[:, 2:3, :3]) / (w ** 2)[:, :, None]
        r = (np.asarray(uv, float) - xh[:, :2] / w) / sig[:, None]
        Jw = (J / sig[:, None, None]).reshape(-1, 3)
        step, *_ = np.linalg.lstsq(Jw, r.ravel(), rcond=None)
        X = X + step
        if np.linalg.norm(step) < 1e-12 * max(1.0, np.linalg.norm(X)):
            break
    return X


def predicted_covariances(P, X, target, camera, sigma, model=cov.LINEAR):
    """The planner's Lambda_X of every target from its observations, in one batch.

    P (C, 3, 4); X (T, 3) the points; per observation: ``target``, ``camera`` (indices) and
    ``sigma`` (px). The terms are ``covariance.observation_terms`` / ``model_terms`` summed per
    target, and Lambda_X is ``covariance.covariance_matrices`` of the sums (S^-1 T S^-1 linear,
    S^-1 ML). Returns (T, 3, 3), NaN for targets that are not reconstructable."""
    G, w = cov.observation_terms(P, X)
    t, c = np.asarray(target), np.asarray(camera)
    terms = cov.model_terms(G[t, c], w[t, c], np.asarray(sigma, float), model)
    sums = np.zeros((len(X), terms.shape[1]))
    np.add.at(sums, t, terms)
    return cov.covariance_matrices(sums, np.bincount(t, minlength=len(X)), model)


# ---------------------------------------------------------------- chi-square(3)

def chi2_3_cdf(x):
    """CDF of chi-square with 3 degrees of freedom (closed form)."""
    x = np.clip(np.asarray(x, float), 0.0, None)
    from math import erf
    erfv = np.vectorize(erf)
    return erfv(np.sqrt(x / 2)) - np.sqrt(2 * x / np.pi) * np.exp(-x / 2)


def chi2_3_pdf(x):
    x = np.clip(np.asarray(x, float), 0.0, None)
    return np.sqrt(x) * np.exp(-x / 2) / math.sqrt(2 * math.pi)


def chi2_3_quantile(p):
    """Inverse CDF by bisection (p in (0, 1))."""
    lo, hi = 0.0, 1.0
    while chi2_3_cdf(hi) < p:
        hi *= 2
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if chi2_3_cdf(mid) < p else (lo, mid)
    return 0.5 * (lo + hi)


def ks_chi2_3(e):
    """Kolmogorov-Smirnov statistic of the sample e against chi-square(3), and its asymptotic
    p-value (Kolmogorov distribution)."""
    e = np.sort(np.asarray(e, float))
    n = len(e)
    F = chi2_3_cdf(e)
    d = float(max(np.max(np.arange(1, n + 1) / n - F), np.max(F - np.arange(n) / n)))
    t = (math.sqrt(n) + 0.12 + 0.11 / math.sqrt(n)) * d
    p = 2 * sum((-1) ** (j - 1) * math.exp(-2 * j * j * t * t) for j in range(1, 101))
    return d, float(min(max(p, 0.0), 1.0))


def e_statistics(e):
    """Mean, median, quantiles and KS statistic of normalised errors e against chi-square(3)."""
    e = np.asarray(e, float)
    q = [0.5, 0.9, 0.99]
    ks, p = ks_chi2_3(e)
    return {"n": int(len(e)), "mean": float(e.mean()), "median": float(np.median(e)),
            "max": float(e.max()),
            "quantiles": {str(k): float(np.quantile(e, k)) for k in q},
            "chi2_3_quantiles": {str(k): chi2_3_quantile(k) for k in q},
            "ks": ks, "ks_p": p}


# ---------------------------------------------------------------- the analysis

def measured(measurements):
    """The "ok" measurements (list) and, as arrays, their target and camera indices, image points
    uv (n, 2) in pixels and incidence angles (degrees)."""
    ok = [m for m in measurements if m["status"] == "ok"]
    return (ok, np.array([m["target"] for m in ok], np.int64),
            np.array([m["camera"] for m in ok], np.int64),
            np.array([m["uv"] for m in ok], float).reshape(-1, 2),
            np.array([m["incidence_deg"] for m in ok], float))


def analyse(report, P, measurements, reference, mm_per_unit=1000.0, model=None):
    """Noise fit, triangulation, errors and the decision from image measurements.

    ``P`` (C, 3, 4): the cameras as the validator knows them; ``measurements``: one dict per
    plan observation with ``target``, ``camera``, ``incidence_deg``, ``status`` and ``uv``
    (measured, px); ``reference`` (T, 3): the true target positions (world). ``model``: the
    covariance model of the prediction (default the plan's; "bundle" is treated as "ml").
    Returns the result dict (docs/validation.md, "Output")."""
    model = model or report.get("fitness", {}).get("covariance_model", cov.LINEAR)
    model = cov.ML if model not in (cov.LINEAR, cov.ML) else model
    ref = np.asarray(reference, float)
    ok, t_idx, c_idx, uv, inc = measured(measurements)
    if not ok:
        raise ValueError("no target was measured in any image")
    truth, _ = project(P, ref)
    resid = uv - truth[t_idx, c_idx]
    for m, r in zip(ok, resid):
        m["residual"] = [float(r[0]), float(r[1])]
    bins = noise_by_incidence(inc, resid)
    fit = fit_noise_model(bins)
    sig = cov.sigma_incidence(inc, fit["a"], fit["b"], fit["g"])

    Lams = predicted_covariances(P, ref, t_idx, c_idx, sig, model)
    per_target, e, d2, tr = [], [], [], []
    chi2_rep, dof_rep = 0.0, 0
    order = np.argsort(t_idx, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(t_idx[order]) != 0])
    for s0, s1 in zip(starts, np.r_[starts[1:], len(order)]):
        rows = order[s0:s1]
        t = int(t_idx[rows[0]])
        Lam = Lams[t]
        if len(rows) < 2 or not np.all(np.isfinite(Lam)):
            continue
        Pk, uvk, sk = P[c_idx[rows]], uv[rows], sig[rows]
        X_lin = triangulate_linear(Pk, uvk)
        X_ml = triangulate_ml(Pk, uvk, sk, X_lin)
        X = X_lin if model == cov.LINEAR else X_ml
        d = X - ref[t]
        chi2_rep += float(np.sum((reprojection(Pk, X_ml, uvk) / sk[:, None]) ** 2))
        dof_rep += 2 * len(rows) - 3
        e.append(d)
        d2.append(float(d @ d))
        tr.append(float(np.trace(Lam)))
        per_target.append({"target": t, "n_obs": len(rows), "position": ref[t].tolist(),
                           "measured": X.tolist(), "error": float(np.linalg.norm(d)),
                           "error_ml": float(np.linalg.norm(X_ml - ref[t])),
                           "error_linear": float(np.linalg.norm(X_lin - ref[t])),
                           "sigma_predicted": math.sqrt(np.trace(Lam)),
                           "covariance": Lam.tolist()})
    if not per_target:
        raise ValueError("no target was measured in two images or more")
    D = np.array(e)  # e = d^T Lambda^-1 d, the inverses in one batch
    L = Lams[[p["target"] for p in per_target]]
    e = np.einsum("ti,ti->t", D, np.linalg.solve(L, D[:, :, None])[..., 0])
    for p, et in zip(per_target, e):
        p["e"] = float(et)
    rms = math.sqrt(float(np.mean(d2)))
    rms_pred = math.sqrt(float(np.mean(tr)))
    stats = e_statistics(e)
    n_plan = len(measurements)
    status = {}
    for m in measurements:
        status[m["status"]] = status.get(m["status"], 0) + 1
    result = {
        "covariance_model": model,
        "observations": {"planned": n_plan, "measured": len(ok),
                         "missed": n_plan - len(ok), "by_status": status},
        "noise": {"bins": bins, "fit": fit,
                  "residual_rms_px": math.sqrt(float(np.mean(np.sum(resid ** 2, 1)) / 2))},
        "triangulation": {
            "method": "linear" if model == cov.LINEAR else "ml", "n_targets": len(per_target),
            "rms_error": rms, "rms_error_mm": rms * mm_per_unit,
            "worst_error": float(max(t["error"] for t in per_target)),
            "worst_error_mm": float(max(t["error"] for t in per_target)) * mm_per_unit,
            "predicted_rms": rms_pred, "predicted_rms_mm": rms_pred * mm_per_unit,
            "rms_ratio": rms / rms_pred,
            "rms_error_linear_mm": math.sqrt(np.mean([t["error_linear"] ** 2 for t in per_target])) * mm_per_unit,
            "rms_error_ml_mm": math.sqrt(np.mean([t["error_ml"] ** 2 for t in per_target])) * mm_per_unit},
        "normalised_error": stats,
        "variance_factor": {"value": chi2_rep / max(dof_rep, 1), "dof": dof_rep},
        "mm_per_unit": mm_per_unit,
        "targets": per_target,
    }
    result["decision"] = decide(result)
    return result


def max_e_limit(stats):
    """The largest e allowed (``decide``, max_e) for the statistics of ``e_statistics``: the
    chi-square(3) quantile at 1 - OUTLIER_FAMILY_RATE / n times max(1, median e / 2.366)."""
    kappa = max(1.0, stats["median"] / chi2_3_quantile(0.5))
    return kappa * chi2_3_quantile(1.0 - OUTLIER_FAMILY_RATE / stats["n"])


def decide(result):
    """The pass/fail rules (docs/validation.md): every check has a value, its range and a verdict.

    - detected: share of the plan's observations measured >= MIN_DETECTED, not counting the
      "crowded" and "merged" ones (targets too close to another for a disc of the chosen size: a
      limit of the validation, not of the plan);
    - mean_e: mean of e within MEAN_E_RANGE (chi-square(3) mean 3);
    - rms_ratio: measured RMS 3D error / predicted RMS within 1/1.5 .. 1.5;
    - max_e: the largest e below the chi-square(3) quantile 1 - 0.001 / n (a single target off:
      false alarm 0.1 % for the whole set when the prediction is right) times
      max(1, median e / 2.366), the robust scale of e (this check looks for one target that
      disagrees with the others; the overall scale is mean_e's and rms_ratio's business);
    - variance_factor: the reprojection chi-square of the ML-triangulated points over its degrees
      of freedom within 0.5 .. 2 (the images agree with the cameras as the validator knows them:
      catches an intrinsics error that the fitted noise would otherwise absorb).
    """
    o, st = result["observations"], result["normalised_error"]
    checks = {
        "detected": {"value": o["measured"] / max(o["planned"] - o["by_status"].get("crowded", 0)
                                                  - o["by_status"].get("merged", 0), 1),
                     "range": [MIN_DETECTED, 1.0]},
        "mean_e": {"value": st["mean"], "range": list(MEAN_E_RANGE)},
        "rms_ratio": {"value": result["triangulation"]["rms_ratio"], "range": list(RMS_RATIO_RANGE)},
        "max_e": {"value": st["max"], "range": [0.0, max_e_limit(st)]},
        "variance_factor": {"value": result["variance_factor"]["value"],
                            "range": list(VARIANCE_FACTOR_RANGE)},
    }
    for c in checks.values():
        c["pass"] = bool(c["range"][0] <= c["value"] <= c["range"][1])
    return {"pass": all(c["pass"] for c in checks.values()), "checks": checks}
