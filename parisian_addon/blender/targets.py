"""Validation of a plan in Blender: circular targets on the surface, renders, measurements.

``validate_steps`` is the whole validation as a generator (one slice per ``next``: adding the
targets, one render + its measurements per camera, the analysis), yielding ``(fraction, label)``
and returning the result dict of ``core.measure.analyse`` with the detection bookkeeping and
the bundle adjustment from approximate poses (``core.adjust.analyse_bundle``, the "bundle"
section); a UI timer drives it and cancels with ``gen.close()``; ``validate_plan`` runs it to
completion.

Targets: a disc per plan target (``target_discs``), all of them one mesh object in their own
collection, removed afterwards.

Rendering reuses ``render.render_steps`` (camera objects, resolution, restoring its settings).
Workbench (default; it runs in the ``bpy`` wheel in background mode): flat lighting, object
colours, targets white on objects made dark, the Raw view transform, no dithering, 32-sample
anti-aliasing, transparent film (intensity = linear grey times alpha). Cycles: the targets are
emissive and the scene's meshes holdouts (they occlude, but render transparent). Every display, colour-management and object
colour setting changed is restored, and everything added is removed, also on cancel or error.
"""
from __future__ import annotations

import math
import os
import time
from typing import NamedTuple

import bpy
import numpy as np

from ..core import adjust, measure
from ..core import bundle as bundle_criterion
from ..core import camera as cam
from . import mesh as bmesh
from . import render
from .target_discs import (MIN_SHARE, TAG, add_targets, disc_sizes, remove_targets, rim_hidden,
                           tangents)

DARK = (0.05, 0.05, 0.05, 1.0)
ENGINES = ("BLENDER_WORKBENCH", "CYCLES")


class _LookState:
    """Snapshot and restore of the display, colour-management and object colour settings."""

    SHADING = ("light", "color_type", "show_shadows", "show_cavity", "show_object_outline",
                "show_specular_highlight", "show_xray", "show_backface_culling")

    def __init__(self, scene):
        self.scene = scene
        sh, vs = scene.display.shading, scene.view_settings
        self.shading = {k: getattr(sh, k) for k in self.SHADING}
        self.display = {"render_aa": scene.display.render_aa}
        self.view = {k: getattr(vs, k) for k in ("view_transform", "look", "exposure", "gamma")}
        self.dither = scene.render.dither_intensity
        self.colors = {ob.name: tuple(ob.color) for ob in scene.objects if ob.type == 'MESH'}
        self.holdout = {name: scene.objects[name].is_holdout for name in self.colors}

    def apply_workbench(self, aa):
        s = self.scene
        sh = s.display.shading
        sh.light, sh.color_type = 'FLAT', 'OBJECT'
        for k in self.SHADING[2:]:
            setattr(sh, k, False)
        s.display.render_aa = aa
        self.apply_common()
        for name in self.colors:
            s.objects[name].color = DARK

    def apply_cycles(self):
        """The scene's meshes as holdouts: they hide what is behind them but render transparent,
        so the emissive discs are the only thing in the image."""
        self.apply_common()
        for name in self.colors:
            self.scene.objects[name].is_holdout = True

    def apply_common(self):
        vs = self.scene.view_settings
        vs.view_transform, vs.look, vs.exposure, vs.gamma = 'Raw', 'None', 0.0, 1.0
        self.scene.render.dither_intensity = 0.0

    def restore(self):
        s = self.scene
        for k, v in self.shading.items():
            setattr(s.display.shading, k, v)
        s.display.render_aa = self.display["render_aa"]
        vs = s.view_settings
        vs.view_transform = self.view["view_transform"]
        vs.look, vs.exposure, vs.gamma = self.view["look"], self.view["exposure"], self.view["gamma"]
        s.render.dither_intensity = self.dither
        for name, c in self.colors.items():
            ob = s.objects.get(name)
            if ob is not None:
                ob.color = c
                ob.is_holdout = self.holdout[name]


