"""The engine study of docs/results.md (section "Engines"), run through scripts/reproduce_paper.py:

    python scripts/reproduce_paper.py --engines [--jobs 2] [--runs 20] [--docs docs/results.md]

Every engine on the built-in object (M 9 / N 3 and Table 1's M 12), with and without
refinement, the canonical GA at equal generations and at equal CPU time, two organic objects,
time to quality; writes engines.json and engines.md into the results folder. The best known
network of each setting comes out of the same command: the multi-start search is every refined
run of the study (all engines, all seeds), and the best ``--polish-top`` of them are refined again
with a grid climb that may move any camera to any grid direction (``grid_reach=40``), then the
exact polish; the best value of all is the reference of every ratio.
CPU times are ``time.process_time`` of the worker process (one thread).
"""
import dataclasses
import json
import multiprocessing
import os
import platform
import sys
import time

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

import study_common as sc  # noqa: E402
from parisian_addon.core.settings import auto_islands  # noqa: E402

IMPROVED = {}                                   # the defaults (islands by M: these plans refine)
ONE_ISLAND = {"islands": 1}                     # the improved engine as one population
CANONICAL = {}
PAPER = sc.PAPER_ENGINE
PROBLEMS = {}                                   # name -> Problem, set before the workers fork
OPTIONS = {"improved": "the default", "one island": "`--islands 1`",
           "paper": "`--parisian-variant paper`", "canonical": "`--method canonical`",
           "greedy": "`--method greedy`"}              # how a plan asks for each engine


def setup(names):
    from parisian_addon.core import planner
    PROBLEMS["built-in"] = sc.setup_problem()
    if len(names) > 1:
        import bench_engine
        for label, md in bench_engine.test_meshes()[1:]:
            planner._DATABASE_CACHE.clear()
            PROBLEMS[label] = planner.prepare(md, planner.PlanSettings())


def problem_for(job):
    """The prepared problem of a job's object with the job's M, N, population, generations and
    seed (its regions and database stay the object's)."""
    name, _, _, M, N, pop, gens, seed = job[:8]
    base = PROBLEMS[name]
    return dataclasses.replace(base, settings=dataclasses.replace(
        base.settings, cameras=M, subnet_size=N, population=pop, generations=gens, seed=seed))


