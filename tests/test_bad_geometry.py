"""Bad geometry through the command line (issue 9): NaN vertices, zero-area faces, every face
flipped, a mesh 1e6 units from the origin. Each must give a plan or one clear error line with
exit status 2 and no output file, never a traceback; where the issue asks for more (faces dropped
and counted, visibility decided by the ray and not the winding) the test asserts that too.

The meshes are the built-in default object (tests/objects.py) written as OBJ files (and one
.blend, because Blender's OBJ importer turns "nan" into 0 before the planner sees it); every plan
runs with a small budget, two at a time."""
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # tests/objects.py
import objects  # noqa: E402

from parisian_addon.core import default_object  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "plan_cameras.py")
FAST = ["--population", "8", "--generations", "3", "--grid-step", "15"]
NAN_VERTS = [3, 50, 400]
FAR = 1.0e6

BLEND_WITH_NAN = """
import sys
import bpy
import numpy as np
sys.path.insert(0, {tests!r})
import objects
from parisian_addon.core import default_object
bpy.ops.wm.read_factory_settings(use_empty=True)
v, f, _ = default_object.build()
v = v.copy()
v[{nan!r}] = np.nan
objects.link("nan_object", v, f)
bpy.ops.wm.save_as_mainfile(filepath={path!r})
"""


def _faces_with(faces, verts):
    return {i for i, f in enumerate(faces) if set(f.tolist()) & set(verts)}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{case: (returncode, stdout, stderr, report or None, out path)} for every bad mesh."""
    d = tmp_path_factory.mktemp("bad")
    v, f, _ = default_object.build()
    objects.write_obj(d / "ok.obj", v, f)
    vn = v.copy()
    vn[NAN_VERTS] = np.nan
    objects.write_obj(d / "nan.obj", vn, f)
    # 40 zero-area quads: four distinct collinear vertices each, on the top of the left arm
    t = np.linspace(0.0, 0.01, 4)
    line = np.concatenate([np.stack([-0.45 + 0.005 * k + t, np.zeros(4), np.full(4, 0.5)], 1)
                           for k in range(40)])
    objects.write_obj(d / "zero_area.obj", np.vstack([v, line]),
                      np.vstack([f, len(v) + np.arange(160).reshape(40, 4)]))
    objects.write_obj(d / "flipped.obj", *objects.flipped_default())
    objects.write_obj(d / "far_unit.obj", v + FAR, f)              # 1-unit object at 1e6
    objects.write_obj(d / "far_large.obj", 100.0 * v + FAR, f)     # 100-unit object at 1e6
    script = BLEND_WITH_NAN.format(tests=os.path.dirname(os.path.abspath(__file__)),
                                   nan=NAN_VERTS, path=str(d / "nan.blend"))
    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True,
                       timeout=120, env={**os.environ, "PYTHONPATH": ROOT})
    assert r.returncode == 0, r.stderr

    def plan(case):
        mesh = d / ("nan.blend" if case == "nan_blend" else f"{case}.obj")
        out = d / f"{case}.json"
        r = subprocess.run([sys.executable, SCRIPT, "--mesh", str(mesh), *FAST, "--out", str(out)],
                           capture_output=True, text=True, cwd=ROOT, timeout=300)
        report = json.loads(out.read_text()) if out.exists() else None
        return case, (r.returncode, r.stdout, r.stderr, report, out)

    cases = ["ok", "nan", "nan_blend", "zero_area", "flipped", "far_unit", "far_large"]
    with ThreadPoolExecutor(2) as pool:
        return dict(pool.map(plan, cases))


def assert_plan_or_clear_error(result):
    """A plan (exit 0, the report written) or one line 'plan_cameras: error: ...', exit 2 and no
    output file; never a traceback."""
    rc, out, err, report, path = result
    assert "Traceback" not in err and "Traceback" not in out
    if rc == 0:
        assert report is not None and report["format"] == "parisian-camera-plan"
    else:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert rc == 2 and len(lines) == 1 and lines[0].startswith("plan_cameras: error: "), err
        assert not path.exists()
        assert not [p for p in os.listdir(path.parent) if p.startswith(".partial-")]


def valid(report):
    return report["object"]["n_targets"] - report["object"]["n_excluded"]


@pytest.mark.parametrize("case", ["ok", "nan", "nan_blend", "zero_area", "flipped", "far_unit",
                                  "far_large"])
def test_plan_or_one_error_line(runs, case):
    assert_plan_or_clear_error(runs[case])


def test_reference_plan_sees_every_target(runs):
    rc, _, _, report, _ = runs["ok"]
    assert rc == 0 and report["object"]["n_faces"] == 896
    # the object stands upright (OBJ +Y up read back as +Z up): its bounding box is 1 x 0.6 x 0.5
    c = np.array(report["object"]["center"])
    np.testing.assert_allclose(c, [0.0, 0.0, 0.25], atol=1e-6)
    assert valid(report) >= 0.95 * 896


def test_nan_in_obj_is_read_as_zero_by_blender_and_planned(runs):
    # Blender's OBJ importer reads "nan" as 0: the planner gets finite (moved) vertices
    rc, _, _, report, _ = runs["nan"]
    assert rc == 0 and report["object"]["n_faces"] == 896


def test_nan_vertices_in_a_blend_drop_their_faces_and_plan(runs):
    rc, _, err, report, _ = runs["nan_blend"]
    assert rc == 0, err
    v, f, _ = default_object.build()
    bad = _faces_with(f, NAN_VERTS)          # face indices of the original mesh
    assert {t["face"] for t in report["targets"]}.isdisjoint(bad)
    assert valid(report) >= 0.9 * (896 - len(bad))


def test_zero_area_faces_are_not_targets(runs):
    rc, _, _, report, _ = runs["zero_area"]
    assert rc == 0
    # the 40 zero-area quads are faces 896..935 of the file (face indices of the original mesh)
    assert all(t["face"] < 896 for t in report["targets"])
    assert valid(report) >= valid(runs["ok"][3]) - 0.02 * 896


def test_flipped_mesh_is_seen_like_the_original(runs):
    ok, flipped = runs["ok"][3], runs["flipped"][3]
    assert flipped is not None
    assert valid(flipped) >= valid(ok) - 0.02 * 896


def test_far_mesh_plans_like_at_the_origin(runs):
    # the BVH holds single floats: built around the object's centre (blender/mesh.BVHRayCaster)
    # a ray's start offset of 1e-5 object sizes survives at 1e6 units
    # 100 units wide: float32 spacing at 1e6 (1/16 unit) is 1/80 of a face, a plan is possible
    rc, _, err, report, _ = runs["far_large"]
    assert rc == 0, err
    assert valid(report) >= valid(runs["ok"][3]) - 0.02 * 896
    assert report["summary"]["n_reconstructable"] > 0
    # 1 unit wide: the spacing is coarser than its faces; one error line will do, or a real plan
    rc, _, err, report, _ = runs["far_unit"]
    assert rc == 2 or report["summary"]["n_reconstructable"] > 0, err
