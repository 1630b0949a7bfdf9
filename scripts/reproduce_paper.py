"""Reproduce the paper's experiments (Fig. 4, Table 1, Fig. 6) and compare with the baselines.

    python scripts/reproduce_paper.py [--quick] [--jobs N] [--runs 20] [--out results/paper]
                                      [--docs docs/results.md]
    python scripts/reproduce_paper.py --engines [--jobs N] [--docs docs/results.md]

The paper's experiments run the paper's procedure exactly (``parisian_variant="paper"``, the flat
criterion, no camera spacing), so they reproduce as published. ``--engines`` measures the improved
engine, the refinement and the baselines against the best known networks (found by the same
command, see scripts/engines_study.py) and writes its own section of the docs page (between ENGINES_BEGIN/END markers,
kept when the paper's part is regenerated).

Writes ``results.json``, PNG plots and ``summary.md`` into the results folder; with ``--docs`` the
summary also goes to that Markdown page (what docs/results.md is made from). Every run optimises on
the built-in object with the visibility database built once; the final networks are evaluated
exactly (fresh ray casts at the final camera positions). Fitness is the paper's
#targets / max f1 with f1 in square scene units (metres here), so its magnitude differs from the
paper's numbers; ratios between methods are what compare.
"""
import argparse
import dataclasses
import json
import multiprocessing
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from study_common import PAPER_ENGINE, exact, setup_problem, write_docs  # noqa: E402

PAPER_TABLE1 = {2: (1666.43, 29.72), 3: (1630.21, 21.41), 4: (1310.84, 11.48), 6: (1758.68, 5.03),
                12: (1702.05, 1.0)}
LAMBDAS = [(1.0, 1.0), (0.8, 0.2), (0.0, 1.5)]
_PROBLEM = None  # set in the parent before the worker processes fork


def one_run(job):
    """One optimisation run; returns its history and exact final figures."""
    from parisian_addon.core.engines import ENGINES
    method, M, N, pop, gens, seed, l1, l2 = job
    s = dataclasses.replace(_PROBLEM.settings, method=method, cameras=M, subnet_size=N,
                            population=pop, generations=gens, seed=seed, lambda1=l1, lambda2=l2)
    problem = dataclasses.replace(_PROBLEM, settings=s)
    problem.evaluator.pairs_evaluated = 0
    engine = ENGINES[method](problem.evaluator, problem.database.grid,
                             dataclasses.replace(s.engine_settings(), **PAPER_ENGINE))
    t = time.perf_counter()
    engine.run()
    wall = time.perf_counter() - t
    glob, worst_mm, complete = exact(problem, engine.result())
    h = engine.history
    return {"job": list(job), "wall_s": wall, "pairs": int(problem.evaluator.pairs_evaluated),
            "final_grid": engine.result().fitness, "final_exact": glob, "worst_sigma_mm": worst_mm,
            "complete": complete,
            "best": [e["best_local"] for e in h], "mean": [e["mean_local"] for e in h],
            "worst": [e["worst_local"] for e in h], "aggregate": [e["aggregate_global"] for e in h],
            "elapsed": [e["elapsed_s"] for e in h], "evaluations": [e["evaluations"] for e in h]}


def evaluation_cost(problem, population=30, repeat=7):
    """Seconds to evaluate a population of 3-camera subnetworks and of 9-camera networks."""
    ev = problem.evaluator
    rng = np.random.default_rng(0)
    D = problem.database.visible.shape[0]
    out = {}
    for n in (3, 9):
        nets = rng.integers(0, D, (population, n))
        times = []
        for _ in range(repeat):
            t = time.perf_counter()
            ev.evaluate(nets)
            times.append(time.perf_counter() - t)
        out[f"population_of_{n}_cameras_s"] = min(times)
    out["ratio_9_to_3"] = out["population_of_9_cameras_s"] / out["population_of_3_cameras_s"]
    return out


