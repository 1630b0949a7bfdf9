"""Synthetic renders of a plan: one image per planned camera, with the intrinsics and poses.

``render_plan`` renders the camera objects that ``scene.build_result`` created for the object
(``scene.result_cameras``), or, when there are none (or not as many as the plan has), temporary
cameras made from the report and removed afterwards. Each image is ``<camera>_sub<j>.png``
(``export.image_name``); ``cameras.json`` next to them gives, per image, K, width, height,
matrix_world (Blender camera-to-world) and P (OpenCV, world to pixels, pixel origin at the
image's top-left corner, third row unit-norm), all read from the camera objects actually
rendered and the render resolution.

The scene is left as it was: active camera, engine, resolution (x, y, percentage), samples,
device, denoising, film transparency, output path and file format are restored, and a
temporary world and sun (added only when the scene has no world, resp. no light, so the object
is visible) are removed.

``even_light``: photogrammetry wants the object lit evenly (no black shadow on the side away
from a sun, which matching cannot use): the render then uses a temporary uniform white world
(``EVEN_WORLD_STRENGTH``) and switches the scene's lights off for its images
(``hide_render``); the world and the lights are restored afterwards.

``render_steps`` is the same as a generator (one image per ``next``), for a UI timer: closing it
(``gen.close()``) cancels and restores the scene.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time

import bpy
import numpy as np
from mathutils import Euler, Matrix

from ..core import camera as cam
from ..core import export
from . import scene as bscene
from .attributes import RENDER_TEMP

ENGINES = ("CYCLES", "BLENDER_EEVEE", "BLENDER_EEVEE_NEXT", "BLENDER_WORKBENCH")
CAMERAS_JSON = "cameras.json"
EVEN_WORLD_STRENGTH = 1.0      # the uniform world of even lighting: white at this strength


def _np(m):
    return np.array([list(r) for r in m], float)


def camera_intrinsics(cam_obj, width, height):
    """The planner's Intrinsics of a Blender camera object at a resolution (pixel aspect 1)."""
    d = cam_obj.data
    return cam.Intrinsics(d.lens, d.sensor_width, d.sensor_height, d.sensor_fit, int(width),
                          int(height), d.shift_x, d.shift_y)


class _SceneState:
    """Snapshot and restore of the render settings this module changes."""

    def __init__(self, scene):
        r, c = scene.render, getattr(scene, "cycles", None)
        self.scene = scene
        self.values = {
            "camera": scene.camera, "world": scene.world,
            "engine": r.engine, "resolution_x": r.resolution_x, "resolution_y": r.resolution_y,
            "resolution_percentage": r.resolution_percentage, "filepath": r.filepath,
            "film_transparent": r.film_transparent, "pixel_aspect_x": r.pixel_aspect_x,
            "pixel_aspect_y": r.pixel_aspect_y, "use_border": r.use_border,
            "file_format": r.image_settings.file_format, "color_mode": r.image_settings.color_mode,
            "color_depth": r.image_settings.color_depth,
        }
        if c is not None:
            self.values.update({"cycles_samples": c.samples, "cycles_device": c.device,
                                "cycles_denoise": c.use_denoising})
        self.values["eevee_samples"] = scene.eevee.taa_render_samples

    def restore(self):
        v, s = self.values, self.scene
        r = s.render
        s.camera = v["camera"]
        s.world = v["world"]
        if v.get("cycles_samples") is not None:
            s.cycles.samples = v["cycles_samples"]
            s.cycles.device = v["cycles_device"]
            s.cycles.use_denoising = v["cycles_denoise"]
        s.eevee.taa_render_samples = v["eevee_samples"]
        r.engine = v["engine"]
        for k in ("resolution_x", "resolution_y", "resolution_percentage", "filepath",
                  "film_transparent", "pixel_aspect_x", "pixel_aspect_y", "use_border"):
            setattr(r, k, v[k])
        r.image_settings.file_format = v["file_format"]
        r.image_settings.color_mode = v["color_mode"]
        r.image_settings.color_depth = v["color_depth"]


@contextlib.contextmanager
def stdout_silenced(active=True):
    """Hide what Blender's C code prints on stdout (its "Saved: ..." line per render, "Info:
    Saved copy as ..." of a save)."""
    if not active:
        yield
        return
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _temp_world(grey=0.8, strength=1.0):
    w = bpy.data.worlds.new("Parisian render world")
    w[RENDER_TEMP] = True
    w.color = (grey, grey, grey)
    if w.node_tree is None:
        w.use_nodes = True
    bg = next((n for n in w.node_tree.nodes if n.type == 'BACKGROUND'), None)
    if bg is not None:
        bg.inputs["Color"].default_value = (grey, grey, grey, 1.0)
        bg.inputs["Strength"].default_value = strength
    return w