def calibrate_offset(engine, aa, samples, target_px, out_dir, size=(320, 240), grid=(6, 4)):
    """The renderer's constant image shift (px): Workbench's anti-aliasing jitter pattern does
    not average to the pixel centre (about 0.1 px at 32 samples), a fixed sub-pixel principal
    point offset of the synthetic camera. Rendered in a temporary scene (the user's scene is not
    touched): a grid of fronto-parallel discs of ``target_px`` pixels at known sub-pixel
    positions, measured like the targets. Returns {"offset": [du, dv], "std": [su, sv], "n"}:
    the mean and spread of measured minus true centres."""
    from ..core import camera as cam
    from mathutils import Matrix

    sc = bpy.data.scenes.new("Parisian validation calibration")
    data = bpy.data.cameras.new("Parisian calibration camera")
    co = bpy.data.objects.new(data.name, data)
    try:
        sc.collection.objects.link(co)
        loc = np.array([0.0, 0.0, 10.0])
        Mw = cam.matrix_world(loc, *cam.look_at_rotation(loc, [0.0, 0.0, 0.0]))
        co.matrix_world = Matrix(Mw.tolist())
        sc.camera = co
        W, H = size
        K = cam.Intrinsics(data.lens, data.sensor_width, data.sensor_height, data.sensor_fit,
                           W, H).K()
        P = cam.projection_matrix(K, Mw)
        f = K[0, 0]
        nx, ny = grid
        step = min(W / (nx + 1), H / (ny + 1)) * 10.0 / f
        rng = np.random.default_rng(7)
        g = np.stack(np.meshgrid(np.arange(nx) - (nx - 1) / 2, np.arange(ny) - (ny - 1) / 2),
                     -1).reshape(-1, 2) * step
        C = np.c_[g + rng.uniform(-0.3, 0.3, g.shape) * 10.0 / f, np.zeros(len(g))]
        r = 0.5 * target_px * 10.0 / f
        add_targets(sc, C, np.tile([0.0, 0.0, 1.0], (len(C), 1)), np.full(len(C), r), engine)
        rs = sc.render
        rs.engine = engine
        rs.resolution_x, rs.resolution_y, rs.resolution_percentage = W, H, 100
        rs.film_transparent = True
        rs.image_settings.file_format, rs.image_settings.color_mode = 'PNG', 'RGBA'
        rs.dither_intensity = 0.0
        sc.view_settings.view_transform = 'Raw'
        if engine == "BLENDER_WORKBENCH":
            sh = sc.display.shading
            sh.light, sh.color_type = 'FLAT', 'OBJECT'
            sc.display.render_aa = aa
        else:
            sc.cycles.samples, sc.cycles.use_denoising, sc.cycles.device = samples, False, 'CPU'
            sc.world = bpy.data.worlds.new("Parisian calibration world")
            sc.world.color = (0.0, 0.0, 0.0)
        path = os.path.join(out_dir, "calibration.png")
        os.makedirs(out_dir, exist_ok=True)
        rs.filepath = path
        with render.stdout_silenced(True):
            bpy.ops.render.render(write_still=True, scene=sc.name)
        img = load_intensity(path)
        pred, _ = measure.project(P[None], C)
        d = []
        for p in pred[:, 0]:
            m = measure.measure_target(img, p, 1.5 * target_px + 6.0)
            if m["status"] == "ok":
                d.append(np.asarray(m["uv"]) - p)
        if len(d) < len(C) // 2:
            raise RuntimeError("calibration: the discs were not found in the calibration render")
        d = np.array(d)
        return {"offset": d.mean(0).tolist(), "std": d.std(0).tolist(), "n": len(d)}
    finally:
        world = sc.world
        for c in [c for c in sc.collection.children if c.get(TAG)]:
            remove_targets(c)
        bpy.data.objects.remove(co)
        bpy.data.cameras.remove(data)
        bpy.data.scenes.remove(sc)
        if world is not None and world.users == 0:
            bpy.data.worlds.remove(world)


