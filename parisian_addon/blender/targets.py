"""Validation of a plan in Blender: circular targets on the surface, renders, measurements.

``validate_steps`` is the whole validation as a generator (one slice per ``next``: adding the
targets, one render + its measurements per camera, the analysis), yielding ``(fraction, label)``
and returning the result dict of ``core.measure.analyse`` with the detection bookkeeping and
the bundle adjustment from approximate poses (``core.adjust.analyse_bundle``, the "bundle"
section); a UI timer drives it and cancels with ``gen.close()``; ``validate_plan`` runs it to
completion.

Targets: a disc (``SEGMENTS``-gon fan) per plan target, on the plane of its face through the
target point, lifted along the normal onto the surface under it plus ``LIFT`` times its radius
(``disc_lifts``: no depth fighting, no part sunk into a curved surface; the lifted centre is the
reference position the errors are measured from), sized by
``measure.disc_radii``, kept inside its face (but not below half its size: small faces would
give invisible discs; a disc that overhangs onto a rising surface is lifted, one partly hidden
is not measured) and at most a quarter of the distance to the nearest other target
(neighbouring blobs stay apart at low resolutions). All discs are one mesh object in their own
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

import bpy
import numpy as np

from ..core import adjust, measure
from ..core import bundle as bundle_criterion
from ..core import camera as cam
from . import mesh as bmesh
from . import render

COLLECTION = "Parisian validation targets"
TAG = "parisian_validation_temp"
SEGMENTS = 32
LIFT = 0.05            # disc lift along the normal, in disc radii
EDGE_SHARE = 0.8       # a disc's radius at most this share of its distance to the face's edges
SPACING_SHARE = 0.25   # ... and this share of the distance to the nearest other target
MIN_SHARE = 0.5        # the face-edge cap never makes a disc smaller than this share of its size;
                       # a disc the spacing cap makes smaller is not measured ("crowded")
DARK = (0.05, 0.05, 0.05, 1.0)
WHITE = (1.0, 1.0, 1.0, 1.0)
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


def _tangents(n):
    """Two unit vectors spanning the plane normal to n."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def disc_limits(md, report):
    """Per target, EDGE_SHARE times the distance from its point to its face's edges (world
    units) on the mesh data ``md``; inf where the report gives no face index."""
    out = np.full(len(report["targets"]), np.inf)
    for i, t in enumerate(report["targets"]):
        f = t.get("face")
        if f is not None and 0 <= f < len(md.polygons):
            out[i] = EDGE_SHARE * measure.edge_distance(md.vertices, md.polygons[f], t["position"])
    return out


def disc_lifts(md, report, centers, normals, radii, points=8):
    """Per disc, how far (scene units) to lift it along its normal so that it lies on top of the
    surface under it: the highest point of the mesh above the disc's plane under its centre and
    ``points`` points on each of two rings (half and full radius), found by casting rays down
    the normal from one radius above, and at least the highest vertex of its own face above that
    plane (a twisted quad is rendered along a diagonal that the BVH may not share), plus LIFT
    radii. Curved or non-planar faces would otherwise hide part of a flat disc."""
    tree = md.blocked.tree
    ang = 2 * np.pi * np.arange(points) / points
    out = np.zeros(len(centers))
    for i, (c, n, r) in enumerate(zip(centers, normals, radii)):
        if not np.isfinite(r):
            continue
        t1, t2 = _tangents(n)
        ring = np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2
        pts = np.vstack([c[None], c + 0.5 * r * ring, c + r * ring]) + r * n
        f = report["targets"][i].get("face")
        top = 0.0
        if f is not None and 0 <= f < len(md.polygons):
            top = max(0.0, float(np.max((md.vertices[md.polygons[f]] - c) @ n)))
        for p in pts:
            hit = tree.ray_cast(tuple(p), tuple(-n), 2 * r)
            if hit[0] is not None:
                top = max(top, r - hit[3])
        out[i] = top + LIFT * r
    return out


