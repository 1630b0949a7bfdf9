"""Validate a camera plan with rendered targets: ``python scripts/validate_plan.py PLAN --out DIR``.

PLAN is a plan JSON (``plan_cameras.py --out``) or a .blend saved by ``plan_cameras.py
--save-blend`` (its plan collection's cameras are re-evaluated, method none, at the resolution
stored with them). A plan JSON of the built-in object rebuilds it; for other objects give
``--mesh FILE`` (and ``--object NAME``). Writes DIR/validation.json, DIR/validation.png and the
renders in DIR/images. Exit status: 0 when the measured errors agree with the prediction, 1 when
they do not, 2 with a one-line error for bad input (the bundle adjustment from approximate poses
is reported beside the decision, not in it). See docs/validation.md.
Also runs inside Blender: ``blender -b --python scripts/validate_plan.py -- ARGS``.
"""
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from parisian_addon.cli import Parser, UsageError, parse_resolution  # noqa: E402
from parisian_addon.core.adjust import START_CENTRE_SHARE, START_ROTATION_DEG  # noqa: E402

PROG = "validate_plan"


def build_parser():
    p = Parser(prog=PROG, description="Render, measure and triangulate a plan's targets and "
                                       "compare the errors with the predicted precision.")
    a = p.add_argument
    a("plan", help="plan JSON or .blend written by plan_cameras.py")
    a("--out", required=True, help="output folder (validation.json, validation.png, images/)")
    a("--mesh", help="mesh file of the plan's object (.obj .ply .stl .glb/.gltf .blend)")
    a("--object", help="the object's name in --mesh (default: the plan's object, or the only mesh)")
    a("--target-px", type=float, default=10.0, help="target diameter in pixels (default 10)")
    a("--engine", default=None, choices=("BLENDER_WORKBENCH", "CYCLES"),
      help="render engine (default Workbench; Cycles for a plan with depth of field: "
           "Workbench's depth of field is a screen-space approximation)")
    a("--optics-from", metavar="PLAN.json",
      help="render with the depth of field of this plan of the same cameras (each camera's "
           "focus distance and f-number), e.g. to check a pinhole evaluation of them on the "
           "images a real lens gives")
    a("--samples", type=int, default=16, help="Cycles samples (default 16)")
    a("--resolution", type=parse_resolution, default=None,
      help="WxH of the renders, the plan's aspect ratio (default: the plan's resolution)")
    a("--noise", type=float, default=0.0, help="image noise, standard deviation (intensity 0..1)")
    a("--blur", type=float, default=0.0, help="Gaussian blur, standard deviation in pixels")
    a("--focal-scale", type=float, default=1.0,
      help="test: the validator's focal lengths times this (1.01: intrinsics off by 1%%)")
    a("--target-offset-mm", type=float, default=0.0,
      help="test: render the first --offset-targets targets this far (mm) from their plan position")
    a("--offset-targets", type=int, default=1)
    a("--aa", default="16", choices=("OFF", "FXAA", "5", "8", "11", "16", "32"),
      help="Workbench anti-aliasing samples (default 16)")
    a("--no-calibrate", action="store_true",
      help="do not measure and subtract the renderer's constant sub-pixel image shift")
    a("--no-bundle", action="store_true",
      help="skip the bundle adjustment from approximate poses")
    a("--pose-error-deg", type=float, default=START_ROTATION_DEG,
      help="bundle adjustment: the approximate poses turned by this angle "
           f"(degrees, default {START_ROTATION_DEG:g})")
    a("--pose-error-pct", type=float, default=100 * START_CENTRE_SHARE,
      help="bundle adjustment: ... and moved by this share of their distance to the targets "
           f"(percent, default {100 * START_CENTRE_SHARE:g})")
    a("--seed", type=int, default=0,
      help="seed of the image noise and of the approximate poses' directions")
    a("--max-targets", type=int, default=None, help=".blend input: targets to evaluate")
    a("--quiet", action="store_true", help="print only the verdict line")
    return p


