"""What lens optics cost a plan: the visibility database and a default plan of the scan (3920
faces, 2000 targets) at 0.5 m, pinhole against f/8 with auto focus (docs/bench.json,
"lens_optics"). Prints JSON.

    python scripts/bench_lens.py [--repeat 3] [--f-number 8] [--radius 0.5]
"""
import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests"))

import bpy  # noqa: E402

import objects  # noqa: E402
from parisian_addon.blender import mesh as bm  # noqa: E402
from parisian_addon.core import planner  # noqa: E402
from parisian_addon.core.settings import PlanSettings  # noqa: E402


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        planner._DATABASE_CACHE.clear()
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--f-number", type=float, default=8.0)
    p.add_argument("--radius", type=float, default=0.5)
    args = p.parse_args(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else None)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, f = objects.scan(frequency=14, seed=7)
    mesh = bm.mesh_data(objects.link("scan", v, f))
    out = {"object": "scan (tests/objects.py, frequency 14, seed 7)", "faces": len(f),
           "radius": args.radius, "f_number": args.f_number, "repeat": args.repeat}
    for label, lens in (("pinhole", {}), ("lens", {"f_number": args.f_number})):
        s = PlanSettings(seed=3, radius=args.radius, **lens)
        out[f"{label}_database_s"] = round(best_of(lambda: planner.prepare(mesh, s),
                                                   args.repeat), 3)
        out[f"{label}_plan_s"] = round(best_of(lambda: planner.plan(mesh, s), 1), 2)
    out["database_ratio"] = round(out["lens_database_s"] / out["pinhole_database_s"], 3)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
