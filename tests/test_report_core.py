"""Fast tests of the plan report (core/report.py) on a small problem built without Blender: the
observations against the geometry (projection, incidence by arccos), the covariances against a
numerical propagation of the pixel noise, the summary against a recount, and the printed lines
written out by hand."""
import math
import os
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from parisian_addon.core import bundle, planner, report
from parisian_addon.core import covariance as cov
from parisian_addon.core import measure
from parisian_addon.core.network_cameras import cameras_from_network

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import core_problem  # noqa: E402


def test_unit_name():
    assert [report.unit_name(v) for v in (1.0, 10.0, 1000.0, 25.4)] == ["mm", "cm", "m", "in"]
    assert report.unit_name(1000.0 * (1 + 5e-10)) == "m"
    assert report.unit_name(1000.0 * (1 + 2e-9)) == f"{1000.0 * (1 + 2e-9):g} mm"
    assert report.unit_name(2.5) == "2.5 mm"


def _sigma(x, s):
    return s.sigma_scale * (s.noise_b * (math.exp(s.noise_a / (90 - x))
                                         + math.exp(s.noise_a / (90 + x))) + s.noise_g)


def _proj(P, X):
    x = P @ np.append(X, 1.0)
    return x[:2] / x[2]


def _covariance(Ps, X, sig, model):
    """Lambda_X of one target: ML (J^T W J)^-1 with a numerical J, linear: the numerical
    derivative of the linear triangulation of the exact image points, applied to the noise."""
    if model == cov.ML:
        J = []
        for p in Ps:
            J.append(np.array([(_proj(p, X + 1e-6 * e) - _proj(p, X - 1e-6 * e)) / 2e-6
                               for e in np.eye(3)]).T)
        J = np.concatenate(J)
        return np.linalg.inv(J.T @ np.diag(np.repeat(1 / np.asarray(sig) ** 2, 2)) @ J)
    flat = np.array([_proj(p, X) for p in Ps]).ravel()
    D = np.zeros((3, len(flat)))
    for i in range(len(flat)):
        e = np.zeros(len(flat))
        e[i] = 1e-5
        D[:, i] = (measure.triangulate_linear(Ps, (flat + e).reshape(-1, 2))
                   - measure.triangulate_linear(Ps, (flat - e).reshape(-1, 2))) / 2e-5
    return D @ np.diag(np.repeat(np.asarray(sig) ** 2, 2)) @ D.T


@pytest.mark.parametrize("model,kw", [(cov.LINEAR, {}), (cov.ML, {"sigma_max": 0.0006}),
                                      (cov.LINEAR, {"elevation_min": 50.0, "cameras": 3,
                                                    "elevation_max": 80.0}),
                                      (cov.ML, {"sigma_scale": 2.5, "noise_a": 9.0,
                                                "noise_b": 0.2, "noise_g": 0.05})])