def _plan_from_blend(path, max_targets):
    """Open a .blend with a plan collection and re-evaluate its cameras (method none)."""
    import bpy

    from parisian_addon.blender import attributes
    from parisian_addon.blender import mesh as bmesh
    from parisian_addon.blender import scene as bscene
    from parisian_addon.core import planner

    bscene.load_mesh_file(path)
    plans = [c for c in bpy.data.collections if c.get(attributes.PLAN_FOR)]
    if not plans:
        raise UsageError(f"{path} has no camera plan collection (save it with --save-blend)")
    name = plans[0][attributes.PLAN_FOR]
    obj, _ = bscene.pick_object(bpy.context.scene, name)
    cams = bscene.result_cameras(name)
    if len(cams) < 2:
        raise UsageError(f"{path}: the plan for {name!r} has fewer than two cameras")
    d = cams[0].data
    res = tuple(int(v) for v in plans[0].get("parisian_resolution", (1920, 1080)))
    s = planner.PlanSettings(method="none", lens=d.lens, sensor_width=d.sensor_width,
                             sensor_height=d.sensor_height, sensor_fit=d.sensor_fit,
                             resolution=res, **({"max_targets": max_targets} if max_targets else {}))
    entries = [{"name": c.name, "subnetwork": int(c.get(attributes.SUBNETWORK, -1)),
                "matrix_world": [list(r) for r in c.matrix_world]} for c in cams]
    _, report = planner.plan(bmesh.mesh_data(obj), s, entries)
    return obj, report


def _plan_from_json(args):
    import bpy
    import numpy as np

    from parisian_addon.blender import mesh as bmesh
    from parisian_addon.blender import scene as bscene
    from parisian_addon.core import default_object, export

    report = export.load_plan(args.plan)
    if not any(t.get("observations") for t in report["targets"]):
        raise UsageError(f"{args.plan}: the plan has no observed targets")
    name = report["object"]["name"]
    if args.mesh:
        bscene.load_mesh_file(args.mesh)
        scene = bpy.context.scene
        obj, _ = bscene.pick_object(scene, args.object or (name if name in scene.objects else None))
    elif name == default_object.NAME:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        obj = bmesh.create_default_object(bpy.context)
    else:
        raise UsageError(f"the plan is for object {name!r}: give its mesh with --mesh FILE")
    md = bmesh.mesh_data(obj)
    faces = [t.get("face") for t in report["targets"]]
    if None not in faces:
        faces = np.array(faces)
        X = np.array([t["position"] for t in report["targets"]], float)
        if faces.max() >= len(md.centroids) or np.max(np.linalg.norm(
                md.centroids[faces] - X, axis=1)) > 1e-5 * report["object"].get("size", 1.0):
            raise UsageError(f"the mesh of {obj.name!r} does not match the plan's targets")
    return obj, report


def _take_optics(report, path):
    """Give the cameras of ``report`` the depth of field of the same cameras in the plan at
    ``path`` (their ``f_number`` and ``focus_distance``; the renders use them, the prediction
    stays the report's)."""
    import numpy as np

    from parisian_addon.core import export

    if not os.path.isfile(path):
        raise UsageError(f"plan file not found: {path}")
    other = export.load_plan(path)["cameras"]
    cams = report["cameras"]
    same = len(other) == len(cams) and all(
        np.allclose(a["matrix_world"], b["matrix_world"], atol=1e-6) for a, b in zip(cams, other))
    if not same:
        raise UsageError(f"--optics-from {path}: its cameras are not the plan's")
    if not any(c.get("f_number") for c in other):
        raise UsageError(f"--optics-from {path}: that plan has no depth of field (--f-number)")
    for c, o in zip(cams, other):
        c["f_number"], c["focus_distance"] = o["f_number"], o["focus_distance"]
    report.setdefault("notes", []).append(f"rendered with the depth of field of {path}")


def verdict_lines(result):
    o, t, e = result["observations"], result["triangulation"], result["normalised_error"]
    fit = result["noise"]["fit"]
    lines = [
        f"observations: {o['measured']} of {o['planned']} measured, missed {o['missed']} "
        f"{o['by_status']}, extra blobs {o.get('extra', 0)} "
        f"({o.get('extra_near_unlisted_target', 0)} at an unlisted target)",
        f"image noise fit: a {fit['a']:.2f} ({'free' if fit['a_free'] else 'fixed'}), "
        f"b {fit['b']:.3g}, g {fit['g']:.3g} px, reduced chi2 {fit['reduced_chi2']:.2f}; "
        f"residual RMS {result['noise']['residual_rms_px']:.4f} px",
        f"3D error ({t['method']}, {t['n_targets']} targets): RMS {t['rms_error_mm']:.4f} mm, "
        f"worst {t['worst_error_mm']:.4f} mm; predicted RMS {t['predicted_rms_mm']:.4f} mm "
        f"(ratio {t['rms_ratio']:.2f})",
        f"e = d^T Sigma^-1 d: mean {e['mean']:.2f} (chi2(3): 3), median {e['median']:.2f} "
        f"(2.37), KS {e['ks']:.3f}; variance factor {result['variance_factor']['value']:.2f}",
    ]
    b = result.get("bundle")
    if b is not None:
        lines.append(_bundle_line(b))
    d = result["decision"]
    lines.append("PASS: the measured errors agree with the prediction" if d["pass"] else
                 f"FAIL: {_failed(d)}")
    return lines


