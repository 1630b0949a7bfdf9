"""The camera model against Blender's own camera projection and geometry."""
import bpy
import numpy as np
import pytest
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Matrix, Vector

from parisian_addon.core import camera as cam


@pytest.fixture
def scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


@pytest.mark.parametrize("fit,res,shift", [
    ("AUTO", (640, 480), (0.0, 0.0)), ("AUTO", (480, 640), (0.1, -0.05)),
    ("HORIZONTAL", (800, 600), (-0.2, 0.1)), ("VERTICAL", (800, 600), (0.05, 0.2)),
    ("VERTICAL", (600, 900), (0.0, 0.0)),
])
def test_projection_matches_blender(scene, fit, res, shift):
    intr = cam.Intrinsics(lens_mm=35.0, sensor_width_mm=36.0, sensor_height_mm=20.0,
                          sensor_fit=fit, width=res[0], height=res[1], shift_x=shift[0],
                          shift_y=shift[1])
    sphere = cam.ViewingSphere((0.2, -0.1, 0.3), 4.0)
    Mw, P = sphere.cameras([37.0], [25.0], intr.K())
    data = bpy.data.cameras.new("c")
    data.lens, data.sensor_width, data.sensor_height = 35.0, 36.0, 20.0
    data.sensor_fit, data.shift_x, data.shift_y = fit, shift[0], shift[1]
    ob = bpy.data.objects.new("c", data)
    scene.collection.objects.link(ob)
    ob.matrix_world = Matrix(Mw[0].tolist())
    scene.render.resolution_x, scene.render.resolution_y = res
    scene.render.resolution_percentage = 100
    bpy.context.view_layer.update()
    rng = np.random.default_rng(0)
    for X in rng.uniform(-0.6, 0.6, (20, 3)) + np.array(sphere.center):
        ndc = world_to_camera_view(scene, ob, Vector(X.tolist()))
        h = P[0] @ np.append(X, 1.0)
        u, v = h[0] / h[2], h[1] / h[2]
        assert u == pytest.approx(ndc.x * res[0], abs=1e-6 * res[0])
        assert v == pytest.approx((1.0 - ndc.y) * res[1], abs=1e-6 * res[1])
        assert h[2] == pytest.approx(ndc.z, rel=1e-6)  # third coordinate = depth (float32 there)


def test_cameras_look_at_the_centre_with_z_up():
    center = np.array([1.0, 2.0, 0.5])
    sphere = cam.ViewingSphere(tuple(center), 3.0, -90, 90)
    az = np.array([0.0, 45.0, 200.0, 330.0, 10.0, 10.0])
    el = np.array([0.0, 30.0, -20.0, 70.0, 90.0, -90.0])  # includes the zenith and the nadir
    Mw, P = sphere.cameras(az, el, cam.Intrinsics().K())
    assert np.all(np.isfinite(Mw)) and np.all(np.isfinite(P))
    for m, p in zip(Mw, P):
        R = m[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        forward = -R[:, 2]
        to_c = (center - m[:3, 3]) / np.linalg.norm(center - m[:3, 3])
        np.testing.assert_allclose(forward, to_c, atol=1e-12)
        assert np.linalg.norm(m[:3, 3] - center) == pytest.approx(3.0)
        assert abs(R[2, 0]) < 1e-12            # no roll: the image x axis stays horizontal
        assert R[2, 1] >= -1e-12               # image up never points down
        np.testing.assert_allclose(np.linalg.norm(p[2, :3]), 1.0)
        # the centre projects to the principal point
        h = p @ np.append(center, 1.0)
        np.testing.assert_allclose(h[:2] / h[2], [960.0, 540.0], atol=1e-9)


def test_zenith_pose_is_the_limit_of_nearby_poses():
    right0, up0, fw0 = cam.look_at_axes(40.0, 90.0)
    right1, up1, fw1 = cam.look_at_axes(40.0, 89.999)
    np.testing.assert_allclose(right0, right1, atol=1e-4)
    np.testing.assert_allclose(up0, up1, atol=1e-4)


@pytest.mark.parametrize("shape", ["cloud", "plate"])
def test_default_radius_fills_the_frame_up_to_the_margin(shape):
    rng = np.random.default_rng(0)
    verts = rng.uniform(-1, 1, (200, 3)) * ([1.0, 1.0, 0.02] if shape == "plate" else 1.0)
    intr = cam.Intrinsics(lens_mm=50, width=640, height=480)
    margin = 1.2
    r = cam.default_radius(verts, np.zeros(3), intr, margin, (0.0, 80.0), step_deg=10.0)
    sphere = cam.ViewingSphere((0, 0, 0), r, 0, 80)
    az, el = np.meshgrid(np.arange(0, 360, 10.0), np.arange(0, 81, 10.0))
    _, P = sphere.cameras(az.ravel(), el.ravel(), intr.K())
    fill = []
    for p in P:
        h = (p @ np.c_[verts, np.ones(len(verts))].T)
        u, v = h[0] / h[2] - 320, h[1] / h[2] - 240      # about the principal point
        assert h[2].min() > 0
        fill.append(max(np.abs(u).max() / 320, np.abs(v).max() / 240))
    # never more than 1/margin of the half-image from the centre, and exactly that somewhere
    assert max(fill) == pytest.approx(1 / margin, rel=1e-6)


def test_angles_from_location_round_trip():
    for a, e in [(0, 0), (123.0, 45.0), (359.0, -30.0)]:
        C = cam.sphere_positions(a, e, (1, 1, 1), 2.5)
        az, el, r = cam.angles_from_location(C, (1, 1, 1))
        assert (az, el, r) == pytest.approx((a, e, 2.5))
