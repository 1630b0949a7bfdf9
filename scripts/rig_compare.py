"""The rig a user has (issue 27): a turntable plan against the usual routine at the same number
of shots, on objects nobody tuned for (tests/objects.py), and the time a plan takes per rig.

    python scripts/rig_compare.py [--objects scan suzanne cavity_box open_cup]
                                  [--out docs/results/rig_compare.json] [--docs docs/results.md]
    python scripts/rig_compare.py --from docs/results/rig_compare.json --docs docs/results.md

Per object, default settings otherwise (lens, band 0-80, seed 0):
- routine: two rings at 15 and 45 degrees with 12 stops each from 0 (``--rig turntable
  --method none --ring-elevations 15,45 --stops 12``), evaluated as it is;
- turntable, 12 stops: the plan's two rings of 12 stops (elevations and start angles chosen),
  planned to the spec (``sigma_max``: targets within it rank first) and without it (coverage
  first, then the criterion);
- turntable, 24 shots: two rings sharing 24 shots (the stops per ring chosen as well);
- sphere: free cameras, M 24 (the default plan, exact stage on), for reference;
- band: M 24 on 3 shells from the automatic radius to 1.3 times it;
- candidates: M 24 of a dome of 72 poses (6 elevations 5-80 x 12 azimuths, distances 1 to 1.2
  times the radius, aimed at points a tenth of the object's size off the centre).
The spec of an object is the routine's median sigma_total (mm) over its reconstructed targets;
every plan but the one marked "no spec" is planned with it (``sigma_max``), and every plan's
share within it is counted from its targets' sigma_total. Coverage is over the valid targets of the
sphere's band (the same targets for every rig). Times: wall seconds of one plan from a cold
visibility database (what a fresh command line pays), on this machine. The table goes into
docs/results.md between RIGS markers.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [ROOT, os.path.join(ROOT, "tests")]

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import objects  # noqa: E402
from parisian_addon.blender import mesh as bm  # noqa: E402
from parisian_addon.core import planner  # noqa: E402
from parisian_addon.core.settings import PlanSettings  # noqa: E402

OBJECTS = ("scan", "suzanne", "cavity_box", "open_cup")
BEGIN, END = "<!-- RIGS_BEGIN -->", "<!-- RIGS_END -->"
SECTION = "## The rig a user has: turntable plan against the routine"
BEFORE = "## Islands by network size"
LABELS = {"routine": "routine: rings 15 and 45 deg, 12 stops each from 0 (evaluated)",
          "turntable_12": "turntable plan, 2 rings x 12 stops, to the spec",
          "turntable_12_coverage": "turntable plan, 2 rings x 12 stops, no spec (coverage first)",
          "turntable_24": "turntable plan, 2 rings sharing 24 shots",
          "sphere": "sphere plan, 24 free cameras (default)",
          "band": "band plan, 24 cameras on 3 shells (r to 1.3 r)",
          "candidates": "candidates plan, 24 of a 72-pose dome"}


def mesh_of(name):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, f = objects.BUILDERS[name]()
    return bm.mesh_data(objects.link(name, v, f))


def dome(report):
    """72 poses: 6 elevations x 12 azimuths, distances 1 to 1.2 r, aimed off the centre."""
    c = np.asarray(report["object"]["center"], float)
    r = report["object"]["sphere_radius"]
    size = report["object"]["size"]
    rng = np.random.default_rng(0)
    out = []
    for i, el in enumerate(np.linspace(5.0, 80.0, 6)):
        for j in range(12):
            az = 30.0 * j + 15.0 * (i % 2)
            d = r * (1.0 + 0.2 * rng.random())
            loc = c + d * np.array([math.cos(math.radians(el)) * math.cos(math.radians(az)),
                                    math.cos(math.radians(el)) * math.sin(math.radians(az)),
                                    math.sin(math.radians(el))])
            aim = c + 0.1 * size * rng.normal(size=3)
            out.append({"name": f"dome_{i}_{j:02d}", "location": loc.tolist(),
                        "look_at": aim.tolist()})
    return out


def plan(mesh, s, candidates=None):
    planner._DATABASE_CACHE.clear()
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    _, rep = planner.plan(mesh, s, candidates=candidates)
    return rep, time.perf_counter() - t0, load


def within(rep, spec):
    """Targets within the spec (mm) from the report's targets."""
    mm = rep["summary"]["mm_per_unit"]
    return sum(1 for t in rep["targets"] if not t["excluded"] and
               t.get("sigma_total") is not None and t["sigma_total"] * mm <= spec)


def row(name, key, rep, wall, load, spec):
    s = rep["summary"]
    n_within = within(rep, spec)
    rig = rep.get("rig") or {}
    return {"object": name, "plan": key, "label": LABELS[key], "shots": len(rep["cameras"]),
            "faces": rep["object"]["n_faces"], "n_valid": s["n_valid_targets"],
            "reconstructed": s["n_reconstructable"], "coverage": s["coverage"],
            "spec_mm": spec, "n_within_spec": n_within,
            "coverage_at_spec": n_within / max(s["n_valid_targets"], 1),
            "worst_sigma_mm": s["worst_sigma_total_mm"], "rms_sigma_mm": s["rms_sigma_total_mm"],
            "rings": [(r["elevation_deg"], r["stops"], round(r["start_deg"], 2))
                      for r in rig.get("rings", [])],
            "upper_bound": (s.get("optimality") or {}).get("upper_bound"),
            "wall_s": round(wall, 2), "load_average_1min": round(load, 2),
            "timing": {k: round(v, 2) for k, v in rep["timing"].items()}}


