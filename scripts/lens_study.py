"""A pinhole plan against a plan with the lens on, at close range (docs/results.md, "Lenses").

For each object and seed: the default plan with a pinhole, the same cameras evaluated with the
lens (what that plan keeps sharp once shot with a real aperture), and the plan made with the lens
on; coverage (targets reconstructed from sharp observations, of all the object's targets), the
share within a precision spec, and the plan time.

    python scripts/lens_study.py [--objects scan cup] [--seeds 3 5] [--f-number 8]
                                 [--radius 0.5] [--sigma-max 0.015] [--out docs/results/lens_study.json]
"""
import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests"))

import bpy  # noqa: E402

import objects  # noqa: E402
from parisian_addon.blender import mesh as bm  # noqa: E402
from parisian_addon.core import planner  # noqa: E402
from parisian_addon.core.settings import PlanSettings  # noqa: E402

BUILDERS = {"scan": lambda: objects.scan(frequency=14, seed=7),
            "cup": lambda: objects.open_cup(radius=0.06, height=0.12, segments=48)}


def mesh_of(name):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, f = BUILDERS[name]()
    return bm.mesh_data(objects.link(name, v, f))


def row(label, report, wall):
    s, o = report["summary"], report["object"]
    lens = report.get("lens") or {}
    return {"run": label, "reconstructed": s["n_reconstructable"], "targets": o["n_targets"],
            "coverage_all": s["n_reconstructable"] / o["n_targets"],
            "within_spec": s["n_within_spec"],
            "within_spec_all": s["n_within_spec"] / o["n_targets"],
            "worst_sigma_mm": s["worst_sigma_total_mm"], "rms_sigma_mm": s["rms_sigma_total_mm"],
            "dropped_blurred": lens.get("dropped_blurred"), "plan_s": wall}


def study(name, seed, args):
    mesh = mesh_of(name)
    base = dict(seed=seed, radius=args.radius, sigma_max=args.sigma_max)
    t = time.perf_counter()
    pin = planner.plan(mesh, PlanSettings(**base))[1]
    t_pin = time.perf_counter() - t
    given = [{"matrix_world": c["matrix_world"]} for c in pin["cameras"]]
    shot = planner.plan(mesh, PlanSettings(method="none", f_number=args.f_number, **base), given)[1]
    t = time.perf_counter()
    lens = planner.plan(mesh, PlanSettings(f_number=args.f_number, **base))[1]
    t_lens = time.perf_counter() - t
    return [dict(object=name, seed=seed, **r) for r in
            (row("pinhole plan", pin, t_pin), row(f"pinhole plan shot at f/{args.f_number:g}", shot, None),
             row(f"plan with the lens (f/{args.f_number:g})", lens, t_lens))]


def _seconds(v):
    return "" if v is None else f"{v:.1f}"


def table(rows, args):
    out = [f"| object | seed | run | reconstructed (of all targets) | within {args.sigma_max:g} mm | "
           "worst / RMS sigma mm | observations out of focus | plan s |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['object']} | {r['seed']} | {r['run']} | {r['reconstructed']} of "
                   f"{r['targets']} ({100 * r['coverage_all']:.1f} %) | {r['within_spec']} "
                   f"({100 * r['within_spec_all']:.1f} %) | {r['worst_sigma_mm']:.4f} / "
                   f"{r['rms_sigma_mm']:.4f} | {'' if r['dropped_blurred'] is None else r['dropped_blurred']} | "
                   f"{_seconds(r['plan_s'])} |")
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", nargs="+", default=["scan", "cup"], choices=sorted(BUILDERS))
    p.add_argument("--seeds", nargs="+", type=int, default=[3, 5])
    p.add_argument("--f-number", type=float, default=8.0)
    p.add_argument("--radius", type=float, default=0.5)
    p.add_argument("--sigma-max", type=float, default=0.015)
    p.add_argument("--out", default=None)
    args = p.parse_args(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else None)
    rows = [r for name in args.objects for seed in args.seeds for r in study(name, seed, args)]
    print("\n".join(table(rows, args)))
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"settings": vars(args), "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
