"""Time the default engine and the refinement on the built-in object (M 9, N 3, paper settings).

    python scripts/bench_refine.py [--seeds 6]

Prints, per engine, the mean CPU seconds (``time.process_time``, one thread) of the engine alone,
of the refinement, and of both, and the slowest run; the issue 11 target is at most 1.5 s in all.
"""
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from parisian_addon.blender import mesh as bm  # noqa: E402
from parisian_addon.core import default_object
from parisian_addon.core import planner, refine, visibility as vis  # noqa: E402
from parisian_addon.core.engines import EngineSettings, build  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=6)
    args = p.parse_args()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    prob = planner.prepare(bm.mesh_data(bm.create_default_object()), planner.PlanSettings(radius=default_object.REPRODUCTION_RADIUS))
    out = {"load_average_1min": os.getloadavg()[0], "cpus": os.cpu_count()}
    for method in ("parisian", "canonical"):
        te, tr = [], []
        for seed in range(args.seeds):
            es = EngineSettings(seed=seed)
            e = build(method, prob.evaluator, prob.database.grid, es)
            t0 = time.process_time()
            e.run()
            t1 = time.process_time()
            vis.run_steps(refine.refine_steps(prob, e.result(), es, candidates=e.candidates()))
            te.append(t1 - t0)
            tr.append(time.process_time() - t1)
        total = np.add(te, tr)
        out[method] = {"engine_cpu_s": round(float(np.mean(te)), 3),
                       "refine_cpu_s": round(float(np.mean(tr)), 3),
                       "total_cpu_s": round(float(total.mean()), 3),
                       "slowest_total_cpu_s": round(float(total.max()), 3)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