def test_build_report_against_a_recount(model, kw):
    p, cams, rep = core_problem.plan_report(model, **kw)
    s = p.settings
    assert rep["format"] == "parisian-camera-plan" and rep["version"] == 1
    assert rep["settings"] == s.to_dict()
    assert rep["history"] == [1.0, 2.0] and rep["timing"] == {"visibility_s": 0.5}
    # cameras: their entries, and P projects through their centre
    W, H = s.resolution
    P = []
    for c, e in zip(cams, rep["cameras"]):
        assert e["name"] == c["name"] and e["subnetwork"] == c["subnetwork"]
        assert e["azimuth_deg"] == c["azimuth_deg"] and e["elevation_deg"] == c["elevation_deg"]
        assert e["location"] == list(c["matrix_world"][:3, 3])
        assert e["matrix_world"] == np.asarray(c["matrix_world"]).tolist()
        assert e["K"] == p.intrinsics.K().tolist() and (e["width"], e["height"]) == (W, H)
        Pc = np.array(e["P"])
        assert Pc @ np.append(e["location"], 1.0) == pytest.approx(np.zeros(3), abs=1e-9)
        assert np.linalg.norm(Pc[2, :3]) == pytest.approx(1.0)
        P.append(Pc)
    P = np.array(P)
    C = np.array([e["location"] for e in rep["cameras"]])
    # targets: observations where the geometry allows one, incidence by arccos, sigma by hand
    n_recon, sig_total, valid = 0, [], ~p.excluded
    for t, e in enumerate(rep["targets"]):
        X, n = p.X[t], p.n[t]
        assert e["face"] == p.target_faces[t] and e["position"] == X.tolist()
        assert e["normal"] == n.tolist() and e["region"] == p.target_region[t]
        assert e["excluded"] == bool(p.excluded[t])
        assert e["exclusion_reason"] == p.exclusion_reasons[t]
        obs = e["observations"]
        for o in obs:
            j = o["camera"]
            u, v = _proj(P[j], X)
            assert 0 <= u <= W and 0 <= v <= H
            ray = (C[j] - X) / np.linalg.norm(C[j] - X)
            inc = math.degrees(math.acos(float(np.clip(n @ ray, -1, 1))))
            assert o["incidence_deg"] == pytest.approx(inc, abs=1e-6)
            assert inc < s.max_incidence
            assert o["sigma_px"] == pytest.approx(_sigma(inc, s), rel=1e-9)
        assert [o["camera"] for o in obs] == sorted({o["camera"] for o in obs})
        if len(obs) >= 2 and not p.excluded[t]:
            Lam = _covariance(P[[o["camera"] for o in obs]], X,
                              [o["sigma_px"] for o in obs], model)
            assert np.array(e["covariance"]) == pytest.approx(Lam, rel=2e-4, abs=1e-16)
            assert e["sigma_total"] == pytest.approx(math.sqrt(np.trace(Lam)), rel=2e-4)
            assert e["semi_axes"] == pytest.approx(
                np.sqrt(np.linalg.eigvalsh(Lam))[::-1], rel=2e-4)
            n_recon += 1
            sig_total.append(e["sigma_total"])
        else:
            assert e["covariance"] is None and "sigma_total" not in e and "semi_axes" not in e
    n_valid = int(valid.sum())
    sm = rep["summary"]
    assert sm["n_reconstructable"] == n_recon and sm["n_valid_targets"] == n_valid
    assert sm["coverage"] == pytest.approx(n_recon / n_valid)
    assert sm["all_reconstructed"] == (n_recon == n_valid)
    worst = max(sig_total) if sig_total else None
    assert sm["worst_sigma_total"] == (pytest.approx(worst) if worst else None)
    assert sm["worst_sigma_total_mm"] == (pytest.approx(10 * worst) if worst else None)
    assert sm["worst_sigma_reconstructed_mm"] == sm["worst_sigma_total_mm"]
    rms = math.sqrt(np.mean(np.square(sig_total))) if sig_total else None
    assert sm["rms_sigma_total"] == (pytest.approx(rms) if rms else None)
    assert sm["rms_sigma_total_mm"] == (pytest.approx(10 * rms) if rms else None)
    assert sm["mm_per_unit"] == 10.0
    size = float(np.linalg.norm(p.mesh.vertices.max(0) - p.mesh.vertices.min(0)))
    assert sm["relative_precision"] == (pytest.approx(size / worst) if worst else None)
    assert sm["mean_rays_per_target"] == pytest.approx(
        np.mean([len(e["observations"]) for e, ok in zip(rep["targets"], valid) if ok]))
    # a ray is cast for every pair in the image within the incidence limit (this mesh gives no
    # free sides to skip)
    candidates = 0
    for t in range(len(p.X)):
        for j in range(len(P)):
            x = P[j] @ np.append(p.X[t], 1.0)
            ray = (C[j] - p.X[t]) / np.linalg.norm(C[j] - p.X[t])
            inc = math.degrees(math.acos(float(np.clip(p.n[t] @ ray, -1, 1))))
            candidates += bool(x[2] > 0 and 0 <= x[0] / x[2] <= W and 0 <= x[1] / x[2] <= H
                               and inc < s.max_incidence)
    assert sm["rays_cast_for_report"] == candidates > 0
    f1 = [max(np.diag(e["covariance"])) for e in rep["targets"] if e["covariance"] is not None]
    assert sm["worst_f1"] == (pytest.approx(max(f1), rel=2e-4) if f1 else None)
    # regions, captured when every valid target of theirs is reconstructed
    rec = {t for t, e in enumerate(rep["targets"]) if e["covariance"] is not None}
    for r, g in enumerate(rep["regions"]):
        mine = [t for t in range(len(p.X)) if p.target_region[t] == r and valid[t]]
        got = [t for t in mine if t in rec]
        assert g["index"] == r and g["n_targets"] == len(mine)
        assert g["n_reconstructable"] == len(got)
        assert g["captured"] == bool(mine and len(got) == len(mine))
        if g["captured"]:
            assert g["f1"] == pytest.approx(max(max(np.diag(rep["targets"][t]["covariance"]))
                                                for t in got), rel=2e-4)
        else:
            assert g["f1"] is None
    req = [g for g in rep["regions"] if g["n_targets"]]
    assert sm["regions_required"] == len(req)
    assert sm["regions_captured"] == sum(g["captured"] for g in rep["regions"])
    assert sm["all_regions_captured"] == all(g["captured"] for g in req)
    if all(g["captured"] for g in req):
        assert rep["fitness"]["global"] == pytest.approx(
            sum(g["n_reconstructable"] for g in req) / max(g["f1"] for g in req), rel=2e-4)
    else:
        assert rep["fitness"]["global"] == 1.0
    if s.sigma_max > 0:
        within = sum(1 for e in rep["targets"] if e["covariance"] is not None
                     and 10 * e["sigma_total"] <= s.sigma_max)
        assert 0 < within < n_recon
        assert sm["sigma_max_mm"] == s.sigma_max and sm["n_within_spec"] == within
        assert sm["coverage_at_spec"] == pytest.approx(within / n_valid)
    else:
        assert sm["sigma_max_mm"] is None and sm["n_within_spec"] is None
        assert sm["coverage_at_spec"] is None
    o = rep["object"]
    # the box is open at the bottom: each side of a face its own target, some dropped
    assert p.sides_split and p.sides_dropped > 0
    assert o == {"name": "box", "center": list(p.sphere.center),
                 "sphere_radius": p.sphere.radius, "n_faces": len(p.mesh.polygons),
                 "n_targets": len(p.X), "n_excluded": int(p.excluded.sum()), "n_regions": 6,
                 "regions_source": "attribute", "regions_tagged": False, "occluders": [],
                 "unit": "cm",
                 "mesh_check": p.check.to_dict(), "sides_split": True,
                 "sides_dropped": p.sides_dropped,
                 "modifiers": [], "modifier_evaluation": "viewport settings (what the 3D View "
                 "shows)", "size": pytest.approx(size)}
    assert rep["fitness"] == {"global": rep["fitness"]["global"],
                              "criterion": "max_diagonal_covariance", "covariance_model": model,
                              "search_covariance_model": model,
                              "datum": "fixed cameras (each target triangulated with known "
                                       "poses)"}
    assert rep["visibility"] == {"grid_step_deg": s.grid_step,
                                 "directions": p.database.visible.shape[0],
                                 "rays": p.database.rays, "build_s": p.database.build_s}
    assert rep["feasibility"] is p.feasibility
    assert "precision" in sm


