"""The command line's renders, exports, precision report, sigma colours and plan re-import."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import bpy  # noqa: E402
from PIL import Image  # noqa: E402

from parisian_addon import cli  # noqa: E402
from parisian_addon.blender import scene as bscene  # noqa: E402
from parisian_addon.core import export  # noqa: E402

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "plan_cameras.py"
FAST = ["--generations", "4", "--population", "12", "--max-targets", "400"]


def _leftovers(root):
    return [os.path.join(d, n) for d, dirs, files in os.walk(root) for n in dirs + files
            if n.startswith(".partial-") or n.endswith(".blend1")]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    argv = FAST + ["--out", str(d / "plan.json"), "--save-blend", str(d / "plan.blend"),
                   "--render", str(d / "img"), "--render-resolution", "48x27",
                   "--render-samples", "1", "--render-no-denoise",
                   "--export-colmap", str(d / "colmap"),
                   "--export-nerf", str(d / "nerf" / "transforms.json"), "--summary-png"]
    proc = subprocess.run([sys.executable, str(SCRIPT), *argv], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((d / "plan.json").read_text())
    return {"dir": d, "stdout": proc.stdout, "stderr": proc.stderr, "report": report}


def test_outputs_written_and_consistent(run):
    d, rep = run["dir"], run["report"]
    assert run["stderr"].strip() == ""
    assert not _leftovers(d)
    assert sorted(os.listdir(d / "colmap")) == ["cameras.txt", "images.txt", "points3D.txt"]
    png = Image.open(d / "plan_summary.png")
    assert png.format == "PNG" and png.size == (1100, 750)
    nerf = json.loads((d / "nerf" / "transforms.json").read_text())
    assert (nerf["w"], nerf["h"]) == (48, 27)  # the exports follow the rendered images
    for f, c in zip(nerf["frames"], rep["cameras"]):
        img = d / "nerf" / f["file_path"]
        assert f["file_path"].startswith("../img/") and Image.open(img).size == (48, 27)
    line = (d / "colmap" / "cameras.txt").read_text().splitlines()[-1].split()
    assert line[1:4] == ["PINHOLE", "48", "27"]
    assert float(line[4]) == pytest.approx(50 / 36 * 48)
    renders = json.loads((d / "img" / "cameras.json").read_text())
    assert [i["camera"] for i in renders["images"]] == [c["name"] for c in rep["cameras"]]


def test_precision_summary_and_printed_lines(run):
    rep, text = run["report"], run["stdout"]
    p = rep["summary"]["precision"]
    C = np.array([c["location"] for c in rep["cameras"]])
    angles, rays = [], []
    for t in rep["targets"]:
        if t["excluded"]:
            continue
        rays.append(len(t["observations"]))
        best = 0.0
        obs = [o["camera"] for o in t["observations"]]
        for i in obs:  # every pair, with atan2 (a different formula from the module's)
            for j in obs:
                a, b = C[i] - t["position"], C[j] - t["position"]
                best = max(best, math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), a @ b)))
        if len(obs) >= 2:
            angles.append(best)
    ia = rep["summary"]["intersection_angle_deg"]
    assert ia["min"] == pytest.approx(min(angles), abs=1e-9)
    assert ia["median"] == pytest.approx(float(np.median(angles)), abs=1e-9)
    assert ia["max"] == pytest.approx(max(angles), abs=1e-9)
    assert 0 < ia["min"] < ia["max"] < 180
    rp = rep["summary"]["rays_per_target"]
    assert (rp["min"], rp["max"], rp["mean"]) == (min(rays), max(rays), pytest.approx(np.mean(rays)))
    assert rep["summary"]["n_excluded"] == rep["object"]["n_excluded"]
    for g in p["regions"]:
        s = np.array([t["sigma_total"] for t in rep["targets"]
                      if t["region"] == g["index"] and t["covariance"] is not None]) * 1000.0
        if not len(s):  # a region that no two cameras see
            assert g["worst_sigma_mm"] is None and g["rms_sigma_mm"] is None
            continue
        assert g["worst_sigma_mm"] == pytest.approx(s.max())
        assert g["rms_sigma_mm"] == pytest.approx(math.sqrt(np.mean(s ** 2)))
        assert f"sigma worst {g['worst_sigma_mm']:.4f} mm RMS {g['rms_sigma_mm']:.4f} mm" in text
    assert p["worst_sigma_mm"] == pytest.approx(rep["summary"]["worst_sigma_reconstructed_mm"])
    assert f"intersection angle (largest between a target's rays): min {ia['min']:.1f} deg" in text
    assert f"rays per target: min {rp['min']:g}, median {rp['median']:g}" in text
    assert f"excluded targets: {rep['object']['n_excluded']} of {rep['object']['n_targets']}" in text
    assert "rendered 9 images" in text and "Saved:" not in text


def _plan_scene(object_name):
    cams = {}
    for ob in bscene.result_cameras(object_name):
        coll = ob.users_collection[0]
        parents = [p.name for p in bpy.data.collections if coll.name in p.children]
        cams[ob.name] = {"matrix": np.array([list(r) for r in ob.matrix_world]),
                         "sub": ob["parisian_subnetwork"], "collection": coll.name,
                         "parent": parents, "color_tag": coll.color_tag, "lens": ob.data.lens,
                         "sensor": (ob.data.sensor_width, ob.data.sensor_fit)}
    return cams


def test_sigma_colours_and_plan_reimport(run):
    d, rep = run["dir"], run["report"]
    bpy.ops.wm.open_mainfile(filepath=str(d / "plan.blend"))
    name = rep["object"]["name"]
    obj = bpy.data.objects[name]
    me = obj.data
    attr = me.color_attributes["parisian_sigma"]
    assert me.color_attributes.active_color_name == "parisian_sigma"
    F = len(me.polygons)
    col = np.empty(len(me.loops) * 4, np.float32)
    attr.data.foreach_get("color", col)
    col = col.reshape(-1, 4)[:, :3]
    if attr.domain == "CORNER":  # one colour per face: all corners of a face agree
        start = np.empty(F, np.int64)
        total = np.empty(F, np.int64)
        me.polygons.foreach_get("loop_start", start)
        me.polygons.foreach_get("loop_total", total)
        np.testing.assert_array_equal(col[start], col[start + total - 1])
        col = col[start]
    face_mm = np.empty(F, np.float32)
    me.attributes["parisian_sigma_mm"].data.foreach_get("value", face_mm)
    tg = [t for t in rep["targets"] if t["covariance"] is not None]
    sig = np.array([t["sigma_total"] for t in tg])
    faces = np.array([t["face"] for t in tg])
    np.testing.assert_allclose(face_mm[faces], sig * 1000.0, rtol=1e-6)
    lin = lambda c: np.where(np.asarray(c) <= 0.04045, np.asarray(c) / 12.92,
                             ((np.asarray(c) + 0.055) / 1.055) ** 2.4)
    np.testing.assert_allclose(col[faces[sig.argmax()]], lin([0.993, 0.906, 0.144]), atol=1e-5)
    np.testing.assert_allclose(col[faces[sig.argmin()]], lin([0.267, 0.005, 0.329]), atol=1e-5)
    green = col[faces[np.argsort(sig)], 1]  # viridis' green channel rises with sigma
    assert np.all(np.diff(green) >= -1e-6)
    centers = np.empty(F * 3)
    obj.data.polygons.foreach_get("center", centers)
    centers = centers.reshape(F, 3)
    without = sorted(set(range(F)) - {t["face"] for t in rep["targets"]})
    assert len(without) > 100
    X = np.array([t["position"] for t in rep["targets"]])
    for f in without[::37]:  # faces without a target take the nearest target's colour
        k = int(np.argmin(np.linalg.norm(X - centers[f], axis=1)))
        np.testing.assert_allclose(col[f], col[rep["targets"][k]["face"]], atol=1e-6)
    lo, hi = obj["parisian_sigma_range_mm"]
    assert (lo, hi) == (pytest.approx(sig.min() * 1000), pytest.approx(sig.max() * 1000))

    saved = _plan_scene(name)
    assert len(saved) == len(rep["cameras"])
    plan = export.load_plan(str(d / "plan.json"))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bscene.build_result(bpy.context.scene, name, plan)
    rebuilt = _plan_scene(name)
    assert sorted(rebuilt) == sorted(saved) == sorted(c["name"] for c in rep["cameras"])
    for k, a in saved.items():
        b = rebuilt[k]
        np.testing.assert_allclose(b["matrix"], a["matrix"], atol=1e-6)
        assert (b["sub"], b["collection"], b["parent"], b["color_tag"], b["sensor"]) == \
            (a["sub"], a["collection"], a["parent"], a["color_tag"], a["sensor"])
        assert b["lens"] == pytest.approx(a["lens"])
    assert len({v["collection"] for v in rebuilt.values()}) == rep["settings"]["cameras"] // 3


def test_bad_colmap_folder_fails_cleanly(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    rc = cli.main(FAST + ["--out", str(tmp_path / "plan.json"),
                          "--export-nerf", str(tmp_path / "transforms.json"),
                          "--export-colmap", str(blocker / "colmap")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("plan_cameras: error: cannot write into") \
        and "colmap" in err[0], err
    assert sorted(os.listdir(tmp_path)) == ["a_file"]


def test_existing_folder_kept_and_png_skipped_without_matplotlib(tmp_path, capsys, monkeypatch):
    col = tmp_path / "colmap"
    col.mkdir()
    (col / "keep.txt").write_text("mine")
    (col / "cameras.txt").write_text("old")
    for mod in ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, mod, None)  # as inside a real Blender
    rc = cli.main(FAST + ["--out", str(tmp_path / "plan.json"), "--export-colmap", str(col),
                          "--summary-png", str(tmp_path / "s.png"), "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "summary PNG" in out and "skipped" in out and "matplotlib" in out
    assert sorted(os.listdir(tmp_path)) == ["colmap", "plan.json"]
    assert sorted(os.listdir(col)) == ["cameras.txt", "images.txt", "keep.txt", "points3D.txt"]
    assert (col / "keep.txt").read_text() == "mine"
    assert "PINHOLE 1920 1080" in (col / "cameras.txt").read_text()
