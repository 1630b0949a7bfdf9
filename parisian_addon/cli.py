"""The command line of ``scripts/plan_cameras.py`` (docs/design.md, "Command line").

Runs with the ``bpy`` wheel (``python scripts/plan_cameras.py ARGS``) and inside Blender
(``blender -b [file.blend] --python scripts/plan_cameras.py -- ARGS``). Bad input ends with one
line on stderr and exit status 2; no output file is left behind by a failed run.
"""
from __future__ import annotations

import argparse
import os
import sys
import uuid
import time

from .core import settings
from .core.planner import PlanError
from .core.report import UNIT_MM, summary_lines, summary_text
from .core.settings import PlanSettings

PROG = "plan_cameras"


class UsageError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    """argparse that raises ``UsageError`` (one line, exit 2) instead of exiting."""

    def error(self, message):
        raise UsageError(message)


def parse_resolution(text):
    """"1920x1080" -> (1920, 1080)."""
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


def _cameras(text):
    """M: a whole number, or "auto" (the fewest cameras, ``PlanSettings.cameras_auto``)."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"cameras must be a whole number or auto, not "
                                         f"{text!r}") from None


def _focus(text):
    """--focus: "auto", "centre" (or "center") or a distance (scene units, above 0)."""
    word = text.strip().lower()
    if word in ("auto", "centre", "center"):
        return "centre" if word == "center" else word
    try:
        value = float(word)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"focus must be auto, centre or a distance above 0, "
                                         f"not {text!r}")
    return value


def _angles(text):
    """"15,45" -> (15.0, 45.0): the turntable's ring elevations."""
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if not v:
        raise argparse.ArgumentTypeError(f"ring elevations must look like 15,45, not {text!r}")
    return v


_TYPES = {"resolution": parse_resolution, "center": _center, "cameras": _cameras,
          "ring_elevations": _angles}


def _add_setting(group, f):
    """One command-line option for a settings field, from its schema metadata."""
    m = f.metadata
    flag = m["cli"] if isinstance(m["cli"], str) else "--" + f.name.replace("_", "-")
    unit = {"deg": "degrees", "scene": "scene units", "mm": "mm", "px": "pixels"}.get(m["unit"])
    text = m["help"] + (f" [{unit}]" if unit and unit not in m["help"] else "")
    if f.type == "bool":
        if f.default:
            group.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction,
                               default=True, help=text)
        else:
            group.add_argument(flag, dest=f.name, action="store_true", help=text)
        return
    kind = _TYPES.get(f.name) or {"int": int, "str": str}.get(f.type.split(" ")[0], float)
    choices = [v for v, _, _ in m["items"]] if m["items"] else None
    group.add_argument(flag, dest=f.name, type=kind, default=f.default, choices=choices,
                       help=text.replace("%", "%%"))


def build_parser():
    """The options: every field of the settings schema, then inputs and outputs."""
    p = Parser(prog=PROG, description="Plan a photogrammetric camera network (Parisian evolution).")
    a = p.add_argument
    a("--mesh", help=".obj .ply .stl .glb/.gltf or .blend; none: the built-in test object")
    a("--object", help="the mesh object to plan for (default: the only or active mesh)")
    a("--cameras-from", help="plan JSON whose cameras are evaluated (--method none) or seed the run")
    a("--unit", choices=tuple(UNIT_MM), help="the length unit of an .obj .ply .stl file (and of "
      "the built-in object); default m. A .blend keeps its own unit scale, glTF is metres")
    groups = {g: p.add_argument_group(f"{g} settings") for g in settings.GROUPS}
    for f in settings.schema():
        if f.metadata["cli"]:
            _add_setting(groups[f.metadata["group"]], f)
    groups["camera"].add_argument(
        "--focus", type=_focus, default="auto", metavar="auto|centre|DISTANCE",
        help="where each shot focuses, with --f-number: auto (where it keeps the most of its "
             "targets sharp; default), centre (the plane through the viewing sphere's centre) or "
             "a distance along the optical axis [scene units]")
    out = p.add_argument_group("outputs")
    a = out.add_argument
    a("--out", help="write the plan report JSON here")
    a("--save-blend", help="save the scene with the camera collections")
    a("--render", help="render one image per camera into this folder")
    a("--render-samples", type=int, default=16, help="samples per pixel (default 16)")
    a("--render-engine", default="CYCLES",
      choices=("CYCLES", "BLENDER_EEVEE", "BLENDER_EEVEE_NEXT", "BLENDER_WORKBENCH"),
      help="render engine (default CYCLES, on the CPU)")
    a("--render-resolution", type=parse_resolution, default=None,
      help="WxH of the renders (default: the planning resolution; K is scaled to it)")
    a("--render-no-denoise", action="store_true",
      help="switch Cycles denoising off for the renders (default: the scene's setting)")
    a("--export-colmap", help="write a COLMAP text model into this folder")
    a("--export-nerf", help="write a NeRF transforms.json (images: the --render folder, else "
                            "an 'images' folder next to it)")
    a("--summary-png", nargs="?", const="", default=None, metavar="FILE",
      help="write a PNG precision summary; without FILE: <out>_summary.png next to --out")
    a("--shot-list", metavar="FILE.csv", help="write the shot list (one row per shot: ring, "
      "stop, turntable angle, elevation, tripod distance, height, tilt, pose) as CSV and print "
      "it; --cameras-from reads it back")
    a("--shot-sheet", metavar="FILE.png", help="write a printable sheet of the shot list: a top "
      "view with the stops, the table, the expected coverage and precision")
    a("--quiet", action="store_true", help="print only the headline figures")
    return p


