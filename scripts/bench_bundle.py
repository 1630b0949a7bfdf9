"""Benchmark the bundle-adjustment criterion and print the figures as JSON.

    python scripts/bench_bundle.py [--repeat 5] [--out results/bench_bundle.json]

On one core, on the built-in object's visibility database (the planner's default settings):
CPU milliseconds per network of ``bundle.BundleEvaluator.evaluate`` for 3, 6, 9 and 12 cameras,
one network at a time and in batches of 30, with and without self-calibration, next to the
fixed-pose criterion (``fitness.NetworkEvaluator``) for the same networks.
"""
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core: the figures are per core

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402


def default_problem():
    import bpy

    from parisian_addon.blender import mesh as bm
    from parisian_addon.core import planner
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return planner.prepare(bm.mesh_data(bm.create_default_object()), planner.PlanSettings())


def ms_per_network(ev, nets, batch, repeat):
    """Best-of-``repeat`` CPU milliseconds of this process per network (the machine is shared:
    CPU time is what the criterion costs, wall time also counts the other jobs), evaluating
    ``batch`` networks per call."""
    best = np.inf
    for _ in range(repeat):
        t = time.process_time()
        for s in range(0, len(nets), batch):
            ev.evaluate(nets[s:s + batch])
        best = min(best, time.process_time() - t)
    return 1e3 * best / len(nets)


def main():
    from parisian_addon.core.bundle import BundleEvaluator
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--out")
    args = p.parse_args()
    problem = default_problem()
    evaluators = {"fixed_pose": problem.evaluator,
                  "bundle": BundleEvaluator.from_problem(problem),
                  "bundle_self_calibration": BundleEvaluator.from_problem(problem, True)}
    rng = np.random.default_rng(0)
    D = problem.database.visible.shape[0]
    res = {"machine": {"platform": platform.platform(), "python": platform.python_version(),
                       "numpy": np.__version__, "cpus": os.cpu_count(), "threads": 1},
           "date": time.strftime("%Y-%m-%d"), "targets": int(problem.evaluator.n_targets),
           "ms_per_network": {}}
    for name, ev in evaluators.items():
        rows = {}
        for M in (3, 6, 9, 12):
            nets = rng.integers(0, D, (30, M))
            rows[f"{M}_cameras"] = {"single": round(ms_per_network(ev, nets, 1, args.repeat), 4),
                                    "batch_30": round(ms_per_network(ev, nets, 30, args.repeat), 4)}
        rows["ratio_9_to_3_batch_30"] = round(rows["9_cameras"]["batch_30"]
                                              / rows["3_cameras"]["batch_30"], 2)
        res["ms_per_network"][name] = rows
    text = json.dumps(res, indent=1)
    print(text)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
