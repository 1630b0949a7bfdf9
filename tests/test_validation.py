"""Validation of a plan with measured targets (core/measure.py, blender/targets.py,
scripts/validate_plan.py).

The numpy core is checked against independent computations: discs drawn analytically with
supersampled anti-aliasing (known sub-pixel centres), a brute-force flood fill, synthetic
residuals from a known noise model, noise-free and Monte Carlo projections, numerical integration
of the chi-square(3) density. The end-to-end tests render the built-in object with a small plan.
"""
import copy
import importlib.util
import json
import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from parisian_addon.core import camera as cam
from parisian_addon.core import covariance as cov
from parisian_addon.core import measure

ROOT = Path(__file__).resolve().parent.parent


def draw_ellipse(shape, center, axes, angle_deg=0.0, ss=16, fg=1.0, bg=0.05):
    """Anti-aliased filled ellipse: each pixel's value is bg + (fg - bg) * its covered share,
    estimated with ss x ss samples per pixel (pixel (i, j) covers [j, j+1] x [i, i+1])."""
    h, w = shape
    o = (np.arange(ss) + 0.5) / ss
    X = (np.arange(w)[:, None] + o[None]).ravel()
    Y = (np.arange(h)[:, None] + o[None]).ravel()
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    dx, dy = X[None, :] - center[0], Y[:, None] - center[1]
    u, v = c * dx + s * dy, -s * dx + c * dy
    inside = (u / axes[0]) ** 2 + (v / axes[1]) ** 2 <= 1.0
    cover = inside.reshape(h, ss, w, ss).mean(axis=(1, 3))
    return bg + (fg - bg) * cover


def test_centroid_of_antialiased_discs_and_ellipses():
    rng = np.random.default_rng(1)
    errs = []
    for k in range(30):
        c = np.array([20.0, 18.0]) + rng.uniform(-0.5, 0.5, 2)
        axes = (5.0, 5.0) if k % 2 else (5.0, 5.0 * rng.uniform(0.4, 0.9))
        img = draw_ellipse((36, 40), c, axes, rng.uniform(0, 180))
        m = measure.measure_target(img, c + rng.uniform(-2, 2, 2), 21)
        assert m["status"] == "ok"
        errs.append(np.subtract(m["uv"], c))
        assert m["area"] == pytest.approx(math.pi * axes[0] * axes[1], rel=0.02)
    assert np.max(np.abs(errs)) < 0.01  # px; the error of a 16x16 supersampled coverage
    # the blob nearest the prediction is taken, a neighbour in the window is left alone
    img = draw_ellipse((40, 60), (20.3, 20.6), (4, 4)) + draw_ellipse((40, 60), (38.7, 19.2),
                                                                      (4, 4), bg=0.0)
    m = measure.measure_target(img, (36.0, 21.0), 24)
    assert m["n_blobs"] == 2 and np.allclose(m["uv"], (38.7, 19.2), atol=0.01)
    # a blob cut by the window edge and an empty window are reported, not measured
    assert measure.measure_target(img, (26.0, 20.6), 6)["status"] == "truncated"
    assert measure.measure_target(np.full((30, 30), 0.05), (15, 15), 10)["status"] == "no_blob"
    assert measure.measure_target(img, (35.0, 21.0), 24, max_offset=3)["status"] == "far"


def test_partly_covered_discs_are_flagged_by_their_area():
    full = draw_ellipse((30, 30), (15.2, 14.7), (5, 5))
    cut = full.copy()
    cut[:, 17:] = 0.05  # the right part of the disc hidden
    ms = []
    for img in [full] * 5 + [cut]:
        m = measure.measure_target(img, (15.2, 14.7), 12)
        m["area_expected"] = math.pi * 25
        ms.append(m)
    assert measure.flag_partial(ms) == 1
    assert [m["status"] for m in ms] == ["ok"] * 5 + ["partial"]
    assert ms[-1]["uv"][0] < 15.2 - 0.5  # why: the centroid of a cut disc is far off