def _temp_sun(scene):
    data = bpy.data.lights.new("Parisian render sun", 'SUN')
    data.energy = 3.0
    ob = bpy.data.objects.new("Parisian render sun", data)
    ob[RENDER_TEMP] = True
    ob.rotation_euler = Euler((math.radians(40), 0.0, math.radians(30)))
    scene.collection.objects.link(ob)
    return ob


def _temp_cameras(scene, report):
    settings = dict(report["settings"])
    settings["_sphere_radius"] = report["object"].get("sphere_radius")
    obs = []
    for c in report["cameras"]:
        data = bpy.data.cameras.new(f"parisian_tmp_{c['name']}")
        bscene.set_camera_data(data, settings)
        bscene.set_camera_lens(data, c, report.get("summary", {}).get("mm_per_unit", 1000.0))
        ob = bpy.data.objects.new(f"parisian_tmp_{c['name']}", data)
        ob[RENDER_TEMP] = True
        ob.matrix_world = Matrix(c["matrix_world"])
        scene.collection.objects.link(ob)
        obs.append(ob)
    return obs


def _remove_objects(obs):
    for ob in obs:
        data = ob.data
        bpy.data.objects.remove(ob)
        if data is not None and data.users == 0:
            if isinstance(data, bpy.types.Camera):
                bpy.data.cameras.remove(data)
            elif isinstance(data, bpy.types.Light):
                bpy.data.lights.remove(data)


def _configure(scene, engine, samples, width, height, transparent, denoise):
    r = scene.render
    try:
        r.engine = engine
    except TypeError:
        raise ValueError(f"render engine {engine!r} is not available in this Blender") from None
    if engine == "CYCLES":
        scene.cycles.device = 'CPU'
        scene.cycles.samples = int(samples)
        if denoise is not None:
            scene.cycles.use_denoising = bool(denoise)
    elif engine.startswith("BLENDER_EEVEE"):
        scene.eevee.taa_render_samples = int(samples)
    r.resolution_x, r.resolution_y, r.resolution_percentage = int(width), int(height), 100
    r.pixel_aspect_x = r.pixel_aspect_y = 1.0
    r.use_border = False
    r.film_transparent = bool(transparent)
    r.image_settings.file_format = 'PNG'
    r.image_settings.color_mode = 'RGBA'
    r.image_settings.color_depth = '8'


def render_steps(scene, object_name, report, out_dir, samples=16, engine="CYCLES",
                 resolution=None, transparent=True, denoise=None, quiet=True, even_light=False):
    """Generator: renders one image per ``next`` and yields (done, total, image path); returns
    the result dict (see ``render_plan``). Closing it early cancels (cameras.json then lists the
    images done) and the scene is restored in every case."""
    if engine not in ENGINES:
        raise ValueError(f"unknown render engine {engine!r} (one of {', '.join(ENGINES)})")
    if int(samples) < 1:
        raise ValueError("render samples must be at least 1")
    cams = report["cameras"]
    if not cams:
        raise ValueError("the plan has no cameras to render")
    if resolution is None:
        resolution = report["settings"]["resolution"]
    width, height = (int(v) for v in resolution)
    if width < 1 or height < 1:
        raise ValueError("render resolution must be at least 1x1 pixels")
    # "//" paths are relative to the .blend (the UI's file browser); others to the working folder
    out_dir = os.path.abspath(bpy.path.abspath(out_dir) if out_dir.startswith("//") else out_dir)
    os.makedirs(out_dir, exist_ok=True)
    state = _SceneState(scene)
    temps = []
    images = []
    lights_off = []
    t0 = time.perf_counter()
    try:
        obs = bscene.result_cameras(object_name)
        if len(obs) != len(cams):
            obs = _temp_cameras(scene, report)
            temps += obs
        if even_light:
            scene.world = _temp_world(1.0, EVEN_WORLD_STRENGTH)
            for ob in scene.objects:
                if ob.type == 'LIGHT' and not ob.hide_render:
                    ob.hide_render = True
                    lights_off.append(ob.name)
        elif scene.world is None:
            scene.world = _temp_world()
            if not any(o.type == 'LIGHT' for o in scene.objects):
                temps.append(_temp_sun(scene))
        _configure(scene, engine, samples, width, height, transparent, denoise)
        for i, (c, ob) in enumerate(zip(cams, obs)):
            name = export.image_name(c)
            path = os.path.join(out_dir, name)
            scene.camera = ob
            scene.render.filepath = path
            t = time.perf_counter()
            with stdout_silenced(quiet):
                bpy.ops.render.render(write_still=True, scene=scene.name)
            if not os.path.isfile(path):
                raise RuntimeError(f"Blender did not write {path}")
            K = camera_intrinsics(ob, width, height).K()
            Mw = _np(ob.matrix_world)
            P = cam.projection_matrix(K, Mw)
            R, tv = cam.world_to_camera_cv(Mw)
            images.append({"file": name, "camera": c["name"], "subnetwork": int(c["subnetwork"]),
                           "index": i, "width": width, "height": height, "K": K.tolist(),
                           "matrix_world": Mw.tolist(), "P": P.tolist(),
                           "R_cv": R.tolist(), "t_cv": tv.tolist(),
                           "render_s": time.perf_counter() - t})
            yield i + 1, len(cams), path
    except GeneratorExit:
        _write_cameras_json(out_dir, images, engine, samples, transparent, cancelled=True)
        raise
    finally:
        state.restore()
        for name in lights_off:
            ob = bpy.data.objects.get(name)
            if ob is not None:
                ob.hide_render = False
        _remove_objects(temps)
        for w in [w for w in bpy.data.worlds if w.get(RENDER_TEMP) and w.users == 0]:
            bpy.data.worlds.remove(w)
    path = _write_cameras_json(out_dir, images, engine, samples, transparent, cancelled=False)
    return {"images": images, "cameras_json": path, "cancelled": False,
            "seconds": time.perf_counter() - t0}


