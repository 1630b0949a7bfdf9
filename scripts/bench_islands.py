"""How many islands the improved Parisian engine should run, by the network size M.

    python scripts/bench_islands.py [--cameras 6 9 12 18 24 36] [--islands 1 3 6] [--seeds 12]
                                    [--first 0] [--objects built-in torus suzanne] [--jobs 2]
                                    [--out docs/results/islands.json]

For each object, M (N 3 cameras per subnetwork, population 30, 100 generations, the defaults
otherwise) and island count, runs the engine and the refinement (greedy start included, as a plan
does) on the same seeds, and scores the refined network exactly (fresh ray casts): the regions it
captures and #V / max f1 over them (the paper's eq. 6 when it captures every region). It prints,
per configuration, the share of the best network found for that object and M by any run here
(mean and worst over the seeds; a run capturing fewer regions than the best counts 0), the runs
that capture the most regions any run captured, and the CPU seconds of engine + refinement
(``time.process_time`` of each worker). ``settings.auto_islands`` is chosen from these figures
(docs/design.md, section Islands).
"""
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import sys  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import engines_study as es  # noqa: E402
import study_common as sc  # noqa: E402

OBJECTS = {"built-in": "built-in", "torus": "torus 4000 faces", "suzanne": "Suzanne subdivided"}


def run(job):
    """``engines_study.run_one`` and the exact score of its refined network: regions captured
    and #V / max f1 over them."""
    from parisian_addon.core.engines import Network
    r = es.run_one(job)
    M, N = job[3], job[4]
    az, el = (np.asarray(v, float) for v in r["refined_network"])
    _, regions, _ = sc.exact_regions(es.problem_for(job),
                                     Network(az, el, np.arange(M) // N, 0.0))
    got = [g for g in regions if g["captured"]]
    r["regions_captured"] = len(got)
    r["captured_fitness"] = (sum(g["n_reconstructable"] for g in got) / max(g["f1"] for g in got)
                             if got else 0.0)
    return r


def table(runs):
    """Rows: per object, M and islands, the shares of the best run (most regions, then the
    highest captured fitness), the runs with the most regions, CPU seconds."""
    best = {}
    for r in runs:
        key = (r["job"][0], r["job"][3])
        best[key] = max(best.get(key, (0, 0.0)), (r["regions_captured"], r["captured_fitness"]))
    groups = {}
    for r in runs:
        groups.setdefault((r["job"][0], r["job"][3], r["job"][2]["islands"]), []).append(r)
    rows = []
    for (name, M, k), rs in sorted(groups.items()):
        most, top = best[(name, M)]
        share = np.array([r["captured_fitness"] / top if top and r["regions_captured"] == most
                          else 0.0 for r in rs])
        cpu = np.array([r["optimise_cpu_s"] + r["refine_cpu_s"] for r in rs])
        rows.append({"object": name, "cameras": M, "islands": k,
                     "mean_share": round(float(share.mean()), 4),
                     "worst_share": round(float(share.min()), 4),
                     "most_regions": f"{sum(r['regions_captured'] == most for r in rs)}/{len(rs)}"
                                     f" ({most})",
                     "mean_cpu_s": round(float(cpu.mean()), 2),
                     "slowest_cpu_s": round(float(cpu.max()), 2)})
    return rows


def markdown(rows):
    lines = ["| object | M | islands | mean / best found | worst | most regions (how many) | CPU s mean (slowest) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['object']} | {r['cameras']} | {r['islands']} | "
                     f"{100 * r['mean_share']:.1f} % | {100 * r['worst_share']:.1f} % | "
                     f"{r['most_regions']} | {r['mean_cpu_s']:.2f} ({r['slowest_cpu_s']:.2f}) |")
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cameras", type=int, nargs="+", default=[6, 9, 12, 18, 24, 36])
    p.add_argument("--islands", type=int, nargs="+", default=[1, 3, 6])
    p.add_argument("--seeds", type=int, default=12)
    p.add_argument("--first", type=int, default=0)
    p.add_argument("--objects", nargs="+", default=["built-in"], choices=sorted(OBJECTS))
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", help="write the runs' figures and the table as JSON")
    args = p.parse_args()
    names = [OBJECTS[o] for o in args.objects]
    es.setup(["built-in"] + [n for n in names if n != "built-in"])   # more than one: all of them
    jobs = [(name, "parisian", {"islands": k}, M, 3, 30, 100, seed, True, None, 3)
            for name in names for M in args.cameras for k in args.islands
            for seed in range(args.first, args.first + args.seeds)]
    if args.jobs <= 1:
        runs = [run(j) for j in jobs]
    else:
        with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
            runs = pool.map(run, jobs, chunksize=1)
    rows = table(runs)
    print(markdown(rows))
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"load_average_1min": os.getloadavg()[0], "cpus": os.cpu_count(),
                       "objects": args.objects, "cameras": args.cameras,
                       "islands": args.islands,
                       "seeds": f"{args.first}-{args.first + args.seeds - 1}", "rows": rows,
                       "runs": [{k: r[k] for k in ("job", "regions_captured", "captured_fitness",
                                                    "refined_network", "optimise_cpu_s",
                                                    "refine_cpu_s")}
                                for r in runs]}, f, indent=1)


if __name__ == "__main__":
    main()
