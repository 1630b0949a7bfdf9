"""scripts/plan_cameras.py as a user runs it: the report, evaluation, saved scene, bad input."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from parisian_addon.core import covariance as cov

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "plan_cameras.py")
FAST = ["--population", "12", "--generations", "8", "--grid-step", "10"]


def run(*args, cwd=None):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True,
                          cwd=cwd or ROOT, timeout=300)


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    d = tmp_path_factory.mktemp("plan")
    out, blend = d / "plan.json", d / "plan.blend"
    r = run(*FAST, "--seed", "4", "--out", str(out), "--save-blend", str(blend))
    assert r.returncode == 0, r.stderr
    return json.loads(out.read_text()), out, blend, r.stdout


def test_report_has_every_field(plan):
    report = plan[0]
    assert report["format"] == "parisian-camera-plan" and report["version"] == 1
    for key in ("settings", "object", "cameras", "targets", "regions", "fitness", "history", "timing"):
        assert key in report
    s = report["settings"]
    for key in ("seed", "method", "cameras", "subnet_size", "regions", "population", "generations",
                "lambda1", "lambda2", "sharing_radius", "max_incidence", "covariance", "lens",
                "resolution", "max_targets", "elevation_min", "elevation_max"):
        assert key in s
    assert s["seed"] == 4 and s["method"] == "parisian" and s["population"] == 12
    for key in ("name", "center", "sphere_radius", "n_faces", "n_targets", "n_excluded", "n_regions"):
        assert key in report["object"]
    for key in ("global", "criterion", "covariance_model"):
        assert key in report["fitness"]
    for key in ("visibility_s", "optimise_s", "total_s"):
        assert report["timing"][key] >= 0
    assert len(report["history"]) == 8
    for key in ("generation", "best_local", "mean_local", "worst_local", "aggregate_global",
                "evaluations", "elapsed_s"):
        assert key in report["history"][0]
    assert [r["index"] for r in report["regions"]] == list(range(6))


def test_cameras_are_consistent_and_on_the_sphere(plan):
    report = plan[0]
    c = np.array(report["object"]["center"])
    r = report["object"]["sphere_radius"]
    assert len(report["cameras"]) == 9
    assert sorted(cam["subnetwork"] for cam in report["cameras"]) == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    for cam in report["cameras"]:
        M, K, P = (np.array(cam[k]) for k in ("matrix_world", "K", "P"))
        loc = np.array(cam["location"])
        a, e = np.radians(cam["azimuth_deg"]), np.radians(cam["elevation_deg"])
        np.testing.assert_allclose(loc, c + r * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]), atol=1e-9)
        np.testing.assert_allclose(M[:3, 3], loc)
        assert report["settings"]["elevation_min"] <= cam["elevation_deg"] <= report["settings"]["elevation_max"]
        # P from the Blender pose, rebuilt here: OpenCV camera axes are (x, -y, -z) of Blender's
        R = np.diag([1.0, -1.0, -1.0]) @ M[:3, :3].T
        P_ref = K @ np.hstack([R, (-R @ loc)[:, None]])
        np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(P[2, :3]), 1.0)
        h = P @ np.append(c, 1.0)           # the camera looks at the centre
        np.testing.assert_allclose(h[:2] / h[2], [cam["width"] / 2, cam["height"] / 2], atol=1e-6)


def test_observations_and_covariances(plan):
    report = plan[0]
    cams = report["cameras"]
    limit = report["settings"]["max_incidence"]
    n_cov = 0
    for t in report["targets"]:
        X = np.array(t["position"])
        for o in t["observations"]:
            cam = cams[o["camera"]]
            h = np.array(cam["P"]) @ np.append(X, 1.0)
            u, v = h[:2] / h[2]
            assert h[2] > 0 and 0 <= u <= cam["width"] and 0 <= v <= cam["height"]
            assert 0 <= o["incidence_deg"] < limit
            to_c = np.array(cam["location"]) - X
            inc = np.degrees(np.arccos(np.dot(to_c, t["normal"]) / np.linalg.norm(to_c)))
            assert o["incidence_deg"] == pytest.approx(inc, abs=1e-6)
            assert o["sigma_px"] == pytest.approx(cov.sigma_incidence(inc), rel=1e-9)
        if t["covariance"] is None:
            continue
        n_cov += 1
        P = np.array([cams[o["camera"]]["P"] for o in t["observations"]])
        sig = [o["sigma_px"] for o in t["observations"]]
        np.testing.assert_allclose(t["covariance"], cov.point_covariance(P, X, sig), rtol=1e-9)
    assert n_cov > 0.5 * len(report["targets"])
    for r in report["regions"]:
        mine = [t for t in report["targets"] if t["region"] == r["index"] and not t["excluded"]]
        assert r["n_targets"] == len(mine)
        assert r["captured"] == all(t["covariance"] is not None for t in mine)
        if r["captured"]:
            assert r["f1"] == pytest.approx(max(max(np.diag(t["covariance"])) for t in mine))
    if all(r["captured"] for r in report["regions"]):
        worst = max(r["f1"] for r in report["regions"])
        n_valid = sum(r["n_targets"] for r in report["regions"])
        assert report["fitness"]["global"] == pytest.approx(n_valid / worst)
    else:
        assert report["fitness"]["global"] == 1.0


def test_method_none_evaluates_given_cameras(plan, tmp_path):
    report, path, _, _ = plan
    out = tmp_path / "eval.json"
    r = run("--method", "none", "--cameras-from", str(path), "--grid-step", "10", "--out", str(out))
    assert r.returncode == 0, r.stderr
    ev = json.loads(out.read_text())
    assert ev["fitness"]["global"] == pytest.approx(report["fitness"]["global"], rel=1e-9)
    assert ev["history"] == []
    # cameras given by location only (looking at the centre) evaluate the same way
    given = {"cameras": [{"location": c["location"]} for c in report["cameras"]]}
    f = tmp_path / "locations.json"
    f.write_text(json.dumps(given))
    r = run("--method", "none", "--cameras-from", str(f), "--grid-step", "10", "--out", str(out))
    assert r.returncode == 0, r.stderr
    ev2 = json.loads(out.read_text())
    assert ev2["fitness"]["global"] == pytest.approx(report["fitness"]["global"], rel=1e-6)
    assert {c["subnetwork"] for c in ev2["cameras"]} == {-1}


def test_saved_blend_has_a_collection_per_subnetwork(plan):
    report, _, blend, _ = plan
    code = (
        "import bpy, json\n"
        f"bpy.ops.wm.open_mainfile(filepath={str(blend)!r})\n"
        "parents = [c for c in bpy.data.collections if c.get('parisian_plan_for')]\n"
        "out = {c.name: sorted(o.name for o in c.objects) for p in parents for c in p.children}\n"
        "out['_parents'] = [p.name for p in parents]\n"
        "out['_mesh'] = [o.name for o in bpy.data.objects if o.type == 'MESH']\n"
        "print('RESULT' + json.dumps(out))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    data = json.loads(r.stdout.split("RESULT", 1)[1])
    assert data.pop("_parents") == ["Camera plan: ParisianTestObject"]
    assert data.pop("_mesh") == ["ParisianTestObject"]
    expected = {}
    for c in report["cameras"]:
        expected.setdefault(f"ParisianTestObject: subnetwork {c['subnetwork']}", []).append(c["name"])
    assert data == {k: sorted(v) for k, v in expected.items()}


def test_summary_is_printed(plan):
    stdout = plan[3]
    assert "global fitness" in stdout and "worst" in stdout and "mm" in stdout


def _write(path, text):
    path.write_text(text)
    return str(path)


BAD = {
    "missing file": (lambda d: ["--mesh", str(d / "nope.obj")], "not found"),
    "no mesh": (lambda d: ["--mesh", _write(d / "empty.obj", "# nothing\n")], "no mesh"),
    "zero faces": (lambda d: ["--mesh", _write(d / "points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n")], "no faces"),
    "M not a multiple of N": (lambda d: ["--cameras", "8", "--subnet-size", "3"], "multiple"),
    # the common arguments give a population of 4: J = 12 / 2 = 6 subnetworks cannot come from it
    "population below J": (lambda d: ["--cameras", "12", "--subnet-size", "2"],
                           "the population (4) must be at least that"),
    "R above faces": (lambda d: ["--mesh", _write(d / "tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n"),
                                 "--regions", "6"], "regions"),
    "radius inside": (lambda d: ["--radius", "0.2"], "inside the object"),
    "unknown option": (lambda d: ["--bogus", "3"], "unrecognized arguments"),
    "bad cameras file": (lambda d: ["--method", "none", "--cameras-from", _write(d / "c.json", "{")], "cannot read"),
    "impossible incidence": (lambda d: ["--max-incidence", "95"], "incidence"),
    "unknown occluder collection": (lambda d: ["--occluders", "Fixtures"], "no collection named 'Fixtures'"),
    "unknown object": (lambda d: ["--object", "Nope"], "meshes: Cube"),
    "unit of a .blend": (lambda d: ["--mesh", _blend(d), "--unit", "mm"], "a .blend keeps its own unit"),
}


def _blend(d):
    path = str(d / "cube.blend")
    code = ("import bpy; bpy.ops.wm.read_homefile(app_template=''); "
            f"bpy.ops.wm.save_as_mainfile(filepath={path!r})")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, timeout=120)
    return path


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_one_line_error_and_no_output(case, tmp_path):
    make_args, words = BAD[case]
    out_dir = tmp_path / "out"
    args = make_args(tmp_path) + ["--out", str(out_dir / "plan.json"), "--save-blend", str(out_dir / "p.blend")]
    r = run(*args, "--generations", "2", "--population", "4", "--grid-step", "15")
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [l for l in r.stderr.strip().splitlines() if l.strip()]
    assert len(lines) == 1 and lines[0].startswith("plan_cameras: error:"), r.stderr
    assert words in lines[0]
    assert not out_dir.exists() or list(out_dir.iterdir()) == []


def test_unit_of_an_obj_file_scales_the_millimetres(tmp_path):
    from parisian_addon.core import default_object
    verts, faces, _ = default_object.build(cell=0.1)
    obj = tmp_path / "part.obj"
    obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in verts * 1000.0)
                   + "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in faces))
    reports = {}
    for unit in ("mm", "m"):
        out = tmp_path / f"{unit}.json"
        r = run("--mesh", str(obj), "--unit", unit, "--method", "ring", "--out", str(out),
                "--grid-step", "10", "--quiet")
        assert r.returncode == 0, r.stderr
        assert "Info: Saved" not in r.stdout and len(r.stdout.strip().splitlines()) <= 2
        reports[unit] = json.loads(out.read_text())
    mm, m = reports["mm"], reports["m"]
    assert (mm["object"]["unit"], m["object"]["unit"]) == ("mm", "m")
    assert m["summary"]["mm_per_unit"] == 1000 * mm["summary"]["mm_per_unit"]
    # the same file read as metres is 1000 times larger: same sigma in scene units, x1000 in mm
    assert m["summary"]["worst_sigma_total_mm"] == pytest.approx(
        1000 * mm["summary"]["worst_sigma_total_mm"], rel=1e-6)


def test_regions_a_blender_plan_tagged_for_other_settings_are_tagged_again(tmp_path):
    """A .blend whose regions the add-on tagged for 9 cameras (stamped on the object): planned
    for 12 from the command line they are tagged again, with a note; for 9 they are kept."""
    path = str(tmp_path / "tagged.blend")
    code = (
        "import bpy\n"
        "from parisian_addon.blender import attributes as battr, mesh as bm\n"
        "from parisian_addon.core import planner\n"
        "bpy.ops.wm.read_factory_settings(use_empty=True)\n"
        "ob = bm.create_default_object()\n"
        "ob.data.attributes.remove(ob.data.attributes[battr.REGION])\n"
        "s = planner.PlanSettings(grid_step=10.0)\n"
        "p = planner.prepare(bm.mesh_data(ob), s)\n"
        "battr.write_tagged_regions(ob, p.face_region, s)\n"
        f"bpy.ops.wm.save_as_mainfile(filepath={path!r})\n")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, timeout=120,
                   cwd=ROOT)
    reports = {}
    for m in (9, 12):
        out = tmp_path / f"m{m}.json"
        r = run("--mesh", path, "--cameras", str(m), "--grid-step", "10", "--method", "ring",
                "--out", str(out), "--quiet")
        assert r.returncode == 0, r.stderr
        reports[m] = json.loads(out.read_text())
    assert reports[9]["object"]["regions_source"] == "attribute"
    assert not any("tagged automatically" in n for n in reports[9]["notes"])
    assert reports[12]["object"]["regions_source"] == "automatic"
    assert any("tagged automatically for cameras 9 (now 12)" in n for n in reports[12]["notes"])
