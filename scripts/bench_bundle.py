"""Benchmark the bundle-adjustment criterion and print the figures as JSON.

    python scripts/bench_bundle.py [--repeat 5] [--out results/bench_bundle.json]

On one core, on the built-in object's visibility database (the planner's default settings):
CPU milliseconds per network of ``bundle.BundleEvaluator.evaluate`` for 3, 6, 9 and 12 cameras,
one network at a time and in batches of 30, with and without self-calibration, next to the
fixed-pose criterion (``fitness.NetworkEvaluator``) for the same networks (30 random networks of
grid directions per size, seed 0), and how many of those networks the bundle solves (at least one
target adjusted) and how many cameras it leaves out. ``scripts/bench_engine.py`` includes the
same figures.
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


def bundle_figures(problem, repeat):
    """The figures of the module docstring for a prepared ``planner.Problem``."""
    from parisian_addon.core import bundle
    evaluators = {"fixed_pose": problem.evaluator,
                  "bundle": bundle.BundleEvaluator.from_problem(problem),
                  "bundle_self_calibration": bundle.BundleEvaluator.from_problem(problem, True)}
    rng = np.random.default_rng(0)
    D = problem.database.visible.shape[0]
    nets = {M: rng.integers(0, D, (30, M)) for M in (3, 6, 9, 12)}
    res = {"targets": int(problem.evaluator.n_targets), "ms_per_network": {}, "participation": {}}
    for name, ev in evaluators.items():
        rows = {}
        for M, n in nets.items():
            rows[f"{M}_cameras"] = {"single": round(ms_per_network(ev, n, 1, repeat), 4),
                                    "batch_30": round(ms_per_network(ev, n, 30, repeat), 4)}
        rows["ratio_9_to_3_batch_30"] = round(rows["9_cameras"]["batch_30"]
                                              / rows["3_cameras"]["batch_30"], 2)
        res["ms_per_network"][name] = rows
    for M, n in nets.items():
        q, used = evaluators["bundle"].adjustment(n)
        res["participation"][f"{M}_cameras"] = {
            "networks_solved": int((~np.isnan(q[..., 0])).any(axis=1).sum()),
            "networks_with_cameras_left_out": int((~used).any(axis=1).sum()),
            "mean_adjusted_targets": round(float((~np.isnan(q[..., 0])).sum(axis=1).mean()), 1)}
    return res


def machine_header():
    """The machine and date fields of a benchmark result (one thread per process)."""
    return {"machine": {"platform": platform.platform(), "python": platform.python_version(),
                        "numpy": np.__version__, "cpus": os.cpu_count(), "threads": 1},
            "date": time.strftime("%Y-%m-%d")}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--out")
    args = p.parse_args()
    res = machine_header()
    res.update(bundle_figures(default_problem(), args.repeat))
    text = json.dumps(res, indent=1)
    print(text)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
