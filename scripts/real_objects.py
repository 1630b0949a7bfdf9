"""Plans with the default settings on objects nobody tuned for (tests/objects.py): the Parisian
engine (with refinement) against the ring heuristic and random search of the same budget.

    python scripts/real_objects.py [--seeds 0 1 2] [--objects scan ...] [--cameras M]
                                   [--methods parisian ring random]
                                   [--out docs/results/real_objects.json] [--docs docs/results.md]

Per object and method: regions the feasibility step calls capturable by the network (each alone,
and together: those the greedy M-camera network captures at once), regions captured, coverage
of the reconstructable targets (targets that some pair of allowed directions reconstructs) beside the feasibility step's upper bound on it for M cameras, the exact graded
fitness (``refine.exact_key``: eq. 5-6 when every region is
captured, below every complete network otherwise) and the worst and RMS sigma; first a summary per
object: the mean graded fitness of each method over the seeds and the seeds on which the Parisian
plan is at least as good as both baselines. The tables go
into docs/results.md between REAL_OBJECTS markers.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [ROOT, os.path.join(ROOT, "tests")]

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import objects  # noqa: E402
from parisian_addon.blender import mesh as bm  # noqa: E402
from parisian_addon.core import planner, refine  # noqa: E402
from parisian_addon.core.settings import PlanSettings  # noqa: E402

OBJECTS = ("scan", "open_terrain", "suzanne", "cavity_box", "flipped_default")
METHODS = ("parisian", "ring", "random")
BEGIN, END = "<!-- REAL_OBJECTS_BEGIN -->", "<!-- REAL_OBJECTS_END -->"


def run(name, method, seed, cameras=None):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, f = objects.BUILDERS[name]()
    obj = objects.link(name, v, f)
    t0 = time.perf_counter()
    extra = {} if cameras is None else {"cameras": cameras}
    problem, rep = planner.plan(bm.mesh_data(obj), PlanSettings(method=method, seed=seed, **extra))
    wall = time.perf_counter() - t0
    cams = rep["cameras"]
    key = refine.exact_key(problem, [c["azimuth_deg"] for c in cams],
                           [c["elevation_deg"] for c in cams], problem.settings.min_camera_spacing_deg)
    feas = rep["feasibility"]["regions"]
    s = rep["summary"]
    return {"object": name, "method": method, "seed": seed, "faces": rep["object"]["n_faces"],
            "targets": rep["object"]["n_targets"], "excluded": rep["object"]["n_excluded"],
            "normals": rep["object"]["mesh_check"]["normals"],
            "capturable": sum(bool(g["capturable_by_network"]) for g in feas if g["n_targets"]),
            "captured_capturable": sum(bool(g["capturable_by_network"] and r["captured"])
                                       for g, r in zip(feas, rep["regions"]) if g["n_targets"]),
            "together": rep["feasibility"]["regions_captured_by_greedy_network"],
            "regions_captured": s["regions_captured"], "regions_required": s["regions_required"],
            "coverage": s["coverage"], "graded_fitness": key[1], "spacing_violations": -key[0],
            "cameras": len(cams), "coverage_bound": rep["feasibility"]["coverage_bound"]["share"],
            "greedy_cameras_for_all": rep["feasibility"]["greedy_cameras_for_all_targets"],
            "worst_sigma_mm": s["worst_sigma_total_mm"], "rms_sigma_mm": s["rms_sigma_total_mm"],
            "wall_s": round(wall, 2)}


LEVEL = 1e-3   # relative difference of graded fitness below which two plans count as level


def summary(rows, methods=METHODS):
    """Per object: the mean graded fitness of each method over the seeds, the seeds on which
    the Parisian plan is ahead of (or ties) the other methods (the baselines), and the seeds on
    which it is ahead of the best of them, level with it (within ``LEVEL``) or behind it."""
    others = "both baselines" if len(methods) == 3 else ", ".join(methods[1:])
    lines = ["| object | M | seeds | " + " | ".join(f"{m}: mean graded fitness" for m in methods)
             + f" | seeds where parisian >= {others} | parisian against the best of them: "
             f"ahead / level (within {100 * LEVEL:g} %) / behind |",
             "|---|---|---|" + "---|" * (len(methods) + 2)]
    for name in dict.fromkeys(r["object"] for r in rows):
        mine = [r for r in rows if r["object"] == name]
        seeds = sorted({r["seed"] for r in mine})
        by = {(r["method"], r["seed"]): r["graded_fitness"] for r in mine}
        means = [sum(by[(m, k)] for k in seeds) / len(seeds) for m in methods]
        best_other = [max((by[(m, k)] for m in methods[1:]), default=0.0) for k in seeds]
        ratio = [by[("parisian", k)] / b if b > 0 else (np.inf if by[("parisian", k)] > 0 else 1.0)
                 for k, b in zip(seeds, best_other)]
        ahead = sum(r >= 1 - 1e-9 for r in ratio)
        above = sum(r > 1 + LEVEL for r in ratio)
        below = sum(r < 1 - LEVEL for r in ratio)
        lines.append(f"| {name} | {mine[0]['cameras']} | {len(seeds)} | "
                     + " | ".join(f"{v:.4g}" for v in means) + f" | {ahead}/{len(seeds)} | "
                     f"{above} / {len(seeds) - above - below} / {below} |")
    return "\n".join(lines)


def table(rows):
    lines = ["| object | M | seed | method | regions captured (capturable alone; together) | coverage of "
             "reconstructable (bound) | graded fitness | worst / RMS sigma (mm) |",
             "|---|---|---|---|---|---|---|---|"]
    fmt = lambda v: "n/a" if v is None else f"{v:.3g}"
    for r in rows:
        bound = r["coverage_bound"]
        lines.append(f"| {r['object']} ({r['faces']} faces, {r['normals']}) | {r['cameras']} | "
                     f"{r['seed']} | {r['method']} | "
                     f"{r['regions_captured']}/{r['regions_required']} ({r['captured_capturable']}"
                     f" of {r['capturable']}; {r['together']}) | "
                     f"{100 * r['coverage']:.1f} % "
                     f"({'n/a' if bound is None else f'<= {100 * bound:.1f} %'}) | "
                     f"{r['graded_fitness']:.4g} | {fmt(r['worst_sigma_mm'])} / "
                     f"{fmt(r['rms_sigma_mm'])} |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--objects", nargs="+", default=list(OBJECTS))
    p.add_argument("--cameras", type=int, default=None,
                   help="M for every object (default: the planner's default)")
    p.add_argument("--out", default=os.path.join(ROOT, "docs", "results", "real_objects.json"))
    p.add_argument("--docs", default=None, help="update this markdown file's table")
    p.add_argument("--methods", nargs="+", default=list(METHODS),
                   help="parisian first, then the methods it is compared with (e.g. parisian "
                        "greedy: the refinement of the greedy network alone)")
    a = p.parse_args(argv)
    rows = []
    for name in a.objects:
        for seed in a.seeds:
            for method in a.methods:
                rows.append(run(name, method, seed, a.cameras))
                print(json.dumps(rows[-1]), flush=True)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=1)
    text = summary(rows, tuple(a.methods)) + "\n\n" + table(rows)
    print(text)
    if a.docs:
        doc = open(a.docs).read()
        block = f"{BEGIN}\n{text}\n{END}"
        if BEGIN in doc:
            doc = doc[:doc.index(BEGIN)] + block + doc[doc.index(END) + len(END):]
        else:
            doc += ("\n## Objects nobody tuned for\n\nDefault settings, `python "
                    "scripts/real_objects.py --docs docs/results.md` (" + ", ".join(
                        f"seed {s}" for s in a.seeds) + "):\n\n" + block + "\n")
        with open(a.docs, "w") as f:
            f.write(doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
