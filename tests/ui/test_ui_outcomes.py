"""The Blender UI with the ``bpy`` wheel on an organic object (tests/gui/organic.py): a failing
plan's outcome (state, reasons, fixes), the one-click fix, region highlighting, results that
follow a planned camera, camera display size and colours, the plot on failure, the legend's
colours, and the render settings of the panel (size, engine, even lighting, restored)."""
import json
import math
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from parisian_addon.blender import attributes as battr
from parisian_addon.blender import scene as bscene
from parisian_addon.core import feasibility as feas
from parisian_addon.ui import outcome, panel, plot, results, results_panel
from parisian_addon.ui.ops import view

from ui_helpers import props, report_of, result, select_only

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gui"))
import organic  # noqa: E402


def _blob_plan(**kw):
    """The blob, planned with small settings (a few seconds)."""
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    ob = organic.make_blob()
    bpy.context.view_layer.update()
    select_only(ob)
    p = props()
    p.population, p.generations, p.min_targets, p.occluder_mode = 10, 5, 100, 'NONE'
    for k, v in kw.items():
        setattr(p, k, v)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    return ob


def _underside_faces(ob):
    """Faces of the flat underside, from the vertices (independent of the planner): every
    vertex at the floor height."""
    me = ob.data
    z = np.array([v.co.z for v in me.vertices])
    return np.array([np.allclose(z[list(f.vertices)], organic.FLOOR_Z) for f in me.polygons])


def test_failing_plan_says_why_and_the_fix_is_one_click():
    ob = _blob_plan()
    entry = result(ob.name)
    oc = entry.outcome()
    assert oc["state"] == "missed" and not entry.all_captured
    # automatic regions rank after coverage: the status says how many targets the network
    # misses (recounted from the report: valid targets without a covariance)
    rep = report_of(ob.name)
    assert rep["object"]["regions_source"] == "automatic" and oc["regions_automatic"]
    lost = sum(1 for t in rep["targets"] if not t["excluded"] and t["covariance"] is None)
    assert lost > 0 and f"; {lost} target{'s' if lost != 1 else ''} missed: see Results" in \
        outcome.status_line(oc, "finished")
    painted = dict(oc, regions_automatic=False)    # painted regions are told in regions
    assert "not captured" in outcome.status_line(painted, "finished")
    assert all(r["reason"] for r in oc["regions"] if not r["captured"])
    # the underside's targets are excluded as facing below the band: every target on an
    # underside face (found from the vertices) has that reason
    rep = report_of(ob.name)
    under_faces = np.nonzero(_underside_faces(ob))[0]
    on_under = [t for t in rep["targets"] if t["face"] in set(under_faces)]
    assert on_under and all(t["exclusion_reason"] == "below_band" for t in on_under)
    labels = np.zeros(len(ob.data.polygons), int)
    ob.data.attributes[battr.REGION].data.foreach_get("value", labels)
    under = np.bincount(labels[under_faces]).argmax()
    assert "below the allowed elevation band" in oc["regions"][under]["excluded"]
    # nothing a person reads says inf; the fitness line says 1 means failure
    lines = outcome.headline(oc, entry.worst_sigma_mm, entry.rms_sigma_mm, entry.coverage,
                             entry.regions_captured, entry.n_regions)
    assert not any("inf" in s for s in lines)
    assert f"Regions captured {entry.regions_captured}/{entry.n_regions}" in lines
    # the headline: the share of all the object's targets, then why the rest are not
    # (counted here from the report's targets)
    n_all = len(rep["targets"])
    n_recon = sum(1 for t in rep["targets"] if not t["excluded"] and t["covariance"] is not None)
    by = {}
    for t in rep["targets"]:
        if t["excluded"]:
            by[t["exclusion_reason"]] = by.get(t["exclusion_reason"], 0) + 1
    n_ex = sum(by.values())
    assert lines[0].startswith("Reconstructed ") and lines[0].endswith(
        f"of the object's targets ({n_recon} of {n_all})")
    assert abs(float(lines[0].split()[1].rstrip("%")) - 100 * n_recon / n_all) < 0.1
    assert lines[1] == (f"Not reconstructed: {n_ex} excluded before the search ("
                        + ", ".join(f"{v} {feas.REASONS[k]}" for k, v in
                                    sorted(by.items(), key=lambda kv: -kv[1])) + ")")
    assert lines[2] == f"{n_all - n_ex - n_recon} missed by this network"
    s = rep["summary"]
    assert (s["n_targets"], s["n_excluded"], s["n_missed"]) == (n_all, n_ex, n_all - n_ex - n_recon)
    assert s["coverage_all"] == pytest.approx(n_recon / n_all)
    assert s["coverage"] == pytest.approx(n_recon / (n_all - n_ex))     # over the valid ones
    assert "misses a region" in outcome.fitness_text(entry.global_fitness, False, "m")
    fix = next(f for f in oc["fixes"] if f.get("setting") == "elevation_min")
    assert bpy.ops.parisian.apply_fix(setting="elevation_min", value=fix["value"]) == {'FINISHED'}
    assert props().elevation_min == pytest.approx(fix["value"] * math.pi / 180, abs=1e-6)
    # lowered to -30: a face pointing straight down is seen from elevation -30 at incidence
    # 90 - 30 = 60 < 65 degrees, so no target is below the band any more
    assert fix["value"] <= -25
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of(ob.name)
    assert "below_band" not in rep["feasibility"]["excluded_by_reason"]
    assert rep["feasibility"]["regions"][under]["capturable_by_network"]
    assert not any(f.get("setting") == "elevation_min" for f in result(ob.name).outcome()["fixes"])


