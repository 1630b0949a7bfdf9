"""What a plan's report means for a person, in plain values (no bpy): the outcome (captured
everything, missed regions, nothing reconstructed), the regions that failed with the reason the
feasibility analysis gives and what the optimiser did, the suggested fixes, and the headline
numbers as text (docs/design.md, section "Outcomes in the sidebar").

``outcome(report)`` is stored as JSON on the results entry, so the panel never parses the full
report while it draws.
"""
from __future__ import annotations

import math

from ..core import feasibility as feas

FEW_TARGETS = 50      # below this many targets the figures mean little (as the CLI's summary)


def length_text(mm):
    """A length given in mm as text a person reads: "n/a" when None or not finite, micrometres
    below 0.1 mm, metres from 1000 mm, else millimetres; 3 significant digits."""
    if mm is None or not math.isfinite(mm) or mm < 0:
        return "n/a"
    if mm < 0.1:
        return f"{mm * 1000:.3g} \u00b5m"
    if mm >= 1000:
        return f"{mm / 1000:.3g} m"
    return f"{mm:.3g} mm"


def scene_length_text(value, unit):
    """A length in scene units with the scene's unit name ("38.5 m"), 3 significant digits."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:.3g} {unit}".rstrip()


def fitness_text(value, all_captured, unit):
    """The global fitness with its unit (#targets / worst f1, f1 a variance in scene units^2)
    and what 1 means."""
    if not all_captured:
        return "Fitness 1: failed (a region is missed)"
    if value is None or not math.isfinite(value) or value <= 0:
        return "Fitness: n/a"
    return f"Fitness {value:.3g} /{unit}\u00b2 (higher: better)"


def _excluded_text(fe):
    """The region's targets excluded up front, by reason ("94 facing below ..."), or ""."""
    return "; ".join(f"{n} {feas.REASONS.get(k, k)}" for k, n in
                     fe.get("excluded_by_reason", {}).items())


def _region_reason(fe):
    """Why a region was not captured: no network of these cameras can (feasibility), or the
    search did not find one."""
    if fe.get("leftover"):
        return ("the targets a greedy network of this many cameras leaves out (kept apart so "
                "that the other regions can be captured together): more cameras")
    if not fe.get("capturable_by_network"):
        k = fe.get("greedy_cameras")
        return ("no network of this many cameras captures it" +
                (f" (a greedy one needs {k})" if k else ": its targets are not seen twice"))
    if not fe.get("capturable_by_subnetwork"):
        return "needs more than one subnetwork: more regions (R) or a larger N"
    return "capturable, not found by the optimiser: more generations or population"


def outcome(report):
    """The outcome of a plan or evaluation report as plain values:

    ``state``: "ok" (every region captured), "missed" (some region not captured), "none"
    (nothing reconstructed); ``regions``: per region {index, n_targets, captured, reason};
    ``fixes``: the feasibility suggestions ({text, setting?, value?}); ``unit``,
    ``sphere_radius`` (scene units), ``relative_precision`` (None: n/a), ``n_targets``,
    ``few_targets``.
    """
    s, o = report["summary"], report["object"]
    fe = report.get("feasibility") or {"regions": [], "suggestions": []}
    by_index = {g["index"]: g for g in fe.get("regions", [])}
    regions = []
    for r in report["regions"]:
        g = by_index.get(r["index"], {})
        captured = bool(r["captured"])
        regions.append({"index": int(r["index"]), "n_targets": int(r["n_targets"]),
                        "captured": captured, "excluded": _excluded_text(g),
                        "reason": "" if captured or not r["n_targets"] else _region_reason(g)})
    if not s.get("n_reconstructable"):
        state = "none"
    elif s["all_regions_captured"]:
        state = "ok"
    else:
        state = "missed"
    return {"state": state, "regions": regions,
            "fixes": [dict(f) for f in fe.get("suggestions", [])],
            "unit": o.get("unit", ""), "sphere_radius": float(o["sphere_radius"]),
            "relative_precision": s.get("relative_precision"),
            "n_reconstructable": int(s.get("n_reconstructable", 0)),
            "n_valid": int(s.get("n_valid_targets", 0)),
            "n_targets": int(o["n_targets"]), "few_targets": int(o["n_targets"]) < FEW_TARGETS,
            "spec": ({"sigma_max_mm": s["sigma_max_mm"], "coverage": s["coverage_at_spec"],
                      "n_within": s["n_within_spec"]} if s.get("sigma_max_mm") else None),
            "optimality": _optimality_text(s.get("optimality")),
            "cameras_lower_bound": s.get("cameras_lower_bound"),
            "pareto": [{"name": r["name"], "kept": r["kept"],
                        "coverage": r["reconstructed"] / max(int(s.get("n_valid_targets", 0)), 1),
                        "p95_sigma_mm": r["p95_sigma_mm"]} for r in report.get("pareto") or []]}


def _optimality_text(o):
    """One line on the proven bound (``summary.optimality``), or None."""
    if not o:
        return None
    if o["proven_optimal"]:
        return f"Proven optimal: no {o['cameras']}-camera grid network reconstructs more"
    return (f"Within {o['gap_targets']} targets ({100 * o['gap']:.1f}%) of the proven bound "
            f"({o['upper_bound']})")


def headline(oc, worst_mm, rms_mm, coverage, captured, n_regions):
    """The headline lines of a result: the share within the precision spec first when there is
    one, then sigma, coverage, regions, relative precision."""
    spec = oc.get("spec")
    lines = [f"Within spec \u03c3 \u2264 {length_text(spec['sigma_max_mm'])}: "
             f"{100 * spec['coverage']:.1f}% ({spec['n_within']}/{oc['n_valid']} targets)"] \
        if spec else []
    lines += [f"Worst \u03c3 {length_text(worst_mm)}, RMS {length_text(rms_mm)}",
             f"Coverage {100 * coverage:.1f}% ({oc['n_reconstructable']}/{oc['n_valid']} targets)",
             f"Regions captured {captured}/{n_regions}"]
    rel = oc.get("relative_precision")
    if rel:
        lines.append(f"Relative precision 1:{rel:,.0f}")
    return lines


def optimality_lines(oc):
    """The proven bound and the least camera count of a result, for the Results panel's end."""
    lines = [oc["optimality"]] if oc.get("optimality") else []
    if oc.get("cameras_lower_bound") is not None:
        lines.append(f"At least {oc['cameras_lower_bound']} cameras needed (proven)")
    return lines


def fix_value(setting_value, is_angle):
    """The property value of a suggested fix: the suggestions give angles in degrees, the angle
    properties store radians."""
    return math.radians(setting_value) if is_angle else setting_value


def status_line(oc, message):
    """The Run panel's line for a finished plan: the job's message, with the outcome."""
    if oc["state"] == "ok":
        return message
    missed = sum(1 for r in oc["regions"] if r["n_targets"] and not r["captured"])
    if oc["state"] == "none":
        return f"{message}; nothing is reconstructed: see Results"
    return f"{message}; {missed} region{'s' if missed != 1 else ''} not captured: see Results"