def rim_hidden(md, report, centers, normals, radii, camera_centers, points=8):
    """(T, C) bool: True where a ray from one of ``points`` points on the disc's rim (lifted
    like the disc, plus the planner's ray offset) to the camera centre hits the mesh. The plan
    checks the target point only; a disc whose rim is hidden is partly covered, and its
    centroid is biased, so such observations are not measured ("partial")."""
    T = len(centers)
    out = np.zeros((T, len(camera_centers)), bool)
    size = float(np.linalg.norm(np.ptp(md.vertices, axis=0)))
    ang = 2 * np.pi * np.arange(points) / points
    orig, dirs, dist, own, where = [], [], [], [], []
    for i, t in enumerate(report["targets"]):
        if not np.isfinite(radii[i]):
            continue
        t1, t2 = _tangents(normals[i])
        rim = (centers[i] + 1e-5 * size * normals[i]
               + radii[i] * (np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2))
        for o in t.get("observations", []):
            c = int(o["camera"])
            d = camera_centers[c] - rim
            L = np.linalg.norm(d, axis=1)
            orig.append(rim)
            dirs.append(d / L[:, None])
            dist.append(L)
            own.append(np.full(points, t.get("face", -1)))
            where.append((i, c))
    if not where:
        return out
    hit = np.asarray(md.blocked(np.concatenate(orig), np.concatenate(dirs), np.concatenate(dist),
                                np.concatenate(own)), bool).reshape(len(where), points)
    for (i, c), h in zip(where, hit.any(axis=1)):
        out[i, c] = h
    return out


def add_targets(scene, centers, normals, radii, engine="BLENDER_WORKBENCH"):
    """One mesh object of discs (centre (T, 3), normal (T, 3), radius (T,), NaN radius: none) in
    a new collection linked to the scene; returns the collection."""
    verts, faces = [], []
    ang = 2 * np.pi * np.arange(SEGMENTS) / SEGMENTS
    for c, n, r in zip(centers, normals, radii):
        if not np.isfinite(r):
            continue
        t1, t2 = _tangents(n)
        k = len(verts)
        ring = c + r * (np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2)
        verts.append(np.asarray(c, float))
        verts.extend(ring)
        faces.extend((k, k + 1 + j, k + 1 + (j + 1) % SEGMENTS) for j in range(SEGMENTS))
    coll = bpy.data.collections.new(COLLECTION)
    coll[TAG] = True
    scene.collection.children.link(coll)
    me = bpy.data.meshes.new(COLLECTION)
    me.from_pydata([tuple(v) for v in verts], [], faces)
    me.update()
    mat = bpy.data.materials.new(COLLECTION)
    mat[TAG] = True
    mat.diffuse_color = WHITE
    if engine == "CYCLES":
        mat.use_nodes = True
        nodes = mat.node_tree.nodes
        out = next(n for n in nodes if n.type == 'OUTPUT_MATERIAL')
        emit = nodes.new("ShaderNodeEmission")
        emit.inputs["Strength"].default_value = 1.0  # Raw view: white, linear in coverage
        mat.node_tree.links.new(emit.outputs[0], out.inputs["Surface"])
    me.materials.append(mat)
    ob = bpy.data.objects.new(COLLECTION, me)
    ob[TAG] = True
    ob.color = WHITE
    coll.objects.link(ob)
    return coll