@pytest.mark.parametrize("self_calibration", [False, True])
def test_a_report_of_the_bundle_criterion(self_calibration):
    p, cams, rep = core_problem.plan_report("bundle", self_calibration=self_calibration)
    P = np.array([c["P"] for c in rep["cameras"]])
    T, M = len(p.X), len(cams)
    mask = np.zeros((T, M), bool)
    sigma = np.zeros((T, M))
    for t, e in enumerate(rep["targets"]):
        for o in e["observations"]:
            mask[t, o["camera"]] = True
            sigma[t, o["camera"]] = o["sigma_px"]
    Q, used = bundle.bundle_adjustment(P, p.X, mask, sigma, p.intrinsics.K(), self_calibration)
    assert rep["fitness"]["datum"] == bundle.DATUM
    assert rep["fitness"]["search_covariance_model"] == cov.ML
    assert rep["fitness"]["cameras_left_out"] == [j for j in range(M) if not used[j]]
    n = 0
    for t, e in enumerate(rep["targets"]):
        if np.isnan(Q[t, 0, 0]):
            assert e["covariance"] is None
        else:
            assert np.array(e["covariance"]) == pytest.approx(Q[t])
            n += 1
    assert rep["summary"]["n_reconstructable"] == n > 0
    f1 = np.nanmax(np.diagonal(Q, axis1=1, axis2=2), axis=1)
    assert rep["summary"]["worst_f1"] == pytest.approx(np.nanmax(f1))
    # each captured region's f1 is the largest of its own targets'
    for g in rep["regions"]:
        mine = (p.target_region == g["index"]) & ~p.excluded
        if g["captured"]:
            assert g["f1"] == pytest.approx(np.max(f1[mine]))
    assert len({g["f1"] for g in rep["regions"] if g["captured"]}) > 1
    # a camera turned away from the object sees no target: its pose is not determined, it is
    # left out (and the others keep their covariances)
    away = dict(cams[0], name="away",
                matrix_world=np.asarray(cams[0]["matrix_world"]) @ np.diag([-1.0, 1.0, -1.0, 1.0]))
    rep2 = report.build_report(p, cams + [away])
    assert all(e["camera"] != M for t in rep2["targets"] for e in t["observations"])
    assert rep2["fitness"]["cameras_left_out"] == [j for j in range(M) if not used[j]] + [M]
    assert [t["covariance"] is None for t in rep2["targets"]] == \
        [t["covariance"] is None for t in rep["targets"]]


