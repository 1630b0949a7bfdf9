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


def test_a_parisian_plan_on_the_bundle_criterion_says_what_ran_and_what_plans_better():
    """The improved variant cannot run on the bundle criterion: the report's notes say that the
    paper's procedure ran, that no refinement ran, and point to the canonical GA."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    md = bm.mesh_data(bm.create_default_object())
    s = PlanSettings(covariance="bundle", grid_step=10.0, population=6, generations=2)
    _, rep = planner.plan(md, s)
    notes = " ".join(rep["notes"])
    assert "paper's procedure was run" in notes and "--method canonical" in notes
    assert "no refinement" in notes
    assert rep["timing"]["refine_s"] == 0.0
