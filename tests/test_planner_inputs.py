"""Inputs of a plan checked against independent computations: the image-bounds test in portrait
and landscape, camera entries given by angles, unique targets."""
import numpy as np
import pytest

from parisian_addon.core import camera as cam
from parisian_addon.core import regions, visibility
from parisian_addon.core.planner import cameras_from_entries


@pytest.mark.parametrize("width,height", [(1080, 1920), (1920, 1080)])
def test_targets_outside_the_image_are_not_observed(width, height):
    intr = cam.Intrinsics(50.0, 36.0, 24.0, "AUTO", width, height)
    K = intr.K()
    sphere = cam.ViewingSphere((0.0, 0.0, 0.0), 10.0)
    Mw, P = sphere.cameras([30.0], [20.0], K)
    C = Mw[0, :3, 3]
    R = Mw[0, :3, :3] @ np.diag([1.0, -1.0, -1.0])      # OpenCV camera axes in world space
    # pixels inside, beyond each edge, and between the two sides' lengths on either axis (inside
    # only along the longer side: a test of v against the width would get them wrong)
    mid = 0.5 * (width + height)
    pix = [(10, 10), (width - 10, height - 10), (width / 2, height / 2),
           (width + 40, height / 2), (width / 2, height + 40), (-40, height / 2),
           (width / 2, -40), (mid, 10), (10, mid)]
    inside = [True, True, True, False, False, False, False, width > height, height > width]
    rays = np.array([np.linalg.solve(K, [u, v, 1.0]) for u, v in pix])
    X = C + 6.0 * (R @ rays.T).T                          # 6 units in front of the camera
    n = -(R @ rays.T).T
    n /= np.linalg.norm(n, axis=1, keepdims=True)          # facing the camera: incidence 0
    mask, inc = visibility.candidate_pairs(P, Mw[:, :3, 3], X, n, width, height, 65.0)
    assert mask[:, 0].tolist() == inside
    np.testing.assert_allclose(inc[:, 0], 0.0, atol=1e-4)


def test_camera_entries_by_angles_stand_where_the_angles_say():
    class Problem:  # what cameras_from_entries reads
        sphere = cam.ViewingSphere((0.5, -0.2, 1.0), 4.0)
        intrinsics = cam.Intrinsics(35.0, 36.0, 24.0, "AUTO", 800, 600)

    entries = [{"azimuth_deg": 30.0, "elevation_deg": 10.0},
               {"azimuth_deg": 250.0, "elevation_deg": 55.0, "name": "mine", "subnetwork": 2}]
    out = cameras_from_entries(Problem, entries)
    for e, c in zip(entries, out):
        a, b = np.radians(e["azimuth_deg"]), np.radians(e["elevation_deg"])
        expected = np.array([0.5, -0.2, 1.0]) + 4.0 * np.array(
            [np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)])
        np.testing.assert_allclose(c["matrix_world"][:3, 3], expected, atol=1e-9)
        assert c["azimuth_deg"] == pytest.approx(e["azimuth_deg"])
        assert c["elevation_deg"] == pytest.approx(e["elevation_deg"])
        forward = -c["matrix_world"][:3, 2]                # Blender cameras look down -Z
        to_centre = np.array([0.5, -0.2, 1.0]) - expected
        np.testing.assert_allclose(forward, to_centre / np.linalg.norm(to_centre), atol=1e-9)
    assert out[1]["name"] == "mine" and out[1]["subnetwork"] == 2 and out[0]["subnetwork"] == -1


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_sampled_targets_are_distinct_faces(seed):
    areas = np.random.default_rng(seed).uniform(0.1, 5.0, 3000)
    picked = regions.sample_targets(areas, 2000, seed)
    assert len(picked) == 2000 and len(np.unique(picked)) == 2000
    assert picked.min() >= 0 and picked.max() < 3000


def test_frustum_corners_project_to_the_image_corners():
    intr = cam.Intrinsics(35.0, 36.0, 24.0, "AUTO", 800, 600, 0.1, -0.05)
    K = intr.K()
    Mw, P = cam.ViewingSphere((0.2, 0.1, 0.3), 5.0).cameras([20.0, 200.0], [10.0, 70.0], K)
    seg = cam.frustum_segments(Mw, K, 800, 600, 1.5)
    assert seg.shape == (2, 16, 3)
    for c in range(2):
        np.testing.assert_allclose(seg[c, 0:8:2], np.tile(Mw[c, :3, 3], (4, 1)), atol=1e-12)
        corners = seg[c, 1:8:2]
        h = P[c] @ np.c_[corners, np.ones(4)].T
        np.testing.assert_allclose((h[:2] / h[2]).T, [[0, 0], [800, 0], [800, 600], [0, 600]],
                                   atol=1e-6)
        np.testing.assert_allclose(h[2], 1.5, atol=1e-9)          # depth along the axis
        # the rectangle's edges join consecutive corners
        np.testing.assert_allclose(seg[c, 8::2], corners, atol=1e-12)
        np.testing.assert_allclose(seg[c, 9::2], np.roll(corners, -1, axis=0), atol=1e-12)


def test_a_camera_given_by_location_looks_at_the_centre_upright():
    class Problem:
        sphere = cam.ViewingSphere((0.5, -0.2, 1.0), 4.0)
        intrinsics = cam.Intrinsics(35.0, 36.0, 24.0, "AUTO", 800, 600)

    loc = np.array([3.0, 2.0, 2.5])
    Mw = cameras_from_entries(Problem, [{"location": loc.tolist()}])[0]["matrix_world"]
    R = Mw[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    to_centre = np.array([0.5, -0.2, 1.0]) - loc
    np.testing.assert_allclose(-R[:, 2], to_centre / np.linalg.norm(to_centre), atol=1e-12)
    assert abs(R[2, 0]) < 1e-12 and R[2, 1] > 0        # image x horizontal, image up upwards
    np.testing.assert_allclose(Mw[:3, 3], loc)