def test_centroid_error_with_image_noise_and_blur():
    rng = np.random.default_rng(2)
    errs = []
    for _ in range(40):
        c = np.array([25.0, 25.0]) + rng.uniform(-0.5, 0.5, 2)
        img = measure.degrade(draw_ellipse((50, 50), c, (5, 5)), noise=0.02, blur=0.7, rng=rng)
        errs.append(np.subtract(measure.measure_target(img, c, 21)["uv"], c))
    rms = float(np.sqrt(np.mean(np.square(errs))))
    assert 0.003 < rms < 0.06  # noise moves the centroid, by a few hundredths of a pixel


def test_degrade_blur_keeps_the_sum_and_noise_has_its_deviation():
    img = np.zeros((41, 41))
    img[20, 20] = 1.0
    b = measure.degrade(img, blur=2.0)
    assert b.sum() == pytest.approx(1.0, rel=1e-9)
    yy, xx = np.mgrid[:41, :41]
    assert np.sum(b * (xx - 20) ** 2) == pytest.approx(4.0, rel=0.02)  # variance = blur^2
    n = measure.degrade(np.zeros((200, 200)), noise=0.1, rng=np.random.default_rng(0))
    assert n.std() == pytest.approx(0.1, rel=0.02)


def _flood_fill(mask):
    """Reference 8-connected labelling by breadth-first search."""
    h, w = mask.shape
    lab = np.zeros((h, w), int)
    n = 0
    for i in range(h):
        for j in range(w):
            if mask[i, j] and not lab[i, j]:
                n += 1
                q = deque([(i, j)])
                lab[i, j] = n
                while q:
                    a, b = q.popleft()
                    for da in (-1, 0, 1):
                        for db in (-1, 0, 1):
                            x, y = a + da, b + db
                            if 0 <= x < h and 0 <= y < w and mask[x, y] and not lab[x, y]:
                                lab[x, y] = n
                                q.append((x, y))
    return lab, n


def test_connected_components_match_a_flood_fill():
    rng = np.random.default_rng(3)
    for p in (0.2, 0.45, 0.6):
        mask = rng.random((30, 37)) < p
        lab, n = measure.label_components(mask)
        ref, nref = _flood_fill(mask)
        assert n == nref
        # same partition: a one-to-one map between the two labellings
        pairs = set(zip(lab[mask].tolist(), ref[mask].tolist()))
        assert len(pairs) == n and len({a for a, _ in pairs}) == n


def _bins(a, b, g, n_per_bin, rng, xs=(5, 15, 25, 35, 45, 55, 62)):
    inc, res = [], []
    for x in xs:
        s = cov.sigma_incidence(x, a, b, g)
        inc.append(np.full(n_per_bin, float(x)))
        res.append(rng.normal(0, s, (n_per_bin, 2)))
    return measure.noise_by_incidence(np.concatenate(inc), np.concatenate(res))


def test_noise_model_fit_recovers_known_parameters():
    rng = np.random.default_rng(4)
    a, b, g = 60.0, 0.004, 0.01
    fit = measure.fit_noise_model(_bins(a, b, g, 20000, rng))
    assert fit["a_free"]
    assert fit["a_interval"][0] <= a <= fit["a_interval"][1]
    assert fit["a"] == pytest.approx(a, rel=0.15)
    xs = np.linspace(0, 62, 20)
    assert np.allclose(cov.sigma_incidence(xs, fit["a"], fit["b"], fit["g"]),
                       cov.sigma_incidence(xs, a, b, g), rtol=0.03)
    assert 0.2 < fit["reduced_chi2"] < 3
    # flat noise: a is not determined by the data; it is fixed at the paper's value, g is found
    flat = measure.fit_noise_model(_bins(a, 0.0, 0.02, 5000, rng))
    assert not flat["a_free"] and flat["a"] == cov.PAPER_NOISE["a"]
    assert flat["g"] == pytest.approx(0.02, rel=0.05) and flat["b"] < 2e-4


def test_robust_noise_estimate_ignores_a_few_gross_errors():
    rng = np.random.default_rng(5)
    r = rng.normal(0, 0.02, (2000, 2))
    r[:10] = 0.7  # ten gross errors (a moved target)
    b = measure.noise_by_incidence(np.full(2000, 30.0), r)[0]
    assert b["sigma"] == pytest.approx(0.02, rel=0.05)
    assert b["sigma_rms"] > 0.03