def run_all(jobs, n_jobs):
    if n_jobs <= 1:
        return [one_run(j) for j in jobs]
    with multiprocessing.get_context("fork").Pool(n_jobs) as pool:
        return pool.map(one_run, jobs, chunksize=1)


def curves(runs):
    """Per-generation means over runs of best, mean, worst and the best aggregate so far."""
    out = {k: np.mean([r[k] for r in runs], axis=0).tolist() for k in ("best", "mean", "worst", "aggregate")}
    out["best_aggregate_so_far"] = np.mean([np.maximum.accumulate(r["aggregate"]) for r in runs], 0).tolist()
    return out


def time_to(runs, target):
    """Wall time (s) and evaluation work each run needs for its best-so-far to reach target."""
    times, work = [], []
    for r in runs:
        best = np.maximum.accumulate(r["aggregate"])
        hit = np.nonzero(best >= target)[0]
        if len(hit):
            times.append(r["elapsed"][hit[0]])
            work.append(r["evaluations"][hit[0]])
    return {"reached": len(times), "runs": len(runs),
            "mean_s": float(np.mean(times)) if times else None,
            "mean_pairs": float(np.mean(work)) if work else None}


def summarise(runs):
    f = np.array([r["final_exact"] for r in runs])
    return {"runs": len(runs), "best_final": float(f.max()), "mean_final": float(f.mean()),
            "std_final": float(f.std()), "complete_fraction": float(np.mean([r["complete"] for r in runs])),
            "median_worst_sigma_mm": float(np.median([r["worst_sigma_mm"] for r in runs])),
            "mean_wall_s": float(np.mean([r["wall_s"] for r in runs])),
            "mean_pairs": float(np.mean([r["pairs"] for r in runs]))}