def run_one(job):
    """One engine run (and its refinement): exact final figures, CPU time per generation."""
    from parisian_addon.core import planner, refine, visibility as vis
    from parisian_addon.core.engines import build
    name, method, kw, M, N, pop, gens, seed, do_refine, budget, reach = job[:11]
    problem = problem_for(job)
    s = problem.settings
    es = dataclasses.replace(s.engine_settings(), **kw)
    if method == "polish":   # refine a given network (job[11]: angles) over the whole grid
        from parisian_addon.core.engines import Network
        az, el = (np.asarray(v, float) for v in job[11])
        t1 = time.process_time()
        r = vis.run_steps(refine.refine_steps(problem, Network(az, el, np.arange(M) // N, 0.0), es,
                                              grid_reach=reach))
        f, _, complete = sc.exact(problem, r)
        return {"job": list(job[:11]), "refined_exact": f, "refined_complete": complete,
                "refine_cpu_s": time.process_time() - t1,
                "refined_network": [r.azimuth_deg.tolist(), r.elevation_deg.tolist()]}
    if method == "greedy":   # no engine: the refinement of the greedy start every plan gets
        greedy = planner.greedy_start(problem)
        if not greedy:
            raise ValueError(f"{name}: no greedy network of {M} cameras keeps the spacing")
        start = greedy[0]
        f0, _, complete0 = sc.exact(problem, start)
        t1 = time.process_time()
        r = vis.run_steps(refine.refine_steps(problem, start, es, grid_reach=reach))
        f, _, complete = sc.exact(problem, r)
        return {"job": [name, method, kw, M, N, pop, gens, seed, do_refine, budget],
                "generations_run": 0, "optimise_cpu_s": 0.0, "cpu": [0.0], "best_so_far": [f0],
                "engine_exact": f0, "engine_complete": complete0, "engine_graded": f0,
                "refine_cpu_s": time.process_time() - t1, "refined_exact": f,
                "refined_complete": complete,
                "refined_network": [r.azimuth_deg.tolist(), r.elevation_deg.tolist()]}
    engine = build(method, problem.evaluator, problem.database.grid, es)
    t0 = time.process_time()
    cpu, best = [], []
    while True:
        more = engine.step()
        cpu.append(time.process_time() - t0)
        best.append(engine.result().fitness)
        if not more or (budget is not None and cpu[-1] >= budget):
            break
    net = engine.result()
    out = {"job": [name, method, kw, M, N, pop, gens, seed, do_refine, budget],
           "generations_run": engine.generation, "optimise_cpu_s": cpu[-1], "cpu": cpu,
           "best_so_far": np.maximum.accumulate(best).tolist()}
    out["engine_exact"], _, out["engine_complete"] = sc.exact(problem, net)
    out["engine_graded"] = net.fitness   # the graded criterion at the result's grid directions
    if do_refine:
        t1 = time.process_time()
        r = vis.run_steps(refine.refine_steps(problem, net, es, grid_reach=reach,
                                              candidates=engine.candidates()
                                              + planner.greedy_start(problem)))
        out["refine_cpu_s"] = time.process_time() - t1
        out["refined_exact"], _, out["refined_complete"] = sc.exact(problem, r)
        out["refined_network"] = [r.azimuth_deg.tolist(), r.elevation_deg.tolist()]
    return out


def pool_map(jobs, n_jobs):
    if n_jobs <= 1:
        return [run_one(j) for j in jobs]
    with multiprocessing.get_context("fork").Pool(n_jobs) as pool:
        return pool.map(run_one, jobs, chunksize=1)


def _label(r):
    method, kw = r["job"][1], r["job"][2]
    if method != "parisian":
        return method
    return "Parisian " + ("paper" if kw.get("parisian_variant") == "paper" else "improved") + f" N={r['job'][4]}"


def recorded_best(out_dir):
    """The best known networks of an earlier run of this command (``engines.json`` in
    ``out_dir``), so that a re-run never records a worse one: {key: entry} or {}."""
    try:
        with open(os.path.join(out_dir, "engines.json")) as f:
            return json.load(f)["settings"]["best_known"]
    except (OSError, KeyError, ValueError):
        return {}


def best_known(res, M, top, n_jobs, recorded=None):
    """The best refined network of the study's runs with M cameras, after a whole-grid climb of
    the ``top`` best of them and of the ``recorded`` best known (``recorded_best``):
    (value, network, how it was found)."""
    refined = sorted([r for r in res if r["job"][3] == M and "refined_exact" in r],
                     key=lambda r: -r["refined_exact"])
    jobs = [(r["job"][0], "polish", IMPROVED, M, r["job"][4], 30, 1, r["job"][7], True, None, 40,
             r["refined_network"]) for r in refined[:top]]
    sources = [_label(r) + f" seed {r['job'][7]} + refinement + whole-grid climb" for r in refined[:top]]
    if recorded:
        jobs.append(("built-in", "polish", IMPROVED, M, 3, 30, 1, 0, True, None, 40, recorded["network"]))
        tag = " (recorded by an earlier run, climbed again)"
        sources.append(recorded["found_by"].removesuffix(tag) + tag)
    polished = pool_map(jobs, n_jobs)
    for r, src in zip(polished, sources):
        r["source"] = src
    for r in refined:
        r["source"] = _label(r) + f" seed {r['job'][7]} + refinement"
    best = max(refined + polished, key=lambda r: r["refined_exact"])
    return {"value": best["refined_exact"], "network": best["refined_network"],
            "found_by": best["source"],
            "study_best": refined[0]["refined_exact"],
            "polished": [r["refined_exact"] for r in polished]}


def _summary(runs, key, best):
    f = np.array([r[key] for r in runs])
    comp = "refined_complete" if key == "refined_exact" else "engine_complete"
    return {"runs": len(runs), "mean_ratio": float(f.mean() / best), "best_ratio": float(f.max() / best),
            "worst_ratio": float(f.min() / best), "complete": int(sum(r[comp] for r in runs)),
            "mean_optimise_cpu_s": float(np.mean([r["optimise_cpu_s"] for r in runs])),
            "mean_refine_cpu_s": float(np.mean([r.get("refine_cpu_s", 0.0) for r in runs])),
            "mean_generations": float(np.mean([r["generations_run"] for r in runs]))}


def _paired(runs, others, key):
    """Seeds on which ``runs`` score above ``others`` (matched by seed) on ``key``: 'k/n'."""
    theirs = {r["job"][7]: r[key] for r in others}
    mine = [(r[key], theirs[r["job"][7]]) for r in runs if r["job"][7] in theirs]
    return f"{sum(a > b for a, b in mine)}/{len(mine)}" if mine else None


def _time_to(runs, target, refined=False):
    """CPU time for each run's best-so-far (grid) to reach target; with ``refined``: the run's
    total CPU (engine + refinement) when its refined network reaches it."""
    t = []
    for r in runs:
        if refined:
            if r["refined_exact"] >= target:
                t.append(r["optimise_cpu_s"] + r["refine_cpu_s"])
            continue
        hit = np.nonzero(np.array(r["best_so_far"]) >= target)[0]
        if len(hit):
            t.append(r["cpu"][hit[0]])
    return {"reached": len(t), "runs": len(runs), "mean_cpu_s": float(np.mean(t)) if t else None}


def engines(args):
    runs = 2 if args.quick else args.runs
    gens = 10 if args.quick else 100
    organic_runs = 2 if args.quick else args.organic_runs
    table_runs = 2 if args.quick else args.table1_runs
    t_start = time.perf_counter()
    setup(["built-in"] if args.quick else ["built-in", "organic"])
    seeds = range(runs)
    jobs = []
    for label, method, kw in [("improved", "parisian", IMPROVED), ("one island", "parisian", ONE_ISLAND),
                              ("paper", "parisian", PAPER), ("canonical", "canonical", CANONICAL)]:
        jobs += [("built-in", method, kw, 9, 3, 30, gens, s, True, None, 3) for s in seeds]
    jobs += [("built-in", "random", CANONICAL, 9, 3, 30, gens, s, False, None, 3) for s in seeds]
    jobs += [("built-in", "greedy", CANONICAL, 9, 3, 30, gens, s, True, None, 3) for s in seeds]
    for N in (2, 3, 4, 6):
        for kw in (IMPROVED, PAPER):
            jobs += [("built-in", "parisian", kw, 12, N, 50, gens, s, kw is IMPROVED, None, 3)
                     for s in range(table_runs)]
    jobs += [("built-in", "canonical", CANONICAL, 12, 2, 50, gens, s, True, None, 3)
             for s in range(table_runs)]
    organic = [n for n in PROBLEMS if n != "built-in"]
    for name in organic:   # no refinement: the engine such a plan runs is one island
        for method, kw in (("parisian", ONE_ISLAND), ("canonical", CANONICAL)):
            jobs += [(name, method, kw, 9, 3, 30, gens, s, False, None, 3) for s in range(organic_runs)]
    res = pool_map(jobs, args.jobs)
    groups = {}
    for r in res:
        name, method, kw, M, N = r["job"][:5]
        label = method if method != "parisian" else (
            "paper" if kw.get("parisian_variant") == "paper" else
            "one island" if kw.get("islands") == 1 else "improved")
        groups.setdefault((name, label, M, N if method == "parisian" else M), []).append(r)
    # equal CPU: the canonical GA runs as many generations as the mean CPU time of the Parisian
    # engine that a plan without the refinement runs (one island) pays for, from the canonical
    # GA's mean CPU trace: its first generation, then its mean cost per further generation;
    # both come from the runs above, made in the same pool (a per-seed CPU budget measured in
    # another pool moved the result by several points with the machine's state)
    budget_jobs, equal_cpu_generations = [], {}
    for name in ["built-in"] + organic:
        par = sorted(groups[(name, "one island", 9, 3)], key=lambda r: r["job"][7])
        trace = np.mean([r["cpu"] for r in groups[(name, "canonical", 9, 9)]], axis=0)
        per_generation = (trace[-1] - trace[0]) / max(len(trace) - 1, 1)
        spend = np.mean([r["optimise_cpu_s"] for r in par]) - trace[0]
        n_gens = equal_cpu_generations[name] = max(1, 1 + int(round(spend / per_generation)))
        budget_jobs += [(name, "canonical", CANONICAL, 9, 3, 30, n_gens, r["job"][7], False,
                         None, 3) for r in par]
    for r in pool_map(budget_jobs, args.jobs):
        groups.setdefault((r["job"][0], "canonical equal CPU", 9, 9), []).append(r)
    built_in = [r for r in res if r["job"][0] == "built-in"]
    top = 1 if args.quick else args.polish_top
    recorded = {} if args.quick else recorded_best(args.out)
    known = {"M9N3": best_known(built_in, 9, top, args.jobs, recorded.get("M9N3")),
             "M12": best_known(built_in, 12, top, args.jobs, recorded.get("M12"))}
    b9, b12 = known["M9N3"]["value"], known["M12"]["value"]
    out = {"settings": {"runs": runs, "organic_runs": organic_runs, "table1_runs": table_runs,
                        "generations": gens,
                        "jobs": args.jobs, "best_known": known},
           "objects": {n: {"targets": int(len(p.X)), "excluded": int(p.excluded.sum())} for n, p in PROBLEMS.items()}}
    m9 = {}
    for label in ("improved", "one island", "paper", "canonical", "random", "greedy"):
        rs = groups[("built-in", label, 9, 3 if label in ("improved", "one island", "paper") else 9)]
        m9[label] = {"engine": _summary(rs, "engine_exact", b9)}
        if "refined_exact" in rs[0]:
            m9[label]["refined"] = _summary(rs, "refined_exact", b9)
            m9[label]["max_total_cpu_s"] = float(max(r["optimise_cpu_s"] + r["refine_cpu_s"] for r in rs))
        m9[label]["time_to"] = {f"{q}": _time_to(rs, q * b9) for q in (0.9, 0.95)}
        if "refined_exact" in rs[0]:
            m9[label]["time_to_refined"] = {f"{q}": _time_to(rs, q * b9, True) for q in (0.9, 0.95)}
    m9["canonical equal CPU"] = {"engine": _summary(groups[("built-in", "canonical equal CPU", 9, 9)], "engine_exact", b9)}
    m9["canonical equal CPU"]["one_island_seeds_ahead"] = _paired(
        groups[("built-in", "one island", 9, 3)], groups[("built-in", "canonical equal CPU", 9, 9)],
        "engine_exact")
    out["m9"] = m9
    out["equal_cpu_generations"] = equal_cpu_generations
    t1 = []
    for N in (2, 3, 4, 6, 12):
        row = {"N": N}
        for label in ("paper", "improved") if N < 12 else ("canonical",):
            rs = groups[("built-in", label, 12, N if N < 12 else 12)]
            row[label] = {"engine": _summary(rs, "engine_exact", b12)}
            if "refined_exact" in rs[0]:
                row[label]["refined"] = _summary(rs, "refined_exact", b12)
            row[label]["time_to"] = {f"{q}": _time_to(rs, q * b12) for q in (0.9, 0.95)}
        t1.append(row)
    out["table1"] = t1
    org = {}
    for name in organic:
        rs = {lab: groups[(name, lab, 9, 3 if lab == "one island" else 9)] for lab in ("one island", "canonical", "canonical equal CPU")}
        # some region of these objects cannot be captured (issue 9): the exact global fitness
        # is the paper's flat 1 for every run, so they are compared on the graded criterion
        ref = max(r["engine_graded"] for v in rs.values() for r in v)
        org[name] = {lab: _summary(v, "engine_graded", ref) for lab, v in rs.items()}
        org[name]["reference"] = ref
        org[name]["one_island_seeds_ahead"] = {
            lab: _paired(rs["one island"], rs[lab], "engine_graded")
            for lab in ("canonical", "canonical equal CPU")}
    out["organic"] = org
    out["elapsed_s"] = time.perf_counter() - t_start
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "engines.json"), "w") as f:
        json.dump(out, f, indent=1)
    md = markdown(out)
    with open(os.path.join(args.out, "engines.md"), "w") as f:
        f.write(md)
    if args.docs:
        sc.write_docs(args.docs, engines=md)
    print(md)


