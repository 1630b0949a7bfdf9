"""Fast tests of what the plan report prints (core/report.py) on a small problem built without
Blender: the summary lines, the feasibility warnings, the optimality, pareto, spec, lens and rig
lines written out by hand, and the grid estimate of the worst sigma."""
import math
import os
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from parisian_addon.core import planner, report
from parisian_addon.core import covariance as cov
from parisian_addon.core.engines import Network
from parisian_addon.core.network_cameras import cameras_from_network

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import core_problem  # noqa: E402


def _lines_report(p, rep, **changes):
    rep = dict(rep)
    rep["timing"] = {"visibility_s": 1.234, "optimise_s": 2.5, "total_s": 4.0}
    rep.update(changes)
    return rep


def test_summary_lines_written_out():
    p, cams, rep = core_problem.plan_report(sigma_max=0.0006)
    rep = _lines_report(p, rep, notes=["first note"])
    s, o = rep["summary"], rep["object"]
    lines = report.summary_lines(rep)
    mm = lambda v: f"{v:.4f} mm"
    rel = s["relative_precision"]
    want = [
        f"within the spec sigma <= 0.0006 mm: {100 * s['coverage_at_spec']:.1f}% of the valid "
        f"targets ({s['n_within_spec']} of {s['n_valid_targets']})",
        f"object box: {o['n_faces']} faces, {o['n_targets']} targets ({o['n_excluded']} "
        f"excluded: no two allowed views), 6 regions (attribute), sphere radius "
        f"{o['sphere_radius']:.4g} cm",
        f"method parisian: 9 cameras, global fitness {rep['fitness']['global']:.6g} (linear)",
        f"coverage {100 * s['coverage']:.1f}% of targets reconstructable "
        f"({s['n_reconstructable']} of {s['n_valid_targets']}), regions captured "
        f"{s['regions_captured']}/{s['regions_required']}",
        f"target sigma (sqrt trace) over the reconstructed targets: worst "
        f"{mm(s['worst_sigma_total_mm'])}, RMS {mm(s['rms_sigma_total_mm'])}, relative "
        f"precision 1:{rel:.0f}"]
    assert lines[:5] == want
    for r, line in zip(rep["regions"], lines[5:11]):
        g = s["precision"]["regions"][r["index"]]
        state = "captured" if r["captured"] else "NOT captured"
        assert line == (f"  region {r['index']}: {r['n_targets']} targets, {state}, "
                        f"{g['n_reconstructed']} reconstructed, sigma worst "
                        f"{mm(g['worst_sigma_mm'])} RMS {mm(g['rms_sigma_mm'])}")
    assert "note: first note" in lines
    assert lines[-1] == ("time: visibility 1.23 s, optimise 2.50 s, refine 0.00 s, "
                         "total 4.00 s")
    assert not any(l.startswith("warning: only") for l in lines)
    # islands, automatic regions with an optimality bound, few targets, the bundle's cameras
    rep2 = _lines_report(p, rep, object=dict(o, regions_source="automatic", n_targets=49))
    rep2["settings"] = dict(rep["settings"], islands_in_use=3)
    rep2["summary"] = dict(s, optimality={"proven_optimal": True, "reconstructed": 10,
                                          "cameras": 9, "upper_bound": 10,
                                          "bound_source": "milp"},
                           relative_precision=None, worst_sigma_total_mm=None)
    rep2["fitness"] = dict(rep["fitness"], cameras_left_out=[0, 2])
    rep2["timing"]["refine_s"] = 0.25
    lines = report.summary_lines(rep2)
    assert lines[1].startswith("object box:") and "sphere radius" in lines[1]
    assert lines[2].startswith("method parisian (3 islands): 9 cameras")
    assert lines[3].endswith(f"{s['regions_captured']}/{s['regions_required']} (automatic "
                             f"regions: ranked after coverage)")
    assert lines[4].startswith("target sigma (sqrt trace) over the reconstructed targets: worst "
                               "n/a, RMS") and lines[4].endswith("relative precision n/a")
    assert (f"bundle adjustment: left out {rep['cameras'][0]['name']}, "
            f"{rep['cameras'][2]['name']} (pose not determined by the rest of the network)"
            in lines)
    assert ("warning: only 49 targets: too few for the figures to mean much (raise "
            "--min-targets)") in lines
    assert ("optimality: 10 targets reconstructed; no network of 9 grid cameras reconstructs "
            "more than 10 (solver bound): proven optimal") in lines
    assert lines[-1] == ("time: visibility 1.23 s, optimise 2.50 s, refine 0.25 s, "
                         "total 4.00 s")
    rep3 = _lines_report(p, rep)
    rep3["settings"] = dict(rep["settings"], islands_in_use=1)
    rep3["object"] = dict(o, unit="", regions_source="automatic")
    lines = report.summary_lines(rep3)
    assert lines[2].startswith("method parisian: 9 cameras")
    assert lines[1].endswith(f"sphere radius {o['sphere_radius']:.4g}")
    assert not lines[3].endswith("ranked after coverage)")
    assert report.summary_lines(dict(rep3, summary=dict(s, sigma_max_mm=None)))[0].startswith(
        "object box")
    mm_nan = dict(s, worst_sigma_total_mm=float("inf"))
    assert any(l.startswith("target sigma (sqrt trace) over the reconstructed targets: worst "
                            "n/a, RMS ") for l in report.summary_lines(dict(rep3, summary=mm_nan)))