def test_region_fitness_rule():
    prob = SimpleNamespace(n_regions=3, excluded=np.array([0, 0, 0, 0, 1, 0, 0], bool),
                           target_region=np.array([0, 0, 1, 1, 1, 2, 2]),
                           settings=SimpleNamespace(capture_fraction=1.0))
    f1 = np.array([2.0, 3.0, 1.0, 4.0, np.inf, 0.5, 0.25])
    regions, glob = report.region_fitness(prob, f1)
    assert regions == [
        {"index": 0, "n_targets": 2, "captured": True, "n_reconstructable": 2, "f1": 3.0},
        {"index": 1, "n_targets": 2, "captured": True, "n_reconstructable": 2, "f1": 4.0},
        {"index": 2, "n_targets": 2, "captured": True, "n_reconstructable": 2, "f1": 0.5}]
    assert glob == 6 / 4.0
    f1[3] = np.inf                       # region 1 misses a target
    regions, glob = report.region_fitness(prob, f1)
    assert regions[1] == {"index": 1, "n_targets": 2, "captured": False,
                          "n_reconstructable": 1, "f1": None}
    assert glob == 1.0
    prob.settings.capture_fraction = 0.5  # half of 2: one is enough
    regions, glob = report.region_fitness(prob, f1)
    assert regions[1]["captured"] and regions[1]["f1"] == 1.0 and glob == 5 / 3.0
    prob.settings.capture_fraction = 0.51  # ceil(1.02) = 2
    assert not report.region_fitness(prob, f1)[0][1]["captured"]
    # an empty region is not required, and not captured
    prob.target_region = np.array([0, 0, 1, 1, 1, 0, 0])
    prob.settings.capture_fraction = 1.0
    f1[3] = 4.0
    regions, glob = report.region_fitness(prob, f1)
    assert regions[2] == {"index": 2, "n_targets": 0, "captured": False, "n_reconstructable": 0,
                          "f1": None}
    assert glob == 6 / 4.0
    # a region of one target is required like any other
    prob.target_region = np.array([0, 0, 1, 1, 1, 2, 0])
    f1[5] = np.inf
    regions, glob = report.region_fitness(prob, f1)
    assert regions[2] == {"index": 2, "n_targets": 1, "captured": False, "n_reconstructable": 0,
                          "f1": None}
    assert glob == 1.0
    assert report.region_fitness(SimpleNamespace(
        n_regions=1, excluded=np.ones(2, bool), target_region=np.zeros(2, int),
        settings=SimpleNamespace(capture_fraction=1.0)), np.ones(2))[1] == 1.0