def run_object(name, only=None):
    mesh = mesh_of(name)
    base = PlanSettings()
    routine = dataclasses.replace(base, rig="turntable", method="none",
                                  ring_elevations=(15.0, 45.0), stops=12)
    rep, wall, load = plan(mesh, routine)
    sig = [t["sigma_total"] * rep["summary"]["mm_per_unit"] for t in rep["targets"]
           if not t["excluded"] and t.get("sigma_total") is not None]
    spec = float(np.median(sig))
    rep, wall, load = plan(mesh, dataclasses.replace(routine, sigma_max=spec))
    rows = [row(name, "routine", rep, wall, load, spec)]
    r = rep["object"]["sphere_radius"]
    spec_s = dataclasses.replace(base, sigma_max=spec)
    todo = [("turntable_12", dataclasses.replace(spec_s, rig="turntable", rings=2, stops=12), None),
            ("turntable_12_coverage", dataclasses.replace(base, rig="turntable", rings=2,
                                                          stops=12), None),
            ("turntable_24", dataclasses.replace(spec_s, rig="turntable", rings=2, cameras=24),
             None),
            ("sphere", dataclasses.replace(spec_s, cameras=24), None),
            ("band", dataclasses.replace(spec_s, cameras=24, radius_min=r, radius_max=1.3 * r),
             None),
            ("candidates", dataclasses.replace(spec_s, rig="candidates", candidates="dome",
                                               cameras=24), dome(rep))]
    if only:
        rows = [r for r in rows if r["plan"] in only]
    for key, s, cand in todo:
        if only and key not in only:
            continue
        rep, wall, load = plan(mesh, s, cand)
        rows.append(row(name, key, rep, wall, load, spec))
        print(json.dumps(rows[-1]), flush=True)
    return rows


def pct(v):
    return "n/a" if v is None else f"{100 * v:.1f}%"


def mm(v):
    return "n/a" if v is None else f"{v:.4f}"


def table(rows):
    lines = [BEGIN, "",
             "| object | plan | shots | coverage | within spec (mm) | worst sigma mm | RMS sigma "
             "mm | rings (elevation, stops, start) | plan time s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rings = "; ".join(f"{e:g}/{n}/{a:g}" for e, n, a in r["rings"]) or "-"
        lines.append(f"| {r['object']} | {r['label']} | {r['shots']} | {pct(r['coverage'])} | "
                     f"{pct(r['coverage_at_spec'])} ({r['spec_mm']:.4f}) | "
                     f"{mm(r['worst_sigma_mm'])} | {mm(r['rms_sigma_mm'])} | {rings} | "
                     f"{r['wall_s']:.1f} |")
    lines += ["", END]
    return "\n".join(lines)


def write_docs(rows, path):
    text = open(path).read()
    block = table(rows)
    if BEGIN in text:
        i, j = text.index(BEGIN), text.index(END) + len(END)
        text = text[:i] + block + text[j:]
    else:
        intro = (f"{SECTION}\n\nFrom `python scripts/rig_compare.py` (the script's docstring "
                 f"says what each plan is). The spec of an object is the routine's median "
                 f"sigma, so the routine measures about half of its targets within it.\n\n")
        i = text.index(BEFORE)
        text = text[:i] + intro + block + "\n\n" + text[i:]
    open(path, "w").write(text)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "results", "rig_compare.json"))
    ap.add_argument("--docs", default=None)
    ap.add_argument("--from", dest="source", default=None)
    ap.add_argument("--only", nargs="+", default=None, help="run these plans only and merge "
                    "them into --out (kept in the order of LABELS)")
    a = ap.parse_args(argv)
    if a.source:
        rows = json.load(open(a.source))["rows"]
    else:
        rows = []
        for name in a.objects:
            rows += run_object(name, a.only)
        if a.only and os.path.exists(a.out):
            old = [r for r in json.load(open(a.out))["rows"]
                   if (r["object"], r["plan"]) not in {(x["object"], x["plan"]) for x in rows}]
            order = {k: i for i, k in enumerate(LABELS)}
            objs = list(dict.fromkeys(r["object"] for r in old + rows))
            rows = sorted(old + rows, key=lambda r: (objs.index(r["object"]), order[r["plan"]]))
            for r in rows:
                r["label"] = LABELS[r["plan"]]
        os.makedirs(os.path.dirname(a.out), exist_ok=True)
        with open(a.out, "w") as fh:
            json.dump({"cpu_count": os.cpu_count(), "rows": rows}, fh, indent=1)
    print(table(rows))
    if a.docs:
        write_docs(rows, a.docs)


if __name__ == "__main__":
    main()
