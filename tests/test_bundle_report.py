"""The bundle criterion through the pipeline: the report's covariances are the free-network ones
of its own cameras, they are larger than the fixed-camera ones, and the report says the datum."""
import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import bundle, planner, report
from parisian_addon.core.settings import PlanSettings

RING = [{"azimuth_deg": float(a), "elevation_deg": float(e)}
        for a, e in zip(np.arange(0, 360, 40), [20, 40, 60] * 3)]


# a tenth camera near the ground: everything it sees, camera 4 (azimuth 160) alone sees as well
LOW = {"azimuth_deg": 180.0, "elevation_deg": 5.0}


@pytest.fixture(scope="module")
def reports():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    md = bm.mesh_data(bm.create_default_object())
    out = {c: planner.plan(md, PlanSettings(method="none", covariance=c, grid_step=10.0), RING)[1]
           for c in ("ml", "bundle")}
    s = PlanSettings(method="none", covariance="bundle", grid_step=10.0, cameras=10, subnet_size=2)
    out["low"] = planner.plan(md, s, RING + [LOW])[1]
    return out


def observations(rep):
    """P (M, 3, 4), X (T, 3), visible (T, M) and sigma (T, M) of a report."""
    P = np.array([c["P"] for c in rep["cameras"]])
    X = np.array([t["position"] for t in rep["targets"]])
    vis = np.zeros((len(X), len(P)), bool)
    sig = np.ones((len(X), len(P)))
    for i, t in enumerate(rep["targets"]):
        for o in t["observations"]:
            vis[i, o["camera"]] = True
            sig[i, o["camera"]] = o["sigma_px"]
    return P, X, vis, sig


def test_bundle_report_states_its_datum_and_matches_the_bundle_of_its_cameras(reports):
    rep = reports["bundle"]
    assert rep["fitness"]["covariance_model"] == "bundle" and rep["fitness"]["datum"] == bundle.DATUM
    P, X, vis, sig = observations(rep)
    assert rep["fitness"]["cameras_left_out"] == []
    Q = bundle.bundle_covariances(P, X, vis, sig)
    got = [i for i, t in enumerate(rep["targets"]) if t["covariance"] is not None]
    assert len(got) > 0.75 * len(X)
    np.testing.assert_allclose(np.array([rep["targets"][i]["covariance"] for i in got]), Q[got],
                               rtol=1e-9, atol=1e-18)


def test_estimating_the_poses_costs_precision(reports):
    ml, ba = reports["ml"]["summary"], reports["bundle"]["summary"]
    # same cameras and observations; the poses unknown as well: every figure is worse
    assert ba["rms_sigma_total_mm"] > 1.05 * ml["rms_sigma_total_mm"]
    assert ba["worst_sigma_total_mm"] > ml["worst_sigma_total_mm"]


def test_a_camera_hinged_on_one_other_leaves_the_adjustment_not_the_network(reports):
    """The ring plus a camera at 5 degrees elevation whose every target is seen by one ring camera
    only (brute force over the report's observations): that camera and its targets can be scaled
    about the ring camera without changing an image point. It is left out, the report says so,
    and the other targets keep their covariances: exactly those of the ring alone, finite for
    every target that two ring cameras see."""
    rep, ring = reports["low"], reports["bundle"]
    _, X, vis, _ = observations(rep)
    low = vis[:, 9]
    assert low.sum() > 20
    partners = np.unique(np.nonzero(vis[low, :9])[1])
    assert len(partners) == 1 and vis[low, :9].sum(axis=1).max() == 1
    assert rep["fitness"]["cameras_left_out"] == [9]
    assert any("left out" in line and rep["cameras"][9]["name"] in line
               for line in report.summary_lines(rep))
    got = np.array([t["covariance"] is not None for t in rep["targets"]])
    assert np.array_equal(got, vis[:, :9].sum(axis=1) >= 2)
    assert got.sum() > 0.75 * len(X)
    Q = np.array([rep["targets"][i]["covariance"] for i in np.nonzero(got)[0]])
    Q_ring = np.array([ring["targets"][i]["covariance"] for i in np.nonzero(got)[0]])
    np.testing.assert_allclose(Q, Q_ring, rtol=1e-9, atol=1e-18)


def test_a_bundle_plan_searches_on_the_fixed_pose_surrogate_and_reports_the_bundle():
    """By default the bundle criterion's plan is searched on the fixed-pose ML criterion with the
    improved engine and the refinement, and reported with the bundle covariances of its own
    cameras; searched directly, the paper's procedure runs without refinement and the notes
    point to the canonical GA. The surrogate's plan is the better one under the bundle
    criterion (measured on many seeds by scripts/bundle_speedup.py; here one small run)."""
    from parisian_addon.core.engines import Islands, ParisianEngine
    bpy.ops.wm.read_factory_settings(use_empty=True)
    md = bm.mesh_data(bm.create_default_object())
    s = PlanSettings(covariance="bundle", grid_step=10.0, population=10, generations=6)
    problem = planner.prepare(md, s)
    assert isinstance(problem.evaluator, bundle.BundleEvaluator)
    assert type(planner.make_engine(problem)) is Islands
    assert planner.search_problem(problem).settings.covariance == "ml"
    _, rep = planner.plan(md, s)
    assert rep["fitness"]["covariance_model"] == "bundle"
    assert rep["fitness"]["search_covariance_model"] == "ml"
    assert "fixed-pose ML criterion" in " ".join(rep["notes"]) and rep["timing"]["refine_s"] > 0
    P, X, vis, sig = observations(rep)
    Q = bundle.bundle_covariances(P, X, vis, sig)
    got = [i for i, t in enumerate(rep["targets"]) if t["covariance"] is not None]
    np.testing.assert_allclose(np.array([rep["targets"][i]["covariance"] for i in got]), Q[got],
                               rtol=1e-9, atol=1e-18)

    direct = PlanSettings(covariance="bundle", bundle_search="direct", grid_step=10.0,
                          population=10, generations=6)
    assert type(planner.make_engine(planner.prepare(md, direct))) is ParisianEngine
    _, rep_direct = planner.plan(md, direct)
    notes = " ".join(rep_direct["notes"])
    assert "paper's procedure was run" in notes and "--method canonical" in notes
    assert "no refinement" in notes and rep_direct["timing"]["refine_s"] == 0.0
    assert rep_direct["fitness"]["search_covariance_model"] == "bundle"
    assert rep["fitness"]["global"] > rep_direct["fitness"]["global"]
