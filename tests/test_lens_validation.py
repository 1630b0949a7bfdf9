"""Validation with real optics (issue 28 point 4, docs/validation.md "Lenses"): a plan with a
shallow depth of field, rendered in Cycles with each camera's depth of field, agrees with its
prediction; the same cameras evaluated as pinholes (every observation in view counts, blurred or
not) fail the same check on the same kind of images, so the check can tell.

The scan (0.26 x 0.19 x 0.32 m, 1280 faces, 200 targets) on a 0.45 m sphere at 320x240 px: f/0.6
with a 1.5 px blur limit gives the blur in pixels that f/1.2 gives at 640x480 (blur in pixels
scales with the focal length in pixels times the aperture), at a quarter of the render time.
The blur of each measured observation is recounted here with the thin-lens closed form from the
cameras' poses, focus distances and f-numbers, independently of the plan's own figures."""
import contextlib
import importlib.util
import io
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # tests/objects.py
import objects  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PLAN = ["--max-targets", "200", "--resolution", "320x240", "--seed", "5", "--radius", "0.45",
        "--no-exact", "--quiet"]
VALIDATE = ["--engine", "CYCLES", "--samples", "32", "--no-bundle", "--quiet"]
F_NUMBER, COC_PX = 0.6, 1.5


def _script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _quiet(fn, argv):
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(argv)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The lens plan, the pinhole evaluation of its cameras, and the validation of each on
    images rendered with the lens plan's depth of field: (plan, validation) per run."""
    import bpy  # noqa: F401  (the scripts need Blender)
    from parisian_addon.cli import main as plan_main
    tmp = tmp_path_factory.mktemp("lens_validation")
    mesh = tmp / "scan.obj"
    objects.write_obj(mesh, *objects.scan(frequency=8, seed=5))
    lens, pin = tmp / "lens.json", tmp / "pinhole.json"
    assert _quiet(plan_main, ["--mesh", str(mesh), *PLAN, "--f-number", str(F_NUMBER),
                              "--coc-px", str(COC_PX), "--out", str(lens)]) == 0
    assert _quiet(plan_main, ["--mesh", str(mesh), *PLAN, "--method", "none",
                              "--cameras-from", str(lens), "--out", str(pin)]) == 0
    validate = _script("validate_plan").main
    out = {}
    for name, plan in (("lens", lens), ("pinhole", pin)):
        rc = _quiet(validate, [str(plan), "--mesh", str(mesh), *VALIDATE, "--optics-from",
                               str(lens), "--out", str(tmp / name)])
        out[name] = (rc, json.loads(plan.read_text()),
                     json.loads((tmp / name / "validation.json").read_text()))
    return out


def _blur_of_measurements(lens_plan, validation):
    """Closed-form blur (px) of each measurement: f_px * A * |d - s| / (d s), d the target's
    depth along the camera's axis, s the camera's focus distance, A the aperture diameter."""
    blur = []
    for m in validation["measurements"]:
        c = lens_plan["cameras"][m["camera"]]
        R = np.array(c["matrix_world"])[:3, :3]
        axis = -R[:, 2]                                    # a Blender camera looks down -z
        X = np.array(lens_plan["targets"][m["target"]]["position"])
        d = float(axis @ (X - np.array(c["location"])))
        f_px = c["K"][0][0]
        aperture = 50.0 / c["f_number"] / 1000.0           # the 50 mm lens, scene in metres
        s = c["focus_distance"]
        blur.append(f_px * aperture * abs(d - s) / (d * s))
    return np.array(blur)


def test_the_lens_plan_passes_and_its_pinhole_evaluation_fails(runs):
    rc_lens, lens_plan, val_lens = runs["lens"]
    rc_pin, pin_plan, val_pin = runs["pinhole"]
    assert lens_plan["cameras"][0]["f_number"] == F_NUMBER
    # the pinhole evaluation lists every observation in view, the lens plan only sharp ones
    n_lens = sum(len(t["observations"]) for t in lens_plan["targets"])
    n_pin = sum(len(t["observations"]) for t in pin_plan["targets"])
    assert n_lens == lens_plan["lens"]["observations_kept"]
    assert n_pin == lens_plan["lens"]["observations_pinhole"] > 2 * n_lens
    assert rc_lens == 0 and val_lens["decision"]["pass"]
    assert 2.0 <= val_lens["normalised_error"]["mean"] <= 4.5
    assert rc_pin == 1 and not val_pin["decision"]["pass"]
    checks = val_pin["decision"]["checks"]
    assert not checks["mean_e"]["pass"] and val_pin["normalised_error"]["mean"] > 4.5


def test_the_images_are_blurred_where_the_plan_says(runs):
    _, lens_plan, val_lens = runs["lens"]
    _, _, val_pin = runs["pinhole"]
    blur_lens = _blur_of_measurements(lens_plan, val_lens)
    assert blur_lens.max() <= COC_PX + 1e-6        # the lens plan lists only sharp observations
    blur = _blur_of_measurements(lens_plan, val_pin)
    ok = np.array([m["status"] == "ok" for m in val_pin["measurements"]])
    res = np.array([np.hypot(*m["residual"]) if m["status"] == "ok" else np.nan
                    for m in val_pin["measurements"]])
    sharp, blurred = ok & (blur <= COC_PX), ok & (blur > 3 * COC_PX)
    assert sharp.sum() > 50 and blurred.sum() > 50
    rms = lambda k: np.sqrt(np.mean(res[k] ** 2))  # noqa: E731
    # what the pinhole evaluation ignores: the centroids of blurred discs are noisier
    assert rms(blurred) > 1.8 * rms(sharp)
    # and the most blurred discs run into their neighbours or are cut by the object
    lost = np.array([m["status"] in ("merged", "partial", "truncated", "far")
                     for m in val_pin["measurements"]])
    assert np.median(blur[lost]) > np.median(blur[ok])