def remove_targets(coll):
    """Delete a collection made by ``add_targets`` with its object, mesh and material."""
    for ob in list(coll.objects):
        me = ob.data
        bpy.data.objects.remove(ob)
        if me is not None and me.users == 0:
            mats = [m for m in me.materials if m is not None]
            bpy.data.meshes.remove(me)
            for m in mats:
                if m.get(TAG) and m.users == 0:
                    bpy.data.materials.remove(m)
    bpy.data.collections.remove(coll)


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
    if engine not in ENGINES:
        raise ValueError(f"unknown validation engine {engine!r} (one of {', '.join(ENGINES)})")
    if target_px <= 0:
        raise ValueError("the target size must be positive (pixels)")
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
    t0 = time.perf_counter()
    mm = float(report.get("summary", {}).get("mm_per_unit", 1000.0))
    P_true = measure.scaled_projections(report, resolution)
    P_known = measure.scaled_projections(report, resolution, focal_scale)
    X = np.array([t["position"] for t in targets], float)
    n = np.array([t["normal"] for t in targets], float)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    md = bmesh.mesh_data(obj)
    nominal = measure.disc_radii(report, P_true, target_px)
    edge = np.maximum(disc_limits(md, report), MIN_SHARE * nominal)
    radii = np.minimum(nominal, np.minimum(edge, SPACING_SHARE * measure.nearest_distance(X)))
    lifts = disc_lifts(md, report, X, n, radii)
    ref = X + lifts[:, None] * n
    drawn = ref.copy()
    obs = [(i, o) for i, t in enumerate(targets) for o in t.get("observations", [])]
    moved = []
    if target_offset_mm:
        # moved targets that take part in the plan's bundle adjustment, where some do: both
        # the known-pose and the bundle analyses must then catch them
        planned = np.zeros((len(targets), len(report["cameras"])), bool)
        for i, o in obs:
            planned[i, int(o["camera"])] = True
        observed = np.nonzero(planned.any(axis=1))[0].tolist()
        try:
            in_bundle, _ = bundle_criterion.members(P_true, ref, planned,
                                                    np.where(planned, 1.0, np.inf))
        except np.linalg.LinAlgError:
            in_bundle = np.zeros(len(targets), bool)
        moved = ([i for i in observed if in_bundle[i]] or observed)[:int(offset_targets)]
        for i in moved:
            drawn[i] += target_offset_mm / mm * _tangents(n[i])[0]
    by_cam = {}
    for i, o in obs:
        by_cam.setdefault(int(o["camera"]), []).append((i, o))
    cam_centers = np.array([c["matrix_world"] for c in report["cameras"]], float)[:, :3, 3]
    hidden = rim_hidden(md, report, drawn, n, radii, cam_centers)
    pred, depth = measure.project(P_known, ref)
    f = np.sqrt(np.abs(np.linalg.det(P_true[:, :, :3])))
    half = 1.5 * target_px + 6.0
    rng = np.random.default_rng(seed)
    measurements, extra = [], []
    img_dir = os.path.join(out_dir, "images")
    calib = {"offset": [0.0, 0.0], "std": None, "n": 0}
    if calibrate:
        yield 0.0, "calibrating the renderer"
        calib = calibrate_offset(engine, aa, samples, target_px, img_dir)
    shift = np.asarray(calib["offset"], float)
    yield 0.03, "adding targets"
    look = _LookState(scene)
    coll = add_targets(scene, drawn, n, radii, engine)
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
            claimed = []
            for i, o in by_cam.get(c, []):
                r_px = radii[i] * f[c] / depth[i, c]
                area = math.pi * r_px ** 2 * math.cos(math.radians(o["incidence_deg"]))
                if radii[i] < MIN_SHARE * nominal[i]:  # too close to another target
                    m = {"status": "crowded", "uv": None, "area": 0.0, "n_blobs": 0}
                else:
                    m = measure.measure_target(img, pred[i, c] + shift, half,
                                               max_offset=0.5 * target_px)
                if hidden[i, c] and m["status"] == "ok":
                    m["status"] = "partial"
                if m["uv"] is not None:
                    m["uv"] = [m["uv"][0] - shift[0], m["uv"][1] - shift[1]]
                m.update(target=i, camera=c, incidence_deg=float(o["incidence_deg"]),
                         area_expected=area,
                         predicted=[float(v) for v in pred[i, c]])
                measurements.append(m)
                if m["uv"] is not None:
                    claimed.append(m["uv"])
            extra.append(_extra_blobs(img, claimed, pred[:, c], half, c))
            t_render += t2 - t1
            t_measure += time.perf_counter() - t2
            yield 0.05 + 0.85 * done / ncam, f"rendered and measured image {done} of {total}"
        gen = None
    finally:
        if gen is not None:
            gen.close()
        look.restore()
        remove_targets(coll)
    t3 = time.perf_counter()
    measure.flag_partial(measurements)
    result = measure.analyse(report, P_known, measurements, ref, mm)
    t4 = time.perf_counter()
    if bundle:
        poses = [cam.world_to_camera_cv(c["matrix_world"]) for c in report["cameras"]]
        try:
            result["bundle"] = adjust.analyse_bundle(
                measure.scaled_intrinsics(report, resolution, focal_scale),
                np.array([p[0] for p in poses]), cam_centers, measurements, ref,
                result["noise"]["fit"], mm, pose_rotation_deg, pose_centre_share,
                np.random.default_rng([seed, 1]))
        except (adjust.AdjustmentError, np.linalg.LinAlgError) as exc:
            result["bundle"] = {"status": "failed", "message": str(exc),
                                "decision": {"pass": False, "checks": {}}}
    extras = [e for es in extra for e in es]
    result["observations"]["extra"] = len(extras)
    result["observations"]["extra_near_unlisted_target"] = sum(e["near_target"] is not None
                                                               for e in extras)
    result["extra_detections"] = extras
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
