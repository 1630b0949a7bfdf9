"""Which targets each camera position observes (docs/design.md).

An observation of target X (normal n) by a camera at C exists when X is in front of the camera and
projects inside the image, the incidence angle between n and C - X is below the limit, and the
segment from X (offset slightly along n) to C is not blocked by the mesh (hits on the target's own
face are ignored: a non-planar face can rise above its centroid). Back-facing and
over-incidence pairs are culled in numpy before any ray is cast; so are the rays that leave a
target on a supporting plane of the blocking geometry (``free_sides``), which nothing can block,
and, on a closed object, those that leave the other side of such a target, which the object
blocks (``observe``); the others are cast by a ``RayBlocked`` callable (Blender's BVH tree in the
add-on, a numpy brute force in tests).
"""
from __future__ import annotations

import dataclasses

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import camera as cam
from . import covariance as cov
from . import optics as opt
from .tables import table

# blocked(origins (n,3), unit directions (n,3), distances (n,), own_faces (n,) or None) -> bool (n,):
# True when the segment hits the mesh, hits on each ray's own face ignored
RayBlocked = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class DirectionGrid:
    """A regular azimuth x elevation grid of camera positions (degrees), the database's index."""

    step_deg: float
    elevation_min_deg: float
    elevation_max_deg: float

    @property
    def n_azimuth(self) -> int:
        return max(1, int(round(360.0 / self.step_deg)))

    @property
    def n_elevation(self) -> int:
        span = self.elevation_max_deg - self.elevation_min_deg
        return max(1, int(round(span / self.step_deg)) + 1)

    def angles(self):
        """Azimuth and elevation (D,) of every grid direction, azimuth fastest."""
        az = np.arange(self.n_azimuth) * (360.0 / self.n_azimuth)
        if self.n_elevation == 1:
            el = np.array([self.elevation_min_deg])
        else:
            el = np.linspace(self.elevation_min_deg, self.elevation_max_deg, self.n_elevation)
        A, E = np.meshgrid(az, el)
        return A.ravel(), E.ravel()

    def nearest(self, azimuth_deg, elevation_deg):
        """Index of the nearest grid direction for arrays of angles (azimuth wraps)."""
        ia = np.rint(np.mod(azimuth_deg, 360.0) * (self.n_azimuth / 360.0)).astype(np.int64)
        ia %= self.n_azimuth
        if self.n_elevation == 1:
            ie = np.zeros_like(ia)
        else:
            de = (self.elevation_max_deg - self.elevation_min_deg) / (self.n_elevation - 1)
            ie = np.rint((np.asarray(elevation_deg) - self.elevation_min_deg) / de).astype(np.int64)
            ie = np.clip(ie, 0, self.n_elevation - 1)
        return ie * self.n_azimuth + ia