def load_intensity(path):
    """A rendered PNG as linear intensity (H, W), rows top-down: grey (mean of RGB) times alpha
    (the renders are made with the Raw view transform, so the values are linear)."""
    img = bpy.data.images.load(path, check_existing=False)
    try:
        img.colorspace_settings.name = 'Non-Color'
        w, h = img.size
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    px = px.reshape(h, w, 4)[::-1]
    return px[..., :3].mean(axis=2) * px[..., 3]


def _check_input(scene, object_name, report, engine, target_px, pose_rotation_deg,
                 pose_centre_share):
    """The scene object to validate. ValueError for an unknown engine, a target size (pixels)
    not above 0, approximate poses turned 90 degrees or more or moved their whole distance to
    the targets or more, a plan without observed targets, or no such object."""
    if engine not in ENGINES:
        raise ValueError(f"unknown validation engine {engine!r} (one of {', '.join(ENGINES)})")
    if target_px <= 0:
        raise ValueError("the target size must be positive (pixels)")
    lens = [c["f_number"] for c in report.get("cameras", []) if c.get("f_number")]
    if lens and engine != "CYCLES":
        raise ValueError(f"the plan's cameras have a depth of field (f/{lens[0]:g}): validate it "
                         f"with Cycles (Workbench's depth of field is a screen-space "
                         f"approximation)")
    if not (0 <= pose_rotation_deg < 90 and 0 <= pose_centre_share < 1):
        raise ValueError("the approximate poses' errors must be below 90 degrees and below their "
                         f"distance to the targets (got {pose_rotation_deg:g} degrees, "
                         f"{100 * pose_centre_share:g} %)")
    targets = report.get("targets") or []
    if not targets or not any(t.get("observations") for t in targets):
        raise ValueError("the plan has no observed targets to validate")
    obj = scene.objects.get(object_name)
    if obj is None:
        raise ValueError(f"no object named {object_name!r} in the scene")
    return obj


def _moved_targets(report, observations, P_true, ref, count):
    """The targets a ``target_offset_mm`` check moves: the first ``count`` observed ones that
    take part in the plan's bundle adjustment (the known-pose and the bundle analyses must then
    both catch them), or the first observed ones when none does. ``observations``: (target,
    observation) pairs; ``ref`` (T, 3): the disc centres."""
    planned = np.zeros((len(report["targets"]), len(report["cameras"])), bool)
    for i, o in observations:
        planned[i, int(o["camera"])] = True
    observed = np.nonzero(planned.any(axis=1))[0].tolist()
    try:
        in_bundle, _ = bundle_criterion.members(P_true, ref, planned,
                                                np.where(planned, 1.0, np.inf))
    except np.linalg.LinAlgError:
        in_bundle = np.zeros(len(report["targets"]), bool)
    return ([i for i in observed if in_bundle[i]] or observed)[:int(count)]


class _Expected(NamedTuple):
    """What each image should show, in pixels unless said: per target the drawn and nominal disc
    radii (T,), scene units; per target and camera the predicted centre (T, C, 2) from the
    validator's projections, the depth (T, C), scene units, and whether the rim is hidden
    (T, C); per camera the focal length (C,) of the true projections and the observations
    {camera: [(target, observation)]}; the search window's half size, the largest centroid
    offset accepted and the renderer's constant shift (2,)."""
    radii: np.ndarray
    nominal: np.ndarray
    pred: np.ndarray
    depth: np.ndarray
    hidden: np.ndarray
    focal_px: np.ndarray
    by_camera: dict
    half_px: float
    max_offset_px: float
    shift_px: np.ndarray


