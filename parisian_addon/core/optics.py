"""Real lenses: depth of field and image scale (docs/design.md, "Lenses").

Conventions:
- the camera's focal length in pixels ``f_px`` (K[0, 0]) is the principal distance of the
  projection (what a calibration gives and what Blender's lens setting makes); the aperture is
  a disc of diameter ``aperture = lens_mm / f_number`` (millimetres, then scene units), Blender's
  (Cycles') convention;
- a shot focuses on a plane at distance ``s`` along its optical axis; a point at depth ``d``
  (along the axis, scene units) is imaged as a blur disc of diameter
  ``blur_px = f_px * aperture * |d - s| / (d * s)`` pixels (thin lens; rays from every point
  of the aperture through the point meet the image where the focal plane's point does, shifted
  by the lens point times ``1/s - 1/d``);
- the sharp zone (``blur_px <= coc_px``) is ``1/d`` within ``1/s +- coc_px / (f_px * aperture)``,
  i.e. ``near = s H / (H + s)``, ``far = s H / (H - s)`` (infinite for ``s >= H``) with the
  hyperfocal distance ``H = f_px * aperture / coc_px`` (= f^2 / (N c) on the sensor);
- the image scale of an observation is the footprint of one pixel on the surface, along its
  longest direction (``pixel_footprint``: 1 / the smallest singular value of the surface-to-image
  Jacobian), in scene units per pixel; incidence and the off-axis stretch are included.

Pinhole (``f_number`` 0) keeps every target sharp; ``gsd_max_mm`` 0 sets no image-scale limit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FOCUS_MODES = ("auto", "centre", "distance")


@dataclass(frozen=True)
class Optics:
    """The lens of every shot of a plan.

    f_number: 0 for a pinhole (everything sharp); coc_px: acceptable blur circle (pixels);
    focus: "auto" (each shot focuses where it keeps the most of its targets sharp), "centre"
    (on the plane through the viewing sphere's centre) or "distance" (``focus_distance``, scene
    units); gsd_max_mm: the largest pixel footprint an observation may have (mm; 0: no limit);
    lens_mm: focal length; mm_per_unit: the scene's unit; centre: the viewing sphere's centre."""

    f_number: float = 0.0
    coc_px: float = 2.0
    focus: str = "auto"
    focus_distance: float = 0.0
    gsd_max_mm: float = 0.0
    lens_mm: float = 50.0
    mm_per_unit: float = 1000.0
    centre: tuple = (0.0, 0.0, 0.0)

    @property
    def has_depth_of_field(self):
        return self.f_number > 0

    @property
    def active(self):
        """Whether the lens changes which observations count."""
        return self.has_depth_of_field or self.gsd_max_mm > 0

    @property
    def aperture(self):
        """Aperture diameter in scene units (inf-free: 0 for a pinhole)."""
        if not self.has_depth_of_field:
            return 0.0
        return self.lens_mm / self.f_number / self.mm_per_unit


def depths(P, X):
    """Depth along the optical axis (T, C) of points X (T, 3) in cameras P (C, 3, 4) whose third
    row has a unit-norm rotation part (``camera.projection_matrix``)."""
    Xh = np.concatenate([np.asarray(X, float), np.ones((len(X), 1))], axis=1)
    return Xh @ np.asarray(P, float)[:, 2, :].T


def blur_px(depth, focus, f_px, aperture):
    """Blur disc diameter (pixels) of points at ``depth`` for shots focused at ``focus``
    (broadcasting; scene units; ``aperture`` the aperture diameter)."""
    d = np.maximum(np.asarray(depth, float), 1e-300)
    s = np.asarray(focus, float)
    return f_px * aperture * np.abs(d - s) / (d * s)


def hyperfocal(f_px, aperture, coc_px):
    """Focus distance beyond which everything to infinity is sharp (scene units)."""
    return f_px * aperture / coc_px


def dof_limits(focus, f_px, aperture, coc_px):
    """Near and far limits of the sharp zone (scene units) for shots focused at ``focus``;
    far is inf at or beyond the hyperfocal distance."""
    s = np.asarray(focus, float)
    if aperture <= 0:
        return np.zeros_like(s), np.full_like(s, np.inf)
    k = coc_px / (f_px * aperture)                 # half-width of the sharp zone in 1/depth
    near = 1.0 / (1.0 / s + k)
    inv_far = 1.0 / s - k
    with np.errstate(divide="ignore"):
        far = np.where(inv_far > 0, 1.0 / np.where(inv_far > 0, inv_far, 1.0), np.inf)
    return near, far


def auto_focus(depth, usable, f_px, aperture, coc_px, fallback):
    """The focus distance (C,) at which each shot keeps the most of its ``usable`` (T, C)
    targets sharp: a target at depth d is sharp for 1/s in [1/d - k, 1/d + k] (k =
    coc_px / (f_px aperture)), so the best 1/s is where most of these intervals overlap (a sweep
    over their sorted ends). Among the best, the middle of the first overlap met from far
    focus to near (the deepest); a shot without usable targets gets ``fallback`` (C,)."""
    depth = np.asarray(depth, float)
    usable = np.asarray(usable, bool)
    T, C = depth.shape
    fallback = np.broadcast_to(np.asarray(fallback, float), (C,)).copy()
    if aperture <= 0 or T == 0:
        return fallback
    k = coc_px / (f_px * aperture)
    inv = 1.0 / np.maximum(depth, 1e-300)
    lo = np.maximum(inv - k, 0.0)                  # focus beyond infinity is not possible
    hi = inv + k
    big = np.inf
    # events: (position, +1 opening / -1 closing); closings sort after openings at one position
    # so that touching intervals overlap (blur == coc is sharp)
    pos = np.concatenate([np.where(usable, lo, big), np.where(usable, hi, big)], axis=0)
    step = np.concatenate([np.ones((T, C)), -np.ones((T, C))], axis=0)
    order = np.lexsort((-step, pos), axis=0)
    pos_s = np.take_along_axis(pos, order, axis=0)
    step_s = np.take_along_axis(step, order, axis=0)
    count = np.cumsum(step_s, axis=0)              # overlap just after each event
    count[~np.isfinite(pos_s)] = -1
    best = np.argmax(count, axis=0)                # first event reaching the maximum
    start = pos_s[best, np.arange(C)]
    nxt = pos_s[np.minimum(best + 1, 2 * T - 1), np.arange(C)]
    inv_s = 0.5 * (start + nxt)
    ok = usable.any(axis=0) & (inv_s > 0)
    out = fallback
    out[ok] = 1.0 / inv_s[ok]
    return out


def pixel_footprint(P, X, n):
    """Footprint of one pixel on the surface (T, C), scene units per pixel: the inverse of the
    smallest singular value of the Jacobian from the surface plane (normal n (T, 3)) at X (T, 3)
    to the image of camera P (C, 3, 4) (third row unit-norm, as ``depths``); inf behind it."""
    X, n = np.asarray(X, float), np.asarray(n, float)
    P = np.asarray(P, float)
    # a tangent basis of each target's plane
    helper = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    Xh = np.concatenate([X, np.ones((len(X), 1))], axis=1)
    x = np.einsum("cij,tj->tci", P, Xh)                     # (T, C, 3)
    w = x[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = x[..., :2] / w[..., None]
        # d(u, v)/dX = (P_row - (u, v) P_3) / w  (T, C, 2, 3)
        dX = (P[None, :, :2, :3] - uv[..., None] * P[None, :, None, 2, :3]) / w[..., None, None]
    J = np.stack([np.einsum("tcij,tj->tci", dX, t1), np.einsum("tcij,tj->tci", dX, t2)], axis=-1)
    # smallest singular value of the 2x2 J from its closed form
    a, b, c, d = J[..., 0, 0], J[..., 0, 1], J[..., 1, 0], J[..., 1, 1]
    s1 = a * a + b * b + c * c + d * d
    det = np.abs(a * d - b * c)
    smin = np.sqrt(np.maximum(0.5 * (s1 - np.sqrt(np.maximum(s1 * s1 - 4 * det * det, 0.0))), 0.0))
    with np.errstate(divide="ignore"):
        out = np.where((w > 0) & (smin > 0), 1.0 / np.where(smin > 0, smin, 1.0), np.inf)
    return out


@dataclass
class LensResult:
    """What ``apply`` decided: ``mask`` (T, C) the observations kept, ``focus`` (C,) the focus
    distance of each shot (scene units; nan for a pinhole), ``blur_px`` and ``gsd_mm`` (T, C) of
    every pair (blur 0 for a pinhole), ``sharp`` and ``fine`` (T, C) the two tests alone,
    ``observed`` (T, C) the observations before them (what a pinhole would have)."""

    mask: np.ndarray
    focus: np.ndarray
    blur_px: np.ndarray
    gsd_mm: np.ndarray
    sharp: np.ndarray
    fine: np.ndarray
    observed: np.ndarray


def apply(optics: Optics, P, X, n, mask, f_px):
    """The observations ``mask`` (T, C) of cameras P (C, 3, 4) that are sharp and fine enough.
    Auto focus chooses each shot's focus among the targets that pass the image-scale limit."""
    mask = np.asarray(mask, bool)
    T, C = mask.shape
    gsd_mm = pixel_footprint(P, X, n) * optics.mm_per_unit
    fine = gsd_mm <= optics.gsd_max_mm if optics.gsd_max_mm > 0 else np.ones_like(mask)
    depth = depths(P, X)
    if not optics.has_depth_of_field:
        return LensResult(mask & fine, np.full(C, np.nan), np.zeros((T, C)), gsd_mm,
                          np.ones_like(mask), fine, mask)
    centre = depths(P, np.asarray(optics.centre, float)[None])[0]
    if optics.focus == "distance":
        focus = np.full(C, float(optics.focus_distance))
    elif optics.focus == "centre":
        focus = centre
    else:
        focus = auto_focus(depth, mask & fine, f_px, optics.aperture, optics.coc_px, centre)
    blur = blur_px(depth, focus[None, :], f_px, optics.aperture)
    sharp = blur <= optics.coc_px * (1 + 1e-9)
    return LensResult(mask & fine & sharp, focus, blur, gsd_mm, sharp, fine, mask)
