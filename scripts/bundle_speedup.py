"""The paper's speed-up claim with the bundle-adjustment criterion: Parisian engine against the
canonical GA, side by side in one run.

    python scripts/bundle_speedup.py [--seeds 3] [--generations 100] [--jobs 2]
                                     [--out results/bundle_speedup] [--md table.md]

The built-in object is prepared with the planner's defaults, then its evaluator is replaced by
``bundle.BundleEvaluator`` (free-network bundle covariance, inner-constraint datum); both engines
optimise that criterion. Configurations: M 9 (Parisian N 3, population 30) and M 12 (Parisian
N 2, 3, 4, 6, population 50), each against the canonical GA of the same M and population, every
seed. For each configuration it reports the mean time each engine's best-so-far global fitness
needs to reach a common quality (the lower of the two engines' mean final fitness, so that both
get there; and the canonical GA's mean final), in CPU seconds of the run's process (the machine
may be shared) and in wall time, the final fitness (re-evaluated exactly: fresh ray casts at the
final cameras, the bundle covariance of those observations) and the cost of one evaluation.
Writes ``results.json`` and ``table.md`` into the output folder.
"""
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core per run

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from parisian_addon.core.settings import auto_islands  # noqa: E402

CONFIGS = [(9, 3, 30), (12, 2, 50), (12, 3, 50), (12, 4, 50), (12, 6, 50)]  # M, N, population
_PROBLEM = None  # set in the parent before the workers fork
_PLANNED = None  # the same object prepared as a plan with --covariance bundle (its surrogate)


def _prepare(**settings):
    """The built-in object prepared by the planner with these settings."""
    import bpy

    from parisian_addon.blender import mesh as bm
    from parisian_addon.core import planner
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return planner.prepare(bm.mesh_data(bm.create_default_object()),
                           planner.PlanSettings(**settings))


def setup_problem():
    from parisian_addon.core.bundle import BundleEvaluator
    problem = _prepare()
    return dataclasses.replace(problem, evaluator=BundleEvaluator.from_problem(problem))


def setup_planned():
    """The built-in object prepared as a plan on the bundle criterion: its evaluator is the
    bundle one, its ``surrogate`` the fixed-pose ML evaluator that the plan searches on."""
    return _prepare(covariance="bundle")


def surrogate_run(job):
    """What a plan with ``--covariance bundle`` runs (``planner.search_problem``): the default
    engine and the refinement on the fixed-pose ML criterion; judged by the bundle criterion."""
    from parisian_addon.core import planner, refine, visibility as vis
    _, M, N, pop, gens, seed = job
    s = dataclasses.replace(_PLANNED.settings, cameras=M, subnet_size=N, population=pop,
                            generations=gens, seed=seed)
    problem = dataclasses.replace(_PLANNED, settings=s)
    search = planner.search_problem(problem)
    c0 = time.process_time()
    engine = planner.make_engine(problem)
    engine.run()
    net = vis.run_steps(refine.refine_steps(search, engine.result(), s,
                                            candidates=engine.candidates()))
    cpu = time.process_time() - c0
    glob, worst = exact(problem, net)
    return {"job": list(job), "cpu_s": cpu, "final_exact": glob, "worst_sigma_mm": worst}


def exact(problem, network):
    """Exact global fitness (bundle criterion) and worst target sigma (mm) of a network."""
    from parisian_addon.core import planner, report
    from parisian_addon.core.bundle import bundle_covariances
    cams = planner.cameras_from_network(problem, network)
    ev = report.evaluate_cameras(problem, cams)
    Q = bundle_covariances(ev["P"], problem.X, ev["mask"], ev["sigma"])
    d = np.diagonal(Q, axis1=1, axis2=2)
    f1 = np.where(np.isnan(d[:, 0]) | problem.excluded, np.inf, d.max(axis=1))
    _, glob = report.region_fitness(problem, f1)
    sigma = np.sqrt(d.sum(axis=1))
    worst = float(np.nanmax(np.where(problem.excluded, np.nan, sigma))) * 1000.0
    return float(glob), worst


def one_run(job):
    from parisian_addon.core import planner
    method, M, N, pop, gens, seed = job
    if method == "surrogate":
        return surrogate_run(job)
    s = dataclasses.replace(_PROBLEM.settings, method=method, cameras=M, subnet_size=N,
                            population=pop, generations=gens, seed=seed)
    problem = dataclasses.replace(_PROBLEM, settings=s)
    problem.evaluator.pairs_evaluated = 0
    engine = planner.make_engine(problem)
    cpu, c0 = [], time.process_time()
    while True:  # engine.run(), with this process's CPU time at the end of every generation
        going = engine.step()
        cpu.append(time.process_time() - c0)
        if not going:
            break
    glob, worst = exact(problem, engine.result())
    h = engine.history
    return {"job": list(job), "wall_s": engine.elapsed_s, "cpu_s": cpu[-1],
            "final_grid": engine.result().fitness,
            "final_exact": glob, "worst_sigma_mm": worst,
            "best_so_far": np.maximum.accumulate([e["aggregate_global"] for e in h]).tolist(),
            # the wall time at the end of each generation (the history logs its start)
            "elapsed": [e["elapsed_s"] for e in h[1:]] + [engine.elapsed_s], "cpu": cpu}


