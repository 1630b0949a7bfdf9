"""Time and score the default engine and the refinement on the built-in object (M 9, N 3, paper
settings).

    python scripts/bench_refine.py [--seeds 6] [--first 0] [--methods parisian canonical]
    python scripts/bench_refine.py --equal-cpu [--seeds 40] [--first 20] [--generations 100]
    python scripts/bench_refine.py --equal-cpu --curves docs/results/equal_cpu_curves.png
    python scripts/bench_refine.py --table1 N [--islands 1] [--methods parisian] [--seeds 10]

Prints, per engine (and for "greedy": the refinement of the feasibility step's greedy network
alone, the start every plan's refinement gets beside the engine's), the mean CPU seconds
(``time.process_time``, one thread) of the engine alone, of the refinement, and of both, and the
slowest run (the issue 11 target is at most 1.5 s in all), and the exact global fitness of the
refined network as a share of the best known network recorded by the engine study
(docs/results/engines.json): mean, worst, and the runs that capture every region.
``--equal-cpu``: without refinement, the one-population Parisian engine against the canonical GA
given the same CPU time (what ``--generations`` of the Parisian engine cost), seed by seed (mean
shares, the seeds each wins, and the mean paired difference with its standard error: a
difference within two standard errors is a tie); with ``--curves PNG`` instead, the mean best
grid fitness of both against CPU time, plotted.
``--table1 N``: the Table 1 setting instead (M 12, N cameras per subnetwork, population 50),
against the best known M 12 network.
"""
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import study_common as sc  # noqa: E402
from parisian_addon.core import planner, refine, visibility as vis  # noqa: E402
from parisian_addon.core.engines import EngineSettings, build  # noqa: E402


def equal_cpu(prob, best, seeds, generations=100, elite_step=-1.0):
    """Exact share of the best known of the one-population Parisian engine run for
    ``generations`` and of the canonical GA stopped once it has used the same CPU time (same
    seed), without refinement."""
    par, can, gens, cpu = [], [], [], []
    for seed in seeds:
        e = build("parisian", prob.evaluator, prob.database.grid,
                  EngineSettings(seed=seed, islands=1, generations=generations,
                                 elite_step_deg=elite_step))
        t0 = time.process_time()
        e.run()
        budget = time.process_time() - t0
        cpu.append(budget)
        c = build("canonical", prob.evaluator, prob.database.grid,
                  EngineSettings(seed=seed, generations=100000))
        t0 = time.process_time()
        while c.step() and time.process_time() - t0 < budget:
            pass
        par.append(sc.exact(prob, e.result())[0] / best)
        can.append(sc.exact(prob, c.result())[0] / best)
        gens.append(c.generation)
    diff = np.array(par) - np.array(can)
    return {"seeds": f"{seeds[0]}-{seeds[-1]}", "parisian_generations": generations,
            "elite_step_deg": elite_step,
            "parisian_mean_cpu_s": round(float(np.mean(cpu)), 3),
            "mean_difference": round(float(diff.mean()), 4),
            "difference_standard_error": round(float(diff.std(ddof=1) / np.sqrt(len(diff))), 4)
            if len(diff) > 1 else None,
            "parisian_one_island_mean_share": round(float(np.mean(par)), 4),
            "canonical_equal_cpu_mean_share": round(float(np.mean(can)), 4),
            "canonical_mean_generations": round(float(np.mean(gens)), 1),
            "seeds_parisian_ahead": f"{sum(p > q for p, q in zip(par, can))}/{len(par)}"}