def _cameras(k, rng):
    sphere = cam.ViewingSphere((0.0, 0.0, 0.0), 4.0, -60, 80)
    K = cam.Intrinsics(width=1920, height=1080).K()
    _, P = sphere.cameras(rng.uniform(0, 360, k), rng.uniform(-40, 70, k), K)
    return P


def test_triangulation_is_exact_on_noise_free_points():
    rng = np.random.default_rng(6)
    for k in (2, 3, 6):
        P = _cameras(k, rng)
        X = rng.uniform(-0.5, 0.5, 3)
        uv, _ = measure.project(P, X[None])
        assert np.allclose(measure.triangulate_linear(P, uv[0]), X, atol=1e-10)
        X0 = X + 0.01
        assert np.allclose(measure.triangulate_ml(P, uv[0], np.full(k, 0.1), X0), X, atol=1e-10)


def test_chi2_3_functions_against_numerical_integration():
    x = np.linspace(0, 20, 200001)
    cdf = np.concatenate([[0], np.cumsum(0.5 * (measure.chi2_3_pdf(x[1:]) +
                                                measure.chi2_3_pdf(x[:-1])) * np.diff(x))])
    for v in (0.5, 2.366, 3.0, 7.81, 16.27):
        assert measure.chi2_3_cdf(v) == pytest.approx(np.interp(v, x, cdf), abs=1e-6)
    assert measure.chi2_3_quantile(0.95) == pytest.approx(7.8147, abs=1e-3)  # table value
    assert measure.chi2_3_quantile(0.5) == pytest.approx(2.3660, abs=1e-3)


def _simulate(n, rng, model=cov.LINEAR, focal=1.0):
    """Monte Carlo measurements: noisy projections of random points in 3 to 5 random cameras
    with noise from the paper's model at random incidence angles."""
    P = _cameras(8, rng)
    X = rng.uniform(-0.5, 0.5, (n, 3))
    uv, _ = measure.project(P, X)
    meas = []
    for t in range(n):
        for c in rng.choice(8, rng.integers(3, 6), replace=False):
            x = rng.uniform(0, 65)
            s = 20 * cov.sigma_incidence(x)
            meas.append({"target": t, "camera": int(c), "incidence_deg": x, "status": "ok",
                         "uv": (uv[t, c] + rng.normal(0, s, 2)).tolist()})
    report = {"cameras": [{}] * 8, "fitness": {"covariance_model": model}}
    Pk = P.copy()
    if focal != 1.0:  # the validator's focal lengths off (principal point kept)
        K = cam.Intrinsics(width=1920, height=1080).K()
        Kp = K.copy()
        Kp[0, 0] *= focal
        Kp[1, 1] *= focal
        Pk = np.einsum("ij,cjk->cik", Kp @ np.linalg.inv(K), P)
    return measure.analyse(report, Pk, meas, X)


@pytest.mark.parametrize("model", [cov.LINEAR, cov.ML])
def test_normalised_errors_follow_chi2_3_on_simulated_data(model):
    r = _simulate(600, np.random.default_rng(7), model)
    e = r["normalised_error"]
    assert e["mean"] == pytest.approx(3.0, abs=0.3)    # sd of the mean: sqrt(6 / 600) = 0.1
    assert e["median"] == pytest.approx(2.366, abs=0.3)
    assert e["ks"] < 0.06                               # 5 % critical value 1.36 / sqrt(600)
    assert r["variance_factor"]["value"] == pytest.approx(1.0, abs=0.1)
    assert r["triangulation"]["rms_ratio"] == pytest.approx(1.0, abs=0.1)
    assert r["decision"]["pass"]


def test_the_check_fails_with_the_focal_length_off_by_one_percent():
    r = _simulate(400, np.random.default_rng(8), focal=1.01)
    assert not r["decision"]["pass"]
    assert not r["decision"]["checks"]["variance_factor"]["pass"]