def view_geometry(P, C, X, n, width, height, two_sided=False):
    """Which targets X (T,3) project inside the image, in front of cameras P (C,3,4) at centres
    C (C,3), and their incidence angles (degrees); with ``two_sided`` a face's back counts as
    well (the incidence angle is then measured to the surface line: 0..90 degrees on either
    side). Returns (in_image (T, C) bool, incidence_deg (T, C))."""
    Xh = np.concatenate([X, np.ones((len(X), 1))], axis=1)
    proj = np.einsum("cij,tj->tci", P, Xh)
    depth = proj[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = proj[..., 0] / depth
        v = proj[..., 1] / depth
    to_cam = C[None, :, :] - X[:, None, :]
    dist = np.linalg.norm(to_cam, axis=-1)
    cos_inc = np.einsum("tcj,tj->tc", to_cam, n) / np.maximum(dist, 1e-300)
    if two_sided:
        cos_inc = np.abs(cos_inc)
    incidence = np.degrees(np.arccos(np.clip(cos_inc, -1.0, 1.0)))
    in_image = (depth > 0) & (u >= 0) & (u <= width) & (v >= 0) & (v <= height)
    return in_image, incidence


def candidate_pairs(P, C, X, n, width, height, max_incidence_deg, two_sided=False):
    """Geometric tests without occlusion (``view_geometry`` within the incidence limit).

    Returns (mask (T, C) bool, incidence_deg (T, C)).
    """
    in_image, incidence = view_geometry(P, C, X, n, width, height, two_sided)
    return in_image & (incidence < max_incidence_deg), incidence


def free_sides(X, n, vertices, tolerance, chunk=256, sample=4096):
    """Where no ray can be blocked: (T, 2) bool, column 0 for rays leaving target X (T, 3) on
    the side of its normal n (T, 3), column 1 on the other side, True when every blocking vertex
    (``vertices`` (V, 3): the object's and the occluders') lies behind the plane through X on that
    side, within ``tolerance`` (scene units). Such a plane supports all the geometry, so a
    segment whose two ends are more than ``tolerance`` in front of it meets nothing (``observe``:
    from ``offset`` over the surface to a camera at least that high). A spread ``sample`` of the
    vertices goes first, then every vertex for the targets still free on a side; ``chunk``
    vertices at a time."""
    X, n = np.asarray(X, float), np.asarray(n, float)
    V = np.asarray(vertices, float)
    V = V[np.isfinite(V).all(axis=1)]
    free = np.zeros((len(X), 2), bool)
    if not len(V) or not len(X):
        return free
    origin = V.mean(axis=0)
    N = np.ascontiguousarray(n.T)                          # (3, T)
    height = ((X - origin) * n).sum(axis=1)                # n.(X - origin)
    above = np.full(len(X), -np.inf)                       # max over v of n.(v - X)
    below = np.full(len(X), np.inf)                        # min over v of n.(v - X)
    for rows in (V[::max(1, len(V) // sample)], V):
        for s in range(0, len(rows), chunk):
            live = np.nonzero((above <= tolerance) | (below >= -tolerance))[0]
            if not len(live):
                return free
            h = (rows[s:s + chunk] - origin) @ N[:, live] - height[None, live]
            above[live] = np.maximum(above[live], h.max(axis=0))
            below[live] = np.minimum(below[live], h.min(axis=0))
    free[:, 0] = above <= tolerance
    free[:, 1] = below >= -tolerance
    return free


def observe(P, C, X, n, width, height, max_incidence_deg, blocked: RayBlocked, offset,
            target_faces=None, two_sided=False, candidates=None, free=None, enclosure=None):
    """Exact observations of targets X (T,3) with normals n by cameras P/C, occlusion included.

    ``offset``: how far from the surface, on the camera's side, the ray starts (scene units);
    ``target_faces``: the face of each target, whose hits are ignored; ``two_sided``: see
    ``candidate_pairs``, whose result may be passed as ``candidates``; ``free``: ``free_sides``
    of the targets (computed with a tolerance below ``offset``, by more than the ray caster's
    rounding), whose rays are not cast when the camera is more than ``offset`` over the
    surface; ``enclosure``: (centre, radius) of a ball around the object when its faces form a
    closed surface (``geometry.is_closed_mod2``): a ray leaving a target on the side opposite a
    free one starts inside the object (from there one crossing, its own face, reaches the empty
    half space), so by parity it crosses the surface again before reaching a camera outside the
    ball: it is blocked, and not cast either. That assumes no other face within ``offset``
    behind the target's (a wall thinner than that).
    Returns (mask (T, C) bool, incidence_deg (T, C)); also the number of rays cast.
    """
    if candidates is None:
        candidates = candidate_pairs(P, C, X, n, width, height, max_incidence_deg, two_sided)
    mask, incidence = candidates[0].copy(), candidates[1]
    ti, ci = np.nonzero(mask)
    over = np.einsum("kj,kj->k", C[ci] - X[ti], n[ti])   # the camera's height over the plane
    side = np.sign(over)
    if free is not None and len(ti):
        # the segment runs from ``offset`` to the camera's height: both beyond the tolerance
        column = np.where(side > 0, 0, 1)
        clear = np.abs(over) > offset
        cast = ~(free[ti, column] & clear)
        if enclosure is not None:
            centre, radius = enclosure
            inside = free[ti, 1 - column] & ~free[ti, column] & clear & (
                np.linalg.norm(C[ci] - np.asarray(centre, float), axis=1) > radius)
            mask[ti[inside], ci[inside]] = False
            cast &= ~inside
        ti, ci, side = ti[cast], ci[cast], side[cast]
    if len(ti):
        origins = X[ti] + (offset * side)[:, None] * n[ti]
        seg = C[ci] - origins
        dist = np.linalg.norm(seg, axis=1)
        own = None if target_faces is None else np.asarray(target_faces)[ti]
        hit = np.asarray(blocked(origins, seg / dist[:, None], dist, own), dtype=bool)
        mask[ti[hit], ci[hit]] = False
    return mask, incidence, len(ti)


@dataclass
class VisibilityDatabase:
    """Observations of every target from every grid direction, plus the criterion's terms.

    visible: (D, T) bool; incidence_deg: (D, T) float32; terms: (D, T, k) float32 model terms
    (zero where not visible) divided by ``term_scale``; rays: rays cast to build it.
    """

    grid: DirectionGrid
    visible: np.ndarray
    incidence_deg: np.ndarray
    terms: np.ndarray
    term_scale: float
    model: str
    rays: int
    build_s: float
    n_unoccluded: np.ndarray = None   # (T,) directions passing view and incidence, unoccluded
    n_in_view: np.ndarray = None      # (T,) directions that see it in the image at any incidence
    free_sides: np.ndarray = None     # (T, 2) the ``free_sides`` whose rays were not cast, or None
    enclosure: tuple = None           # ``observe``'s, or None
    n_pinhole: np.ndarray = None      # (T,) directions observing it before the lens tests, or
    #                                   None without an active lens (``optics.apply``)
    n_fine: np.ndarray = None         # (T,) ... of them within the image-scale limit

    def columns(self, keep):
        """The database of the targets ``keep`` (indices) only, in that order."""
        pick = lambda a, axis: None if a is None else np.take(a, keep, axis=axis)
        return dataclasses.replace(
            self, visible=self.visible[:, keep], incidence_deg=self.incidence_deg[:, keep],
            terms=self.terms[:, keep], n_unoccluded=pick(self.n_unoccluded, 0),
            n_in_view=pick(self.n_in_view, 0), free_sides=pick(self.free_sides, 0),
            n_pinhole=pick(self.n_pinhole, 0), n_fine=pick(self.n_fine, 0))


def build_database_steps(grid: DirectionGrid, sphere: cam.ViewingSphere, intr: cam.Intrinsics, X,
                         n, max_incidence_deg, blocked: RayBlocked, offset, model=cov.LINEAR,
                         noise=None, sigma_scale=1.0, pairs_per_step=25000, target_faces=None,
                         two_sided=False, free=None, enclosure=None, optics=None):
    """Build the database a few directions at a time (about ``pairs_per_step`` point-camera pairs,
    some tens of milliseconds): yields the fraction done, returns the ``VisibilityDatabase`` (so a
    UI timer can drive it; ``build_database`` runs it through). Also counts, per target, the
    directions that pass the geometric tests before occlusion (``n_unoccluded``) and those that
    see it in the image at any incidence (``n_in_view``), for the feasibility step. ``free``,
    ``enclosure``: see ``observe``; ``optics``: an active ``optics.Optics`` keeps only the sharp
    and fine enough observations (the directions that observe a target before its tests are
    counted in ``n_pinhole``, those passing the image-scale limit in ``n_fine``)."""
    import time

    t0 = time.perf_counter()
    noise = noise or cov.PAPER_NOISE
    X = np.asarray(X, float)
    n = np.asarray(n, float)
    az, el = grid.angles()
    K = intr.K()
    _, P = sphere.cameras(az, el, K)
    C = sphere.positions(az, el)
    D, T = len(az), len(X)
    scale = K[0, 0] ** 2
    k = 12 if model == cov.LINEAR else 6
    visible = table((D, T), bool)
    incidence = table((D, T), np.float32)
    terms = table((D, T, k), np.float32)
    rays = 0
    n_unoccluded = np.zeros(T, np.int64)
    n_in_view = np.zeros(T, np.int64)
    lens = optics is not None and optics.active
    n_pinhole = np.zeros(T, np.int64) if lens else None
    n_fine = np.zeros(T, np.int64) if lens else None
    chunk = max(1, pairs_per_step // max(T, 1))
    for s in range(0, D, chunk):
        sl = slice(s, min(D, s + chunk))
        in_image, inc = view_geometry(P[sl], C[sl], X, n, intr.width, intr.height, two_sided)
        geometric = in_image & (inc < max_incidence_deg)
        mask, inc, nr = observe(P[sl], C[sl], X, n, intr.width, intr.height, max_incidence_deg,
                                blocked, offset, target_faces, two_sided, (geometric, inc), free,
                                enclosure)
        n_unoccluded += geometric.sum(axis=1)
        n_in_view += in_image.sum(axis=1)
        rays += nr
        if lens:
            kept = opt.apply(optics, P[sl], X, n, mask, K[0, 0])
            n_pinhole += mask.sum(axis=1)
            n_fine += (mask & kept.fine).sum(axis=1)
            mask = kept.mask
        visible[sl] = mask.T
        incidence[sl] = inc.T
        G, w = cov.observation_terms(P[sl], X)
        sigma = cov.sigma_incidence(np.where(mask, inc, 0.0), scale=sigma_scale, **noise)
        t = cov.model_terms(G / scale, w, sigma, model)  # Lambda from these terms is scale x true
        t[~mask] = 0.0
        terms[sl] = np.transpose(t, (1, 0, 2))
        yield sl.stop / D
    return VisibilityDatabase(grid, visible, incidence, terms, scale, model, rays,
                              time.perf_counter() - t0, n_unoccluded, n_in_view, free,
                              enclosure, n_pinhole, n_fine)


def run_steps(steps):
    """Drive a step generator to its end and return its value."""
    while True:
        try:
            next(steps)
        except StopIteration as stop:
            return stop.value


def build_database(*args, **kwargs) -> VisibilityDatabase:
    """``build_database_steps`` run to completion."""
    return run_steps(build_database_steps(*args, **kwargs))


class BruteForceRayCaster:
    """Möller-Trumbore against every triangle, in numpy: an independent check of the BVH.
    ``triangle_faces``: the polygon of each triangle (for ignoring a ray's own face)."""

    def __init__(self, vertices, triangles, triangle_faces=None, eps=1e-12):
        self.triangle_faces = None if triangle_faces is None else np.asarray(triangle_faces)
        tri = np.asarray(vertices, float)[np.asarray(triangles)]
        self.v0 = tri[:, 0]
        self.e1 = tri[:, 1] - tri[:, 0]
        self.e2 = tri[:, 2] - tri[:, 0]
        self.eps = eps

    def __call__(self, origins, directions, distances, own_faces=None, chunk=2048):
        out = np.zeros(len(origins), bool)
        for s in range(0, len(origins), chunk):
            o = origins[s:s + chunk, None, :]
            d = directions[s:s + chunk, None, :]
            pvec = np.cross(d, self.e2[None])
            det = np.einsum("rtj,tj->rt", pvec, self.e1)
            ok = np.abs(det) > self.eps
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            tvec = o - self.v0[None]
            u = np.einsum("rtj,rtj->rt", tvec, pvec) * inv
            qvec = np.cross(tvec, self.e1[None])
            v = np.einsum("rtj,rtj->rt", d, qvec) * inv
            t = np.einsum("tj,rtj->rt", self.e2, qvec) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < distances[s:s + chunk, None])
            if own_faces is not None and self.triangle_faces is not None:
                hit &= self.triangle_faces[None, :] != np.asarray(own_faces)[s:s + chunk, None]
            out[s:s + chunk] = hit.any(axis=1)
        return out


def triangulate(faces):
    """Fan-triangulate polygons (list of vertex index lists) -> (F, 3) and the source face ids."""
    tris, src = [], []
    for fi, f in enumerate(faces):
        for j in range(1, len(f) - 1):
            tris.append((f[0], f[j], f[j + 1]))
            src.append(fi)
    return np.array(tris, dtype=np.int64).reshape(-1, 3), np.array(src, dtype=np.int64)