def time_to(runs, target, clock="cpu"):
    """Mean time (s; ``clock`` 'cpu': the process's CPU time, 'elapsed': wall time) over the runs
    whose best-so-far reaches ``target``, and how many do."""
    times = []
    for r in runs:
        hit = np.nonzero(np.asarray(r["best_so_far"]) >= target)[0]
        if len(hit):
            times.append(r[clock][hit[0]])
    return {"reached": len(times), "runs": len(runs),
            "mean_s": float(np.mean(times)) if times else None}


def evaluation_cost(evaluator, D, repeat=5):
    """Milliseconds per network (batches of 30) for 2, 3, 4, 6, 9 and 12 cameras."""
    rng = np.random.default_rng(0)
    out = {}
    for n in (2, 3, 4, 6, 9, 12):
        nets = rng.integers(0, D, (30, n))
        best = np.inf
        for _ in range(repeat):
            t = time.perf_counter()
            evaluator.evaluate(nets)
            best = min(best, time.perf_counter() - t)
        out[n] = 1e3 * best / 30
    return out


def fmt(v, digits=3):
    return "never" if v is None else f"{v:.{digits}g}"


def main():
    global _PROBLEM, _PLANNED
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--generations", type=int, default=100)
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--configs", default="all", help="'all' or 'm9' (M 9 only)")
    p.add_argument("--out", default="results/bundle_speedup")
    p.add_argument("--md", help="also write the Markdown table here")
    args = p.parse_args()
    t0 = time.perf_counter()
    _PROBLEM = setup_problem()
    _PLANNED = setup_planned()
    D = _PROBLEM.database.visible.shape[0]
    cost = evaluation_cost(_PROBLEM.evaluator, D)
    configs = CONFIGS[:1] if args.configs == "m9" else CONFIGS
    jobs = []
    for M, N, pop in configs:
        for seed in range(args.seeds):
            jobs.append(("parisian", M, N, pop, args.generations, seed))
    for M, pop in sorted({(M, pop) for M, _, pop in configs}):
        for seed in range(args.seeds):
            jobs.append(("canonical", M, M, pop, args.generations, seed))
    for M, N, pop in configs:
        for seed in range(args.seeds):
            jobs.append(("surrogate", M, N, pop, args.generations, seed))
    if args.jobs > 1:
        with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
            results = pool.map(one_run, jobs, chunksize=1)
    else:
        results = [one_run(j) for j in jobs]
    groups = {}
    for r in results:
        method, M, N = r["job"][:3]
        groups.setdefault((method, M, N), []).append(r)
    rows = []
    for M, N, pop in configs:
        par, can = groups[("parisian", M, N)], groups[("canonical", M, M)]
        fp = float(np.mean([r["final_grid"] for r in par]))
        fc = float(np.mean([r["final_grid"] for r in can]))
        common = min(fp, fc)
        sur = groups[("surrogate", M, N)]
        tp, tc = time_to(par, common), time_to(can, common)
        tpc, tcc = time_to(par, fc), time_to(can, fc)
        wp, wc = time_to(par, common, "elapsed"), time_to(can, common, "elapsed")
        rows.append({
            "M": M, "N": N, "population": pop,
            "parisian_final_mean": fp, "canonical_final_mean": fc,
            "parisian_final_exact_mean": float(np.mean([r["final_exact"] for r in par])),
            "canonical_final_exact_mean": float(np.mean([r["final_exact"] for r in can])),
            "parisian_worst_sigma_mm_median": float(np.median([r["worst_sigma_mm"] for r in par])),
            "canonical_worst_sigma_mm_median": float(np.median([r["worst_sigma_mm"] for r in can])),
            "parisian_run_s": float(np.mean([r["wall_s"] for r in par])),
            "canonical_run_s": float(np.mean([r["wall_s"] for r in can])),
            "common_target": common, "parisian_to_common": tp, "canonical_to_common": tc,
            "speedup_to_common": (tc["mean_s"] / tp["mean_s"]
                                  if tp["mean_s"] and tc["mean_s"] else None),
            "parisian_to_canonical_final": tpc, "canonical_to_canonical_final": tcc,
            "speedup_to_canonical_final": (tcc["mean_s"] / tpc["mean_s"]
                                           if tpc["mean_s"] and tcc["mean_s"] else None),
            "parisian_to_common_wall": wp, "canonical_to_common_wall": wc,
            "speedup_to_common_wall": (wc["mean_s"] / wp["mean_s"]
                                       if wp["mean_s"] and wc["mean_s"] else None),
            "parisian_run_cpu_s": float(np.mean([r["cpu_s"] for r in par])),
            "canonical_run_cpu_s": float(np.mean([r["cpu_s"] for r in can])),
            "speedup_per_run": float(np.mean([r["cpu_s"] for r in can])
                                     / np.mean([r["cpu_s"] for r in par])),
            "surrogate_final_exact_mean": float(np.mean([r["final_exact"] for r in sur])),
            "surrogate_reaching_canonical_final": int(sum(
                r["final_exact"] >= np.mean([c["final_exact"] for c in can]) for r in sur)),
            "surrogate_run_cpu_s": float(np.mean([r["cpu_s"] for r in sur])),
            "surrogate_worst_sigma_mm_median": float(np.median([r["worst_sigma_mm"] for r in sur]))})
    out = {"settings": {"seeds": args.seeds, "generations": args.generations, "jobs": args.jobs},
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                       "numpy": np.__version__},
           "targets": int(_PROBLEM.evaluator.n_targets),
           "ms_per_network_batch_30": cost, "rows": rows,
           "elapsed_s": time.perf_counter() - t0}
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(out, f, indent=1)
    md = markdown(out)
    with open(os.path.join(args.out, "table.md"), "w") as f:
        f.write(md)
    if args.md:
        with open(args.md, "w") as f:
            f.write(md)
    print(md)


