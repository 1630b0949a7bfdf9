"""COLMAP and NeRF exports and plan loading, checked against real clients (pycolmap) and against
independent computations from the plan's P matrices."""
import json
import math

import numpy as np
import pytest

import bpy  # noqa: E402
import pycolmap  # noqa: E402

from parisian_addon.blender import mesh as bmesh  # noqa: E402
from parisian_addon.core import covariance as cov  # noqa: E402
from parisian_addon.core import export, planner  # noqa: E402


def _plan(**kw):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = bmesh.create_default_object(bpy.context)
    s = planner.PlanSettings(**{"generations": 4, "population": 12, **kw})
    return planner.plan(bmesh.mesh_data(obj), s)[1]


@pytest.fixture(scope="module")
def report():
    return _plan(max_targets=400)


@pytest.fixture(scope="module")
def colmap_dir(report, tmp_path_factory):
    d = tmp_path_factory.mktemp("colmap")
    export.write_colmap(report, str(d))
    return d


def _proj(P, X):
    x = np.asarray(P) @ np.append(X, 1.0)
    return x[:2] / x[2]


def _cam_from_world(image):
    cfw = image.cam_from_world
    return cfw() if callable(cfw) else cfw


def test_colmap_model_read_by_pycolmap_matches_plan(report, colmap_dir):
    rec = pycolmap.Reconstruction(str(colmap_dir))
    cams = report["cameras"]
    assert rec.num_images() == len(cams) and rec.num_cameras() == 1  # one shared K
    by_name = {im.name: im for im in rec.images.values()}
    for c in cams:
        im = by_name[export.image_name(c)]
        assert im.name == f"{c['name']}_sub{c['subnetwork']}.png"
        P = np.asarray(c["P"])
        K = np.asarray(c["K"])
        # independent of the export's route (matrix_world): [R | t] = K^-1 P, P's third row unit
        Rt = np.linalg.solve(K, P)
        camera = rec.camera(im.camera_id)
        assert camera.model_name == "PINHOLE"
        assert (camera.width, camera.height) == (c["width"], c["height"])
        np.testing.assert_allclose(camera.calibration_matrix(), K, rtol=0, atol=1e-9)
        cfw = _cam_from_world(im)
        np.testing.assert_allclose(cfw.rotation.matrix(), Rt[:, :3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(cfw.translation, Rt[:, 3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(im.projection_center(), c["location"], rtol=0, atol=1e-9)
    # every target with a covariance is a point with the plan's position and exact 2D points
    points = {t_i + 1: t for t_i, t in enumerate(report["targets"]) if t["covariance"] is not None}
    assert len(points) > 100 and set(rec.point3D_ids()) == set(points)
    img_by_id = rec.images
    worst_px, worst_reproj = 0.0, 0.0
    for pid, t in points.items():
        p = rec.point3D(pid)
        np.testing.assert_allclose(p.xyz, t["position"], rtol=0, atol=1e-12)
        track = sorted((e.image_id, e.point2D_idx) for e in p.track.elements)
        assert sorted(i for i, _ in track) == sorted(o["camera"] + 1 for o in t["observations"])
        for image_id, idx in track:
            im = img_by_id[image_id]
            pt = im.points2D[idx]
            assert pt.point3D_id == pid
            ref = _proj(cams[image_id - 1]["P"], np.asarray(t["position"]))
            worst_px = max(worst_px, float(np.abs(np.asarray(pt.xy) - ref).max()))
            # pycolmap's own projection of its own point through its own pose and camera
            own = rec.camera(im.camera_id).img_from_cam(
                (_cam_from_world(im) * p.xyz)[None])[0]
            worst_reproj = max(worst_reproj, float(np.linalg.norm(own - np.asarray(pt.xy))))
    assert worst_px < 1e-6, worst_px
    assert worst_reproj < 1e-6, worst_reproj
    rec.update_point_3d_errors()
    assert max(p.error for p in rec.points3D.values()) < 1e-6
    assert rec.compute_mean_track_length() == pytest.approx(
        np.mean([len(t["observations"]) for t in points.values()]))


def test_colmap_unobserved_targets_are_not_points(report):
    rep = json.loads(json.dumps(report))
    t = rep["targets"][0]
    t["covariance"], t["observations"] = None, t["observations"][:1]
    model = export.colmap_model(rep)
    assert 1 not in {p["point3D_id"] for p in model["points3D"]}
    j = t["observations"][0]["camera"]
    # its single observation stays a 2D point without a 3D point
    assert any(pid == -1 for *_, pid in model["images"][j]["points2D"])
    assert len(model["points3D"]) == sum(x["covariance"] is not None for x in rep["targets"])


def test_quaternions_against_pycolmap():
    rng = np.random.default_rng(3)
    mats = [np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1]), np.eye(3)]
    for _ in range(50):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        mats.append(q * np.sign(np.linalg.det(q)))
    for R in mats:
        w, x, y, z = export.rotation_to_quaternion(R)
        ref = pycolmap.Rotation3d(R).quat  # (x, y, z, w)
        sign = 1.0 if np.dot([x, y, z, w], ref) >= 0 else -1.0
        np.testing.assert_allclose(np.array([x, y, z, w]) * sign, ref, atol=1e-12)


def test_ba_covariance_equals_ml_covariance(tmp_path):
    """Noise model on both sides: 1 px standard deviation, independent, on u and v of every
    observation. pycolmap: bundle-adjustment covariance of the points with every pose and camera
    held constant, i.e. (J^T J)^-1. Planner: the ML model with sigma(x) = b(...) + g and b = 0,
    g = 1, so sigma = 1 px at every incidence (Lambda_p = I)."""
    rep = _plan(covariance="ml", noise_b=0.0, noise_g=1.0, max_targets=150, cameras=6)
    assert all(o["sigma_px"] == 1.0 for t in rep["targets"] for o in t["observations"])
    export.write_colmap(rep, str(tmp_path))
    rec = pycolmap.Reconstruction(str(tmp_path))
    cfg = pycolmap.BundleAdjustmentConfig()
    for iid, im in rec.images.items():
        cfg.add_image(iid)
        cfg.set_constant_rig_from_world_pose(im.frame_id)
        cfg.set_constant_cam_intrinsics(im.camera_id)
    ba = pycolmap.create_default_ceres_bundle_adjuster(pycolmap.BundleAdjustmentOptions(), cfg, rec)
    opts = pycolmap.BACovarianceOptions()
    opts.params = pycolmap.BACovarianceOptionsParams.POINTS
    ba_cov = pycolmap.estimate_ba_covariance(opts, rec, ba)
    assert ba_cov is not None
    worst = 0.0
    n = 0
    for pid in rec.point3D_ids():
        t = rep["targets"][pid - 1]
        C_ba = np.asarray(ba_cov.get_point_cov(pid))
        C_ml = np.asarray(t["covariance"])
        worst = max(worst, np.linalg.norm(C_ba - C_ml) / np.linalg.norm(C_ba))
        n += 1
        if n <= 5:  # the scaling statement: sigma = 0.5 px gives a quarter of the covariance
            P = np.array([rep["cameras"][o["camera"]]["P"] for o in t["observations"]])
            C_half = cov.point_covariance(P, t["position"], 0.5 * np.ones(len(P)), cov.ML)
            np.testing.assert_allclose(C_half, 0.25 * C_ba, rtol=1e-6, atol=0)
    assert n > 50
    assert worst < 1e-6, worst


def test_nerf_transforms_project_like_the_plan(report, tmp_path):
    path = tmp_path / "out" / "transforms.json"
    path.parent.mkdir()
    export.write_nerf(report, str(path), image_dir=str(tmp_path / "renders"))
    data = json.loads(path.read_text())
    c0 = report["cameras"][0]
    K = np.asarray(c0["K"])
    assert (data["w"], data["h"]) == (c0["width"], c0["height"])
    assert data["fl_x"] == K[0, 0] and data["fl_y"] == K[1, 1]
    assert (data["cx"], data["cy"]) == (K[0, 2], K[1, 2])
    assert data["camera_angle_x"] == pytest.approx(2 * math.atan(c0["width"] / (2 * K[0, 0])))
    assert len(data["frames"]) == len(report["cameras"])
    for f, c in zip(data["frames"], report["cameras"]):
        assert f["file_path"] == f"../renders/{c['name']}_sub{c['subnetwork']}.png"
        T = np.asarray(f["transform_matrix"])
        np.testing.assert_allclose(T, c["matrix_world"], atol=0)
        # NeRF / OpenGL camera: x right, y up, looking down -z; image v grows downwards
        seen = [t for t in report["targets"]
                if any(o["camera"] == report["cameras"].index(c) for o in t["observations"])]
        for t in seen[:20]:
            x, y, z = (np.linalg.inv(T) @ np.append(t["position"], 1.0))[:3]
            u = data["cx"] + data["fl_x"] * x / -z
            v = data["cy"] - data["fl_y"] * y / -z
            np.testing.assert_allclose([u, v], _proj(c["P"], np.asarray(t["position"])),
                                       rtol=0, atol=1e-6)
    export.write_nerf(report, str(path))  # no render folder: an images/ folder beside the json
    data = json.loads(path.read_text())
    assert data["frames"][0]["file_path"] == "images/" + export.image_name(report["cameras"][0])


def test_with_render_cameras_rescales_the_exports(report):
    s = 0.05
    imgs = []
    for c in report["cameras"]:
        K = np.diag([s, s, 1.0]) @ np.asarray(c["K"])
        P = np.diag([s, s, 1.0]) @ np.asarray(c["P"])
        imgs.append({"camera": c["name"], "K": K.tolist(), "P": P.tolist(),
                     "width": round(c["width"] * s), "height": round(c["height"] * s),
                     "matrix_world": c["matrix_world"]})
    small = export.colmap_model(export.with_render_cameras(report, imgs))
    big = export.colmap_model(report)
    assert list(small["cameras"].values())[0][:2] == (96, 54)
    for a, b in zip(small["images"], big["images"]):
        np.testing.assert_allclose(np.array(a["points2D"])[:, :2], s * np.array(b["points2D"])[:, :2],
                                   atol=1e-9)
    assert report["cameras"][0]["width"] == 1920  # the report itself is unchanged


def test_load_plan_rejects_bad_files(report, tmp_path):
    good = tmp_path / "good.json"
    good.write_text(json.dumps(report))
    assert len(export.load_plan(str(good))["cameras"]) == len(report["cameras"])
    cases = {
        "missing.json": (None, "not found"),
        "text.json": ("{not json", "not valid JSON"),
        "other.json": (json.dumps({"format": "something", "version": 1}), "not a Parisian"),
        "v9.json": (json.dumps({**report, "version": 9}), "version 9"),
        "nocams.json": (json.dumps({**report, "cameras": None}), "'cameras'"),
        "badmat.json": (json.dumps({**report, "cameras": [{**report["cameras"][0],
                                                            "matrix_world": [[1, 0], [0, 1]]}]}),
                        "matrix_world"),
    }
    for name, (text, words) in cases.items():
        p = tmp_path / name
        if text is not None:
            p.write_text(text)
        with pytest.raises(ValueError) as exc:
            export.load_plan(str(p))
        msg = str(exc.value)
        assert words in msg and "\n" not in msg, msg