def test_disc_radii_and_edge_distance_closed_form():
    P = _cameras(1, np.random.default_rng(9))
    X = np.array([0.1, 0.0, 0.0])
    depth = float(P[0, 2] @ np.append(X, 1))
    f = cam.Intrinsics(width=1920, height=1080).K()[0, 0]
    rep = {"targets": [{"position": X.tolist(), "observations": [{"camera": 0}]}]}
    assert measure.disc_radii(rep, P, 10.0)[0] == pytest.approx(5.0 * depth / f, rel=1e-9)
    pts = np.array([[0, 0, 0], [3, 0, 0], [0, 4, 0], [0, 4, 1.5]], float)
    assert np.allclose(measure.nearest_distance(pts, chunk=3), [3, 3, 1.5, 1.5])
    square = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], float)
    assert measure.edge_distance(square, [0, 1, 2, 3], np.array([0.8, 0.4, 0])) == pytest.approx(0.4)


def test_batched_covariances_are_the_planners():
    rng = np.random.default_rng(10)
    P = _cameras(5, rng)
    X = rng.uniform(-0.5, 0.5, (4, 3))
    t = np.array([0, 0, 0, 1, 1, 2, 2, 2, 2, 3])
    c = np.array([0, 2, 4, 1, 3, 0, 1, 2, 3, 4])
    s = rng.uniform(0.01, 0.1, len(t))
    for model in (cov.LINEAR, cov.ML):
        L = measure.predicted_covariances(P, X, t, c, s, model)
        for k in range(3):
            ref = cov.point_covariance(P[c[t == k]], X[k], s[t == k], model)
            assert np.allclose(L[k], ref, rtol=1e-9, atol=0)
        # target 3 has one observation: not reconstructable for the planner either
        assert cov.point_covariance(P[c[t == 3]], X[3], s[t == 3], model) is None
        assert np.isnan(L[3]).all()


# ---------------------------------------------------------------- end to end, in Blender

def _scene_state(bpy, scene):
    r, sh, vs = scene.render, scene.display.shading, scene.view_settings
    data = {k: sorted(x.name for x in getattr(bpy.data, k)) for k in
            ("objects", "collections", "meshes", "materials", "cameras", "scenes", "worlds",
             "lights")}
    # Blender itself keeps a "Render Result" image after any render; nothing else may stay
    data["images"] = sorted(i.name for i in bpy.data.images if i.name != "Render Result")
    data["render"] = (scene.camera.name if scene.camera else None, r.engine, r.resolution_x,
                      r.resolution_y, r.resolution_percentage, r.filepath, r.film_transparent,
                      r.image_settings.file_format, r.image_settings.color_mode,
                      r.image_settings.color_depth, r.dither_intensity)
    data["look"] = (sh.light, sh.color_type, sh.show_shadows, sh.show_cavity,
                    sh.show_specular_highlight, scene.display.render_aa, vs.view_transform,
                    vs.look, vs.exposure, vs.gamma)
    data["colors"] = {o.name: (tuple(round(v, 6) for v in o.color), o.is_holdout)
                      for o in scene.objects}
    data["children"] = sorted(c.name for c in scene.collection.children_recursive)
    return data


@pytest.fixture(scope="module")
def small_plan():
    """A small plan of the built-in object (9 cameras, 480x270, 150 targets); the validations
    below use 8 anti-aliasing samples (software GL renders cost about a second each)."""
    import bpy
    from parisian_addon.blender import mesh as bmesh
    from parisian_addon.core import planner
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = bmesh.create_default_object(bpy.context)
    s = planner.PlanSettings(cameras=9, population=12, generations=4, max_targets=150,
                             resolution=(480, 270), seed=3)
    _, report = planner.plan(bmesh.mesh_data(obj), s)
    return report


