"""Benchmark the planner's hot paths and print the figures as JSON.

    python scripts/bench_engine.py [--repeat 3] [--out results/bench.json]

Measures, on one core: the batched criterion (point-camera pairs per second), the visibility
database (rays per second, build time) on the built-in object, a 4,000-face torus and a subdivided
Suzanne (about 8,000 faces), the time of one Parisian and one canonical generation, whole runs
with the paper's settings (M 9, N 3, population 30, 100 generations), and the bundle criterion's
cost per network for 3, 6, 9 and 12 cameras, single and batched (``bench_bundle.bundle_figures``).
"""
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core: the figures are per core

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from bench_bundle import bundle_figures, machine_header  # noqa: E402
from parisian_addon.blender import mesh as bm  # noqa: E402
from parisian_addon.core import planner  # noqa: E402


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def test_meshes():
    """(label, MeshData) for the built-in object, a 4,000-face torus and Suzanne subdivided."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    out = [("default object", bm.mesh_data(bm.create_default_object()))]
    bpy.ops.mesh.primitive_torus_add(major_segments=100, minor_segments=40)
    out.append(("torus 4000 faces", bm.mesh_data(bpy.context.object)))
    bpy.ops.mesh.primitive_monkey_add()
    ob = bpy.context.object
    ob.modifiers.new("sub", "SUBSURF").levels = 2
    out.append(("Suzanne subdivided", bm.mesh_data(ob)))
    return out


def criterion_rate(problem, n_cameras, population, repeat):
    ev = problem.evaluator
    rng = np.random.default_rng(0)
    D = problem.database.visible.shape[0]
    nets = rng.integers(0, D, (population, n_cameras))
    reps = 20
    t = best_of(lambda: [ev.evaluate(nets) for _ in range(reps)], repeat)
    return reps * population * n_cameras * ev.n_targets / t


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--out")
    args = p.parse_args()
    res = machine_header()
    meshes = test_meshes()
    res["visibility"] = {}
    problems = {}
    for label, md in meshes:
        planner._DATABASE_CACHE.clear()
        s = planner.PlanSettings()
        t = time.perf_counter()
        prob = planner.prepare(md, s)
        total = time.perf_counter() - t
        db = prob.database
        # rays per second of the BVH caster alone, on this database's own rays
        rng = np.random.default_rng(1)
        n = 200000
        ti = rng.integers(0, len(prob.X), n)
        az, el = db.grid.angles()
        di = rng.integers(0, len(az), n)
        C = prob.sphere.positions(az[di], el[di])
        o = prob.X[ti] + prob.offset * prob.n[ti]
        seg = C - o
        dist = np.linalg.norm(seg, axis=1)
        t_r = best_of(lambda: md.blocked(o, seg / dist[:, None], dist), 1)
        res["visibility"][label] = {
            "faces": len(md.polygons), "targets": int(len(prob.X)),
            "excluded": int(prob.excluded.sum()), "directions": int(len(az)),
            "pairs": int(db.visible.size), "rays_cast": int(db.rays),
            "database_build_s": round(db.build_s, 3), "prepare_s": round(total, 3),
            "bvh_rays_per_s": round(n / t_r)}
        problems[label] = (md, prob)
    md, prob = problems["default object"]
    res["criterion"] = {
        "targets": prob.evaluator.n_targets,
        "pairs_per_s_subnetworks_N3_pop30": round(criterion_rate(prob, 3, 30, args.repeat)),
        "pairs_per_s_networks_M9_pop30": round(criterion_rate(prob, 9, 30, args.repeat)),
        "pairs_per_s_networks_M12_pop50": round(criterion_rate(prob, 12, 50, args.repeat)),
    }
    res["bundle"] = bundle_figures(prob, args.repeat)
    gens = {}
    runs = {}
    for method in ("parisian", "canonical"):
        s = planner.PlanSettings(method=method, seed=0)
        # one generation: the mean over a whole run
        eng = planner.make_engine(planner.prepare(md, s))
        t = time.perf_counter()
        eng.run()
        run_s = time.perf_counter() - t
        gens[method] = round(run_s / s.generations, 6)
        runs[f"{method}_default_object_database_ready_s"] = round(
            best_of(lambda: planner.make_engine(planner.prepare(md, s)).run(), args.repeat), 3)
    res["generation_s"] = gens
    # whole runs including the database (cache cleared) on the bigger meshes
    for label in ("torus 4000 faces", "Suzanne subdivided"):
        mdl, _ = problems[label]

        def full():
            planner._DATABASE_CACHE.clear()
            planner.make_engine(planner.prepare(mdl, planner.PlanSettings(seed=0))).run()
        runs[f"parisian_{label.replace(' ', '_')}_including_database_s"] = round(best_of(full, 1), 3)
    res["run_s"] = runs
    text = json.dumps(res, indent=1)
    print(text)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