def _measure_image(img, c, expected):
    """The measurements of the targets camera ``c`` observes in its image ``img`` (linear
    intensity (H, W)), the shift taken off their centroids, and the centroids claimed (pixels).
    Status "crowded" for a disc the spacing cap made too small, "partial" for one whose rim is
    hidden."""
    e = expected
    measurements, claimed = [], []
    for i, o in e.by_camera.get(c, []):
        r_px = e.radii[i] * e.focal_px[c] / e.depth[i, c]
        area = math.pi * r_px ** 2 * math.cos(math.radians(o["incidence_deg"]))
        if e.radii[i] < MIN_SHARE * e.nominal[i]:  # too close to another target
            m = {"status": "crowded", "uv": None, "area": 0.0, "n_blobs": 0}
        else:
            m = measure.measure_target(img, e.pred[i, c] + e.shift_px, e.half_px,
                                       max_offset=e.max_offset_px)
        if e.hidden[i, c] and m["status"] == "ok":
            m["status"] = "partial"
        if m["uv"] is not None:
            m["uv"] = [m["uv"][0] - e.shift_px[0], m["uv"][1] - e.shift_px[1]]
        m.update(target=i, camera=c, incidence_deg=float(o["incidence_deg"]),
                 area_expected=area,
                 predicted=[float(v) for v in e.pred[i, c]])
        measurements.append(m)
        if m["uv"] is not None:
            claimed.append(m["uv"])
    return measurements, claimed


def _render_and_measure(scene, object_name, report, img_dir, drawn, normals, expected, rng, *,
                        engine, aa, samples, resolution, noise, blur):
    """Generator: the discs added at ``drawn`` (T, 3) facing ``normals``, then one render and
    its measurements per ``next`` (images degraded by ``noise`` and ``blur``, see
    ``validate_steps``), yielding ``(fraction, label)``. The look is restored and the discs
    removed at the end, on ``close`` and on error. Returns (measurements, the unclaimed blobs of
    each image, render seconds, measuring seconds)."""
    yield 0.03, "adding targets"
    look = _LookState(scene)
    coll = add_targets(scene, drawn, normals, expected.radii, engine)
    measurements, extra = [], []
    gen = None
    try:
        if engine == "BLENDER_WORKBENCH":
            look.apply_workbench(aa)
        else:
            look.apply_cycles()
        gen = render.render_steps(scene, object_name, report, img_dir, samples=samples,
                                  engine=engine, resolution=resolution, transparent=True,
                                  denoise=False)
        t_render = t_measure = 0.0
        ncam = len(report["cameras"])
        while True:
            t1 = time.perf_counter()
            try:
                done, total, path = next(gen)
            except StopIteration:
                break
            t2 = time.perf_counter()
            c = done - 1
            img = measure.degrade(load_intensity(path), noise, blur, rng)
            found, claimed = _measure_image(img, c, expected)
            measurements.extend(found)
            extra.append(_extra_blobs(img, claimed, expected.pred[:, c], expected.half_px, c))
            t_render += t2 - t1
            t_measure += time.perf_counter() - t2
            yield 0.05 + 0.85 * done / ncam, f"rendered and measured image {done} of {total}"
        gen = None
    finally:
        if gen is not None:
            gen.close()
        look.restore()
        remove_targets(coll)
    return measurements, extra, t_render, t_measure


def _bundle_section(report, resolution, focal_scale, cam_centers, measurements, ref, fit, mm,
                    rotation_deg, centre_share, seed):
    """The result's "bundle" section: the measurements adjusted from approximate poses (the
    true ones turned by ``rotation_deg`` and moved by ``centre_share`` of their distance to the
    targets, directions drawn with the seed ``[seed, 1]``) and compared with the bundle
    criterion (``core.adjust.analyse_bundle``); status "failed" when the adjustment fails.
    ``fit``: the fitted noise model; ``mm``: millimetres per scene unit."""
    poses = [cam.world_to_camera_cv(c["matrix_world"]) for c in report["cameras"]]
    try:
        return adjust.analyse_bundle(
            measure.scaled_intrinsics(report, resolution, focal_scale),
            np.array([p[0] for p in poses]), cam_centers, measurements, ref, fit, mm,
            rotation_deg, centre_share, np.random.default_rng([seed, 1]))
    except (adjust.AdjustmentError, np.linalg.LinAlgError) as exc:
        return {"status": "failed", "message": str(exc), "decision": {"pass": False, "checks": {}}}