def _failed(decision):
    """The failing checks of a decision, with their values and ranges."""
    out = []
    for k, c in decision["checks"].items():
        if not c["pass"]:
            out.append(f"{k} {c['value']:.3g} not in [{c['range'][0]:.3g}, {c['range'][1]:.3g}]"
                       if "range" in c else k)
    return ", ".join(out)


def _bundle_line(b):
    """One line for the bundle adjustment from approximate poses (the result's "bundle")."""
    if b["status"] == "failed":
        return f"bundle adjustment from approximate poses: not done ({b['message']})"
    e, j = b["normalised_error"], b["joint_error"]
    verdict = "agrees" if b["decision"]["pass"] else f"disagrees ({_failed(b['decision'])})"
    return (f"bundle adjustment from approximate poses ({b['start']['rotation_deg']:g} deg, "
            f"{100 * b['start']['centre_share']:g} %; {b['iterations']} iterations"
            f"{'' if b['converged'] else ', NOT converged'}): RMS {b['rms_error_mm']:.4f} mm, "
            f"predicted {b['predicted_rms_mm']:.4f} mm (ratio {b['rms_ratio']:.2f}); mean e "
            f"{e['mean']:.2f} (model sd {e['mean_sd']:.2f}), joint {j['ratio']:.3f} "
            f"(sd {j['sd_ratio']:.3f}); variance factor {b['variance_factor']['value']:.2f}: "
            f"{verdict}")


def run(argv):
    import bpy

    from parisian_addon.blender import targets
    from parisian_addon.core import export, validation_plot

    args = build_parser().parse_args(argv)
    if not (0 <= args.pose_error_deg < 90 and 0 <= args.pose_error_pct < 100):
        raise UsageError("--pose-error-deg must be in [0, 90) and --pose-error-pct in [0, 100)")
    if not os.path.isfile(args.plan):
        raise UsageError(f"plan file not found: {args.plan}")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise UsageError(f"output {args.out} exists and is not a folder")
    if args.plan.lower().endswith(".blend"):
        obj, report = _plan_from_blend(args.plan, args.max_targets)
    else:
        obj, report = _plan_from_json(args)
    if args.optics_from:
        _take_optics(report, args.optics_from)
    if args.engine is None:
        args.engine = "CYCLES" if any(c.get("f_number") for c in report["cameras"]) \
            else "BLENDER_WORKBENCH"
    os.makedirs(args.out, exist_ok=True)
    show = (lambda f, s: None) if args.quiet else (lambda f, s: print(f"[{f * 100:5.1f}%] {s}"))
    result = targets.validate_plan(
        bpy.context.scene, obj.name, report, args.out, progress=show, target_px=args.target_px,
        engine=args.engine, resolution=args.resolution, samples=args.samples, noise=args.noise,
        blur=args.blur, focal_scale=args.focal_scale, target_offset_mm=args.target_offset_mm,
        offset_targets=args.offset_targets, seed=args.seed, aa=args.aa,
        calibrate=not args.no_calibrate, bundle=not args.no_bundle,
        pose_rotation_deg=args.pose_error_deg, pose_centre_share=args.pose_error_pct / 100.0)
    result["plan"] = {"file": os.path.abspath(args.plan), "object": obj.name,
                      "method": report["settings"]["method"], "cameras": len(report["cameras"]),
                      "targets": len(report["targets"])}
    with open(os.path.join(args.out, "validation.json"), "w") as f:
        json.dump(export.plain(result), f, indent=1)
    try:
        validation_plot.write_validation_png(result, os.path.join(args.out, "validation.png"))
    except validation_plot.MatplotlibMissing as exc:
        print(f"note: validation.png skipped: {exc}")
    lines = verdict_lines(result)
    print("\n".join(lines[-1:] if args.quiet else lines))
    return 0 if result["decision"]["pass"] else 1


def main(argv=None):
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    from parisian_addon.core.planner import PlanError
    try:
        return run(argv)
    except (UsageError, PlanError, ValueError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{PROG}: error: {exc.filename or ''} {exc.strerror or exc}".strip(), file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
