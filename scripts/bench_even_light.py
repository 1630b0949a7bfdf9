"""Even lighting against a sun for photogrammetry renders: plans the organic blob of
tests/gui/organic.py (bpy wheel), renders every planned camera with Cycles (the scene's sun, then
``even_light``) and prints, per lighting, the share of the object's pixels darker than 0.1 (black
shadow, useless for matching), the spread of their brightness and the seconds per image.

    .venv/bin/python scripts/bench_even_light.py [--samples 4] [--size 160 90]
"""
import argparse
import math
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [ROOT, os.path.join(ROOT, "tests", "gui")]

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import organic  # noqa: E402
import parisian_addon  # noqa: E402
from parisian_addon.blender import render  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--size", type=int, nargs=2, default=(160, 90))
    args = ap.parse_args()
    parisian_addon.register()
    bpy.ops.wm.read_homefile(app_template="")
    scene = bpy.context.scene
    for ob in list(scene.objects):
        if ob.type == 'MESH':
            bpy.data.objects.remove(ob)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(40), 0.0, math.radians(30))
    scene.collection.objects.link(sun)
    for ob in scene.objects:
        if ob.type == 'LIGHT' and ob is not sun:
            ob.hide_render = True           # the sun alone: the case of the issue
    blob = organic.make_blob()
    bpy.context.view_layer.update()
    for o in scene.objects:
        o.select_set(o is blob)
    bpy.context.view_layer.objects.active = blob
    p = scene.parisian_planner
    p.population, p.generations, p.min_targets, p.occluder_mode = 20, 30, 200, 'NONE'
    bpy.ops.parisian.plan_cameras()
    import json
    entry = next(r for r in p.results if r.object_name == blob.name)
    report = json.loads(bpy.data.texts[entry.text_name].as_string())
    print(f"blob: {len(blob.data.polygons)} faces, {len(report['cameras'])} cameras, "
          f"{args.size[0]}x{args.size[1]}, Cycles {args.samples} samples (CPU; machine shared)")
    for even in (False, True):
        out = tempfile.mkdtemp(prefix="even_" if even else "sun_")
        t = time.perf_counter()
        res = render.render_plan(scene, blob.name, report, out, samples=args.samples,
                                 resolution=tuple(args.size), even_light=even, denoise=False)
        dt = (time.perf_counter() - t) / len(res["images"])
        lum = []
        for im in res["images"]:
            img = bpy.data.images.load(os.path.join(out, im["file"]))
            px = np.array(img.pixels[:]).reshape(-1, 4)
            lum.append(px[px[:, 3] > 0.5, :3].mean(axis=1))
            bpy.data.images.remove(img)
        lum = np.concatenate(lum)
        print(f"{'even lighting' if even else 'sun only':>14}: {100 * (lum < 0.1).mean():5.1f}% "
              f"of object pixels darker than 0.1, brightness {lum.mean():.3f} +- {lum.std():.3f}, "
              f"{dt:.2f} s per image")


if __name__ == "__main__":
    main()