def _footprint_mm(P, X, n, mm_per_unit):
    """One pixel's footprint on the target's plane (mm): the inverse of the smallest singular
    value of the numerical Jacobian from the plane to the image."""
    w = P[2] @ np.append(X, 1.0)
    if w <= 0:
        return math.inf
    basis = np.linalg.svd(n[None, :])[2][1:]          # two unit vectors orthogonal to n
    h = 1e-6
    J = np.array([(_proj(P, X + h * b) - _proj(P, X - h * b)) / (2 * h) for b in basis]).T
    return mm_per_unit / np.linalg.svd(J, compute_uv=False).min()


@pytest.mark.parametrize("focus,gsd", [("distance", 2.5), ("distance", 0.0), ("centre", 0.0),
                                       ("auto", 2.5)])
def test_a_report_with_a_lens_against_the_thin_lens(focus, gsd):
    """Each observation's blur (thin lens, depth along the optical axis) and pixel footprint
    recomputed; the observations kept are the pinhole ones that are sharp and fine enough, and
    the lens section counts them."""
    q = core_problem.small_problem()
    cams = cameras_from_network(q, planner.greedy_start(q)[0])
    pin = report.build_report(q, cams)
    f_number, coc = 2.8, 2.0
    p = core_problem.small_problem(f_number=f_number, focus=focus, focus_distance=3.0,
                                   gsd_max=gsd)
    assert np.array_equal(p.X, q.X)
    rep = report.build_report(p, cams)
    f_px = p.intrinsics.K()[0, 0]
    A = 50.0 / f_number / 1000.0                        # aperture, scene units (m)
    P = np.array([c["P"] for c in rep["cameras"]])
    centre = np.asarray(p.sphere.center, float)
    focus_at = [c["focus_distance"] for c in rep["cameras"]]
    for j, c in enumerate(rep["cameras"]):
        assert c["f_number"] == f_number
        if focus == "distance":
            assert focus_at[j] == 3.0
        elif focus == "centre":
            assert focus_at[j] == pytest.approx(P[j][2] @ np.append(centre, 1.0))
        assert set(c) - set(pin["cameras"][j]) == {"f_number", "focus_distance"}
    n_pin = blurred = coarse = kept = 0
    for t, (e, e0) in enumerate(zip(rep["targets"], pin["targets"])):
        got = {o["camera"]: o for o in e["observations"]}
        for o0 in e0["observations"]:
            j = o0["camera"]
            d = P[j][2] @ np.append(p.X[t], 1.0)
            s = focus_at[j]
            blur = f_px * A * abs(d - s) / (d * s)
            g = _footprint_mm(P[j], p.X[t], p.n[t], 1000.0)
            sharp, fine = blur <= coc * (1 + 1e-9), gsd == 0 or g <= gsd
            n_pin += 1
            blurred += not sharp
            coarse += sharp and not fine
            if sharp and fine:
                kept += 1
                o = got.pop(j)
                assert o["blur_px"] == pytest.approx(blur, rel=1e-9)
                assert o["gsd_mm"] == pytest.approx(g, rel=1e-5)
                assert o["sigma_px"] == o0["sigma_px"]
                assert o["incidence_deg"] == o0["incidence_deg"]
        assert got == {}                                 # nothing the pinhole did not see
    assert 0 < kept < n_pin and blurred > 0
    assert (coarse > 0) == (gsd > 0)
    L = rep["lens"]
    assert L == {"f_number": f_number, "coc_px": coc, "focus": focus,
                 "focus_distance": 3.0 if focus == "distance" else None,
                 "gsd_max_mm": gsd or None, "aperture_mm": pytest.approx(50.0 / f_number),
                 "hyperfocal": pytest.approx(f_px * A / coc),
                 "observations_pinhole": n_pin, "observations_kept": kept,
                 "dropped_blurred": blurred, "dropped_coarse": coarse, "note": L["note"]}
    assert "blur_px <= coc_px" in L["note"] and "gsd_max_mm" in L["note"]
    assert rep["summary"]["n_reconstructable"] < pin["summary"]["n_reconstructable"]