def markdown(out):
    s = out["settings"]
    c = out["ms_per_network_batch_30"]
    L = [f"Generated by `python scripts/bundle_speedup.py {' '.join(sys.argv[1:])}` on "
         f"{time.strftime('%Y-%m-%d')}: {s['seeds']} seeds x {s['generations']} generations per "
         f"engine and configuration, {s['jobs']} worker processes on a shared "
         f"{out['machine']['cpus']}-CPU machine, {out['elapsed_s']:.0f} s in all; "
         f"{out['targets']} targets.",
         "",
         "Cost of one bundle evaluation (ms per network, batches of 30): "
         + ", ".join(f"{n} cameras {v:.2f}" for n, v in c.items()) + ".",
         "",
         "Times are CPU seconds of each run's process (robust to the other jobs on the "
         "machine); the wall-clock speed-up is given too. Common quality: the lower of the two "
         "engines' mean final fitness (bundle criterion, grid), reached by the best-so-far "
         "global fitness; runs reaching it in brackets.",
         "",
         "| M | N | mean final fitness Parisian / canonical (exact) | common quality | "
         "Parisian CPU s to it | canonical CPU s to it | speed-up (CPU) | speed-up (wall) | "
         "speed-up to the canonical final | CPU s per run Parisian / canonical |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for r in out["rows"]:
        tp, tc = r["parisian_to_common"], r["canonical_to_common"]
        tpc = r["parisian_to_canonical_final"]
        sp = fmt(r["speedup_to_common"]) if r["speedup_to_common"] else "n/a"
        sw = fmt(r["speedup_to_common_wall"]) if r["speedup_to_common_wall"] else "n/a"
        spc = (fmt(r["speedup_to_canonical_final"]) if r["speedup_to_canonical_final"]
               else f"n/a ({tpc['reached']}/{tpc['runs']} Parisian runs reach it)")
        L.append(f"| {r['M']} | {r['N']} | {fmt(r['parisian_final_exact_mean'], 4)} / "
                 f"{fmt(r['canonical_final_exact_mean'], 4)} | {fmt(r['common_target'], 4)} | "
                 f"{fmt(tp['mean_s'])} ({tp['reached']}/{tp['runs']}) | "
                 f"{fmt(tc['mean_s'])} ({tc['reached']}/{tc['runs']}) | {sp} | {sw} | {spc} | "
                 f"{r['parisian_run_cpu_s']:.1f} / {r['canonical_run_cpu_s']:.1f} |")
    L += ["", "What a plan with `--covariance bundle` runs by default (`--bundle-search "
          "surrogate`): the default engine (improved Parisian, its automatic islands: "
          f"{auto_islands(9)} at M 9, {auto_islands(12)} at M 12) and the refinement on "
          "the fixed-pose ML criterion, its final network judged exactly by the bundle "
          "criterion, against the canonical GA searching on the bundle criterion itself:", "",
          "| M | N | mean final fitness surrogate / canonical (exact, bundle) | surrogate runs "
          "at or above the canonical mean | CPU s per run surrogate / canonical | CPU ratio |",
          "|---|---|---|---|---|---|"]
    for r in out["rows"]:
        L.append(f"| {r['M']} | {r['N']} | {fmt(r['surrogate_final_exact_mean'], 4)} / "
                 f"{fmt(r['canonical_final_exact_mean'], 4)} | "
                 f"{r['surrogate_reaching_canonical_final']}/{out['settings']['seeds']} | "
                 f"{r['surrogate_run_cpu_s']:.2f} / {r['canonical_run_cpu_s']:.1f} | "
                 f"{r['canonical_run_cpu_s'] / r['surrogate_run_cpu_s']:.0f}x |")
    return "\n".join(L) + "\n"


if __name__ == "__main__":
    main()