def settings_from_args(args) -> PlanSettings:
    """The validated settings of parsed arguments."""
    values = {f.name: getattr(args, f.name) for f in settings.schema() if f.metadata["cli"]}
    focus = getattr(args, "focus", "auto")
    if isinstance(focus, float):
        values["focus"], values["focus_distance"] = "distance", focus
    else:
        values["focus"] = focus
    if values["cameras"] == "auto":   # M is chosen by the plan: three subnetworks until then
        values["cameras"], values["cameras_auto"] = 3 * values["subnet_size"], True
    s = PlanSettings(**values)
    s.validate()
    return s


def _check_output_targets(args):
    for path in (args.out, args.save_blend, args.export_nerf, args.shot_list, args.shot_sheet):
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
    if path.lower().endswith(".csv"):   # a shot list (core/shots.py): what was really shot
        from .core import shots
        try:
            return shots.read_csv(path)
        except shots.ShotListError as exc:
            raise UsageError(str(exc)) from None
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


def _load_object(args):
    """Load the input and return the object to plan for; ``--unit`` sets the unit of OBJ, PLY
    and STL files (and of the built-in object); a .blend keeps its own unit scale, glTF is in
    metres by its specification."""
    import bpy

    from .blender import mesh as bmesh
    from .blender import scene as bscene
    ext = os.path.splitext(args.mesh)[1].lower() if args.mesh else None
    if args.unit and ext in (".blend", ".glb", ".gltf"):
        raise UsageError(f"--unit applies to .obj .ply .stl files and the built-in object: "
                         f"{'a .blend keeps its own unit scale' if ext == '.blend' else 'glTF is in metres by its specification'}")
    if args.mesh:
        bscene.load_mesh_file(args.mesh)
    elif not args.object:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        obj = bmesh.create_default_object(bpy.context)
    if args.mesh or args.object:
        obj, note = bscene.pick_object(bpy.context.scene, args.object)
        if note and not args.quiet:
            print(note)
    if args.unit:
        units = bpy.context.scene.unit_settings
        units.system = 'IMPERIAL' if args.unit == "in" else 'METRIC'
        units.scale_length = UNIT_MM[args.unit] / 1000.0
    return obj


class _Progress:
    """One updating line on stderr (a terminal only): the database, then the generations."""

    def __init__(self):
        self.last = 0.0

    def __call__(self, pipeline):
        now = time.perf_counter()
        if now - self.last < 0.2:
            return True
        self.last = now
        if pipeline.phase == "prepare":
            text = f"visibility database {100 * pipeline.db_fraction:3.0f}%"
        else:
            text = f"generation {pipeline.generation}/{pipeline.total_generations}"
        sys.stderr.write(f"\r{PROG}: {text}   ")
        sys.stderr.flush()
        return True

    def close(self):
        sys.stderr.write("\r" + " " * 60 + "\r")
        sys.stderr.flush()


def run(argv):
    import bpy

    from .blender import attributes
    from .blender import mesh as bmesh
    from .blender import scene as bscene
    from .core import planner

    t0 = time.perf_counter()
    args = build_parser().parse_args(argv)
    settings = settings_from_args(args)
    _check_output_targets(args)
    seed_cameras = _read_cameras(args.cameras_from) if args.cameras_from else None
    if settings.method == "none" and not seed_cameras and settings.rig == "sphere":
        raise UsageError("--method none needs --cameras-from FILE")
    candidates = None
    if settings.rig == "candidates":   # read before the plan: a bad file fails at once
        from .core import rigs
        candidates = rigs.read_candidates(settings.candidates)
    obj = _load_object(args)
    scene = bpy.context.scene
    occluders = bmesh.scene_occluders(scene, obj, settings.occluders)
    mesh = bmesh.mesh_data(obj, occluders=occluders)
    settings, retagged = attributes.retag_if_stale(obj, settings)   # a .blend saved from the UI
    progress = _Progress() if sys.stderr.isatty() and not args.quiet else None
    _, report = planner.plan(mesh, settings, seed_cameras, progress,
                             mm_per_unit=bmesh.mm_per_unit(scene), candidates=candidates)
    if retagged:
        report["notes"].append(retagged)
    if progress is not None:
        progress.close()
    report["timing"]["total_s"] = time.perf_counter() - t0
    outputs = _Outputs()
    from .core import export, summary_png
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
                summary_png.write_summary_png(report, tmp)
            except summary_png.MatplotlibMissing as exc:
                outputs.pending.remove((tmp, os.path.abspath(png)))
                print(f"note: summary PNG {png} skipped: {exc}")
        if args.save_blend:
            if attributes.write_sigma_colors(obj, report) == "nearest" and not args.quiet:
                print("note: modifiers change the face count: in the saved scene each face "
                      "shows the precision of its nearest target")
        from .core import shots
        if args.shot_list:
            shots.write_csv(report["shots"], outputs.temp_for(args.shot_list),
                            report["object"].get("unit", ""))
        if args.shot_sheet:
            try:
                shots.write_sheet(report, outputs.temp_for(args.shot_sheet))
            except summary_png.MatplotlibMissing as exc:
                outputs.pending.pop()
                print(f"note: shot sheet {args.shot_sheet} skipped: {exc}")
        if args.out:
            export.write_report(outputs.temp_for(args.out), report)
        if args.save_blend:
            tmp = outputs.temp_for(args.save_blend)
            from .blender.render import stdout_silenced
            with stdout_silenced():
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
    if args.shot_list or args.shot_sheet or settings.rig != "sphere":
        from .core import shots
        lines += shots.table_lines(report["shots"], report["object"].get("unit", ""))
    print(summary_text(report) if args.quiet else "\n".join(lines))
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
