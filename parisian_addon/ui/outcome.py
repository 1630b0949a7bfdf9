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
from ..core import headline as hl

FEW_TARGETS = 50      # below this many targets the figures mean little (as the CLI's summary)


def length_text(mm, unit=None):
    """A length given in mm as text a person reads (``core.headline.length_text``): "n/a" when
    None or not finite, micrometres below 0.1 mm, metres from 1000 mm, else millimetres; 3
    significant digits, the same everywhere."""
    return hl.length_text(mm, unit)


def length_texts(values_mm):
    """Lengths shown together (worst and RMS, a legend's range) in one unit."""
    return hl.length_texts(values_mm)


def scene_length_text(value, unit):
    """A length in scene units with the scene's unit name ("38.5 m"), 3 significant digits."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:.3g} {unit}".rstrip()


def fitness_text(value, all_captured, unit):
    """The optimiser's global fitness with its unit (#targets / worst f1, f1 a variance in scene
    units^2), for the Details box only: it ranks networks, it is not a measure a person reads."""
    if not all_captured:
        return "Optimiser fitness: 1 (the value of a network that misses a region)"
    if value is None or not math.isfinite(value) or value <= 0:
        return "Optimiser fitness: n/a"
    return f"Optimiser fitness: {value:.3g} /{unit}\u00b2 (targets / worst variance)"


def _excluded_text(fe):
    """The region's targets excluded up front, by reason ("94 facing below ..."), or ""."""
    return "; ".join(f"{n} {feas.REASONS.get(k, k)}" for k, n in
                     fe.get("excluded_by_reason", {}).items())


def _region_reason(fe, n_cameras=None):
    """Why a region was not captured, in what the feasibility analysis found (the fixes say
    what to change): most of its targets excluded, no network of these cameras can capture it,
    or the search did not find one."""
    n, n_ex = fe.get("n_targets", 0), fe.get("n_excluded", 0)
    if n and n_ex * 2 >= n:
        return f"{n_ex} of its {n} targets cannot be seen twice: {_excluded_text(fe)}"
    m = f"{n_cameras} cameras" if n_cameras else "this many cameras"
    if fe.get("leftover"):
        return (f"it holds the targets a greedy network of {m} leaves out (kept apart so that "
                f"the other regions can be captured together)")
    if not fe.get("capturable_by_network"):
        k = fe.get("greedy_cameras")
        if k:
            return f"no network of {m} captures it (a greedy one needs {k})"
        return ("no network the feasibility search builds, of any size up to four times "
                "the cameras, sees every one of its targets twice with the cameras kept apart "
                "(the elevation band, the incidence limit and the spacing leave some too few "
                "views)")
    if not fe.get("capturable_by_subnetwork"):
        return "it needs more than one subnetwork"
    return ("capturable, not found by the optimiser (more generations or a larger population "
            "may find it)")


# the exclusion reason a setting's fix addresses (core/feasibility.py suggestions)
FIX_REASON = {"elevation_min": "below_band", "elevation_max": "above_band",
              "max_incidence": "grazing", "min_camera_spacing_deg": "narrow"}


def _automatic(report_object):
    """Whether a report's regions are the optimiser's (tagged for the plan, or by Tag Regions
    and not painted over since), not the user's painted requirements."""
    return (report_object.get("regions_source") == "automatic"
            or bool(report_object.get("regions_tagged")))


def ranked_fixes(report, regions, regions_automatic=None):
    """The feasibility suggestions a person is offered, best first: each with ``gain`` (the
    targets of missed regions it would let be seen twice, then all the targets it would) and
    ``primary`` (the first one with a setting that gains anything).  Left out: a fix that would
    not change the outcome (a camera count not above the current one, more regions for
    automatic regions, which are tagged again and miss as before, a split of regions that are
    captured anyway)."""
    fe = report.get("feasibility") or {}
    settings = report.get("settings", {})
    by_index = {g["index"]: g for g in fe.get("regions", [])}
    missed = [r["index"] for r in regions if r["n_targets"] and not r["captured"]]
    out = []
    for f in fe.get("suggestions", []):
        f = dict(f)
        key = f.get("setting")
        if key in FIX_REASON:
            reason = FIX_REASON[key]
            gain = (sum(by_index.get(i, {}).get("excluded_by_reason", {}).get(reason, 0)
                        for i in missed),
                    int((fe.get("excluded_by_reason") or {}).get(reason, 0)))
        elif key == "cameras":
            if f.get("value") is None or f["value"] <= settings.get("cameras", 0):
                continue
            short = [i for i in missed if not by_index.get(i, {}).get("capturable_by_network")
                     or by_index.get(i, {}).get("leftover")]
            gain = (sum(by_index[i]["n_targets"] - by_index[i]["n_excluded"] for i in short
                        if i in by_index),
                    int(report["summary"].get("n_valid_targets", 0))
                    - int(report["summary"].get("n_reconstructable", 0)))
        elif key == "regions":
            if (_automatic(report.get("object", {})) if regions_automatic is None
                    else regions_automatic):
                continue
            split = [i for i in missed if by_index.get(i, {}).get("capturable_by_network")
                     and not by_index.get(i, {}).get("capturable_by_subnetwork")]
            if not split:
                continue
            gain = (sum(by_index[i]["n_targets"] for i in split), 0)
        elif key:                   # another setting (the lens): what it addresses is unknown
            gain = (0, 1)
        else:                       # advice without a setting: listed, never the primary
            gain = (-1, 0)
        f["gain"] = list(gain)
        out.append(f)
    out.sort(key=lambda f: (f.get("setting") is not None, tuple(f["gain"])), reverse=True)
    for i, f in enumerate(out):
        f["primary"] = i == 0 and bool(f.get("setting")) and tuple(f["gain"]) > (0, 0)
    return out


