"""Run time of a plan's validation (issue 13): the default plan of the built-in object (9 cameras,
seed 3) validated at 1920x1080 with Workbench; prints the figures and writes them as JSON.

    python scripts/bench_validation.py [--out docs/bench_validation.json] [--resolution 1920x1080]
"""
import argparse
import datetime
import json
import os
import platform
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from parisian_addon.blender import mesh as bmesh  # noqa: E402
from parisian_addon.blender import targets  # noqa: E402
from parisian_addon.core import planner  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--out", default=None)
    p.add_argument("--resolution", default="1920x1080")
    p.add_argument("--aa", default="16")
    args = p.parse_args(argv)
    res = tuple(int(v) for v in args.resolution.split("x"))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    obj = bmesh.create_default_object(bpy.context)
    t0 = time.perf_counter()
    _, report = planner.plan(bmesh.mesh_data(obj), planner.PlanSettings(seed=3, resolution=res))
    t_plan = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t1 = time.perf_counter()
        r = targets.validate_plan(bpy.context.scene, obj.name, report, tmp, aa=args.aa)
        wall = time.perf_counter() - t1
    t = r["timing"]
    out = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "numpy": np.__version__, "bpy": bpy.app.version_string,
                    "cpus": os.cpu_count(), "note": "machine shared with other work"},
        "date": datetime.date.today().isoformat(),
        "validation": {
            "object": "default object", "cameras": len(report["cameras"]),
            "resolution": list(res), "engine": "BLENDER_WORKBENCH", "aa": args.aa,
            "targets": len(report["targets"]), "observations": r["observations"]["planned"],
            "plan_s": round(t_plan, 2), "total_s": round(wall, 2),
            "render_s": round(t["render_s"], 2), "measure_s": round(t["measure_s"], 2),
            "analyse_s": round(t["analyse_s"], 2), "bundle_s": round(t["bundle_s"], 2),
            "bundle_iterations": r["bundle"].get("iterations"),
            "per_image_s": round((t["render_s"] + t["measure_s"]) / t["images"], 2),
            "passed": r["decision"]["pass"]},
    }
    print(json.dumps(out["validation"], indent=1))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)
            f.write("\n")


if __name__ == "__main__":
    main()