def _script():
    spec = importlib.util.spec_from_file_location("validate_plan", ROOT / "scripts" /
                                                  "validate_plan.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def moved_run(small_plan, tmp_path_factory):
    """The one full render set of these tests: scripts/validate_plan.py on the small plan with
    one target rendered 1 mm from its plan position (6 px targets, 8 anti-aliasing samples).
    Returns the exit status, the printed output, the result and the output folder; the tests
    below also analyse its measurements again without the moved target (a plain render of the
    others) and with the validator's focal lengths off."""
    import contextlib
    import io

    import bpy  # noqa: F401  (the script needs Blender)
    from parisian_addon.core import export
    tmp = tmp_path_factory.mktemp("moved")
    plan = tmp / "plan.json"
    export.write_report(str(plan), small_plan)
    out = tmp / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        rc = _script().main([str(plan), "--out", str(out), "--target-offset-mm", "1", "--aa", "8",
                             "--target-px", "6", "--quiet"])
    return rc, printed.getvalue(), json.loads((out / "validation.json").read_text()), out


def _without_moved(res):
    """The result's measurements and reference positions without the moved target (and without
    the targets the result has no position for: measured by one camera only)."""
    moved = set(res["settings"]["moved_targets"])
    known = {t["target"] for t in res["targets"]}   # measured by two cameras or more
    meas = [m for m in copy.deepcopy(res["measurements"])
            if m["target"] not in moved and m["target"] in known]
    ref = np.full((max(m["target"] for m in res["measurements"]) + 1, 3), np.nan)
    for t in res["targets"]:
        ref[t["target"]] = t["position"]
    return meas, ref


def test_script_fails_for_a_target_moved_by_one_millimetre(moved_run):
    rc, printed, res, out = moved_run
    assert rc == 1
    assert not res["decision"]["checks"]["max_e"]["pass"]
    moved = res["settings"]["moved_targets"][0]
    worst = max(res["targets"], key=lambda t: t["e"])
    assert worst["target"] == moved and worst["error"] * res["mm_per_unit"] > 0.5
    # the bundle adjustment from approximate poses catches it too
    b = res["bundle"]
    assert not b["decision"]["checks"]["max_e"]["pass"]
    assert max(b["targets"], key=lambda t: t["e"])["target"] == moved
    assert (out / "validation.png").stat().st_size > 10000
    assert "FAIL" in printed


def test_rendered_targets_agree_with_the_prediction_and_a_focal_error_is_caught(small_plan,
                                                                                moved_run):
    _, _, res, _ = moved_run
    o = res["observations"]
    n_obs = sum(len(t["observations"]) for t in small_plan["targets"])
    crowded = o["by_status"].get("crowded", 0)
    assert o["planned"] == n_obs and crowded < 0.2 * n_obs, o
    assert o["measured"] >= 0.95 * (n_obs - crowded), o
    meas, ref = _without_moved(res)
    P = measure.scaled_projections(small_plan)
    good = measure.analyse(small_plan, P, meas, ref, res["mm_per_unit"])
    assert good["decision"]["pass"], good["decision"]
    assert 2 <= good["normalised_error"]["mean"] <= 4.5
    # the same measurements with the validator's focal lengths 1 % off: caught
    P = measure.scaled_projections(small_plan, focal_scale=1.01)
    bad = measure.analyse(small_plan, P, copy.deepcopy(meas), ref, res["mm_per_unit"])
    assert not bad["decision"]["pass"]


def test_bundle_adjustment_from_approximate_poses_on_the_rendered_plan(small_plan, moved_run):
    """The rendered measurements adjusted from poses 0.5 degrees and 1 % of the distance off:
    converged, the poses recovered, and the errors agree with the bundle criterion.

    Measured on these renders (9 cameras; the 6-camera plan of the previous small plan, with
    nearly every target seen by two cameras only, left the bundle singular but for two cameras
    once the refinement changed): joint ratio 1.13 (sd 0.067 under the model), variance factor
    1.02, RMS ratio 1.03, mean e 3.36 over 149 targets, its spread under the model 0.27. With
    an earlier engine's plan the mean of e was 4.75,
    outside the issue's [2, 4.5], with a spread of 0.62: the targets share the pose errors
    (``adjust.covariance_spread``, checked against a dense computation and a Monte Carlo in
    tests/test_adjust.py), so the section widens its range to 3 +- 3.5 spreads; the joint
    statistic of all targets is the tight test."""
    from parisian_addon.core import adjust
    _, _, res, _ = moved_run
    meas, ref = _without_moved(res)
    fit = measure.analyse(small_plan, measure.scaled_projections(small_plan), meas, ref,
                          res["mm_per_unit"])["noise"]["fit"]
    cams = small_plan["cameras"]
    R = np.array([cam.world_to_camera_cv(c["matrix_world"])[0] for c in cams])
    C = np.array([c["matrix_world"] for c in cams])[:, :3, 3]
    b = adjust.analyse_bundle(measure.scaled_intrinsics(small_plan), R, C, meas, ref, fit,
                              res["mm_per_unit"], rng=np.random.default_rng([0, 1]))
    assert b["converged"] and b["n_cameras"] == len(cams)
    assert b["n_targets"] == res["triangulation"]["n_targets"] - 1
    start = b["start"]["centre_error_mm"]["median"]
    assert b["poses"]["centre_error_mm"]["max"] < 0.2 * start
    assert b["poses"]["rotation_error_deg"]["max"] < 0.2 * 0.5
    j = b["joint_error"]
    assert abs(j["ratio"] - 1) < 4 * j["sd_ratio"]
    assert 0.5 <= b["variance_factor"]["value"] <= 2
    assert 1 / 1.5 <= b["rms_ratio"] <= 1.5
    st = b["normalised_error"]
    # above sqrt(6 / n), the spread of the mean for independent targets, and below 1
    assert 1.2 * np.sqrt(6.0 / b["n_targets"]) < st["mean_sd"] < 1.0, (st, b["n_targets"])
    assert abs(st["mean"] - 3) < adjust.MEAN_E_SPREAD * st["mean_sd"]
    assert b["decision"]["pass"], b["decision"]


def test_validation_leaves_the_scene_as_it_was_also_when_cancelled(small_plan, tmp_path):
    """The scene bookkeeping does not depend on the resolution: renders at a third of the plan's
    (160x90, most targets then crowded) keep this cheap."""
    import bpy
    from parisian_addon.blender import mesh as bmesh
    from parisian_addon.blender import scene as bscene
    from parisian_addon.blender import targets
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    obj = bmesh.create_default_object(bpy.context)
    bscene.build_result(scene, obj.name, copy.deepcopy(small_plan))
    obj.color = (0.3, 0.6, 0.9, 1.0)
    scene.render.engine = "CYCLES"
    scene.render.filepath = "//mine_"
    scene.display.shading.light = "STUDIO"
    before = _scene_state(bpy, scene)
    steps = []
    res = targets.validate_plan(scene, obj.name, small_plan, str(tmp_path), aa="8",
                                target_px=6.0, resolution=(160, 90),
                                progress=lambda f, s: steps.append(f))
    assert _scene_state(bpy, scene) == before
    assert steps[-1] == 1.0 and all(0 <= a <= b <= 1 for a, b in zip(steps, steps[1:]))
    assert res["observations"]["planned"] == sum(len(t["observations"])
                                                 for t in small_plan["targets"])
    assert res["settings"]["resolution"] == [160, 90] and "bundle" in res
    # cancelling between slices also restores the scene
    gen = targets.validate_steps(scene, obj.name, small_plan, str(tmp_path / "c"), aa="8",
                                 resolution=(160, 90))
    for _ in range(3):  # calibration, targets, first render
        next(gen)
    gen.close()
    assert _scene_state(bpy, scene) == before


def test_script_bad_input_is_a_one_line_error(tmp_path, capsys):
    import bpy  # noqa: F401  (the script needs Blender)
    mod = _script()
    assert mod.main([str(tmp_path / "missing.json"), "--out", str(tmp_path / "o")]) == 2
    plan = tmp_path / "empty.json"
    plan.write_text(json.dumps({"format": "parisian-camera-plan", "version": 1,
                                "settings": {"lens": 50, "sensor_width": 36, "sensor_height": 24,
                                             "sensor_fit": "AUTO", "resolution": [64, 36]},
                                "object": {"name": "x"}, "cameras": [], "targets": []}))
    assert mod.main([str(plan), "--out", str(tmp_path / "o")]) == 2
    assert mod.main([str(plan), "--out", str(tmp_path / "o"), "--pose-error-deg", "95"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and "not found" in err[0] and "no observed targets" in err[1]
    assert "--pose-error-deg must be in [0, 90)" in err[2]
    assert not (tmp_path / "o").exists()
