"""The Blender UI with the ``bpy`` wheel: the precision spec (a length in the scene's unit), the
Auto camera count and the trade-off networks a plan keeps (Use This Network)."""
import math

import bpy
import pytest

from parisian_addon.blender import scene as bscene
from parisian_addon.ui import outcome as uoutcome
from parisian_addon.ui import props as uprops

from ui_helpers import OBJ, default_object, fast, props, report_of, result


@pytest.mark.parametrize("scale", [1.0, 0.001, 0.01])
def test_the_spec_is_a_length_in_the_scene_unit_and_the_headline_leads_with_it(scale):
    default_object()
    fast(cameras=6, grid_step=math.radians(15.0), exact_time_limit_s=10.0)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    plain = report_of(OBJ)
    # the median sigma, in scene units: the spec that splits the targets at any unit scale
    spec_scene = sorted(t["sigma_total"] for t in plain["targets"]
                        if t["covariance"] is not None)[len(plain["targets"]) // 2]
    bpy.context.scene.unit_settings.scale_length = scale
    try:
        spec_mm = spec_scene * 1000.0 * scale          # the same length in millimetres
        props().sigma_max = spec_scene
        assert uprops.plan_settings(props()).sigma_max == pytest.approx(spec_mm, rel=1e-5)
        assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
        r, rep = result(OBJ), report_of(OBJ)
        assert rep["summary"]["sigma_max_mm"] == pytest.approx(spec_mm, rel=1e-5)
        mm = rep["summary"]["mm_per_unit"]
        within = sum(1 for t in rep["targets"] if t["covariance"] is not None and not
                     t["excluded"] and t["sigma_total"] * mm <= rep["summary"]["sigma_max_mm"])
        assert r.coverage_at_spec == pytest.approx(within / rep["summary"]["n_valid_targets"])
        assert 0 < within < rep["summary"]["n_valid_targets"]
        lines = uoutcome.headline(r.outcome(), r.worst_sigma_mm, r.rms_sigma_mm, r.coverage,
                                  r.regions_captured, r.n_regions)
        assert lines[0].startswith("Within spec") and f"{within}/" in lines[0]
        # the report's settings round-trip into the properties in the scene's unit
        props().sigma_max = 0.0
        uprops.apply_settings(props(), rep["settings"])
        assert props().sigma_max == pytest.approx(spec_scene, rel=1e-5)
    finally:
        bpy.context.scene.unit_settings.scale_length = 1.0


def test_auto_cameras_plans_the_proven_count():
    default_object()
    fast(cameras_auto=True, cameras=9, grid_step=math.radians(15.0), exact_time_limit_s=10.0)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep, r = report_of(OBJ), result(OBJ)
    least = rep["summary"]["cameras_lower_bound"]
    assert least is not None and least <= r.n_cameras
    assert r.n_cameras % props().subnet_size == 0 and r.n_cameras - least < props().subnet_size
    assert rep["summary"]["n_reconstructable"] == rep["summary"]["n_valid_targets"]


def test_use_this_network_makes_a_trade_off_network_the_plan():
    default_object()
    fast(cameras=6, grid_step=math.radians(15.0), exact_time_limit_s=10.0)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rows = report_of(OBJ)["pareto"]
    assert len(rows) >= 2
    pick = next(i for i, r in enumerate(rows) if not r["kept"])
    assert bpy.ops.parisian.apply_pareto(object_name=OBJ, index=pick) == {'FINISHED'}
    rep = report_of(OBJ)
    got = sorted((round(c["azimuth_deg"], 6), round(c["elevation_deg"], 6)) for c in rep["cameras"])
    want = sorted((round(c["azimuth_deg"] % 360, 6), round(c["elevation_deg"], 6))
                  for c in rows[pick]["cameras"])
    assert got == want
    assert rep["summary"]["n_reconstructable"] == rows[pick]["reconstructed"]
    assert [r["kept"] for r in rep["pareto"]] == [i == pick for i in range(len(rows))]
    assert len(bscene.result_cameras(OBJ)) == len(rows[pick]["cameras"])
    with pytest.raises(RuntimeError, match="no trade-off network"):
        bpy.ops.parisian.apply_pareto(object_name=OBJ, index=len(rows))
