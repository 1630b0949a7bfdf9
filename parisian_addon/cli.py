"""The command line of ``scripts/plan_cameras.py`` (DESIGN 4).

Runs with the ``bpy`` wheel (``python scripts/plan_cameras.py ARGS``) and inside Blender
(``blender -b [file.blend] --python scripts/plan_cameras.py -- ARGS``). Bad input ends with one
line on stderr and exit status 2; no output file is left behind by a failed run.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import uuid
import time

from .core.planner import METHODS, PlanError, PlanSettings

PROG = "plan_cameras"


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def _resolution(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"resolution must look like 1920x1080, not {text!r}") from None
    return (w, h)


def _center(text):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"centre must be x,y,z, not {text!r}")
    return tuple(v)


def build_parser():
    d = PlanSettings()
    p = _Parser(prog=PROG, description="Plan a photogrammetric camera network (Parisian evolution).")
    a = p.add_argument
    a("--mesh", help=".obj .ply .stl .glb/.gltf or .blend; none: the built-in test object")
    a("--object", help="the mesh object to plan for (default: the only or active mesh)")
    a("--cameras", type=int, default=d.cameras, help="M, cameras in the network (paper: 9)")
    a("--subnet-size", type=int, default=d.subnet_size, help="N, cameras per subnetwork (paper: 3)")
    a("--regions", type=int, default=d.regions, help="R, object regions (paper: 6)")
    a("--retag", action="store_true", help="re-tag regions automatically even if painted")
    a("--population", type=int, default=d.population, help="individuals (paper: 30)")
    a("--generations", type=int, default=d.generations, help="generations (paper: 100)")
    a("--seed", type=int, default=d.seed)
    a("--method", choices=METHODS, default=d.method)
    a("--cameras-from", help="plan JSON whose cameras are evaluated (--method none) or seed the run")
    a("--lambda1", type=float, default=d.lambda1)
    a("--lambda2", type=float, default=d.lambda2)
    a("--sharing-radius", type=float, default=d.sharing_radius,  # [engine branch] help
      help="sigma_sh on the unit sphere (0: 0.75 paper, 1.0 improved)")
    a("--parisian-variant", choices=("improved", "paper"), default=d.parisian_variant,  # [engine branch]
      help="improved (default) or the paper's exact procedure")
    a("--refine", action=argparse.BooleanOptionalAction, default=d.refine,  # [engine branch]
      help="refine the engine's network (grid climb, exact polish); default on")
    a("--min-spacing", type=float, default=d.min_camera_spacing_deg,  # [engine branch]
      help="minimum angle between two cameras, degrees, seen from the centre (0: off)")
    a("--max-incidence", type=float, default=d.max_incidence, help="degrees")
    a("--capture-fraction", type=float, default=d.capture_fraction,
      help="share of a region's targets that must be reconstructable (paper: 1.0)")
    a("--radius", type=float, default=None, help="viewing sphere radius, scene units")
    a("--center", type=_center, default=None, help="viewing sphere centre x,y,z")
    a("--elevation-min", type=float, default=d.elevation_min, help="degrees")
    a("--elevation-max", type=float, default=d.elevation_max, help="degrees")
    a("--grid-step", type=float, default=d.grid_step, help="visibility database step, degrees")
    a("--covariance", choices=("linear", "ml"), default=d.covariance)
    a("--lens", type=float, default=d.lens, help="focal length, mm")
    a("--sensor-width", type=float, default=d.sensor_width, help="mm")
    a("--resolution", type=_resolution, default=d.resolution, help="WxH pixels")
    a("--max-targets", type=int, default=d.max_targets)
    a("--out", help="write the plan report JSON here")
    a("--save-blend", help="save the scene with the camera collections")
    a("--render", help="render one image per camera into this folder")
    a("--render-samples", type=int, default=16, help="samples per pixel (default 16)")
    a("--render-engine", default="CYCLES",
      choices=("CYCLES", "BLENDER_EEVEE", "BLENDER_EEVEE_NEXT", "BLENDER_WORKBENCH"),
      help="render engine (default CYCLES, on the CPU)")
    a("--render-resolution", type=_resolution, default=None,
      help="WxH of the renders (default: the planning resolution; K is scaled to it)")
    a("--render-no-denoise", action="store_true",
      help="switch Cycles denoising off for the renders (default: the scene's setting)")
    a("--export-colmap", help="write a COLMAP text model into this folder")
    a("--export-nerf", help="write a NeRF transforms.json (images: the --render folder, else "
                            "an 'images' folder next to it)")
    a("--summary-png", nargs="?", const="", default=None, metavar="FILE",
      help="write a PNG precision summary; without FILE: <out>_summary.png next to --out")
    a("--quiet", action="store_true", help="print only the summary line")
    return p


def settings_from_args(args) -> PlanSettings:
    s = PlanSettings(
        method=args.method, cameras=args.cameras, subnet_size=args.subnet_size,
        regions=args.regions, population=args.population, generations=args.generations,
        seed=args.seed, lambda1=args.lambda1, lambda2=args.lambda2,
        sharing_radius=args.sharing_radius, max_incidence=args.max_incidence,
        capture_fraction=args.capture_fraction, radius=args.radius,
        center=args.center, elevation_min=args.elevation_min, elevation_max=args.elevation_max,
        grid_step=args.grid_step, covariance=args.covariance, lens=args.lens,
        sensor_width=args.sensor_width, resolution=args.resolution, max_targets=args.max_targets,
        retag_regions=args.retag, parisian_variant=args.parisian_variant,  # [engine branch]
        refine=args.refine, min_camera_spacing_deg=args.min_spacing)
    s.validate()
    return s


def _check_output_targets(args):
    for path in (args.out, args.save_blend, args.export_nerf):
        if path:
            parent = os.path.dirname(os.path.abspath(path)) or "."
            if os.path.isdir(path):
                raise UsageError(f"output {path} is a folder, a file name is needed")
            if os.path.exists(parent) and not os.path.isdir(parent):
                raise UsageError(f"cannot write {path}: {parent} is not a folder")
    for path in (args.render, args.export_colmap):
        if path and os.path.exists(path) and not os.path.isdir(path):
            raise UsageError(f"output {path} exists and is not a folder")


def _read_cameras(path):
    from .core.export import read_json
    data = read_json(path, "cameras")
    cams = data.get("cameras") if isinstance(data, dict) else None
    if not isinstance(cams, list) or not cams:
        raise UsageError(f"{path} has no 'cameras' list")
    return cams


class _Outputs:
    """Files are written to temporaries and moved into place only when the whole run succeeded."""

    def __init__(self):
        self.pending = []

    def temp_for(self, path):
        path = os.path.abspath(path)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        tmp = os.path.join(os.path.dirname(path),
                           f".partial-{uuid.uuid4().hex[:12]}{os.path.splitext(path)[1]}")
        self.pending.append((tmp, path))
        return tmp

    def commit(self):
        for tmp, path in self.pending:
            os.replace(tmp, path)
        self.pending = []

    def discard(self):
        for tmp, _ in self.pending:
            for leftover in (tmp, tmp + "1"):  # Blender may also leave a .blend1 backup
                if os.path.exists(leftover):
                    os.remove(leftover)
        self.pending = []


def summary_lines(report):
    s, o, f = report["summary"], report["object"], report["fitness"]
    mm = lambda v: "inf" if v is None or not math.isfinite(v) else f"{v:.4f} mm"
    lines = [
        f"object {o['name']}: {o['n_faces']} faces, {o['n_targets']} targets "
        f"({o['n_excluded']} excluded: no two allowed views), {o['n_regions']} regions "
        f"({o['regions_source']}), sphere radius {o['sphere_radius']:.3f}",
        f"method {report['settings']['method']}: {len(report['cameras'])} cameras, "
        f"global fitness {f['global']:.6g} ({f['covariance_model']})",
        f"coverage {s['coverage'] * 100:.1f}% of targets reconstructable, all regions captured: "
        f"{s['all_regions_captured']}",
        f"target sigma (sqrt trace): worst {mm(s['worst_sigma_total_mm'])}, "
        f"RMS {mm(s['rms_sigma_total_mm'])}, relative precision 1:{s['relative_precision']:.0f}",
    ]
    per_region = {g["index"]: g for g in s.get("precision", {}).get("regions", [])}
    unit_mm = s.get("precision", {}).get("mm_per_unit", 1000.0)
    for r in report["regions"]:
        f1 = r["f1"]
        g = per_region.get(r["index"])
        extra = (f", sigma worst {mm(g['worst_sigma_mm'])} RMS {mm(g['rms_sigma_mm'])}"
                 if g else "")
        lines.append(f"  region {r['index']}: {r['n_targets']} targets, captured {r['captured']}"
                     f"{extra}, worst coordinate sigma {mm(math.sqrt(f1) * unit_mm if f1 else None)}")
    if "precision" in s:
        from .core.summary_plot import precision_lines
        lines.extend(precision_lines(report))
    t = report["timing"]
    lines.append(f"time: visibility {t['visibility_s']:.2f} s, optimise {t['optimise_s']:.2f} s, "
                 f"total {t['total_s']:.2f} s")
    return lines


def run(argv):
    import bpy

    from .blender import mesh as bmesh
    from .blender import scene as bscene
    from .core import planner

    t0 = time.perf_counter()
    args = build_parser().parse_args(argv)
    settings = settings_from_args(args)
    _check_output_targets(args)
    seed_cameras = _read_cameras(args.cameras_from) if args.cameras_from else None
    if settings.method == "none" and not seed_cameras:
        raise UsageError("--method none needs --cameras-from FILE")
    if args.mesh:
        bscene.load_mesh_file(args.mesh)
        obj = bscene.pick_object(bpy.context.scene, args.object)
    elif args.object:
        obj = bscene.pick_object(bpy.context.scene, args.object)
    else:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        obj = bmesh.create_default_object(bpy.context)
    mesh = bmesh.mesh_data(obj)
    problem, report = planner.plan(mesh, settings, seed_cameras)
    report["timing"]["total_s"] = time.perf_counter() - t0
    outputs = _Outputs()
    from .core import export
    from .core import summary_plot
    summary_plot.add_precision_summary(report)
    folders = []  # folder outputs: staged in hidden sibling folders, moved into place at the end
    try:
        if args.summary_png is not None and not (args.summary_png or args.out):
            raise UsageError("--summary-png without a FILE needs --out (it goes next to it)")
        staged = {}
        for key in ("render", "export_colmap"):
            if getattr(args, key):
                folders.append(export.StagedFolder(getattr(args, key)))
                staged[key] = folders[-1].tmp
        if args.save_blend or args.render:
            bscene.build_result(bpy.context.scene, obj.name, report)
        if args.render:
            from .blender import render
            if args.render_samples < 1:
                raise UsageError("--render-samples must be at least 1")
            done = render.render_plan(bpy.context.scene, obj.name, report, staged["render"],
                                      samples=args.render_samples, engine=args.render_engine,
                                      resolution=args.render_resolution,
                                      denoise=False if args.render_no_denoise else None)
            if not args.quiet:
                n = len(done["images"])
                print(f"rendered {n} images in {done['seconds']:.1f} s "
                      f"({done['seconds'] / max(n, 1):.2f} s each) into {args.render}")
        # the exports describe the rendered images when there are renders (--render-resolution)
        exported = export.with_render_cameras(report, done["images"]) if args.render else report
        if args.export_colmap:
            export.write_colmap(exported, staged["export_colmap"])
        if args.export_nerf:
            try:
                tmp = outputs.temp_for(args.export_nerf)
            except OSError as exc:
                raise UsageError(f"cannot write {args.export_nerf}: {exc.strerror or exc}") from None
            export.write_nerf(exported, tmp, image_dir=args.render)
        if args.summary_png is not None:
            png = args.summary_png or os.path.splitext(args.out)[0] + "_summary.png"
            if os.path.isdir(png):
                raise UsageError(f"output {png} is a folder, a file name is needed")
            try:
                tmp = outputs.temp_for(png)
            except OSError as exc:
                raise UsageError(f"cannot write {png}: {exc.strerror or exc}") from None
            try:
                summary_plot.write_summary_png(report, tmp)
            except summary_plot.MatplotlibMissing as exc:
                outputs.pending.remove((tmp, os.path.abspath(png)))
                print(f"note: summary PNG {png} skipped: {exc}")
        if args.save_blend:
            from .blender import precision
            precision.write_sigma_colors(obj, report)
        if args.out:
            export.write_report(outputs.temp_for(args.out), report)
        if args.save_blend:
            tmp = outputs.temp_for(args.save_blend)
            bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True)
        for folder in folders:
            folder.commit()
        outputs.commit()
    except BaseException:
        outputs.discard()
        for folder in folders:
            folder.discard()
        raise
    lines = summary_lines(report)
    print("\n".join(lines[-1:] if args.quiet else lines))
    return report


def main(argv=None):
    """Entry point; returns the process exit status."""
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    try:
        run(argv)
    except (UsageError, PlanError, ValueError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output that cannot be written
        where = f" {exc.filename}" if exc.filename else ""
        print(f"{PROG}: error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0
