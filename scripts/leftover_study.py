"""Automatic regions with and without the leftover region (the targets the feasibility step's
greedy M-camera network misses, tagged as a region of their own), now that automatic regions
rank after coverage: does the division still help the search?

    python scripts/leftover_study.py [--objects scan suzanne open_terrain cavity_box]
                                     [--seeds 3 4 5 6] [--out docs/results/leftover_region.json]

Default settings (M 9, N 3, R 6) without the exact stage (``exact=False``: engine and refinement
only, deterministic for a seed), each object planned to its spec of docs/results/spec_objects.json
(the ring's 95th percentile). Per object and seed, both taggings: targets reconstructed, measured
within the spec, the worst sigma (mm) and the regions captured. Prints a table; writes the rows.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [ROOT, os.path.join(ROOT, "tests")]

import bpy  # noqa: E402

import objects  # noqa: E402
from parisian_addon.blender import mesh as bm  # noqa: E402
from parisian_addon.core import planner, tagging  # noqa: E402
from parisian_addon.core.settings import PlanSettings  # noqa: E402

SPECS = os.path.join(ROOT, "docs", "results", "spec_objects.json")


def plan(name, mesh, seed, spec_mm, keep_leftover):
    """One --no-exact plan with the leftover region kept or not; the row of the table."""
    def tag(*args, **kwargs):
        return tagging.automatic_regions_steps(*args, keep_leftover=keep_leftover, **kwargs)
    planner.automatic_regions_steps = tag
    try:
        planner._DATABASE_CACHE.clear()
        t0 = time.perf_counter()
        _, rep = planner.plan(mesh, PlanSettings(seed=seed, exact=False, sigma_max=spec_mm))
    finally:
        planner.automatic_regions_steps = tagging.automatic_regions_steps
    s = rep["summary"]
    return {"object": name, "seed": seed, "leftover_region_kept": keep_leftover,
            "spec_mm": spec_mm, "n_valid": s["n_valid_targets"],
            "reconstructed": s["n_reconstructable"], "n_within_spec": s["n_within_spec"],
            "worst_sigma_mm": s["worst_sigma_total_mm"], "regions_captured": s["regions_captured"],
            "leftover_region": rep["feasibility"]["leftover_region"],
            "wall_s": round(time.perf_counter() - t0, 2)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", nargs="+", default=["scan", "suzanne", "open_terrain",
                                                      "cavity_box"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[3, 4, 5, 6])
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "results",
                                                  "leftover_region.json"))
    a = ap.parse_args(argv)
    with open(SPECS) as f:
        specs = {r["object"]: r["spec_mm"] for r in json.load(f)["specs"]}
    rows = []
    print("| object | seed | reconstructed (kept / not) | within spec (kept / not) | "
          "worst sigma mm (kept / not) |")
    print("|---|---|---|---|---|")
    for name in a.objects:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        mesh = bm.mesh_data(objects.link(name, *objects.BUILDERS[name]()))
        for seed in a.seeds:
            kept, plain = (plan(name, mesh, seed, specs[name], k) for k in (True, False))
            rows += [kept, plain]
            print(f"| {name} | {seed} | {kept['reconstructed']} / {plain['reconstructed']} | "
                  f"{kept['n_within_spec']} / {plain['n_within_spec']} | "
                  f"{kept['worst_sigma_mm']:.4g} / {plain['worst_sigma_mm']:.4g} |", flush=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    with open(a.out, "w") as f:
        json.dump({"code": commit, "seeds": a.seeds, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