def _pct(v):
    return f"{v * 100:.1f} %"


def _tt(t):
    return f"{t['mean_cpu_s']:.2f} s ({t['reached']}/{t['runs']})" if t["mean_cpu_s"] is not None else f"never (0/{t['runs']})"


def markdown(out):
    s = out["settings"]
    k9, k12 = s["best_known"]["M9N3"], s["best_known"]["M12"]
    b9, b12 = k9["value"], k12["value"]
    m9 = out["m9"]
    L = ["## Engines: the improved Parisian engine, the refinement and the best known networks", "",
         f"Generated by `python scripts/reproduce_paper.py {' '.join(sys.argv[1:])}` on {time.strftime('%Y-%m-%d')}, "
         f"{platform.platform()}, {os.cpu_count()} CPUs shared with other work, {s['jobs']} worker processes, "
         f"{out['elapsed_s']:.0f} s in all; {s['runs']} seeds per configuration on the built-in object, "
         f"{s['generations']} generations. Fitness is exact (fresh ray casts at the final cameras), given as a "
         "share of the best known network; CPU times are per worker process (one thread). Default settings: "
         "minimum camera spacing 10 degrees, graded criterion (identical to eq. 5-6 on complete networks).", "",
         "Best known networks (this command: every refined run of the study is a start, the best "
         "of them and the best known recorded by the previous run are climbed again over the whole "
         "grid, then polished exactly): "
         f"M 9: **{b9:.5g}** ({k9['found_by']}); M 12: **{b12:.5g}** ({k12['found_by']}), 1/m^2, "
         "with the default minimum camera spacing of 10 degrees. Cameras (azimuth, elevation, degrees) "
         f"of the M 9 one: {', '.join(f'({a:.1f}, {e:.1f})' for a, e in zip(*k9['network']))}.", "",
         "### Built-in object, M 9, N 3, population 30", "",
         "| engine | mean / best known | best run | worst run | all regions captured | engine CPU (s) | refinement CPU (s) |",
         "|---|---|---|---|---|---|---|"]
    for label, title in [("improved", f"improved Parisian, {auto_islands(9)} islands (default with "
                                      "the refinement)"),
                         ("one island", "improved Parisian, one island (default without it)"),
                         ("paper", "Parisian, paper procedure"),
                         ("canonical", "canonical GA"), ("canonical equal CPU", "canonical GA, equal CPU"),
                         ("random", "random search"),
                         ("greedy", "no engine: the greedy network of the feasibility step")]:
        for part in ("refined", "engine"):
            if part not in m9[label]:
                continue
            v = m9[label][part]
            name = title + (" + refinement" if part == "refined" else "")
            ref = f"{v['mean_refine_cpu_s']:.2f}" if part == "refined" else "-"
            L.append(f"| {name} | {_pct(v['mean_ratio'])} | {_pct(v['best_ratio'])} | {_pct(v['worst_ratio'])} | "
                     f"{v['complete']}/{v['runs']} | {v['mean_optimise_cpu_s']:.2f} | {ref} |")
    d = m9["improved"]
    L += ["", f"The canonical GA at equal CPU time runs {out['equal_cpu_generations']['built-in']} "
          f"generations: what the mean engine CPU of the one-island runs pays for at the canonical "
          f"GA's mean cost (its first generation, then per generation), both measured in the same "
          f"pool of runs; the engine CPU column gives what it used.", "",
          f"Default engine with refinement: mean total CPU {d['refined']['mean_optimise_cpu_s'] + d['refined']['mean_refine_cpu_s']:.2f} s, "
          f"slowest run {d['max_total_cpu_s']:.2f} s.", "",
          "### Time to quality (M 9, CPU seconds to reach a share of the best known; runs reaching it)", "",
          "| engine | 0.9 | 0.95 |", "|---|---|---|"]
    for label in ("improved", "one island", "paper", "canonical", "random", "greedy"):
        t = m9[label]["time_to"]
        L.append(f"| {label} (engine) | {_tt(t['0.9'])} | {_tt(t['0.95'])} |")
        if "time_to_refined" in m9[label]:
            t = m9[label]["time_to_refined"]
            L.append(f"| {label} + refinement | {_tt(t['0.9'])} | {_tt(t['0.95'])} |")
    L += ["", f"### Table 1 re-run: M 12, population 50, {s['table1_runs']} seeds (share of the best known M 12, {b12:.4g})", "",
          f"| N | paper procedure | improved ({auto_islands(12)} islands: the default with the "
          "refinement) | improved + refinement | improved CPU (s) | paper CPU (s) |",
          "|---|---|---|---|---|---|"]
    for row in out["table1"]:
        if row["N"] == 12:
            c = row["canonical"]
            L.append(f"| 12 (canonical GA) | | {_pct(c['engine']['mean_ratio'])} | {_pct(c['refined']['mean_ratio'])} | "
                     f"{c['engine']['mean_optimise_cpu_s']:.2f} | |")
            continue
        p, i = row["paper"]["engine"], row["improved"]
        L.append(f"| {row['N']} | {_pct(p['mean_ratio'])} ({p['complete']}/{p['runs']} complete) | "
                 f"{_pct(i['engine']['mean_ratio'])} | {_pct(i['refined']['mean_ratio'])} | "
                 f"{i['engine']['mean_optimise_cpu_s']:.2f} | {p['mean_optimise_cpu_s']:.2f} |")
    if out["organic"]:
        L += ["", f"### Organic objects (M 9, N 3, {s['organic_runs']} seeds, no refinement)", "",
              "Some region of each cannot be captured by 9 cameras in the elevation band (issue 9), so every "
              "exact global fitness is the paper's 1; the engines are compared on the graded criterion "
              "(coverage first) at their results, as a share of the best run found there.", "",
              "| object | improved Parisian (one island) | canonical GA, equal generations | canonical GA, equal CPU | seeds the Parisian engine is ahead (equal generations; equal CPU) | Parisian worst run |", "|---|---|---|---|---|---|"]
        for name, v in out["organic"].items():
            ahead = v.get("one_island_seeds_ahead", {})
            L.append(f"| {name} | {_pct(v['one island']['mean_ratio'])} | {_pct(v['canonical']['mean_ratio'])} | "
                     f"{_pct(v['canonical equal CPU']['mean_ratio'])} "
                     f"({out['equal_cpu_generations'][name]} generations) | "
                     f"{ahead.get('canonical') or '-'}; {ahead.get('canonical equal CPU') or '-'} | "
                     f"{_pct(v['one island']['worst_ratio'])} |")
    L += [""] + recommendation(out)
    return "\n".join(L) + "\n"


