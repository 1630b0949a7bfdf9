"""Targets and regions from mesh faces, without Blender.

Targets are face centroids with face normals; above ``max_targets`` faces an area-weighted sample
(without replacement, seeded) is taken. Automatic region tagging is a seeded k-means on the
targets, on a feature that mixes the normal, the position scaled by the object size and where the
target is seen from, so regions are spatially coherent patches of similar orientation; faces then
take the region of their nearest target (``faces_from_targets``).
"""
from __future__ import annotations

import numpy as np

NORMAL_WEIGHT = 1.0
POSITION_WEIGHT = 1.0


def sample_targets(areas, max_targets, seed):
    """Indices (sorted) of the faces used as targets."""
    n = len(areas)
    if n <= max_targets:
        return np.arange(n)
    rng = np.random.default_rng(seed)
    a = np.asarray(areas, float)
    p = a / a.sum() if a.sum() > 0 else None
    # at most as many as faces of non-zero area
    k = min(max_targets, int(np.count_nonzero(a)) if p is not None else max_targets)
    return np.sort(rng.choice(n, k, replace=False, p=p))


def _squared_distances(points, centres):
    """Squared Euclidean distances (P, C) between rows, as |p|^2 - 2 p.c + |c|^2 (clipped at 0):
    no (P, C, k) temporary. The product is an ``einsum`` (numpy's own loop) rather than a BLAS
    call, whose thread pool made a small product with three columns 20 times slower than one
    thread in a plan (the nearest labels of the time)."""
    pc = np.einsum("ik,jk->ij", points, centres)
    pc *= -2.0
    pc += np.einsum("ik,ik->i", points, points)[:, None]
    pc += np.einsum("jk,jk->j", centres, centres)[None, :]
    return np.maximum(pc, 0.0, out=pc)


def _kmeans(feat, w, n_regions, rng, iterations):
    """One weighted k-means run with k-means++ seeding: labels, inertia and centres."""
    F = len(feat)
    # k-means++ seeding
    centres = [feat[rng.choice(F, p=w)]]
    d2 = ((feat - centres[0]) ** 2).sum(1)
    for _ in range(1, n_regions):
        p = w * d2
        p = p / p.sum() if p.sum() > 0 else w
        centres.append(feat[rng.choice(F, p=p)])
        np.minimum(d2, ((feat - centres[-1]) ** 2).sum(1), out=d2)
    centres = np.array(centres)
    labels = np.zeros(F, np.int64)
    for it in range(iterations):
        d2 = _squared_distances(feat, centres)
        new = d2.argmin(1)
        for r in range(n_regions):  # an empty cluster takes the face farthest from its centre
            if not np.any(new == r):
                far = np.argmax(d2[np.arange(F), new] * (np.bincount(new, minlength=n_regions)[new] > 1))
                new[far] = r
        if it > 0 and np.array_equal(new, labels):
            break
        labels = new
        for r in range(n_regions):
            m = labels == r
            centres[r] = (feat[m] * w[m, None]).sum(0) / max(w[m].sum(), 1e-300)
    inertia = float((w * ((feat - centres[labels]) ** 2).sum(1)).sum())
    return labels, inertia, centres