def _write_cameras_json(out_dir, images, engine, samples, transparent, cancelled):
    path = os.path.join(out_dir, CAMERAS_JSON)
    data = {"format": "parisian-camera-renders", "version": 1, "engine": engine,
            "samples": int(samples), "transparent_background": bool(transparent),
            "cancelled": bool(cancelled),
            "conventions": {"matrix_world": "Blender camera-to-world (camera looks down -Z, +Y up)",
                            "P": "OpenCV world to pixel, P = K [R_cv | t_cv], third row unit-norm",
                            "pixels": "origin at the top-left corner of the image, x right, y down"},
            "images": images}
    with open(path, "w") as f:
        json.dump(data, f, indent=1)
    return path


def render_plan(scene, object_name, report, out_dir, samples=16, engine="CYCLES", resolution=None,
                progress=None, transparent=True, denoise=None, quiet=True, even_light=False):
    """Render every camera of the plan into ``out_dir``; see the module text.

    ``even_light``: light the object evenly (see the module text);
    ``transparent``: film transparency (RGBA, alpha 0 off the object); ``denoise``: None keeps
    the scene's Cycles denoising setting; ``quiet``: hide Blender's per-image log line.
    ``progress(done, total, path)`` is called after each image; returning False cancels (the
    images done so far stay, listed in cameras.json). Returns {"images": [per-image dicts as in
    cameras.json], "cameras_json": path, "cancelled": bool, "seconds": float}."""
    gen = render_steps(scene, object_name, report, out_dir, samples, engine, resolution,
                       transparent, denoise, quiet, even_light)
    t0 = time.perf_counter()
    while True:
        try:
            done, total, path = next(gen)
        except StopIteration as stop:
            return stop.value
        if progress is not None and progress(done, total, path) is False:
            gen.close()
            with open(os.path.join(out_dir, CAMERAS_JSON)) as f:
                images = json.load(f)["images"]
            return {"images": images, "cameras_json": os.path.join(out_dir, CAMERAS_JSON),
                    "cancelled": True, "seconds": time.perf_counter() - t0}


def engine_id(engine):
    """The engine identifier of this Blender for a UI choice: "EEVEE" is BLENDER_EEVEE_NEXT in
    Blender 4.2 to 4.x and BLENDER_EEVEE again from 5.0; the others are unchanged."""
    if engine != "EEVEE":
        return engine
    return "BLENDER_EEVEE_NEXT" if bpy.app.version < (5, 0, 0) else "BLENDER_EEVEE"


def cannot_denoise_here():
    """True where this Blender's Cycles cannot denoise (builds without OpenImageDenoise, such as
    some Linux distributions' packages): a render asking for it would fail."""
    try:
        import _cycles
    except ImportError:
        return False
    return not getattr(_cycles, "with_openimagedenoise", True)
