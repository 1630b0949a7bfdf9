"""Wall time of a default plan (exact stage on) of the 4k-face scan and of ``--cameras auto``
on it (issue item 7), and of ``--cameras auto --coverage-min 0.95``: on the scan the solver
proves that no spaced network reconstructs every valid target, so plain ``--cameras auto`` ends
with that proof (an error; its time is the time to the proof).

    python scripts/bench_plan_spec.py [--repeat 3] [--seed 0] [--out FILE]

The scan is ``tests/objects.py`` ``scan()`` (3,920 faces). Each run is one subprocess (default
settings, ``core.planner.plan`` on ``blender.mesh.mesh_data`` of the linked object, a cold
visibility database), the modes alternating so all see the same load. Per run: ``plan_s``
(wall time of ``planner.plan``, what the command line adds to loading the mesh), ``cpu_s``
(process CPU time over the plan, all threads: the engine and HiGHS's thread), the report's
stage timings, the cameras, the targets reconstructed, the bound and the solver's status (a
time limit reached makes the result depend on the machine's speed), and the load average
before and after. Then per mode the mean, min and max of ``plan_s``. Prints JSON; ``--out``
also writes it. One thread per BLAS/OpenMP library, as in bench_scale.py.
"""
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# mode: the settings beside the defaults (--cameras auto on the scan ends with the solver's proof
# that no spaced network reconstructs every valid target: its time is the time to that proof)
MODES = {"default": {}, "cameras_auto": {"cameras_auto": True},
         "cameras_auto_coverage_min_0.95": {"cameras_auto": True, "coverage_min": 0.95}}


def run_one(mode, seed):
    """One plan of the scan in this process; returns its figures."""
    sys.path[:0] = [ROOT, os.path.join(ROOT, "tests")]
    import bpy
    import objects
    from parisian_addon.blender import mesh as bm
    from parisian_addon.core import planner
    from parisian_addon.core.settings import PlanSettings

    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, f = objects.scan()
    mesh = bm.mesh_data(objects.link("scan", v, f))
    settings = PlanSettings(seed=seed, **MODES[mode])
    load = os.getloadavg()
    c0, t0 = time.process_time(), time.perf_counter()
    try:
        _, rep = planner.plan(mesh, settings)
    except planner.PlanError as exc:
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        return {"mode": mode, "seed": seed, "plan_s": round(wall, 2), "cpu_s": round(cpu, 2),
                "error": str(exc), "load_average_before": [round(x, 2) for x in load],
                "load_average_after": [round(x, 2) for x in os.getloadavg()]}
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    s = rep["summary"]
    opt = s.get("optimality") or {}
    return {"mode": mode, "seed": seed, "faces": rep["object"]["n_faces"],
            "plan_s": round(wall, 2), "cpu_s": round(cpu, 2),
            "timing": {k: round(x, 2) for k, x in rep["timing"].items()},
            "cameras": len(rep["cameras"]), "cameras_lower_bound": s.get("cameras_lower_bound"),
            "reconstructed": s["n_reconstructable"], "valid": s["n_valid_targets"],
            "upper_bound": opt.get("upper_bound"), "bound_source": opt.get("bound_source"),
            "solver_status": (opt.get("solver") or {}).get("status"),
            "kept": (opt.get("networks_compared") or {}).get("kept"),
            "load_average_before": [round(x, 2) for x in load],
            "load_average_after": [round(x, 2) for x in os.getloadavg()]}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None)
    p.add_argument("--one", choices=tuple(MODES), help=argparse.SUPPRESS)   # the subprocess
    a = p.parse_args(argv)
    if a.one:
        print(json.dumps(run_one(a.one, a.seed)))
        return 0
    runs = []
    for _ in range(a.repeat):
        for mode in MODES:
            out = subprocess.run([sys.executable, os.path.abspath(__file__), "--one", mode,
                                  "--seed", str(a.seed)], check=True, capture_output=True,
                                 text=True).stdout
            runs.append(json.loads(out.strip().splitlines()[-1]))
            print(json.dumps(runs[-1]), file=sys.stderr, flush=True)
    summary = {}
    for mode in MODES:
        t = [r["plan_s"] for r in runs if r["mode"] == mode]
        c = [r["cpu_s"] for r in runs if r["mode"] == mode]
        summary[mode] = {"plan_s_mean": round(sum(t) / len(t), 2), "plan_s_min": min(t),
                         "plan_s_max": max(t), "cpu_s_mean": round(sum(c) / len(c), 2),
                         "errors": sum("error" in r for r in runs if r["mode"] == mode)}
    data = {"what": "wall time of planner.plan on the 3,920-face scan of tests/objects.py "
                    "(default settings, exact stage on, cold visibility database, one "
                    "subprocess per run), the modes alternating",
            "command": "python scripts/bench_plan_spec.py --repeat %d --seed %d" % (a.repeat,
                                                                                    a.seed),
            "machine": {"platform": platform.platform(), "python": platform.python_version(),
                        "cpus": os.cpu_count(), "threads": 1},
            "date": time.strftime("%Y-%m-%d", time.gmtime()),
            "runs": runs, "summary": summary}
    print(json.dumps(data, indent=1))
    if a.out:
        with open(a.out, "w") as f:
            json.dump(data, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
