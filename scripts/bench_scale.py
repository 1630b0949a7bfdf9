"""Scale benchmark (issue 9): a 200,000-face scan against its 3,920-face version.

    python scripts/bench_scale.py [--faces 200000 3920] [--max-targets T] [--out FILE] [--profile N]
    python scripts/bench_scale.py --shape suzanne --faces 126000 2000

``--shape suzanne``: Blender's monkey with the Catmull-Clark levels that come nearest to each face
count (1,968 faces at level 1, 7,872 at 2, 125,952 at 4, 503,808 at 5): an open, non-convex mesh
where few rays can be left uncast (docs/design.md, section Scale), unlike the closed scan.

Each mesh is planned in its own subprocess (default settings, seed 0, ``core.planner.plan`` on
``blender.mesh.mesh_data`` of the object from ``tests/objects.py``), so peak memory is that plan's
own. Prints JSON: per mesh the wall time of every stage in seconds (``mesh_data`` without the BVH,
``bvh_build``, ``region_tagging``, ``visibility_database``, ``optimise``, ``report``, ``plan`` =
the last four, and ``total``), ``peak_rss_mb`` (``resource.getrusage(RUSAGE_SELF).ru_maxrss`` of
the subprocess), ``cpu_s`` (its user + system CPU time, from start-up to the end: less sensitive
to other jobs on a shared machine) and the counts; then ``ratio_time`` (the total wall time of
the largest mesh over the smallest's) and ``ratio_cpu`` against the target (<= 5) and the peak
memory against 1200 MB. ``--profile N`` prints
the N functions with the most cumulative time of each run to stderr. One thread per BLAS/OpenMP
library, as in bench_engine.py.
"""
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FREQUENCY = {200000: 100, 3920: 14}   # faces = 20 f^2 (tests/objects.geodesic_sphere)
TARGET_RATIO, TARGET_MB = 5.0, 1200.0


def run_one(faces, profile, max_targets=None, shape="scan"):
    """Plan the ``shape`` with about ``faces`` faces in this process; returns the figures."""
    sys.path.insert(0, ROOT)
    sys.path.insert(0, os.path.join(ROOT, "tests"))
    import bpy
    import objects
    from parisian_addon.blender import mesh as bmesh_
    from parisian_addon.core import planner, regions
    from parisian_addon.core.settings import PlanSettings

    bpy.ops.wm.read_factory_settings(use_empty=True)
    if shape == "suzanne":
        verts, polys = objects.suzanne(max(0, round(math.log(faces / 492.0, 4))))
    else:
        f = FREQUENCY.get(faces) or int(round((faces / 20) ** 0.5))
        verts, polys = objects.scan(f, seed=0)
    obj = objects.link(shape, verts, polys)
    times = {"bvh_build": 0.0, "region_tagging": 0.0}

    def timed(name, fn):
        def wrapper(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                times[name] += time.perf_counter() - t
        return wrapper

    bmesh_.BVHRayCaster.__init__ = timed("bvh_build", bmesh_.BVHRayCaster.__init__)
    regions.tag_targets = timed("region_tagging", regions.tag_targets)
    regions.faces_from_targets = timed("region_tagging", regions.faces_from_targets)
    prof = None
    if profile:
        import cProfile
        prof = cProfile.Profile()
        prof.enable()
    t0 = time.perf_counter()
    mesh = bmesh_.mesh_data(obj)
    t1 = time.perf_counter()
    extra = {} if max_targets is None else {"max_targets": max_targets}
    problem, report = planner.plan(mesh, PlanSettings(seed=0, **extra))
    t2 = time.perf_counter()
    if prof is not None:
        import pstats
        prof.disable()
        pstats.Stats(prof, stream=sys.stderr).sort_stats("cumulative").print_stats(profile)
    tm = report["timing"]
    out = {
        "faces": len(mesh.polygons), "vertices": len(mesh.vertices),
        "targets": int(report["object"]["n_targets"]),
        "directions": int(problem.database.visible.shape[0]),
        "seconds": {
            "mesh_data": t1 - t0 - times["bvh_build"], "bvh_build": times["bvh_build"],
            "region_tagging": times["region_tagging"],
            "visibility_database": tm["visibility_s"] - times["region_tagging"],
            "optimise": tm["optimise_s"], "report": tm["report_s"], "plan": t2 - t1,
            "total": t2 - t0},
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "cpu_s": round(sum(resource.getrusage(resource.RUSAGE_SELF)[:2]), 2),
        "global_fitness": report["fitness"]["global"],
    }
    out["seconds"] = {k: round(v, 3) for k, v in out["seconds"].items()}
    out["peak_rss_mb"] = round(out["peak_rss_mb"], 1)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", type=int, nargs="+", default=[200000, 3920])
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--profile", type=int, default=0, metavar="N")
    ap.add_argument("--max-targets", type=int, help="instead of the default (2000)")
    ap.add_argument("--shape", choices=("scan", "suzanne"), default="scan",
                    help="the closed scan (default) or the open, non-convex Suzanne")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)   # the subprocess's job
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(run_one(args.one, args.profile, args.max_targets, args.shape)))
        return 0
    runs = {}
    for faces in args.faces:
        extra = ["--max-targets", str(args.max_targets)] if args.max_targets else []
        r = subprocess.run([sys.executable, os.path.abspath(__file__), "--one", str(faces),
                            "--profile", str(args.profile), "--shape", args.shape, *extra],
                           capture_output=True, text=True)
        if r.returncode != 0:
            sys.stderr.write(r.stderr)
            return 1
        sys.stderr.write(r.stderr)
        runs[str(faces)] = json.loads(r.stdout.strip().splitlines()[-1])
    big, small = runs[str(max(args.faces))], runs[str(min(args.faces))]
    ratio = big["seconds"]["total"] / small["seconds"]["total"]
    ratio_cpu = big["cpu_s"] / small["cpu_s"]
    result = {"machine": f"{platform.machine()} {os.cpu_count()} cores "
                         f"(shared with other jobs while measured)",
              "shape": args.shape,
              "settings": "defaults, seed 0" + (f", max_targets {args.max_targets}"
                                                 if args.max_targets else ""), "runs": runs,
              "ratio_time": round(ratio, 2), "ratio_cpu": round(ratio_cpu, 2),
              "target_ratio": TARGET_RATIO,
              "peak_rss_mb_largest": big["peak_rss_mb"], "target_mb": TARGET_MB,
              "meets_target": bool(ratio <= TARGET_RATIO and big["peak_rss_mb"] <= TARGET_MB)}
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