def test_a_report_with_a_pixel_footprint_limit_only():
    q = core_problem.small_problem()
    cams = cameras_from_network(q, planner.greedy_start(q)[0])
    pin = report.build_report(q, cams)
    p = core_problem.small_problem(gsd_max=2.5)
    rep = report.build_report(p, cams)
    P = np.array([c["P"] for c in rep["cameras"]])
    n_pin = kept = 0
    for t, (e, e0) in enumerate(zip(rep["targets"], pin["targets"])):
        got = {o["camera"]: o for o in e["observations"]}
        for o0 in e0["observations"]:
            n_pin += 1
            g = _footprint_mm(P[o0["camera"]], p.X[t], p.n[t], 1000.0)
            if g <= 2.5:
                kept += 1
                o = got.pop(o0["camera"])
                assert o["blur_px"] == 0.0 and o["gsd_mm"] == pytest.approx(g, rel=1e-5)
        assert got == {}
    assert all(set(c) == set(c0) for c, c0 in zip(rep["cameras"], pin["cameras"]))
    assert rep["lens"] == {"f_number": None, "coc_px": None, "focus": None,
                           "focus_distance": None, "gsd_max_mm": 2.5, "aperture_mm": None,
                           "hyperfocal": None, "observations_pinhole": n_pin,
                           "observations_kept": kept, "dropped_blurred": 0,
                           "dropped_coarse": n_pin - kept, "note": rep["lens"]["note"]}
    assert 0 < kept < n_pin
    assert "lens" not in pin


def test_report_limits_recounted():
    """Excluded targets, no valid target, no reconstructed target, a target exactly at the spec
    and a rig's camera distances, each against a recount of the report's own entries."""
    import dataclasses
    p = core_problem.small_problem()
    cams = cameras_from_network(p, planner.greedy_start(p)[0])
    rep = report.build_report(p, cams)
    rec = [t for t, e in enumerate(rep["targets"]) if e["covariance"] is not None]
    assert len(rec) > 2
    # one valid target, reconstructed: coverage 1 of 1; the others excluded and not counted
    excl = np.ones(len(p.X), bool)
    excl[rec[1]] = False
    q = dataclasses.replace(p, excluded=excl)
    r = report.build_report(q, cams)
    assert [e["excluded"] for e in r["targets"]] == list(excl)
    assert [t for t, e in enumerate(r["targets"]) if e["covariance"] is not None] == [rec[1]]
    sm = r["summary"]
    assert sm["n_valid_targets"] == 1 and sm["n_reconstructable"] == 1
    assert sm["coverage"] == 1.0 and sm["all_reconstructed"]
    assert sm["mean_rays_per_target"] == len(r["targets"][rec[1]]["observations"])
    # no valid target at all
    r = report.build_report(dataclasses.replace(p, excluded=np.ones(len(p.X), bool)), cams)
    sm = r["summary"]
    assert sm["n_valid_targets"] == 0 and sm["coverage"] == 0.0
    assert sm["mean_rays_per_target"] == 0.0 and not sm["all_reconstructed"]
    # one camera: nothing reconstructed, no figure
    sm = report.build_report(p, cams[:1])["summary"]
    assert sm["n_reconstructable"] == 0 and sm["coverage"] == 0.0
    assert all(sm[k] is None for k in ("worst_sigma_total", "rms_sigma_total", "worst_f1",
                                       "worst_sigma_total_mm", "rms_sigma_total_mm",
                                       "relative_precision"))
    # a spec equal to one target's sigma counts it (sigma <= spec), in mm
    sig = sorted(10.0 * rep["targets"][t]["sigma_total"] for t in rec)
    spec = sig[len(sig) // 2]
    r = report.build_report(dataclasses.replace(p, settings=dataclasses.replace(
        p.settings, sigma_max=spec)), cams, mm_per_unit=10.0)
    assert r["summary"]["n_within_spec"] == sum(1 for v in sig if v <= spec)
    assert r["summary"]["coverage_at_spec"] == pytest.approx(
        sum(1 for v in sig if v <= spec) / len(p.X))
    # a rig's cameras at their own distances keep them; grid cameras have none
    far = [dict(c, distance=2.0 + j) for j, c in enumerate(cams)]
    r = report.build_report(p, far)
    assert [c["distance"] for c in r["cameras"]] == [2.0 + j for j in range(len(cams))]
    assert not any("distance" in c for c in rep["cameras"])