def test_summary_lines_include_the_feasibility_warnings():
    p, cams, rep = core_problem.plan_report()
    rep = _lines_report(p, rep)
    from parisian_addon.core import feasibility
    lines = report.summary_lines(rep)
    warn = feasibility.warning_lines(rep["feasibility"])
    assert warn and all(w in lines for w in warn)


def _opt(**kw):
    o = {"proven_optimal": False, "reconstructed": 50, "cameras": 9, "upper_bound": 55,
         "bound_source": "lagrangian", "gap_targets": 5, "gap": 0.0833}
    o.update(kw)
    return o


def test_optimality_lines():
    rep = {"summary": {"optimality": _opt()}, "cameras": [0] * 9}
    assert report.optimality_lines(rep) == [
        "optimality: 50 targets reconstructed; no network of 9 grid cameras reconstructs more "
        "than 55 (Lagrangian bound): gap 5 targets (8.3% of the valid targets)"]
    rep["summary"]["optimality"] = _opt(painted_regions={"text": "all six"})
    rep["summary"]["cameras_lower_bound"] = 7
    assert report.optimality_lines(rep)[1:] == [
        "painted regions: all six", "cameras: 9 planned, at least 7 needed for the same "
                                    "targets (proven)"]
    rep = {"summary": {"cameras_lower_bound": 0}, "cameras": [0] * 4}
    assert report.optimality_lines(rep) == [
        "cameras: 4 planned, at least 0 needed for the same targets (proven)"]
    assert report.optimality_lines({"summary": {"optimality": None,
                                                "cameras_lower_bound": None}}) == []


