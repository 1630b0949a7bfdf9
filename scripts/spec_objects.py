"""Plans to a precision spec on objects nobody tuned for (tests/objects.py): the default plan
(exact stage on) against the same without it, the ring, random search, the greedy network and
the exact coverage optimum of the grid problem, all at the same M (default settings).

    python scripts/spec_objects.py [--objects scan open_terrain suzanne cavity_box]
                                   [--seeds 3 4] [--optimum-limit 60]
                                   [--out docs/results/spec_objects.json] [--docs docs/results.md]
    python scripts/spec_objects.py --from docs/results/spec_objects.json --docs docs/results.md

The spec of an object is the 95th percentile of the ring's sigma_total (mm) over its
reconstructed valid targets (``--method ring --no-refine --no-exact``, first seed); every
method of that object is then planned with ``sigma_max`` = that spec. The baselines run twice:
alone (``--no-exact``) and as their command line gives them (the exact stage on: it measures
the greedy network, the ring and the solver's networks beside the method's own and keeps the
best). The exact optimum is ``exact.max_coverage`` on the plan's grid problem under
``--optimum-limit`` seconds, warm-started from the default plan's network snapped to the grid,
evaluated with ``--method none``. Per object and method: coverage (reconstructed / valid),
coverage at the spec, the proven upper bound (``summary.optimality``) and gap, the plan's time;
for the default plan also ``--cameras auto`` (first seed): the count and its proven lower
bound (and, where the solver proves that no spaced network reconstructs every valid target,
``--coverage-min 0.95``). The table goes into docs/results.md between SPEC_OBJECTS markers.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
from types import SimpleNamespace

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [ROOT, os.path.join(ROOT, "tests")]

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import objects  # noqa: E402
from parisian_addon.blender import mesh as bm  # noqa: E402
from parisian_addon.core import exact, exact_stage, planner  # noqa: E402
from parisian_addon.core.settings import PlanSettings  # noqa: E402

OBJECTS = ("scan", "open_terrain", "suzanne", "cavity_box")
# name: (label, settings); the exact optimum ("optimum") is computed apart
METHODS = {
    "default": ("default (parisian, exact stage)", {}),
    "no_exact": ("parisian --no-exact", {"exact": False}),
    "ring": ("ring --no-refine --no-exact", {"method": "ring", "refine": False, "exact": False}),
    "random": ("random --no-exact", {"method": "random", "exact": False}),
    "greedy": ("greedy --no-exact", {"method": "greedy", "exact": False}),
    "ring_exact": ("ring --no-refine (exact stage)", {"method": "ring", "refine": False}),
    "random_exact": ("random (exact stage)", {"method": "random"}),
    "greedy_exact": ("greedy (exact stage)", {"method": "greedy"}),
}
OPTIMUM = "optimum"
AUTO_FALLBACK = 0.95   # --coverage-min of --cameras auto where every target is out of reach
LABELS = {**{k: v[0] for k, v in METHODS.items()}, OPTIMUM: "exact coverage optimum",
          "auto": "default, --cameras auto",
          "auto_fallback": f"default, --cameras auto --coverage-min {AUTO_FALLBACK:g}"}
BEGIN, END = "<!-- SPEC_OBJECTS_BEGIN -->", "<!-- SPEC_OBJECTS_END -->"
SECTION = "## Plans to a precision spec on objects nobody tuned for"
BEFORE = "## Islands by network size"


def mesh_of(name):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, f = objects.BUILDERS[name]()
    return bm.mesh_data(objects.link(name, v, f))


def plan(mesh, settings, seed_cameras=None):
    """(problem, report, wall seconds) of one plan from a cold visibility database (what a
    fresh command line pays)."""
    planner._DATABASE_CACHE.clear()
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    problem, rep = planner.plan(mesh, settings, seed_cameras=seed_cameras)
    rep["load_average_1min"] = round(load, 2)
    return problem, rep, time.perf_counter() - t0


def p95_sigma_mm(rep, mm_per_unit):
    sig = [t["sigma_total"] * mm_per_unit for t in rep["targets"]
           if not t["excluded"] and t.get("sigma_total") is not None]
    return float(np.percentile(sig, 95))


def row(name, method, seed, rep, wall, spec):
    s = rep["summary"]
    opt = s.get("optimality") or {}
    solver = opt.get("solver") or {}
    compared = opt.get("networks_compared") or {}
    return {"object": name, "method": method, "label": LABELS[method], "seed": seed,
            "faces": rep["object"]["n_faces"], "cameras": len(rep["cameras"]),
            "spec_mm": spec, "n_valid": s["n_valid_targets"],
            "reconstructed": s["n_reconstructable"], "coverage": s["coverage"],
            "n_within_spec": s["n_within_spec"], "coverage_at_spec": s["coverage_at_spec"],
            "upper_bound": opt.get("upper_bound"), "bound_source": opt.get("bound_source"),
            "gap_targets": opt.get("gap_targets"), "gap": opt.get("gap"),
            "proven_optimal": opt.get("proven_optimal"), "solver_status": solver.get("status"),
            "kept": compared.get("kept"), "p95_sigma_mm": p95_sigma_mm(rep, s["mm_per_unit"]),
            "worst_sigma_mm": s["worst_sigma_total_mm"],
            "cameras_lower_bound": s.get("cameras_lower_bound"),
            "cameras_auto_count": (s.get("cameras_auto") or {}).get("value"),
            "total_s": round(rep["timing"]["total_s"], 2), "wall_s": round(wall, 2),
            "load_average_1min": rep.get("load_average_1min"),
            "timing": {k: round(v, 2) for k, v in rep["timing"].items()}}


def optimum(name, seed, mesh, problem, rep, settings, limit):
    """The exact coverage optimum of the default plan's grid problem, warm-started from its
    network snapped to the grid, evaluated like ``--method none``."""
    V, dirs, spacing = exact_stage.grid_problem(problem)
    cams = rep["cameras"]
    net = SimpleNamespace(azimuth_deg=[c["azimuth_deg"] for c in cams],
                          elevation_deg=[c["elevation_deg"] for c in cams])
    start = exact_stage.snapped(problem, net)
    warm = len(start) == settings.cameras and exact.keeps_spacing(start, dirs, spacing)
    t0 = time.perf_counter()
    result = exact.max_coverage(V, settings.cameras, dirs, spacing, limit, start)
    solve_s = time.perf_counter() - t0
    grid_net = exact_stage.network_on_grid(problem, result.directions, settings.subnet_size)
    seeds = [{"azimuth_deg": float(a), "elevation_deg": float(e)}
             for a, e in zip(grid_net.azimuth_deg, grid_net.elevation_deg)]
    _, ev, wall = plan(mesh, dataclasses.replace(settings, method="none"), seeds)
    r = row(name, OPTIMUM, seed, ev, wall + solve_s, settings.sigma_max)
    n_valid = r["n_valid"]
    gap = max(0, result.bound - r["reconstructed"])
    r.update(upper_bound=int(result.bound), bound_source="milp", gap_targets=int(gap),
             gap=gap / n_valid if n_valid else 0.0, proven_optimal=bool(result.optimal),
             solver_status=result.status, solver_value=int(result.value),
             warm_started=bool(warm), snapped_start_value=int(
                 exact.reconstructed(V, start).sum()) if start else None,
             solve_s=round(solve_s, 2), total_s=round(solve_s + ev["timing"]["total_s"], 2),
             wall_s=round(wall + solve_s, 2), time_limit_s=limit,
             network=[(round(a, 3), round(e, 3)) for a, e in
                      zip(grid_net.azimuth_deg, grid_net.elevation_deg)])
    return r


def measure_object(name, seeds, limit, log):
    mesh = mesh_of(name)
    base = PlanSettings()
    _, ring, wall = plan(mesh, PlanSettings(seed=seeds[0], **METHODS["ring"][1]))
    spec = round(p95_sigma_mm(ring, ring["summary"]["mm_per_unit"]), 6)
    log({"object": name, "spec_mm": spec, "from": "ring seed %d" % seeds[0],
         "ring_wall_s": round(wall, 2)})
    rows = []
    for seed in seeds:
        for method, (_, extra) in METHODS.items():
            settings = dataclasses.replace(base, seed=seed, sigma_max=spec, **extra)
            problem, rep, wall = plan(mesh, settings)
            rows.append(row(name, method, seed, rep, wall, spec))
            log(rows[-1])
            if method == "default":
                default = (problem, rep, settings)
        rows.append(optimum(name, seed, mesh, *default, limit))
        log(rows[-1])
        if seed == seeds[0]:
            rows += cameras_auto(name, seed, mesh, dataclasses.replace(
                base, seed=seed, sigma_max=spec, cameras_auto=True), log)
    return rows


def cameras_auto(name, seed, mesh, settings, log):
    """``--cameras auto``; where the solver proves that no spaced network reconstructs every
    valid target (a ``PlanError``), that is recorded and the fix it names is followed:
    ``--coverage-min AUTO_FALLBACK``."""
    rows = []
    for method, s in (("auto", settings),
                      ("auto_fallback", dataclasses.replace(settings,
                                                            coverage_min=AUTO_FALLBACK))):
        t0 = time.perf_counter()
        try:
            _, rep, wall = plan(mesh, s)
        except planner.PlanError as exc:
            rows.append({"object": name, "method": method, "label": LABELS[method],
                         "seed": seed, "error": str(exc),
                         "wall_s": round(time.perf_counter() - t0, 2)})
            log(rows[-1])
            continue
        rows.append(row(name, method, seed, rep, wall, s.sigma_max))
        log(rows[-1])
        break
    return rows


# ---------------------------------------------------------------- tables and sentences

def _pct(v):
    return "n/a" if v is None else f"{100 * v:.1f} %"


def _cells(rows, fmt):
    return " / ".join(fmt(r) for r in rows)


def _coverage(r):
    return _pct(r["coverage"])


def _at_spec(r):
    return _pct(r["coverage_at_spec"])


def _bound(r):
    return f"{r['upper_bound']} ({r['bound_source']})"


def _gap(r):
    return f"{r['gap_targets']} ({100 * r['gap']:.1f} %)"


def _time(r):
    return f"{r['total_s']:.1f}"


def _load(rows, machine, code):
    loads = [r["load_average_1min"] for r in rows if r.get("load_average_1min") is not None]
    if not loads:
        return ""
    commit = (code or {}).get("commit")
    at = "" if not commit else f"Measured at commit {commit[:7]}" + (
        " (with uncommitted planner edits)" if code.get("planner_files_modified") else "") + ". "
    return (at + f"Machine: {machine.get('cpus')} cores shared with other jobs, 1-minute load "
            f"average {min(loads):g} to {max(loads):g} at the plans' starts; the exact solves "
            f"stop at their time limit, so what they find depends on the load.")


def table(rows, machine=None, code=None):
    seeds = sorted({r["seed"] for r in rows})
    head = " / ".join(f"seed {s}" for s in seeds)
    lines = [f"Cells give seed {head.replace('seed ', '')} (one value: first seed only). Bound: "
             "the proven upper bound on the valid targets any spaced network of M grid "
             "directions reconstructs (milp: the HiGHS solve of the plan's exact stage, or of "
             "the optimum's longer solve; lagrangian: the feasibility step's bound, what a plan "
             "without the exact stage reports); gap: bound minus the plan's reconstructed "
             "targets, share of the valid targets. Time: the plan's total (cold visibility "
             "database); the optimum's is its solve plus the evaluation. "
             + _load(rows, machine or {}, code), "",
             "| object (faces, spec) | method | coverage | coverage at spec | bound | gap | "
             "cameras | time (s) |", "|---|---|---|---|---|---|---|---|"]
    order = list(METHODS) + [OPTIMUM, "auto", "auto_fallback"]
    for name in dict.fromkeys(r["object"] for r in rows):
        mine = [r for r in rows if r["object"] == name]
        first = True
        for method in order:
            rs = sorted((r for r in mine if r["method"] == method), key=lambda r: r["seed"])
            if not rs:
                continue
            obj = (f"{name} ({rs[0]['faces']} faces, sigma <= {rs[0]['spec_mm']:.4g} mm)"
                   if first else "")
            first = False
            if "error" in rs[0]:
                lines.append(f"| {obj} | {LABELS[method]} | {rs[0]['error']} | | | | | "
                             f"{rs[0]['wall_s']:.1f} |")
                continue
            cams = _cells(rs, lambda r: str(r["cameras"]))
            if method.startswith("auto"):
                cams = _cells(rs, lambda r: f"{r['cameras']} ({r['cameras_auto_count']} grid "
                                            f"cameras, lower bound {r['cameras_lower_bound']})")
            lines.append(f"| {obj} | {LABELS[method]} | {_cells(rs, _coverage)} | "
                         f"{_cells(rs, _at_spec)} | {_cells(rs, _bound)} | {_cells(rs, _gap)} | "
                         f"{cams} | {_cells(rs, _time)} |")
    return "\n".join(lines)


def _names(methods):
    labels = [("the " if m == OPTIMUM else "") + LABELS[m] for m in methods]
    return labels[0] if len(labels) == 1 else ", ".join(labels[:-1]) + " and " + labels[-1]


def _loss(name, seed, d, lost, by):
    """One case where the default plan measures fewer within the spec: by how many, than
    which methods, and why when its exact solve ended at the time limit without its network."""
    groups = {}
    for m, k in lost:
        groups.setdefault(k, []).append(m)
    text = f"{name} seed {seed} (" + "; ".join(
        f"{k} fewer than {_names(ms)}" for k, ms in sorted(groups.items())) + ")"
    solved_elsewhere = any((by.get((name, m, seed), {}).get("kept") or "").startswith("exact")
                           for m in METHODS if m != "default")
    if not (d["kept"] or "").startswith("exact") and d["solver_status"] == "Time limit reached" \
            and solved_elsewhere:
        text += (f", where its exact solve reached its time limit without the network the "
                 f"other exact-stage plans found and it kept the {d['kept']} network (1-minute "
                 f"load average {d['load_average_1min']:g} at its start)")
    return text


def sentences(rows):
    """Four sentences read off the figures."""
    out = []
    rows = [r for r in rows if "error" not in r or r["method"] == "auto"]
    objs = list(dict.fromkeys(r["object"] for r in rows))
    by = {(r["object"], r["method"], r["seed"]): r for r in rows}
    seeds = sorted({r["seed"] for r in rows})
    others = list(METHODS)[1:] + [OPTIMUM]
    losses, level = [], 0
    for name in objs:
        for seed in seeds:
            d = by.get((name, "default", seed))
            if d is None:
                continue
            lost = [(m, by[(name, m, seed)]["n_within_spec"] - d["n_within_spec"])
                    for m in others if (name, m, seed) in by
                    and by[(name, m, seed)]["n_within_spec"] > d["n_within_spec"]]
            if lost:
                losses.append(_loss(name, seed, d, lost, by))
            else:
                level += 1
    defaults = [by[(n, "default", s)] for n in objs for s in seeds if (n, "default", s) in by]
    text = (f"The default plan measures at least as many targets within the spec as every other "
            f"method in {level} of {len(defaults)} object-seed cases")
    out.append(text + (f"; it measures fewer on " + " and on ".join(losses) if losses else "")
               + ".")
    pairs = [(d, by[(d["object"], "no_exact", d["seed"])], by.get((d["object"], "ring",
                                                                   d["seed"])))
             for d in defaults if (d["object"], "no_exact", d["seed"]) in by]
    if pairs:
        drop = [100 * (d["coverage_at_spec"] - n["coverage_at_spec"]) for d, n, _ in pairs]
        worst = max(range(len(pairs)), key=lambda i: drop[i])
        below_ring = sum(r is not None and n["n_within_spec"] < r["n_within_spec"]
                         for _, n, r in pairs)
        same = sum(abs(x) < 0.05 for x in drop)
        out.append(f"Without its exact stage (--no-exact) the Parisian plan measures "
                   f"{sum(drop) / len(drop):.1f} points less of the valid targets within the "
                   f"spec on average (up to {drop[worst]:.1f} points: "
                   f"{pairs[worst][0]['object']} seed {pairs[worst][0]['seed']}; the same in "
                   f"{same} of {len(pairs)} cases) and fewer than the ring in {below_ring} of "
                   f"{len(pairs)} cases.")
    proven = sum(bool(r["proven_optimal"]) for r in defaults)
    worst = max(defaults, key=lambda r: r["gap"])
    tight = {}   # the tightest bound known for each object and seed: the smallest of every run's
    for r in rows:
        if not r["method"].startswith("auto") and r.get("upper_bound") is not None:
            k = (r["object"], r["seed"])
            tight[k] = min(tight.get(k, r["upper_bound"]), r["upper_bound"])
    tgap = [max(0, tight[(r["object"], r["seed"])] - r["reconstructed"]) / r["n_valid"]
            for r in defaults]
    text = (f"Its report proves it optimal for coverage in {proven} of {len(defaults)} cases "
            f"and states a gap of at most {100 * worst['gap']:.1f} % of the valid targets "
            f"({worst['object']} seed {worst['seed']}; {100 * max(tgap):.1f} % at most against "
            f"the tightest bound any run proved for the same problem)")
    opt = [(by[(d["object"], OPTIMUM, d["seed"])], d) for d in defaults
           if (d["object"], OPTIMUM, d["seed"]) in by]
    if opt:
        more = sum(o["reconstructed"] > d["reconstructed"] for o, d in opt)
        spec_less = sum(o["n_within_spec"] < d["n_within_spec"] for o, d in opt)
        text += (f"; the exact coverage optimum ({opt[0][0]['time_limit_s']:g} s solve, proven "
                 f"in {sum(bool(o['proven_optimal']) for o, _ in opt)} of {len(opt)}) "
                 f"reconstructs more targets in {more} of {len(opt)} cases but measures fewer "
                 f"within the spec in {spec_less}: it maximises reconstruction, not the spec")
    out.append(text + ".")
    auto = [r for r in rows if r["method"] == "auto" and "error" not in r]
    parts = [f"{r['cameras']} on {r['object']} ({r['cameras_auto_count']} grid cameras, at "
             f"least {r['cameras_lower_bound']} proven needed)" for r in auto]
    for r in rows:
        if r["method"] == "auto" and "error" in r:
            fb = by.get((r["object"], "auto_fallback", r["seed"]))
            parts.append(f"no count on {r['object']} (the solver proves that no spaced network "
                         f"reconstructs every valid target)" + (
                             "" if fb is None else
                             f", and {fb['cameras']} there with --coverage-min {AUTO_FALLBACK:g} "
                             f"({fb['cameras_auto_count']} grid cameras, at least "
                             f"{fb['cameras_lower_bound']} proven needed; that plan reconstructs "
                             f"{100 * fb['coverage']:.1f} % of the valid targets)"))
    if parts:
        out.append("--cameras auto gives " + ", ".join(parts) + ".")
    return " ".join(out)


def write_docs(path, text, seeds, limit):
    doc = open(path).read()
    block = f"{BEGIN}\n{text}\n{END}"
    if BEGIN in doc:
        doc = doc[:doc.index(BEGIN)] + block + doc[doc.index(END) + len(END):]
    else:
        section = (f"{SECTION}\n\nDefault settings (M 9, N 3, R 6), seeds "
                   + " and ".join(str(s) for s in seeds) + ", `python scripts/spec_objects.py "
                   "--docs docs/results.md` (figures in docs/results/spec_objects.json; "
                   "`--from` that file redraws the table). The spec of each object is the 95th "
                   "percentile of the ring's sigma_total over its reconstructed targets "
                   f"(`--method ring --no-refine --no-exact`, seed {seeds[0]}), and every method "
                   "is planned with `--sigma-max` at that spec. The baselines run alone "
                   "(`--no-exact`) and as their command line gives them (the exact stage on: it "
                   "measures the greedy network, the ring and the solver's networks beside the "
                   "method's own and keeps the best, section \"What the plan keeps\" of "
                   f"docs/design.md); the exact coverage optimum is a {limit:g} s HiGHS solve of "
                   "the grid problem (`exact.max_coverage`) warm-started from the default plan's "
                   "network snapped to the grid, evaluated with `--method none`.\n\n"
                   + block + "\n\n")
        at = doc.find(BEFORE)
        doc = doc[:at] + section + doc[at:] if at >= 0 else doc + "\n" + section
    with open(path, "w") as f:
        f.write(doc)


def code_version():
    """The commit measured and whether the planner's files differ from it."""
    def git(*args):
        try:
            return subprocess.run(["git", "-C", ROOT, *args], capture_output=True, text=True,
                                  check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return None
    dirty = git("status", "--porcelain", "parisian_addon", "tests/objects.py")
    return {"commit": git("rev-parse", "HEAD"),
            "planner_files_modified": None if dirty is None else bool(dirty)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=list(OBJECTS))
    p.add_argument("--seeds", type=int, nargs="+", default=[3, 4])
    p.add_argument("--optimum-limit", type=float, default=60.0,
                   help="seconds of the exact coverage optimum's solve (default 60)")
    p.add_argument("--out", default=os.path.join(ROOT, "docs", "results", "spec_objects.json"))
    p.add_argument("--docs", default=None, help="update this markdown file's table")
    p.add_argument("--from", dest="source", default=None,
                   help="measure nothing: the table and sentences of this JSON (an earlier --out)")
    a = p.parse_args(argv)
    if a.source:
        data = json.load(open(a.source))
        text = table(data["rows"], data["machine"], data["code"]) + "\n\n" + \
            sentences(data["rows"])
        print(text)
        if a.docs:
            write_docs(a.docs, text, data["settings"]["seeds"], data["settings"]["optimum_limit_s"])
        return 0
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    specs, rows = [], []

    def log(entry):
        (rows if "method" in entry else specs).append(entry)
        print(json.dumps(entry), flush=True)

    for name in a.objects:
        measure_object(name, a.seeds, a.optimum_limit, log)
    data = {"code": code_version(),
            "settings": {"seeds": a.seeds, "optimum_limit_s": a.optimum_limit,
                         "defaults": PlanSettings().to_dict()},
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                        "load_average_start": load0, "load_average_end": os.getloadavg(),
                        "elapsed_s": round(time.perf_counter() - t0, 1)},
            "specs": specs, "rows": rows}
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(data, f, indent=1)
    text = table(rows, data["machine"], data["code"]) + "\n\n" + sentences(rows)
    print(text)
    if a.docs:
        write_docs(a.docs, text, a.seeds, a.optimum_limit)
    return 0


if __name__ == "__main__":
    sys.exit(main())
