"""The bundle criterion through the pipeline: the report's covariances are the free-network ones
of its own cameras, they are larger than the fixed-camera ones, and the report says the datum."""
import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import bundle, planner
from parisian_addon.core.settings import PlanSettings

RING = [{"azimuth_deg": float(a), "elevation_deg": float(e)}
        for a, e in zip(np.arange(0, 360, 40), [20, 40, 60] * 3)]


@pytest.fixture(scope="module")
def reports():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    md = bm.mesh_data(bm.create_default_object())
    return {c: planner.plan(md, PlanSettings(method="none", covariance=c, grid_step=10.0), RING)[1]
            for c in ("ml", "bundle")}


def test_bundle_report_states_its_datum_and_matches_the_bundle_of_its_cameras(reports):
    rep = reports["bundle"]
    assert rep["fitness"]["covariance_model"] == "bundle" and rep["fitness"]["datum"] == bundle.DATUM
    P = np.array([c["P"] for c in rep["cameras"]])
    X = np.array([t["position"] for t in rep["targets"]])
    vis = np.zeros((len(X), len(P)), bool)
    sig = np.ones((len(X), len(P)))
    for i, t in enumerate(rep["targets"]):
        for o in t["observations"]:
            vis[i, o["camera"]] = True
            sig[i, o["camera"]] = o["sigma_px"]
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