def test_pareto_lines():
    rows = [{"name": "refined", "kept": True, "reconstructed": 50, "p95_sigma_mm": 0.12345,
             "worst_sigma_mm": 0.5, "within_spec": 40},
            {"name": "greedy", "kept": False, "reconstructed": 45, "p95_sigma_mm": None,
             "worst_sigma_mm": 0.25, "within_spec": 44}]
    rep = {"pareto": rows, "summary": {"n_valid_targets": 60, "sigma_max_mm": 0.3}}
    assert report.pareto_lines(rep) == [
        "non-dominated networks of the run (coverage against p95 sigma; cameras in the "
        "report's pareto):",
        f"  {'network':<16} {'coverage':>9} {'p95 mm':>9} {'worst mm':>9} {'in spec':>8}",
        f"  {'refined *':<16} {83.33333:8.1f}% {'0.1235':>9} {'0.5000':>9} {66.66667:7.1f}%",
        f"  {'greedy':<16} {75.0:8.1f}% {'n/a':>9} {'0.2500':>9} {73.33333:7.1f}%"]
    rep["summary"] = {"n_valid_targets": 0, "sigma_max_mm": None}
    lines = report.pareto_lines(rep)
    assert lines[1] == f"  {'network':<16} {'coverage':>9} {'p95 mm':>9} {'worst mm':>9}"
    assert lines[3] == f"  {'greedy':<16} {4500.0:8.1f}% {'n/a':>9} {'0.2500':>9}"
    assert report.pareto_lines({"pareto": rows[:1], "summary": {}}) == []
    assert report.pareto_lines({"summary": {}}) == []


def test_spec_lines_and_summary_text():
    s = {"sigma_max_mm": 0.5, "coverage_at_spec": 0.25, "n_within_spec": 5,
         "n_valid_targets": 20, "worst_sigma_total_mm": 0.123456, "coverage": 0.75,
         "regions_captured": 2, "regions_required": 3}
    s["n_reconstructable"] = 15
    rep = {"summary": s, "cameras": [0] * 6, "object": {"n_targets": 24, "n_excluded": 4}}
    assert report.spec_lines(rep) == ["within the spec sigma <= 0.5 mm: 25.0% of the valid "
                                      "targets (5 of 20)"]
    # the headline of every place (issue 26): the share of all the object's targets, then why
    # the rest are not
    head = ("Reconstructed 62.5% of the object's targets (15 of 24); not reconstructed: 4 "
            "excluded before the search; 5 missed by this network")
    assert report.summary_text(rep) == (f"25.0% within \u03c3 \u2264 0.500 mm. {head}. 6 cameras, "
                                        f"worst \u03c3 0.123 mm, regions captured 2/3")
    s.update(sigma_max_mm=None, worst_sigma_total_mm=None)
    assert report.spec_lines(rep) == []
    assert report.summary_text(rep) == (f"{head}. 6 cameras, worst \u03c3 n/a, regions captured "
                                        f"2/3")
    s["sigma_max_mm"] = 0.0
    assert report.spec_lines(rep) == []


def test_estimated_worst_sigma_on_grid_cameras():
    """On grid directions the database's estimate is the exact report's figure (float32 terms)."""
    p = core_problem.small_problem(cameras=12, min_targets=10, max_targets=500)
    net = planner.greedy_start(p)[0]
    cams = cameras_from_network(p, net)
    rep = report.build_report(p, cams)
    assert rep["summary"]["all_reconstructed"]
    # the default scene unit: metres
    assert rep["summary"]["mm_per_unit"] == 1000.0 and rep["object"]["unit"] == "m"
    assert rep["summary"]["worst_sigma_total_mm"] == 1000.0 * rep["summary"]["worst_sigma_total"]
    est = report.estimated_worst_sigma(p, net)
    assert est == pytest.approx(rep["summary"]["worst_sigma_total"], rel=1e-3)
    # a network that misses a target: inf; no target left: inf
    few = Network(net.azimuth_deg[:2], net.elevation_deg[:2], net.subnetwork[:2], 0.0)
    assert report.estimated_worst_sigma(p, few) == math.inf
    q = SimpleNamespace(database=p.database, excluded=np.ones(len(p.X), bool))
    assert report.estimated_worst_sigma(q, net) == math.inf


def test_summary_lines_limits():
    p, cams, rep = core_problem.plan_report()
    rep = _lines_report(p, rep)
    o = {k: v for k, v in rep["object"].items() if k != "unit"}
    rep2 = dict(rep, object=dict(o, n_targets=50))
    rep2["settings"] = dict(rep["settings"], islands_in_use=2)
    lines = report.summary_lines(rep2)
    obj = [l for l in lines if l.startswith("object box:")][0]
    assert obj.endswith(f"sphere radius {o['sphere_radius']:.4g}")       # no unit known
    assert any(l.startswith("method parisian (2 islands): 9 cameras") for l in lines)
    assert not any(l.startswith("warning: only") for l in lines)          # 50 is enough