def _add_extra_detections(result, extra):
    """The bright blobs no measurement claimed (``extra``: a list per image) into ``result``:
    their count, how many lie near a target the plan does not list, and the blobs."""
    extras = [e for es in extra for e in es]
    result["observations"]["extra"] = len(extras)
    result["observations"]["extra_near_unlisted_target"] = sum(e["near_target"] is not None
                                                               for e in extras)
    result["extra_detections"] = extras


def facing_observers(report, X, n):
    """Target normals (T, 3) turned towards the cameras that observe them: on an inconsistently
    wound mesh a face's normal may point into the object (the plan observes both sides), and a
    disc lifted along it would sink under the surface."""
    C = np.array([c["matrix_world"] for c in report["cameras"]], float)[:, :3, 3]
    out = n.copy()
    for i, t in enumerate(report["targets"]):
        cams = [o["camera"] for o in t.get("observations", [])]
        if cams and np.sum((C[cams] - X[i]) @ n[i]) < 0:
            out[i] = -n[i]
    return out


def validate_steps(scene, object_name, report, out_dir, target_px=10.0,
                   engine="BLENDER_WORKBENCH", resolution=None, samples=16, noise=0.0, blur=0.0,
                   focal_scale=1.0, target_offset_mm=0.0, offset_targets=1, seed=0, aa="16",
                   calibrate=True, bundle=True, pose_rotation_deg=adjust.START_ROTATION_DEG,
                   pose_centre_share=adjust.START_CENTRE_SHARE):
    """Generator: validate ``report`` (a plan) for the scene object ``object_name``; yields
    ``(fraction in [0, 1], label)`` after each slice and returns the result dict.

    target_px: disc diameter in pixels at the median depth of its cameras; engine: Workbench or
    Cycles; resolution: (W, H) override with the plan's aspect ratio; samples: Cycles samples;
    noise: image noise (standard deviation, intensity units of 1) and blur (Gaussian standard
    deviation, pixels), applied to the loaded images; perturbations that the check must catch:
    focal_scale (the validator's focal lengths times this) and target_offset_mm (the first
    ``offset_targets`` observed targets that take part in the plan's bundle adjustment, or the
    first observed ones when none does, rendered that far from their plan position, along
    their face). aa: Workbench anti-aliasing samples ("8", "11", "16", "32"); calibrate: measure the
    renderer's constant image shift first (``calibrate_offset``) and subtract it from every
    measurement. bundle: also adjust the measurements from approximate poses (the true ones
    turned by ``pose_rotation_deg`` and moved by ``pose_centre_share`` of their distance to the
    targets, directions seeded by ``seed``) and compare with the bundle criterion
    (``core.adjust.analyse_bundle``, the result's "bundle" section). Renders go to
    ``out_dir``/images. Raises ValueError for bad input before the first yield."""
    obj = _check_input(scene, object_name, report, engine, target_px, pose_rotation_deg,
                       pose_centre_share)
    t0 = time.perf_counter()
    targets = report["targets"]
    mm = float(report.get("summary", {}).get("mm_per_unit", 1000.0))
    P_true = measure.scaled_projections(report, resolution)
    P_known = measure.scaled_projections(report, resolution, focal_scale)
    X = np.array([t["position"] for t in targets], float)
    n = np.array([t["normal"] for t in targets], float)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n = facing_observers(report, X, n)
    md = bmesh.mesh_data(obj)
    nominal, radii, lifts = disc_sizes(md, report, P_true, X, n, target_px)
    ref = X + lifts[:, None] * n
    obs = [(i, o) for i, t in enumerate(targets) for o in t.get("observations", [])]
    moved = _moved_targets(report, obs, P_true, ref, offset_targets) if target_offset_mm else []
    drawn = ref.copy()
    for i in moved:
        drawn[i] += target_offset_mm / mm * tangents(n[i])[0]
    by_cam = {}
    for i, o in obs:
        by_cam.setdefault(int(o["camera"]), []).append((i, o))
    cam_centers = np.array([c["matrix_world"] for c in report["cameras"]], float)[:, :3, 3]
    hidden = rim_hidden(md, report, drawn, n, radii, cam_centers)
    pred, depth = measure.project(P_known, ref)
    half = 1.5 * target_px + 6.0
    rng = np.random.default_rng(seed)
    img_dir = os.path.join(out_dir, "images")
    calib = {"offset": [0.0, 0.0], "std": None, "n": 0}
    if calibrate:
        yield 0.0, "calibrating the renderer"
        calib = calibrate_offset(engine, aa, samples, target_px, img_dir)
    expected = _Expected(radii=radii, nominal=nominal, pred=pred, depth=depth, hidden=hidden,
                         focal_px=np.sqrt(np.abs(np.linalg.det(P_true[:, :, :3]))),
                         by_camera=by_cam, half_px=half, max_offset_px=0.5 * target_px,
                         shift_px=np.asarray(calib["offset"], float))
    measurements, extra, t_render, t_measure = yield from _render_and_measure(
        scene, object_name, report, img_dir, drawn, n, expected, rng, engine=engine, aa=aa,
        samples=samples, resolution=resolution, noise=noise, blur=blur)
    t3 = time.perf_counter()
    measure.flag_partial(measurements)
    measure.flag_merged(measurements)
    result = measure.analyse(report, P_known, measurements, ref, mm)
    t4 = time.perf_counter()
    if bundle:
        result["bundle"] = _bundle_section(report, resolution, focal_scale, cam_centers,
                                           measurements, ref, result["noise"]["fit"], mm,
                                           pose_rotation_deg, pose_centre_share, seed)
    _add_extra_detections(result, extra)
    result["measurements"] = measurements
    result["settings"] = {"target_px": target_px, "engine": engine,
                          "resolution": list(resolution) if resolution else
                          list(report["settings"]["resolution"]),
                          "samples": samples, "noise": noise, "blur": blur,
                          "focal_scale": focal_scale, "target_offset_mm": target_offset_mm,
                          "moved_targets": moved, "seed": seed,
                          "half_window_px": half, "aa": aa,
                          "calibrate": calibrate, "bundle": bundle,
                          "pose_rotation_deg": pose_rotation_deg,
                          "pose_centre_share": pose_centre_share}
    result["calibration"] = calib
    result["disc_lift"] = {"median": float(np.median(lifts)), "max": float(np.max(lifts))}
    result["disc_radius"] = {"min": float(np.nanmin(radii)), "median": float(np.nanmedian(radii)),
                             "max": float(np.nanmax(radii))}
    result["timing"] = {"render_s": t_render, "measure_s": t_measure,
                        "analyse_s": time.perf_counter() - t3,
                        "bundle_s": time.perf_counter() - t4, "total_s": time.perf_counter() - t0,
                        "images": len(report["cameras"])}
    yield 1.0, "analysed"
    return result


