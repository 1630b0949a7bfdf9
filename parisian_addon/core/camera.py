"""Cameras on the viewing sphere.

Conventions (docs/design.md, "Conventions"):
- angles in degrees; a camera at azimuth a, elevation b sits at
  ``C = c + r (cos b cos a, cos b sin a, sin b)`` and looks at the centre c with world +Z up;
- Blender frame: ``matrix_world`` is camera-to-world, the camera looks down its local -Z, +Y up;
- OpenCV frame for the maths: x right, y down, z forward; ``P = K [R | t]`` maps world points to
  pixels with R, t world-to-camera; the third row of P is a unit vector on its first three entries,
  so the third homogeneous coordinate is the depth along the optical axis;
- pixel coordinates have their origin at the top-left corner of the image (the centre of the first
  pixel is at (0.5, 0.5)), as in COLMAP and NeRF tools: an unshifted principal point is (w/2, h/2).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera built from Blender camera settings.

    lens_mm: focal length; sensor_width_mm / sensor_height_mm: the sensor; sensor_fit:
    'AUTO', 'HORIZONTAL' or 'VERTICAL' (Blender's meaning); width, height: resolution in pixels
    (pixel aspect 1); shift_x, shift_y: Blender's lens shift, in units of the larger image side.
    """

    lens_mm: float = 50.0
    sensor_width_mm: float = 36.0
    sensor_height_mm: float = 24.0
    sensor_fit: str = "AUTO"
    width: int = 1920
    height: int = 1080
    shift_x: float = 0.0
    shift_y: float = 0.0

    def fit(self) -> str:
        """The sensor fit actually used: AUTO resolves to the larger image side."""
        if self.sensor_fit == "AUTO":
            return "HORIZONTAL" if self.width >= self.height else "VERTICAL"
        return self.sensor_fit

    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix in pixels."""
        fit = self.fit()
        if self.sensor_fit == "AUTO":
            sensor_mm = self.sensor_width_mm  # Blender uses the width for AUTO whatever the side
        else:
            sensor_mm = self.sensor_height_mm if fit == "VERTICAL" else self.sensor_width_mm
        view_px = self.width if fit == "HORIZONTAL" else self.height
        f = self.lens_mm / sensor_mm * view_px
        cx = self.width / 2.0 - self.shift_x * view_px
        cy = self.height / 2.0 + self.shift_y * view_px
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def sphere_positions(azimuth_deg, elevation_deg, center, radius) -> np.ndarray:
    """Camera centres (..., 3) on the viewing sphere for arrays of angles in degrees."""
    a = np.radians(np.asarray(azimuth_deg, dtype=float))
    b = np.radians(np.asarray(elevation_deg, dtype=float))
    d = np.stack([np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)], axis=-1)
    return np.asarray(center, dtype=float) + radius * d


def look_at_axes(azimuth_deg, elevation_deg):
    """Right, up and forward unit vectors (..., 3) of cameras on the sphere looking at its centre.

    ``right`` is (-sin a, cos a, 0): the limit of forward x (+Z) as the camera goes to the zenith or
    nadir, so those poses are well defined and continuous in the azimuth.
    """
    a = np.radians(np.asarray(azimuth_deg, dtype=float))
    b = np.radians(np.asarray(elevation_deg, dtype=float))
    forward = -np.stack([np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)], axis=-1)
    right = np.stack([-np.sin(a), np.cos(a), np.zeros_like(a)], axis=-1)
    up = np.cross(right, forward)
    return right, up, forward


def look_at_rotation(location, target):
    """Right, up, forward axes for a camera at ``location`` looking at ``target``, world +Z up."""
    forward = np.asarray(target, float) - np.asarray(location, float)
    forward = forward / np.linalg.norm(forward)
    horizontal = np.hypot(forward[0], forward[1])
    if horizontal < 1e-9:  # straight down or up: keep +Y as the image "up" direction
        right = np.array([1.0, 0.0, 0.0])
    else:
        right = np.array([forward[1], -forward[0], 0.0]) / horizontal
    up = np.cross(right, forward)
    return right, up, forward


def matrix_world(location, right, up, forward) -> np.ndarray:
    """Blender camera-to-world 4x4 (local X right, Y up, -Z forward)."""
    M = np.eye(4)
    M[:3, 0] = right
    M[:3, 1] = up
    M[:3, 2] = -np.asarray(forward)
    M[:3, 3] = location
    return M


def world_to_camera_cv(matrix_world_4x4):
    """OpenCV world-to-camera (R 3x3, t 3) from a Blender camera-to-world matrix."""
    M = np.asarray(matrix_world_4x4, dtype=float)
    rot = M[:3, :3] / np.linalg.norm(M[:3, :3], axis=0)  # drop any object scale
    R_blender_w2c = rot.T
    flip = np.diag([1.0, -1.0, -1.0])  # Blender camera frame -> OpenCV camera frame
    R = flip @ R_blender_w2c
    t = -R @ M[:3, 3]
    return R, t


def projection_matrix(K, matrix_world_4x4) -> np.ndarray:
    """P = K [R | t] (3x4), world to pixels, third row with a unit-norm rotation part."""
    R, t = world_to_camera_cv(matrix_world_4x4)
    P = np.asarray(K, float) @ np.hstack([R, t[:, None]])
    return P / np.linalg.norm(P[2, :3])


@dataclass(frozen=True)
class ViewingSphere:
    """Where cameras may stand: centre (world), radius (scene units), elevation limits (degrees)."""

    center: tuple
    radius: float
    elevation_min_deg: float = 0.0
    elevation_max_deg: float = 80.0

    def positions(self, azimuth_deg, elevation_deg):
        return sphere_positions(azimuth_deg, elevation_deg, self.center, self.radius)

    def cameras(self, azimuth_deg, elevation_deg, K):
        """matrix_world (n,4,4) and P (n,3,4) for flat arrays of angles."""
        az = np.atleast_1d(np.asarray(azimuth_deg, float))
        el = np.atleast_1d(np.asarray(elevation_deg, float))
        C = self.positions(az, el)
        right, up, forward = look_at_axes(az, el)
        Mw = np.stack([matrix_world(C[i], right[i], up[i], forward[i]) for i in range(len(az))])
        P = np.stack([projection_matrix(K, m) for m in Mw])
        return Mw, P


def default_radius(vertices, center, intrinsics: Intrinsics, margin: float = 1.15,
                   elevation_band=(-90.0, 90.0), step_deg: float = 10.0) -> float:
    """The smallest radius at which the object fills the image up to ``margin`` (its projection
    spans at most 1/margin of the image's width and height) from every direction of the band
    (sampled every ``step_deg``), and the cameras stand outside it. For a camera at distance d in
    direction f with image axes (r, u), a point p (relative to the centre) needs
    d >= p.f + margin max(|p.r| / tan_x, |p.u| / tan_y), tan_x and tan_y the half-image tangents;
    the radius is the largest such d over the directions (exact for the vertices, so a flat plate
    gets a closer sphere than its bounding sphere would)."""
    P = np.asarray(vertices, float) - np.asarray(center, float)
    K = intrinsics.K()
    tan_x = intrinsics.width / 2.0 / K[0, 0]
    tan_y = intrinsics.height / 2.0 / K[1, 1]
    lo, hi = elevation_band
    els = np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / step_deg)) + 1))
    azs = np.arange(0.0, 360.0, step_deg)
    A, E = np.meshgrid(azs, els)
    right, up, forward = look_at_axes(A.ravel(), E.ravel())
    f = -forward                                  # from the centre towards the camera
    need = 0.0
    for s in range(0, len(f), 16):
        pf = P @ f[s:s + 16].T
        lateral = np.maximum(np.abs(P @ right[s:s + 16].T) / tan_x, np.abs(P @ up[s:s + 16].T) / tan_y)
        need = max(need, float((pf + margin * lateral).max()))
    bound = float(np.max(np.linalg.norm(P, axis=1)))
    return max(need, 1.05 * bound, 1e-9)


def angles_from_location(location, center):
    """Azimuth, elevation (degrees) and distance of a point seen from the centre."""
    d = np.asarray(location, float) - np.asarray(center, float)
    r = float(np.linalg.norm(d))
    az = float(np.degrees(np.arctan2(d[1], d[0])) % 360.0)
    el = float(np.degrees(np.arcsin(np.clip(d[2] / r, -1.0, 1.0)))) if r > 0 else 0.0
    return az, el, r


def frustum_segments(matrix_world, K, width, height, depth):
    """Line segments drawing camera frustums: (C, 16, 3) end points, pairs (apex, corner) x 4 then
    the 4 edges of the image rectangle, at ``depth`` (scene units) in front of each camera.
    ``matrix_world``: (C, 4, 4) Blender camera-to-world (looking down -Z, +Y up)."""
    u = np.array([0.0, width, width, 0.0])
    v = np.array([0.0, 0.0, height, height])
    x = (u - K[0, 2]) / K[0, 0] * depth
    y = (v - K[1, 2]) / K[1, 1] * depth
    # OpenCV (x right, y down, z forward) -> Blender camera (x right, y up, -z forward)
    corners = np.stack([x, -y, np.full(4, -depth), np.ones(4)], axis=1)
    Mw = np.asarray(matrix_world, float)
    world = np.einsum("cij,kj->cki", Mw, corners)[..., :3]        # (C, 4, 3)
    apex = np.broadcast_to(Mw[:, None, :3, 3], world.shape)
    nxt = np.roll(world, -1, axis=1)
    sides = np.stack([apex, world], axis=2).reshape(len(Mw), 8, 3)
    edges = np.stack([world, nxt], axis=2).reshape(len(Mw), 8, 3)
    return np.concatenate([sides, edges], axis=1)