def plot_fig4(c_par, c_can, path, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, (name, c) in zip(axes, [("canonical GA", c_can), ("Parisian", c_par)]):
        g = np.arange(len(c["best"]))
        ax.plot(g, c["best"], label="best")
        ax.plot(g, c["mean"], label="mean")
        ax.plot(g, c["worst"], label="worst")
        if name == "Parisian":
            ax.plot(g, c["aggregate"], "k", lw=2, label="aggregate (global)")
        ax.set_title(name)
        ax.set_xlabel("generation")
        ax.set_yscale("symlog", linthresh=1e9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("fitness (#targets / max f1, 1/m^2)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_lines(series, path, title, xlabel="generation", key="best_aggregate_so_far", x=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, c in series.items():
        xs = x[label] if x else np.arange(len(c[key]))
        ax.plot(xs, c[key], label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("best global fitness so far")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fmt(v, digits=4):
    if v is None:
        return "never"
    return f"{v:.{digits}g}"


def main():
    global _PROBLEM
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="2 runs of 10 generations (for tests)")
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--generations", type=int, default=100)
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default="results/paper")
    p.add_argument("--docs", help="also write the Markdown summary here (docs/results.md)")
    p.add_argument("--engines", action="store_true", help="the engine study (engines_study.py)")
    p.add_argument("--polish-top", type=int, default=6,
                   help="--engines: refined runs climbed again over the whole grid")
    p.add_argument("--table1-runs", type=int, default=20, help="--engines: seeds of the M 12 runs")
    p.add_argument("--organic-runs", type=int, default=10, help="--engines: seeds per organic object")
    args = p.parse_args()
    if args.engines:
        import engines_study
        return engines_study.main(args)
    runs, gens = (2, 10) if args.quick else (args.runs, args.generations)
    os.makedirs(args.out, exist_ok=True)
    t_start = time.perf_counter()
    _PROBLEM = setup_problem()
    obj = {"targets": int(len(_PROBLEM.X)), "excluded": int(_PROBLEM.excluded.sum()),
           "directions": int(_PROBLEM.database.visible.shape[0]), "database_s": _PROBLEM.database.build_s}
    obj["evaluation_cost"] = evaluation_cost(_PROBLEM)

    seeds = range(runs)
    jobs = []
    jobs += [("parisian", 9, 3, 30, gens, s, 1.0, 1.0) for s in seeds]
    jobs += [("canonical", 9, 3, 30, gens, s, 1.0, 1.0) for s in seeds]
    jobs += [("random", 9, 3, 30, gens, s, 1.0, 1.0) for s in seeds]
    jobs += [("ring", 9, 3, 30, 1, 0, 1.0, 1.0)]
    for N in (2, 3, 4, 6):
        jobs += [("parisian", 12, N, 50, gens, s, 1.0, 1.0) for s in seeds]
    jobs += [("canonical", 12, 2, 50, gens, s, 1.0, 1.0) for s in seeds]
    jobs += [("random", 12, 2, 50, gens, s, 1.0, 1.0) for s in seeds]
    jobs += [("ring", 12, 2, 50, 1, 0, 1.0, 1.0)]
    for l1, l2 in LAMBDAS[1:]:
        jobs += [("parisian", 9, 3, 30, gens, s, l1, l2) for s in seeds]
    results = run_all(jobs, args.jobs)
    groups = {}
    for r in results:
        method, M, N, pop, g, seed, l1, l2 = r["job"]
        key = (method, M, N if method == "parisian" else M, l1, l2)
        groups.setdefault(key, []).append(r)
    P9, C9 = groups[("parisian", 9, 3, 1.0, 1.0)], groups[("canonical", 9, 9, 1.0, 1.0)]
    out = {"object": obj, "settings": {"runs": runs, "generations": gens, "jobs": args.jobs}}

    # Fig. 4
    c_par, c_can = curves(P9), curves(C9)
    plot_fig4(c_par, c_can, os.path.join(args.out, "fig4_convergence.png"),
              f"M=9, N=3, population 30, mean of {runs} runs")
    out["fig4"] = {"parisian": c_par, "canonical": c_can}

    # Table 1
    table = []
    can12 = groups[("canonical", 12, 12, 1.0, 1.0)]
    base = summarise(can12)
    series12 = {}
    for N in (2, 3, 4, 6, 12):
        rs = groups[("parisian", 12, N, 1.0, 1.0)] if N < 12 else can12
        sm = summarise(rs)
        tt = time_to(rs, base["mean_final"])
        row = {"N": N, **sm, "speedup_wall": base["mean_wall_s"] / sm["mean_wall_s"],
               "speedup_pairs": base["mean_pairs"] / sm["mean_pairs"],
               "time_to_canonical_mean": tt, "paper_best": PAPER_TABLE1[N][0],
               "paper_speedup": PAPER_TABLE1[N][1]}
        table.append(row)
        series12["canonical GA" if N == 12 else f"Parisian N={N}"] = curves(rs)
    plot_lines(series12, os.path.join(args.out, "table1_m12_convergence.png"),
               f"M=12, population 50, mean of {runs} runs")
    out["table1"] = table

    # Fig. 6
    lam = {}
    for l1, l2 in LAMBDAS:
        rs = groups[("parisian", 9, 3, l1, l2)]
        lam[f"lambda1={l1}, lambda2={l2}"] = {"summary": summarise(rs), "curves": curves(rs)}
    plot_lines({k: v["curves"] for k, v in lam.items()}, os.path.join(args.out, "fig6_lambdas.png"),
               f"Parisian M=9 N=3, mean of {runs} runs")
    out["fig6"] = lam

    # time to quality and baselines, M = 9
    target = summarise(C9)["mean_final"]
    ttq = {}
    for label, rs in [("Parisian N=3", P9), ("canonical GA", C9),
                      ("random search", groups[("random", 9, 9, 1.0, 1.0)]),
                      ("ring heuristic", groups[("ring", 9, 9, 1.0, 1.0)])]:
        ttq[label] = {"summary": summarise(rs), "time_to_canonical_mean": time_to(rs, target)}
    wall_curves = {k: {"best_aggregate_so_far": np.mean([np.maximum.accumulate(r["aggregate"]) for r in rs], 0).tolist()}
                   for k, rs in [("Parisian N=3", P9), ("canonical GA", C9)]}
    x = {k: np.mean([r["elapsed"] for r in rs], 0).tolist() for k, rs in [("Parisian N=3", P9), ("canonical GA", C9)]}
    plot_lines(wall_curves, os.path.join(args.out, "time_to_quality.png"), "M=9: best global fitness against wall time",
               xlabel="wall time (s)", x=x)
    out["time_to_quality"] = {"target_canonical_mean_final": target, "methods": ttq}
    out["elapsed_s"] = time.perf_counter() - t_start
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(out, f, indent=1)
    md = markdown(out, args, runs, gens)
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write(md)
    if args.docs:
        md_docs = md.replace("](", f"]({os.path.relpath(args.out, os.path.dirname(os.path.abspath(args.docs)))}/")
        write_docs(args.docs, paper=md_docs)
    print(md)


def markdown(out, args, runs, gens):
    cmd = "python scripts/reproduce_paper.py " + " ".join(sys.argv[1:])
    o = out["object"]
    L = ["# Reproducing the paper's experiments",
         "",
         f"Generated by `{cmd}` on {time.strftime('%Y-%m-%d')}, {platform.platform()}, "
         f"{os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}; "
         f"{runs} runs of {gens} generations per configuration, {args.jobs} worker processes, "
         f"{out['elapsed_s']:.0f} s in all.",
         "",
         f"Object: the built-in concave test object, {o['targets']} targets ({o['excluded']} excluded), "
         f"R = 6 regions, {o['directions']} grid directions (5 degrees), database built in {o['database_s']:.2f} s. "
         "Fitness = #targets / max f1 (f1 in m^2, linear covariance); final values are exact "
         "(fresh ray casts at the final cameras), curves are the optimiser's grid estimates.",
         "",
         "## Fig. 4: M = 9, N = 3, population 30",
         "",
         "![fig4](fig4_convergence.png)",
         ""]
    t9 = out["time_to_quality"]["methods"]
    L += ["| method | best final | mean final | all regions captured | median worst sigma (mm) | mean wall (s) | pairs evaluated |",
          "|---|---|---|---|---|---|---|"]
    for k, v in t9.items():
        s = v["summary"]
        L.append(f"| {k} | {fmt(s['best_final'])} | {fmt(s['mean_final'])} | {s['complete_fraction'] * 100:.0f} % | "
                 f"{s['median_worst_sigma_mm']:.4f} | {s['mean_wall_s']:.3f} | {s['mean_pairs']:.3g} |")
    L += ["", "## Table 1: M = 12, population 50", "",
          "| N | best final | mean final | speed-up (wall) | speed-up (pairs) | time to canonical mean (s, runs reaching) | paper best | paper speed-up |",
          "|---|---|---|---|---|---|---|---|"]
    for r in out["table1"]:
        tt = r["time_to_canonical_mean"]
        name = "12 (canonical)" if r["N"] == 12 else str(r["N"])
        L.append(f"| {name} | {fmt(r['best_final'])} | {fmt(r['mean_final'])} | {r['speedup_wall']:.2f} | "
                 f"{r['speedup_pairs']:.2f} | {fmt(tt['mean_s'], 3)} ({tt['reached']}/{tt['runs']}) | "
                 f"{r['paper_best']} | {r['paper_speedup']} |")
    L += ["", "![table1](table1_m12_convergence.png)", "", "## Fig. 6: lambda1, lambda2", "",
          "| lambda1, lambda2 | best final | mean final | all regions captured |", "|---|---|---|---|"]
    for k, v in out["fig6"].items():
        s = v["summary"]
        L.append(f"| {k} | {fmt(s['best_final'])} | {fmt(s['mean_final'])} | {s['complete_fraction'] * 100:.0f} % |")
    L += ["", "![fig6](fig6_lambdas.png)", "", "## Time to quality (M = 9)", "",
          f"Target: the canonical GA's final mean fitness, {fmt(out['time_to_quality']['target_canonical_mean_final'])}.",
          "", "| method | runs reaching it | mean wall time to reach (s) | mean pairs to reach |", "|---|---|---|---|"]
    for k, v in t9.items():
        tt = v["time_to_canonical_mean"]
        L.append(f"| {k} | {tt['reached']}/{tt['runs']} | {fmt(tt['mean_s'], 3)} | {fmt(tt['mean_pairs'], 3)} |")
    L += ["", "![time](time_to_quality.png)", ""]
    L += analysis(out)
    return "\n".join(L) + "\n"


def analysis(out):
    """Where the measurements stand on the paper's claim, in numbers."""
    cost = out["object"]["evaluation_cost"]
    t9 = out["time_to_quality"]["methods"]
    par, can = t9["Parisian N=3"], t9["canonical GA"]
    rows = {r["N"]: r for r in out["table1"]}
    tp, tc = par["time_to_canonical_mean"], can["time_to_canonical_mean"]
    share = [round(rows[n]["mean_final"] / rows[12]["mean_final"] * 100) for n in (2, 3, 4, 6)]
    if tp["mean_s"] and tc["mean_s"]:
        ratio = f"{tc['mean_s'] / tp['mean_s']:.2f} times the canonical GA's speed on the runs that get there"
    else:
        ratio = "no ratio (the Parisian runs never get there)"
    return [
        "## Where this stands on the paper's claim",
        "",
        f"The paper reports the Parisian engine 10 times faster than the canonical GA for M = 9 and up to "
        f"30 times for M = 12. Measured here, it is not. For M = 9, {tp['reached']} of {tp['runs']} Parisian runs "
        f"reach the canonical GA's final mean fitness ({tc['reached']} of {tc['runs']} canonical runs do), "
        f"which is {ratio}. The Parisian final mean is "
        f"{par['summary']['mean_final'] / can['summary']['mean_final'] * 100:.0f} % of the canonical one "
        f"for M = 9, and {min(share)} % to {max(share)} % (over N = 2, 3, 4, 6) for M = 12.",
        "",
        "Why:",
        "",
        f"- The paper's speed-up comes from its criterion: evaluating a 9-camera network cost over 15 times "
        f"a 3-camera subnetwork there. Here the criterion is a sum over cameras of precomputed per-pair "
        f"terms followed by one closed-form 3x3 solve per target, so most of the cost is per target, not per "
        f"camera: evaluating 30 networks of 9 cameras takes {cost['population_of_9_cameras_s'] * 1e3:.2f} ms "
        f"against {cost['population_of_3_cameras_s'] * 1e3:.2f} ms for 30 subnetworks of 3, "
        f"a ratio of {cost['ratio_9_to_3']:.2f}, not 15. The work saved in point-camera pairs is real "
        f"(speed-up {rows[3]['speedup_pairs']:.1f} for N = 3 and {rows[2]['speedup_pairs']:.1f} for N = 2 at M = 12), "
        f"but it does not turn into wall time: the speed-up in wall time per run is "
        f"{rows[3]['speedup_wall']:.2f} (N = 3) and {rows[2]['speedup_wall']:.2f} (N = 2), and a Parisian "
        "generation also pays for the Hausdorff distances, the aggregation and the redistribution.",
        "- The canonical GA is not starved: it has the same population, generations, operators, selection and "
        "elitism, and the same evaluator. With a criterion this cheap, evolving whole networks directly is "
        "the better use of the same time.",
        "- The Parisian aggregate is built from subnetworks chosen by their local fitness (coverage over the "
        "worst f1 of their own regions); the worst target of the whole network, which the global fitness "
        "measures, is not what any individual optimises. Runs whose aggregate misses a region end with "
        "fitness 1 (the 'all regions captured' column).",
        "",
    ]


if __name__ == "__main__":
    main()