def test_estimated_worst_sigma_of_the_ml_model():
    p = core_problem.small_problem(cameras=12, min_targets=10, max_targets=500,
                                   covariance=cov.ML)
    net = planner.greedy_start(p)[0]
    rep = report.build_report(p, cameras_from_network(p, net))
    assert rep["summary"]["all_reconstructed"]
    assert report.estimated_worst_sigma(p, net) == pytest.approx(
        rep["summary"]["worst_sigma_total"], rel=1e-3)


def test_lens_lines_written_out():
    g = {"f_number": 2.8, "focus": "auto", "focus_distance": None, "coc_px": 1.5,
         "hyperfocal": 12.34567, "dropped_blurred": 7, "gsd_max_mm": None, "dropped_coarse": 0,
         "observations_kept": 30, "observations_pinhole": 37}
    assert report.lens_lines({"lens": g}) == [
        "lens: f/2.8, focus auto, blur limit 1.5 px (hyperfocal 12.35): 7 observations out of "
        "focus; 30 of 37 pinhole observations kept"]
    g.update(focus="distance", focus_distance=0.75, gsd_max_mm=0.2, dropped_coarse=4)
    assert report.lens_lines({"lens": g}) == [
        "lens: f/2.8, focus at 0.75, blur limit 1.5 px (hyperfocal 12.35): 7 observations out "
        "of focus; GSD limit 0.2 mm: 4 observations too coarse; 30 of 37 pinhole observations "
        "kept"]
    g.update(f_number=None)
    assert report.lens_lines({"lens": g}) == [
        "lens: GSD limit 0.2 mm: 4 observations too coarse; 30 of 37 pinhole observations kept"]
    assert report.lens_lines({"lens": None}) == [] and report.lens_lines({}) == []
    # the summary carries the line
    p, cams, rep = core_problem.plan_report()
    rep = _lines_report(p, rep, lens=dict(g, f_number=4))
    lines = report.summary_lines(rep)
    assert [l for l in lines if l.startswith("lens:")] == [
        "lens: f/4, focus at 0.75, blur limit 1.5 px (hyperfocal 12.35): 7 observations out of "
        "focus; GSD limit 0.2 mm: 4 observations too coarse; 30 of 37 pinhole observations "
        "kept"]


def test_summary_lines_of_a_rig_plan():
    """A rig's plan: the method line names the rig and its selection, the rig's own lines
    (``rigs.feasibility_lines``) follow, and the optimality line counts the rig's poses."""
    p, cams, rep = core_problem.plan_report()
    rig = {"rig": "turntable", "selection": "coordinate descent", "description": "2 rings",
           "upper_bound": 40, "cameras": 9, "solver": True}
    rep = _lines_report(p, rep, rig=rig)
    rep["summary"] = dict(rep["summary"], headline="all of it", optimality=_opt())
    lines = report.summary_lines(rep)
    assert lines[1].startswith("rig turntable (coordinate descent): 9 cameras, global fitness")
    i = lines.index("rig turntable: 2 rings")
    assert lines[i + 1] == "  at most 40 targets for any 9 of its poses (the solver's bound)"
    assert ("optimality: 50 targets reconstructed; no network of 9 of the rig's poses "
            "reconstructs more than 55 (Lagrangian bound): gap 5 targets (8.3% of the valid "
            "targets)") in lines
    assert lines[-2] == "result: all of it"
    rep["summary"]["headline"] = ""
    assert not any(l.startswith("result:") for l in report.summary_lines(rep))
    rep.pop("rig")
    assert not any(l.startswith("rig ") for l in report.summary_lines(rep))