def cannot_capture(report, regions, fixes):
    """One line per missed region when no offered fix gains anything for the missed regions:
    "Region 4 cannot be captured from this rig: <reason>"."""
    if any(f.get("setting") and f["gain"][0] > 0 for f in fixes):
        return []
    fe = report.get("feasibility") or {}
    by_index = {g["index"]: g for g in fe.get("regions", [])}
    cams = report.get("settings", {}).get("cameras")
    return [f"Region {r['index']} cannot be captured from this rig: "
            f"{_region_reason(by_index.get(r['index'], {}), cams)}"
            for r in regions if r["n_targets"] and not r["captured"]]


def outcome(report, regions_automatic=None):
    """The outcome of a plan or evaluation report as plain values:

    ``state``: "ok" (every region captured), "missed" (some region not captured), "none"
    (nothing reconstructed); ``regions_automatic``: the regions are the optimiser's (ranked
    after coverage: the outcome is told in targets missed, ``missed_targets``); ``regions``: per region {index, n_targets, captured, reason};
    ``fixes``: the feasibility suggestions ({text, setting?, value?}); ``unit``,
    ``sphere_radius`` (scene units), ``relative_precision`` (None: n/a), ``n_targets``,
    ``few_targets``; ``headline``: ``core.headline.counts``; ``cannot``: the missed regions no
    offered fix helps, with why. ``regions_automatic``: whether the regions are tagged
    automatically (also when Tag Regions wrote them on the mesh; None: as the report says).
    """
    s, o = report["summary"], report["object"]
    fe = report.get("feasibility") or {"regions": [], "suggestions": []}
    by_index = {g["index"]: g for g in fe.get("regions", [])}
    cams = report.get("settings", {}).get("cameras")
    regions = []
    for r in report["regions"]:
        g = by_index.get(r["index"], {})
        captured = bool(r["captured"])
        regions.append({"index": int(r["index"]), "n_targets": int(r["n_targets"]),
                        "captured": captured, "excluded": _excluded_text(g),
                        "reason": "" if captured or not r["n_targets"]
                        else _region_reason(g, cams)})
    if not s.get("n_reconstructable"):
        state = "none"
    elif s["all_regions_captured"]:
        state = "ok"
    else:
        state = "missed"
    fixes = ranked_fixes(report, regions, regions_automatic) if state != "ok" else []
    automatic = _automatic(o) if regions_automatic is None else bool(regions_automatic)
    return {"state": state, "regions": regions, "fixes": fixes,
            "regions_automatic": automatic,
            "cannot": cannot_capture(report, regions, fixes) if state == "missed" else [],
            "headline": hl.counts(report),
            "coverage_valid": float(s.get("coverage", 0.0)),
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


def headline_counts(oc):
    """The headline counts (``core.headline.counts``) of an outcome; from the stored totals for
    an outcome saved before they were."""
    c = oc.get("headline")
    if c:
        return c
    n, valid, recon = oc["n_targets"], oc["n_valid"], oc["n_reconstructable"]
    return {"n_targets": n, "n_reconstructed": recon, "n_excluded": n - valid,
            "excluded_by_reason": {}, "n_missed": max(valid - recon, 0)}


def headline(oc, worst_mm, rms_mm, coverage, captured, n_regions):
    """The headline lines of a result: the share within the precision spec first when there is
    one; the share of all the object's targets reconstructed, then why the rest are not (the
    words of ``core.headline``, as the status bar and the command line give them); sigma,
    regions, relative precision."""
    spec = oc.get("spec")
    lines = [f"Within spec {hl.SIGMA} \u2264 {length_text(spec['sigma_max_mm'])}: "
             f"{hl.percent(spec['coverage'])} ({spec['n_within']}/{oc['n_valid']} valid "
             f"targets)"] if spec else []
    share, rest = hl.parts(headline_counts(oc))
    lines.append(share)
    lines += [("Not reconstructed: " if i == 0 else "") + r for i, r in enumerate(rest)]
    worst, rms = length_texts([worst_mm, rms_mm])
    lines += [f"Worst {hl.SIGMA} {worst}, RMS {rms}",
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
    lost = missed_targets(oc)
    if lost:            # automatic regions rank after coverage: say what the network misses
        return f"{message}; {lost} target{'s' if lost != 1 else ''} missed: see Results"
    return f"{message}; {missed} region{'s' if missed != 1 else ''} not captured: see Results"


def missed_targets(oc):
    """With automatic regions (the optimiser's division of the surface, ranked after coverage),
    the valid targets this network does not reconstruct; 0 with painted regions (requirements:
    the outcome is told in regions)."""
    if not oc.get("regions_automatic"):
        return 0
    return int(headline_counts(oc)["n_missed"])