def _extra_blobs(img, claimed, pred_all, half, camera):
    """Bright blobs of an image not claimed by a measurement: each with its centroid and the
    nearest plan target projected within the search window (seen, but not listed by the plan
    as observed by this camera: beyond the incidence limit or judged hidden), or None."""
    bg = float(np.median(img))
    peak = float(np.quantile(img, 0.9999))
    if peak - bg < 0.1:
        return []
    cen, area = measure.bright_blobs(img, bg + 0.5 * (peak - bg))
    if not len(cen):
        return []
    claimed = np.asarray(claimed, float).reshape(-1, 2)
    out = []
    for p, a in zip(cen, area):
        if len(claimed) and np.min(np.linalg.norm(claimed - p, axis=1)) < half:
            continue
        d = np.linalg.norm(np.nan_to_num(pred_all, nan=1e9) - p, axis=1)
        k = int(np.argmin(d))
        out.append({"camera": camera, "uv": p.tolist(), "area": float(a),
                    "near_target": k if d[k] < half else None})
    return out


def validate_plan(scene, object_name, report, out_dir, progress=None, **options):
    """Run ``validate_steps`` to completion; ``progress(fraction, label)`` after each slice."""
    gen = validate_steps(scene, object_name, report, out_dir, **options)
    while True:
        try:
            frac, label = next(gen)
        except StopIteration as stop:
            return stop.value
        if progress is not None:
            progress(frac, label)