def budget_curves(prob, best_network, seeds, generations, png, elite_step=-1.0):
    """Mean best grid fitness so far against CPU seconds, the one-population Parisian engine
    (``generations``) and the canonical GA given each seed's Parisian CPU time, as a share of
    the best known network's own grid fitness (at the nearest grid directions of its cameras):
    a figure (png) and its curves (JSON beside it)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ev, grid = prob.evaluator, prob.database.grid
    az, el = np.asarray(best_network, float)
    reference = float(ev.evaluate(grid.nearest(az, el)[None], penalise_incomplete=True,
                                  graded=True).fitness[0])
    runs = {"parisian": [], "canonical": []}
    for seed in seeds:
        budget = None
        for method in ("parisian", "canonical"):
            e = build(method, ev, grid, EngineSettings(
                seed=seed, islands=1, elite_step_deg=elite_step,
                generations=generations if method == "parisian" else 10 ** 6))
            cpu, share, t0 = [], [], time.process_time()
            while True:
                going = e.step()
                cpu.append(time.process_time() - t0)
                share.append(e.result().fitness / reference)
                if not going or (budget is not None and cpu[-1] >= budget):
                    break
            budget = cpu[-1] if budget is None else budget
            runs[method].append((np.array(cpu), np.array(share)))
    end = min(c[-1] for c, _ in runs["parisian"])
    t = np.linspace(0.0, end, 101)[1:]
    curves = {"cpu_s": t.round(4).tolist(), "reference_grid_fitness": reference,
              "seeds": f"{seeds[0]}-{seeds[-1]}", "parisian_generations": generations,
              "elite_step_deg": elite_step}
    fig, ax = plt.subplots(figsize=(7, 4))
    for method, label in (("parisian", "improved Parisian, one population"),
                          ("canonical", "canonical GA")):
        # the best so far at each time: that of the last generation finished by then (0 before)
        at = np.array([[s[np.searchsorted(c, x, side="right") - 1]
                        if x >= c[0] else 0.0 for x in t] for c, s in runs[method]])
        curves[method] = at.mean(axis=0).round(4).tolist()
        ax.plot(t, at.mean(axis=0), label=label)
    ax.set_xlabel("CPU time (s, one thread)")
    ax.set_ylabel("mean best grid fitness / best known's")
    ax.set_title(f"Built-in object, M 9, N 3, population 30: {len(seeds)} seeds, "
                 f"{generations} Parisian generations")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    with open(os.path.splitext(png)[0] + ".json", "w") as f:
        json.dump(curves, f, indent=1)
    return {"figure": png, "end_cpu_s": round(end, 3),
            "parisian_final": curves["parisian"][-1], "canonical_final": curves["canonical"][-1]}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=6)
    p.add_argument("--first", type=int, default=0,
                   help="first seed (seeds first .. first + seeds - 1)")
    p.add_argument("--methods", nargs="+", default=["parisian", "canonical", "greedy"],
                   help="engines; greedy: no engine, the refinement of the feasibility step's "
                        "greedy network alone")
    p.add_argument("--islands", type=int, default=0,
                   help="islands of the improved Parisian engine (1: one population; 0, the "
                        "default: a plan's, by the number of cameras)")
    p.add_argument("--equal-cpu", action="store_true",
                   help="instead: the engines without refinement, the one-population Parisian "
                        "engine (what --no-refine runs) against the canonical GA given the same "
                        "CPU time, seed by seed")
    p.add_argument("--generations", type=int, default=100,
                   help="with --equal-cpu: the Parisian engine's generations (the CPU budget both "
                        "engines get; the paper's setting is 100)")
    p.add_argument("--elite-step", type=float, default=EngineSettings.elite_step_deg,
                   help="the improved Parisian engine's elite step, degrees (0: off; default "
                        "the engine's)")
    p.add_argument("--curves", metavar="PNG",
                   help="with --equal-cpu, instead of its table: plot the mean best grid "
                        "fitness of both engines against CPU time to PNG (and its curves to the "
                        ".json beside it)")
    p.add_argument("--table1", type=int, metavar="N", default=None,
                   help="the Table 1 setting: M 12, N cameras per subnetwork, population 50")
    args = p.parse_args()
    if args.table1 and args.equal_cpu:
        p.error("--equal-cpu compares at the paper's M 9 setting only")
    prob = sc.setup_problem()
    shape = {}
    if args.table1:
        shape = {"cameras": 12, "subnet_size": args.table1, "population": 50}
        prob = dataclasses.replace(prob, settings=dataclasses.replace(prob.settings, **shape))
    out = {"load_average_1min": os.getloadavg()[0], "cpus": os.cpu_count()}
    study = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs",
                         "results", "engines.json")
    with open(study) as f:
        best = json.load(f)["settings"]["best_known"]["M12" if args.table1 else "M9N3"]["value"]
    out["best_known"] = best
    if args.curves:
        if not args.equal_cpu:
            p.error("--curves goes with --equal-cpu")
        with open(study) as f:
            network = json.load(f)["settings"]["best_known"]["M9N3"]["network"]
        out["curves"] = budget_curves(prob, network, range(args.first, args.first + args.seeds),
                                      args.generations, args.curves, args.elite_step)
        print(json.dumps(out, indent=1))
        return
    if args.equal_cpu:
        out.update(equal_cpu(prob, best, range(args.first, args.first + args.seeds),
                             args.generations, args.elite_step))
        print(json.dumps(out, indent=1))
        return
    out["islands"] = EngineSettings(islands=args.islands, **shape).islands_in_use
    for method in args.methods:
        te, tr, share, complete = [], [], [], 0
        for seed in range(args.first, args.first + args.seeds):
            es = EngineSettings(seed=seed, islands=args.islands, elite_step_deg=args.elite_step,
                                **shape)
            t0 = time.process_time()
            if method == "greedy":     # no engine: the refinement of the greedy start alone
                greedy = planner.greedy_start(prob)
                if not greedy:
                    sys.exit("no greedy network of M cameras keeps the spacing: no greedy row")
                start, candidates = greedy[0], []
            else:
                e = build(method, prob.evaluator, prob.database.grid, es)
                e.run()
                start, candidates = e.result(), e.candidates() + planner.greedy_start(prob)
            t1 = time.process_time()
            r = vis.run_steps(refine.refine_steps(prob, start, es, candidates=candidates))
            te.append(t1 - t0)
            tr.append(time.process_time() - t1)
            glob, _, captured_all = sc.exact(prob, r)
            share.append(glob / best)
            complete += captured_all
        total = np.add(te, tr)
        out[method] = {"engine_cpu_s": round(float(np.mean(te)), 3),
                       "refine_cpu_s": round(float(np.mean(tr)), 3),
                       "total_cpu_s": round(float(total.mean()), 3),
                       "slowest_total_cpu_s": round(float(total.max()), 3),
                       "mean_share_of_best_known": round(float(np.mean(share)), 4),
                       "worst_share_of_best_known": round(float(np.min(share)), 4),
                       "all_regions_captured": f"{complete}/{args.seeds}"}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