def visibility_features(visible, n_azimuth, n_elevation, block=3):
    """Where each target is seen from, as a unit vector per target (T, k): the database's
    visibility (D, T) over the azimuth x elevation grid (azimuth fastest) summed over blocks of
    ``block`` x ``block`` directions; zero for a target no direction sees."""
    v = np.asarray(visible, np.float32).reshape(n_elevation, n_azimuth, -1)
    ne, na = -(-n_elevation // block), -(-n_azimuth // block)
    pad = np.zeros((ne * block, na * block, v.shape[2]), np.float32)
    pad[:n_elevation, :n_azimuth] = v
    f = pad.reshape(ne, block, na, block, -1).sum(axis=(1, 3)).reshape(ne * na, -1).T
    norm = np.linalg.norm(f, axis=1, keepdims=True)
    return f / np.where(norm > 0, norm, 1.0)


def tag_targets(X, normals, weights, n_regions, seed, view=None, view_weight=0.0,
                iterations=50, restarts=5):
    """Region index (T,) of target points in 0..R-1, every region non-empty, deterministic for a
    seed: the best of ``restarts`` seeded k-means runs (lowest weighted inertia) on the normal,
    the position scaled by the object size and the optional visibility features ``view``
    (T, k) weighted by ``view_weight`` (so that a region groups targets seen from the same
    directions); region 0 is the largest by weight, then decreasing."""
    X = np.asarray(X, float)
    size = float(np.linalg.norm(X.max(0) - X.min(0))) or 1.0
    parts = [NORMAL_WEIGHT * np.asarray(normals, float), POSITION_WEIGHT * (X - X.mean(0)) / size * 2.0]
    if view is not None and view_weight > 0:
        parts.append(view_weight * np.asarray(view, float))
    feat = np.hstack(parts)
    w = np.asarray(weights, float)
    w = w / w.sum() if w.sum() > 0 else np.full(len(X), 1.0 / len(X))
    rng = np.random.default_rng(seed)
    best, best_inertia = None, np.inf
    for _ in range(restarts):
        labels, inertia, _ = _kmeans(feat, w, n_regions, rng, iterations)
        if inertia < best_inertia - 1e-12:
            best, best_inertia = labels, inertia
    size_per = np.bincount(best, weights=w, minlength=n_regions)
    rank = np.empty(n_regions, np.int64)
    rank[np.argsort(-size_per, kind="stable")] = np.arange(n_regions)
    return rank[best]


def _morton_order(points, bits=10):
    """Indices that visit the points (P, 3) along a Z-order curve over a 2^bits grid of their
    bounding box, so that consecutive points are close together."""
    lo, span = points.min(axis=0), np.ptp(points, axis=0)
    cell = np.minimum((2 ** bits * (points - lo) / np.where(span > 0, span, 1.0)).astype(np.int64),
                      2 ** bits - 1)
    code = np.zeros(len(points), np.int64)
    for b in range(bits):
        for axis in range(3):
            code |= ((cell[:, axis] >> b) & 1) << (3 * b + axis)
    return np.argsort(code, kind="stable")


def nearest_labels(points, ref_points, ref_labels, chunk=256):
    """The label of the nearest reference point (Euclidean, ties to the first) for every point
    (P,) of 3-D points; finite references; non-finite point coordinates count as 0. Exact,
    searched among few references: the points
    are taken along a Z-order curve (``_morton_order``), ``chunk`` at a time, and a reference
    whose distance to the chunk's bounding box exceeds another reference's farthest distance to
    it cannot be nearest to any of its points, so it is skipped."""
    R = np.asarray(ref_points, float)
    P = np.nan_to_num(np.asarray(points, float), nan=0.0, posinf=0.0, neginf=0.0)
    labels = np.asarray(ref_labels)
    out = np.empty(len(P), labels.dtype)
    if not len(P):
        return out
    order = _morton_order(P)
    for s in range(0, len(P), chunk):
        rows = order[s:s + chunk]
        q = P[rows]
        box_lo, box_hi = q.min(axis=0), q.max(axis=0)
        near = np.square(np.maximum(np.maximum(box_lo - R, R - box_hi), 0.0)).sum(axis=1)
        far = np.square(np.maximum(np.abs(R - box_lo), np.abs(R - box_hi))).sum(axis=1)
        cand = np.nonzero(near <= far.min() * (1.0 + 1e-9))[0]
        Rc = R[cand]
        d2 = np.square(q[:, 0, None] - Rc[None, :, 0])
        for axis in (1, 2):
            d2 += np.square(q[:, axis, None] - Rc[None, :, axis])
        out[rows] = labels[cand[np.argmin(d2, axis=1)]]
    return out


def faces_from_targets(face_centroids, target_faces, target_positions, target_region):
    """Region of every face (F,) from its targets' regions: a face that carries targets takes the
    region of its first target, the others that of the nearest target (by position)."""
    out = np.full(len(face_centroids), -1, np.int64)
    tf = np.asarray(target_faces, np.int64)
    out[tf[::-1]] = np.asarray(target_region)[::-1]
    missing = out < 0
    if missing.any():
        out[missing] = nearest_labels(np.asarray(face_centroids)[missing], target_positions,
                                      target_region)
    return out


def sample_surface(vertices, polygons, areas, usable, count, seed):
    """``count`` points spread over the usable faces by area (stratified: each face gets its
    share, the remainders drawn by area), uniformly inside each face (fan triangles, seeded).
    Returns (face index (count,), points (count, 3)), sorted by face."""
    rng = np.random.default_rng(seed)
    a = np.where(usable, np.asarray(areas, float), 0.0)
    share = a / a.sum() * count
    per_face = np.floor(share).astype(np.int64)
    rest = count - int(per_face.sum())
    if rest > 0:
        frac = share - per_face
        per_face[rng.choice(len(a), rest, replace=False, p=frac / frac.sum())] += 1
    faces = np.repeat(np.arange(len(a)), per_face)
    V = np.asarray(vertices, float)
    points = np.empty((len(faces), 3))
    for i, f in enumerate(faces):
        poly = V[polygons[f]]
        tri = np.stack([np.repeat(poly[:1], len(poly) - 2, 0), poly[1:-1], poly[2:]], axis=1)
        ta = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        t = tri[rng.choice(len(tri), p=ta / ta.sum()) if ta.sum() > 0 else 0]
        r1, r2 = rng.random(2)
        q = np.sqrt(r1)
        points[i] = (1 - q) * t[0] + q * (1 - r2) * t[1] + q * r2 * t[2]
    return faces, points


def compact_regions(face_region):
    """Relabel arbitrary (hand-painted) region values to 0..R-1; returns labels and the values."""
    values, labels = np.unique(np.asarray(face_region), return_inverse=True)
    return labels.astype(np.int64), values