def test_apply_fix_sets_ints_and_refuses_what_is_not_a_setting():
    p = props()
    assert bpy.ops.parisian.apply_fix(setting="cameras", value=12) == {'FINISHED'}
    assert p.cameras == 12
    assert bpy.ops.parisian.apply_fix(setting="max_incidence", value=75) == {'FINISHED'}
    assert math.degrees(p.max_incidence) == pytest.approx(75, abs=1e-4)
    for bad in ("no_such_setting", "results", "center"):
        with pytest.raises(RuntimeError):
            bpy.ops.parisian.apply_fix(setting=bad, value=1)
    with pytest.raises(RuntimeError, match="outside the range"):
        bpy.ops.parisian.apply_fix(setting="cameras", value=-3)
    assert p.cameras == 12


def test_show_region_selects_and_lights_exactly_its_faces():
    ob = _blob_plan()
    labels = np.zeros(len(ob.data.polygons), int)
    ob.data.attributes[battr.REGION].data.foreach_get("value", labels)
    assert bpy.ops.parisian.select_region(region=2) == {'FINISHED'}
    sel = np.zeros(len(labels), bool)
    ob.data.polygons.foreach_get("select", sel)
    assert np.array_equal(sel, labels == 2) and sel.any()
    attr = ob.data.color_attributes[battr.REGION_HIGHLIGHT]
    assert ob.data.color_attributes.active_color.name == battr.REGION_HIGHLIGHT
    first_corner = [f.loop_start for f in ob.data.polygons]
    rgb = np.array([attr.data[i].color[:3] for i in first_corner])
    assert np.allclose(rgb[labels == 2], battr.region_color(2), atol=1e-6)
    assert np.allclose(rgb[labels != 2], view.HIGHLIGHT_OTHER_RGB, atol=1e-6)
    with pytest.raises(RuntimeError, match="no region 99"):
        bpy.ops.parisian.select_region(region=99)


def test_results_follow_a_planned_camera_and_cameras_are_visible():
    ob = _blob_plan()
    rep = report_of(ob.name)
    cams = bscene.result_cameras(ob.name)
    select_only(cams[4])
    got, reason = results.checked_target(bpy.context)
    assert reason is None and got == ob          # the plan stays the target
    assert bpy.ops.parisian.frame_plan.poll()
    radius = rep["object"]["sphere_radius"]
    theme = bpy.context.preferences.themes[0].collection_color
    for cam in cams:
        sub = cam[battr.SUBNETWORK]
        assert cam.data.display_size == pytest.approx(0.08 * radius, rel=1e-5)
        coll = next(c for c in bpy.data.collections if cam.name in c.objects)
        assert coll.color_tag == f"COLOR_0{sub % 8 + 1}"
        # the camera's colour is the colour Blender's default theme gives that tag
        assert np.allclose(cam.color[:3], theme[sub % 8].color, atol=2e-3)
    # a camera of the user's is not a target: the mesh must be selected
    user = bpy.data.objects.new("UserCam", bpy.data.cameras.new("UserCam"))
    bpy.context.scene.collection.objects.link(user)
    select_only(user)
    assert results.checked_target(bpy.context)[0] is None
    # the segments drawn over a camera are its frame and the lines to its origin
    from parisian_addon.blender import camera_draw
    seg = np.array(camera_draw.camera_segments(cams[0], bpy.context.scene))
    origin = np.array(cams[0].matrix_world.translation)
    corner_dist = np.linalg.norm(seg[3::4] - origin, axis=1)
    assert len(seg) == 16 and np.all(corner_dist > 0.5 * cams[0].data.display_size)


def test_plot_keeps_failed_generations_off_the_log_curve():
    hist = [[5.0, 1.0], [50.0, 1.0], [500.0, 2e4], [600.0, 1.0], [700.0, 3e4]]
    lo, hi, failed = plot.plot_range(hist)
    assert (lo, hi, failed) == (pytest.approx(5.0), pytest.approx(3e4), 3)
    img = plot.plot_pixels(hist)
    w = plot.PLOT_SIZE[0]
    xs = 6 + np.arange(5) / 4 * (w - 13)
    red = np.all(np.isclose(img[0:5, :, :3], plot.FAILED_RGB), axis=2).any(axis=0)
    for x, bad in zip(xs, (1, 1, 0, 1, 0)):
        assert red[int(round(x))] == bool(bad)
    # a run that never captures every region: only the best-local curve is plotted
    lo, hi, failed = plot.plot_range([[2.0, 1.0], [4.0, 1.0]])
    assert (lo, hi, failed) == (pytest.approx(2.0), pytest.approx(4.0), 2)


