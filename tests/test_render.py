"""Renders from planned cameras: Cycles' image of the object must agree with the plan's P.

The check is independent of the planner's maths: the object's silhouette is rasterised from the
mesh vertices projected through the plan's P (PIL polygons, supersampled) and compared with the
alpha channel of the Cycles render, read with PIL (rows top-down, as P's pixel convention)."""
import json
import os

import numpy as np
import pytest

import bpy  # noqa: E402
from PIL import Image  # noqa: E402
from PIL import ImageDraw  # noqa: E402

from parisian_addon.blender import mesh as bmesh  # noqa: E402
from parisian_addon.blender import render  # noqa: E402
from parisian_addon.blender import scene as bscene  # noqa: E402
from parisian_addon.core import default_object, planner  # noqa: E402

SCALE = 0.05            # 1920x1080 plan rendered at 96x54: K and the first two rows of P scale
W, H = 96, 54


@pytest.fixture()
def planned():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = bmesh.create_default_object(bpy.context)
    s = planner.PlanSettings(cameras=6, generations=3, population=12, max_targets=300)
    _, report = planner.plan(bmesh.mesh_data(obj), s)
    return bpy.context.scene, obj, report


def _scene_state(scene):
    r = scene.render
    return (scene.camera, scene.world, r.engine, r.resolution_x, r.resolution_y,
            r.resolution_percentage, r.filepath, r.film_transparent,
            r.image_settings.file_format, scene.cycles.samples, scene.cycles.use_denoising,
            len(bpy.data.objects), len(bpy.data.cameras), len(bpy.data.lights),
            len(bpy.data.worlds))


def _silhouette(P, verts, faces, w, h, ss=8):
    """Coverage (h, w) in [0, 1] of the mesh projected through P (pixel origin: top-left corner)."""
    x = np.c_[verts, np.ones(len(verts))] @ np.asarray(P).T
    uv = x[:, :2] / x[:, 2:3]
    img = Image.new("L", (w * ss, h * ss), 0)
    draw = ImageDraw.Draw(img)
    for f in faces:
        draw.polygon([tuple(p) for p in uv[f] * ss], fill=255)
    a = np.asarray(img, float).reshape(h, ss, w, ss).mean(axis=(1, 3)) / 255.0
    return a, uv


def _alpha(path):
    im = Image.open(path)
    assert im.mode == "RGBA" and im.size == (W, H)
    return np.asarray(im, float)[..., 3] / 255.0


def test_render_matches_plan_projection(planned, tmp_path):
    scene, obj, report = planned
    bscene.build_result(scene, obj.name, report)
    scene.render.filepath = "//user_path_"
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.cycles.samples = 77
    before = _scene_state(scene)
    out = tmp_path / "renders"
    calls = []
    result = render.render_plan(scene, obj.name, report, str(out), samples=4, resolution=(W, H),
                                denoise=False, progress=lambda *a: calls.append(a))
    assert _scene_state(scene) == before  # camera, settings, path restored; nothing left over
    assert [c[:2] for c in calls] == [(i + 1, 6) for i in range(6)]
    assert not result["cancelled"]
    data = json.loads((out / render.CAMERAS_JSON).read_text())
    names = sorted(os.listdir(out))
    expect = sorted([f"{c['name']}_sub{c['subnetwork']}.png" for c in report["cameras"]]
                    + [render.CAMERAS_JSON])
    assert names == expect
    verts, faces, _ = default_object.build()
    worst_mismatch, flipped_mismatch = 0.0, []
    for c, rec in zip(report["cameras"], data["images"]):
        assert rec["file"] == f"{c['name']}_sub{c['subnetwork']}.png"
        P_small = np.diag([SCALE, SCALE, 1.0]) @ np.asarray(c["P"])
        # the rendered camera objects hold float32 matrices: agreement to float32 precision
        np.testing.assert_allclose(rec["matrix_world"], c["matrix_world"], rtol=0, atol=1e-6)
        np.testing.assert_allclose(rec["P"], P_small, rtol=2e-5, atol=1e-5)
        np.testing.assert_allclose(rec["K"], np.diag([SCALE, SCALE, 1.0]) @ np.asarray(c["K"]),
                                   atol=1e-9)
        alpha = _alpha(out / rec["file"])
        cover, uv = _silhouette(P_small, verts, faces, W, H)
        obj_px = (cover > 0.5).sum()
        assert obj_px > 100  # the object fills a good part of the little image
        mismatch = (np.abs(alpha - cover) > 0.5).sum() / obj_px
        worst_mismatch = max(worst_mismatch, mismatch)
        flipped_mismatch.append((np.abs(alpha[::-1] - cover) > 0.5).sum() / obj_px)
        # targets that this camera observes land on object pixels
        j = report["cameras"].index(c)
        seen = [t for t in report["targets"] if any(o["camera"] == j for o in t["observations"])]
        Xh = np.c_[np.array([t["position"] for t in seen]), np.ones(len(seen))] @ P_small.T
        px = np.floor(Xh[:, :2] / Xh[:, 2:3]).astype(int)
        on_object = alpha[px[:, 1], px[:, 0]]
        assert np.mean(on_object > 0.5) > 0.9 and np.all(on_object > 0.0)
        # and a pixel well off the object is background: 3 px left of the projected silhouette
        # on the row of the projected centre
        cu, cv = (P_small @ np.append(report["object"]["center"], 1.0))[:2] / \
                 (P_small @ np.append(report["object"]["center"], 1.0))[2]
        row = int(cv)
        left = int(np.floor(uv[:, 0].min())) - 3
        assert cover[row, left] == 0.0 and alpha[row, left] < 0.02
        assert alpha[row, int(cu)] > 0.5
    # the silhouettes agree up to anti-aliased edge pixels, and the check can tell a flip
    assert worst_mismatch < 0.02, worst_mismatch
    assert max(flipped_mismatch) > 4 * worst_mismatch + 0.05, flipped_mismatch


def test_temporary_cameras_and_cancel(planned, tmp_path):
    scene, obj, report = planned  # no build_result: temporary cameras from the report
    before = _scene_state(scene)
    n_before = {ob.name for ob in bpy.data.objects}
    out = tmp_path / "r"
    result = render.render_plan(scene, obj.name, report, str(out), samples=1, resolution=(32, 24),
                                denoise=False, progress=lambda done, total, path: done < 2)
    assert result["cancelled"] and len(result["images"]) == 2
    assert _scene_state(scene) == before
    assert {ob.name for ob in bpy.data.objects} == n_before
    data = json.loads((out / render.CAMERAS_JSON).read_text())
    assert data["cancelled"] and [i["camera"] for i in data["images"]] == \
        [c["name"] for c in report["cameras"][:2]]
    assert len([n for n in os.listdir(out) if n.endswith(".png")]) == 2
    # intrinsics at another aspect ratio follow Blender's sensor fit (AUTO: the width)
    K = np.asarray(data["images"][0]["K"])
    assert K[0, 0] == pytest.approx(50.0 / 36.0 * 32) and (K[0, 2], K[1, 2]) == (16, 12)


def test_render_rejects_bad_settings(planned, tmp_path):
    scene, obj, report = planned
    before = _scene_state(scene)
    with pytest.raises(ValueError, match="engine"):
        render.render_plan(scene, obj.name, report, str(tmp_path), engine="POVRAY")
    with pytest.raises(ValueError, match="samples"):
        render.render_plan(scene, obj.name, report, str(tmp_path), samples=0)
    assert _scene_state(scene) == before