def recommendation(out):
    """Which engine to pick: the best mean with refinement at M 9; within 2 points between the
    improved Parisian engine and the canonical GA, the better at M 12 (Table 1)."""
    m9 = out["m9"]
    names = {"improved": "the improved Parisian engine", "paper": "the paper's Parisian procedure",
             "canonical": "the canonical GA"}
    ranked = sorted(names, key=lambda k: -m9[k]["refined"]["mean_ratio"])
    first, second = ranked[0], ranked[1]
    tie = {first, second} == {"improved", "canonical"} and abs(
        m9[first]["refined"]["mean_ratio"] - m9[second]["refined"]["mean_ratio"]) < 0.02
    why = []
    if tie:   # within 2 points on the built-in object: Table 1 (M 12) decides
        t12 = {r["N"]: r for r in out["table1"]}
        imp12 = max(t12[n]["improved"]["refined"]["mean_ratio"] for n in (2, 3, 4, 6))
        can12 = t12[12]["canonical"]["refined"]["mean_ratio"]
        first, second = ("improved", "canonical") if imp12 >= can12 else ("canonical", "improved")
        org = "; ".join(
            f"{n}: {_pct(v['one island']['mean_ratio'])} against "
            f"{_pct(v['canonical equal CPU']['mean_ratio'])} at equal CPU, "
            f"{'ahead' if v['one island']['mean_ratio'] > v['canonical equal CPU']['mean_ratio'] else 'behind'}"
            f" on the mean"
            + (f", ahead on {v['one_island_seeds_ahead']['canonical equal CPU']} seeds"
               if v.get("one_island_seeds_ahead", {}).get("canonical equal CPU") else "")
            for n, v in out["organic"].items())
        g = m9["greedy"]["refined"]
        totals = {k: m9[k]["refined"]["mean_optimise_cpu_s"] + m9[k]["refined"]["mean_refine_cpu_s"]
                  for k in ("improved", "one island", "paper", "canonical", "greedy")}
        level = [k for k in totals if m9[k]["refined"]["mean_ratio"] >= g["mean_ratio"] - 0.001]
        quickest = min(level, key=totals.get)
        fastest = (", and `--method greedy` is the fastest plan of that quality"
                   if quickest == "greedy" else
                   f" (the fastest plan of that quality here: {OPTIONS[quickest]}, "
                   f"{totals[quickest]:.2f} s in all)")
        gap = abs(m9["improved"]["refined"]["mean_ratio"] - m9["canonical"]["refined"]["mean_ratio"])
        why = [f"With the refinement the improved Parisian engine and the canonical GA are "
               f"{f'{gap * 100:.1f} points apart' if gap >= 0.001 else 'level'} on the built-in "
               f"object at M 9 "
               f"({_pct(m9['improved']['refined']['mean_ratio'])} and "
               f"{_pct(m9['canonical']['refined']['mean_ratio'])}), and the refinement of the "
               f"feasibility step's greedy network alone, with no engine (`--method greedy`), reaches "
               f"{_pct(g['mean_ratio'])} "
               f"in {g['mean_refine_cpu_s']:.2f} s: there the refinement and its greedy start do "
               f"the work{fastest}. Table 1 "
               f"decides between the engines: at M 12 the improved engine with refinement reaches "
               f"up to {_pct(imp12)} (over N = 2, 3, 4, 6), the canonical GA {_pct(can12)}."
               + (f" Without the refinement, on the organic objects (graded criterion, share of "
                  f"the best run), the one-island Parisian engine against the canonical GA: "
                  f"{org}." if org else ""), ""]
    a, b = m9[first]["refined"], m9[second]["refined"]
    total = a["mean_optimise_cpu_s"] + a["mean_refine_cpu_s"]
    eng = {k: m9[k]["engine"]["mean_ratio"] for k in ("improved", "one island", "canonical")}
    eq = m9["canonical equal CPU"]["engine"]["mean_ratio"]
    paired = m9["canonical equal CPU"].get("one_island_seeds_ahead")
    seeds = f" (the Parisian engine ahead on {paired} seeds)" if paired else ""
    return ["### Which engine to pick", ""] + why + [
            f"Pick **{names[first]} with the refinement** (`--method {'parisian' if first != 'canonical' else 'canonical'}"
            f"{' --parisian-variant paper' if first == 'paper' else ''} --refine`): on the built-in object it ends at "
            f"{_pct(a['mean_ratio'])} of the best known network on average (worst seed {_pct(a['worst_ratio'])}, "
            f"{a['complete']}/{a['runs']} seeds capture every region) in {total:.2f} s of CPU, against "
            f"{_pct(b['mean_ratio'])} for {names[second]} with the refinement. Without the refinement (`--no-refine`) "
            f"a plan runs the improved Parisian engine as one population of 100 generations, which reaches "
            f"{_pct(eng['one island'])} (the best of {auto_islands(9)} islands alone: {_pct(eng['improved'])}), against "
            f"{_pct(eng['canonical'])} for the canonical GA at equal generations and {_pct(eq)} at equal CPU time{seeds}. Keep the refinement on whatever the engine: it is the "
            "largest single gain. Use `--parisian-variant paper` only to reproduce the paper's figures.", ""]


def main(args):
    return engines(args)