def test_legend_swatches_are_viridis_on_a_log_scale():
    from matplotlib import cm
    vals = panel.legend_values(0.05, 5.0)
    ratios = np.array(vals[1:]) / np.array(vals[:-1])
    assert vals[0] == pytest.approx(0.05) and vals[-1] == pytest.approx(5.0)
    assert np.allclose(ratios, 100 ** (1 / 9))
    srgb = plot.linear_to_srgb(panel.legend_rgb(0.05, 5.0))
    # the mesh's scale is viridis from best (small) to worst: matplotlib's own colour map
    for k in (0, len(vals) // 2, len(vals) - 1):
        t = k / (len(vals) - 1)
        assert np.allclose(srgb[k], cm.viridis(t)[:3], atol=0.04)


def _render_plan():
    ob = _blob_plan(cameras=2, subnet_size=1, regions=1, resolution_x=40, resolution_y=20)
    p = props()
    p.render_samples, p.render_percentage, p.render_engine = 1, 50, 'BLENDER_WORKBENCH'
    return ob


def test_render_settings_of_the_panel_and_everything_restored(tmp_path):
    _render_plan()
    scene = bpy.context.scene
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    scene.collection.objects.link(sun)
    world = scene.world
    before = (scene.render.engine, scene.render.resolution_x, scene.render.resolution_y, scene.camera)
    props().render_even_light = True
    # one image per tick: while rendering the world is the uniform one and the sun is off
    assert bpy.ops.parisian.render_plan(directory=str(tmp_path), mode='TIMER') == {'FINISHED'}
    from parisian_addon.ui.jobs import scheduler
    scheduler.tick()
    bg = next(n for n in scene.world.node_tree.nodes if n.type == 'BACKGROUND')
    assert scene.world is not world and sun.hide_render
    assert tuple(bg.inputs["Color"].default_value)[:3] == (1.0, 1.0, 1.0)
    while scheduler.is_running("render"):
        scheduler.tick()
    assert scene.world is world and not sun.hide_render
    assert (scene.render.engine, scene.render.resolution_x, scene.render.resolution_y,
            scene.camera) == before
    data = json.load(open(tmp_path / "cameras.json"))
    assert data["engine"] == "BLENDER_WORKBENCH" and len(data["images"]) == 2
    img = bpy.data.images.load(str(tmp_path / data["images"][0]["file"]))
    assert tuple(img.size) == (20, 10)               # 50 % of 40 x 20
    assert data["images"][0]["K"][0][2] == pytest.approx(10.0)   # principal point at the centre


def test_swatch_icons_show_the_viewport_colour_of_a_linear_colour():
    from mathutils import Color
    rgb = (0.2, 0.05, 0.7)
    want = Color(rgb).from_scene_linear_to_srgb()     # Blender's own display transform
    assert np.allclose(plot.linear_to_srgb(rgb), want, atol=2e-3)
    icon = plot.swatch_icon(rgb)
    pv = next(p for p in plot._previews().values() if p.icon_id == icon)
    for kind in ("icon", "image"):
        assert tuple(getattr(pv, f"{kind}_size")) == plot.SWATCH_SIZE
        px = np.array(getattr(pv, f"{kind}_pixels_float")[:]).reshape(-1, 4)
        assert np.allclose(px[:, :3], want, atol=2e-3)


def test_few_targets_are_flagged_and_the_radius_in_use_is_shown():
    # the start-up cube with one target per face: 6 targets, a plan that looks like a success
    cube = bpy.data.objects["Cube"]
    select_only(cube)
    p = props()
    p.population, p.generations, p.min_targets, p.occluder_mode = 10, 3, 1, 'NONE'
    p.regions = 2
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    oc = result("Cube").outcome()
    assert oc["n_targets"] == 6 and oc["few_targets"]
    # the greyed automatic radius shows the radius the plan used, in the scene's unit
    r = report_of("Cube")["object"]["sphere_radius"]
    assert panel._radius_in_use(bpy.context, p) == f"Radius in use: {r:.3g} m"
    assert r > 3.0        # not the fixed radius' default


def test_fix_labels_give_degrees_for_angle_settings():
    p = props()
    assert results_panel._fix_label(p, {"setting": "elevation_min", "value": -30.0}) == \
        "Set elevation min = -30\u00b0"
    assert results_panel._fix_label(p, {"setting": "cameras", "value": 12}) == "Set cameras = 12"
