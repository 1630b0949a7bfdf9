"""The real-GUI test on an organic object (tests/gui/organic.py): run inside Blender 4.3 with its
GUI under Xvfb, after tests/gui/gui_test.py (``scripts/run_gui_test.sh`` runs both).

    xvfb-run -a -s "-screen 0 1600x900x24" blender --enable-event-simulate scan.blend \
        --python tests/gui/gui_scan_test.py -- EXTENSION.zip OUT_DIR

The whole flow a user goes through on a scan: Tag Regions; Plan Cameras (clicked: the sidebar's
highlighted button) ends with a plan that misses regions; the panel says so (alert lines on the
screenshot, none before), lists the regions with their reasons and the suggested fixes; the fix
"lower the elevation limit" is clicked (the highlighted button below Plan Cameras) and sets the
setting; the re-plan no longer excludes the underside; the planned cameras are drawn in their
subnetwork's colour inside the framed view; selecting a planned camera keeps its plan in the
Results; the precision legend's swatches are on the screen in the colours of the mesh's scale and
its range is the report's; Render Images with even lighting (the scene's light off, restored);
COLMAP and NeRF exports; the offered fixes applied in turn (at most three) until every region is
captured or the panel says why one cannot be from this rig.  The object is real-sized (0.25 m):
the camera outlines drawn are measured on the screen against the object (and the old drawing,
at display size 1, fails that check), the framing against the free part of the view, and every
line of text the sidebar wraps is read back off the screen whole (lines wrapped for a wider
sidebar, which Blender cuts, are not).
The captured count ("Regions captured k/R") and the legend's range ("5.87 µm (best)", "15.4 µm (worst)": one unit) are
read off the screenshots' pixels with Blender's own font (tests/gui/screen_text.py) and compared
with the report; controls show the reading follows the pixels (the panel made to show another
count, the legend drawn 10x larger: read as such, rejected).  Screenshots ``scan_*.png`` and
``verdict_scan.json`` in OUT_DIR.
"""
import json
import math
import os
import sys

import bpy
import numpy as np
from mathutils import Vector

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import screen_text  # noqa: E402
from gui_helpers import (Record, addon_module, click, region, view3d, wait_until,  # noqa: E402
                         win)
from gui_screen import (MATCH, alert_lines, colour_pixels, find_anywhere,  # noqa: E402
                        find_on_screen, free_view, grab, highlighted_buttons, legend_matches,
                        match_lines, measure_outlines, outlines_ok, projected_extent,
                        read_count, read_legend, redraw_sidebar, scroll_sidebar, scroll_top,
                        span, ui_context)

argv = sys.argv[sys.argv.index("--") + 1:]
ZIP, OUT = argv[0], argv[1]
OBJECT = "Scan"
TAB = "Camera Planner"
REC = Record("gui_scan", OUT, "verdict_scan.json")
log, check, screenshot = REC.log, REC.check, REC.screenshot
timing = REC.timing




def read_back_sidebar(render, panel_mod, pages=10, shot=None):
    """Every line the sidebar's panels wrapped at their last redraw, looked for on the screen
    from the top of the sidebar down (a generator): ``(lines, {line: best NCC})``."""
    yield from scroll_top()
    yield from redraw_sidebar()
    lines = list(dict.fromkeys(panel_mod.DRAWN_LINES))
    best = {}
    ui = region(view3d(), 'UI')
    red = [int(round(255 * v)) for v in addon_module("ui.plot").FAILED_RGB]
    best_red = 0
    for page in range(pages):
        img = grab()
        match_lines(img, render, lines, best)
        best_red = max(best_red, colour_pixels(img, ui, red, 10))    # the plot's failure marks
        timing.setdefault("plot_red_px", {})[shot] = best_red
        if shot and page < 3:
            screenshot(f"{shot}_{page}.png")
        if all(v >= MATCH for v in best.values()):
            break
        yield from scroll_sidebar(10)
    yield from scroll_top()
    return lines, best


def report_of(props):
    entry = next(r for r in props.results if r.object_name == OBJECT and r.kind == "PLAN")
    return entry, json.loads(bpy.data.texts[entry.text_name].as_string())


def replan(scheduler, props):
    """Plan Cameras as the sidebar starts it, waited for; returns (results entry, report)."""
    with ui_context():
        bpy.ops.parisian.plan_cameras('INVOKE_DEFAULT')
    run = scheduler.active()
    yield from wait_until(lambda: run is None or not run.running, 120.0)
    yield 1.0
    return report_of(props)


def script():
    yield 0.5
    w = win()
    with bpy.context.temp_override(window=w):
        res = bpy.ops.extensions.package_install_files(filepath=ZIP, repo="user_default",
                                                       enable_on_install=True)
    if not check("extension installed", res == {'FINISHED'}
                 and hasattr(bpy.types.Scene, "parisian_planner"), res):
        return
    bpy.context.preferences.system.viewport_aa = 'OFF'
    # Blender's own font at the UI's text size, to read the screenshots with
    render = screen_text.blf_renderer(screen_text.ui_text_size(bpy.context.preferences))

    def count_on_screen(img):
        return read_count(img, render)
    area = view3d()
    area.spaces.active.show_region_ui = True
    yield 1.0
    region(area, 'UI').active_panel_category = TAB
    area.tag_redraw()
    yield 0.8
    scheduler, outcome, plot, panel, attributes = (addon_module(m) for m in (
        "ui.jobs.scheduler", "ui.outcome", "ui.plot", "ui.panel", "blender.attributes"))
    scene = bpy.context.scene
    props = scene.parisian_planner
    props.population, props.generations, props.min_targets = 20, 100, 300
    obj = bpy.data.objects[OBJECT]
    light = next(o for o in scene.objects if o.type == 'LIGHT')

    # --- tag the regions
    with ui_context():
        bpy.ops.parisian.tag_regions('INVOKE_DEFAULT')
    tag = scheduler.active("tag")
    check("Tag Regions runs as a timer job (the visibility database a slice at a time)",
          tag is not None and tag.running, tag and tag.status)
    yield from wait_until(lambda: tag is None or not tag.running, 60.0)
    check("Tag Regions finished and says what a greedy network captures",
          tag is not None and tag.status == "FINISHED" and "captures" in tag.message,
          tag and tag.message)
    timing["tag_regions"] = {"message": tag and tag.message,
                             "wall_s": tag and (tag.t_end or 0) - tag.t_start}
    labels = np.zeros(len(obj.data.polygons), int)
    obj.data.attributes["parisian_region"].data.foreach_get("value", labels)
    check("Tag Regions: every face in one of R regions",
          set(np.unique(labels)) == set(range(props.regions)), np.bincount(labels).tolist())
    yield 0.5
    img = grab()
    alerts_before = alert_lines(img)
    screenshot("scan_1_tagged.png")

    # --- plan (clicked): misses regions
    buttons = highlighted_buttons(img)
    if not check("Plan Cameras button found (highlighted)", buttons, buttons):
        return
    r3d = view3d().spaces.active.region_3d
    distance_before = r3d.view_distance
    yield from click(*buttons[0][:2])
    ok = yield from wait_until(lambda: scheduler.active() is not None, 3.0)
    run = scheduler.active()
    check("Plan Cameras started by a click", ok and run is not None)
    # the live preview stays in view: once the sphere is known the view is fitted to it
    yield from wait_until(lambda: run is None or not run.running or run.generation >= 1, 60.0)
    running = run is not None and run.running
    if check("the preview seen while the run goes on", running, run and run.generation):
        from bpy_extras.view3d_utils import location_3d_to_region_2d
        sph = run.pipeline.problem.sphere
        wr = region(view3d(), 'WINDOW')
        top = Vector(sph.center) + Vector((0.0, 0.0, sph.radius))
        r3d.update()   # the view matrices follow the framing at the next redraw: now
        p = location_3d_to_region_2d(wr, r3d, top)
        check("during the run the view is fitted to the viewing sphere (the preview in view)",
              r3d.view_distance > 2 * distance_before and p is not None and 0 <= p.y <= wr.height,
              f"distance {distance_before:.3g} -> {r3d.view_distance:.3g}, sphere top at {p}")
        yield 0.3
        screenshot("scan_2a_running.png")
    lines = addon_module("blender.draw")._LINES or []
    preview_size = (float(np.median([span(c) for _, pts in lines
                                     for c in pts.reshape(-1, 16, 3)])) if lines else None)
    yield from wait_until(lambda: run is None or not run.running, 120.0)
    yield 1.0
    entry, rep = report_of(props)
    oc = entry.outcome()
    last = scheduler.last("plan")
    check("the failing plan ends with a warning, not a success",
          oc["state"] == "missed" and outcome.status_line(oc, last.message).endswith(
              f"{outcome.missed_targets(oc)} targets missed: see Results")
          and outcome.missed_targets(oc) > 1,
          outcome.status_line(oc, last.message))
    missed = [r for r in oc["regions"] if r["n_targets"] and not r["captured"]]
    check("every missed region has a reason",
          missed and all(r["reason"] for r in missed), [(r["index"], r["reason"]) for r in missed])
    check("the underside's exclusion is explained",
          any("below the allowed elevation band" in r["excluded"] for r in oc["regions"]),
          [r["excluded"] for r in oc["regions"]])
    img = grab()
    screenshot("scan_2_failed.png")
    n_alert = alert_lines(img)
    check("the screenshot shows the warning (alert lines in the sidebar, none before)",
          alerts_before == 0 and n_alert >= 1, f"before {alerts_before}, after {n_alert}")
    shown, detail, _, scrolled = yield from find_on_screen(count_on_screen)
    want = (rep["summary"]["regions_captured"], rep["object"]["n_regions"])
    check("the screenshot shows the report's captured count (read off the pixels)",
          shown == want == (sum(r["captured"] for r in rep["regions"]), len(rep["regions"])),
          f"{detail}; report {want[0]}/{want[1]}")
    if scrolled:
        yield from scroll_sidebar(scrolled + 10, down=False)
    check("no 'inf' in the numbers a person reads",
          not any("inf" in s for s in outcome.headline(oc, entry.worst_sigma_mm, entry.rms_sigma_mm,
                                                       entry.coverage, entry.regions_captured,
                                                       entry.n_regions)))
    # --- cameras visible: coloured, inside the framed view
    from bpy_extras.view3d_utils import location_3d_to_region_2d
    wr = region(view3d(), 'WINDOW')
    r3d = view3d().spaces.active.region_3d
    cams = [o for o in scene.objects if o.type == 'CAMERA' and o.get("parisian_subnetwork") is not None]
    pts = [location_3d_to_region_2d(wr, r3d, c.matrix_world.translation) for c in cams]
    inside = [p is not None and 0 <= p.x <= wr.width and 0 <= p.y <= wr.height for p in pts]
    check("after the plan the view frames every planned camera", cams and all(inside),
          f"{sum(inside)}/{len(cams)} inside, distance {r3d.view_distance:.3g}")
    theme = bpy.context.preferences.themes[0].collection_color
    red = [int(round(255 * v)) for v in theme[0].color]
    n_red = colour_pixels(img, wr, red, 12)
    check("the cameras are drawn in their collection's colour (subnetwork 0)", n_red > 30,
          f"{n_red} pixels of {red}")
    check("camera display size scaled to the sphere",
          all(abs(c.data.display_size - 0.08 * rep["object"]["sphere_radius"]) < 1e-4 for c in cams),
          f"{cams[0].data.display_size:.3g} for radius {rep['object']['sphere_radius']:.3g}")
    # --- what is drawn: each camera's outline on the screen against the object's extent
    camera_draw = addon_module("blender.camera_draw")
    view_mod = addon_module("ui.ops.view")
    plan_coll = next(c for c in bpy.data.collections if c.get("parisian_plan_for") == OBJECT)
    m, shot = yield from measure_outlines(cams, obj, plan_coll, camera_draw)
    screenshot("scan_2b_outlines.png")
    timing["outlines"] = {"drawn": m}
    check("the drawn camera outlines are small beside the 0.25 m object and as large as their "
          "display size (measured on the screen)", outlines_ok(m),
          f"{m['components']} outlines, median {m['drawn_median_px']:.0f} px (expected "
          f"{m['expected_median_px']:.0f}), largest {m['drawn_max_px']} px; object "
          f"{m['object_px']:.0f} px")
    # control: the drawing before issue 26 (view_frame's corners as they come, display size 1)
    # is measured as such and fails the check
    real_scale = camera_draw.display_scale
    camera_draw.display_scale = lambda ob: 1.0
    old_m, _ = yield from measure_outlines(cams, obj, plan_coll, camera_draw)
    screenshot("scan_control_outlines_unscaled.png")
    camera_draw.display_scale = real_scale
    region(view3d(), 'WINDOW').tag_redraw()     # the later screenshots show the real drawing
    yield 0.8
    timing["outlines"]["control_unscaled"] = old_m
    check("control: outlines drawn at display size 1 (the old drawing) are measured larger than "
          "the object and fail the check", not outlines_ok(old_m)
          and old_m["drawn_max_px"] > old_m["object_px"],
          f"largest {old_m['drawn_max_px']} px, {old_m['components']} components; object "
          f"{old_m['object_px']:.0f} px")
    built_size = float(np.median([span(camera_draw.camera_segments(c, scene)) for c in cams]))
    check("the outlines keep their size when the run ends (the preview's = the built cameras')",
          preview_size is not None and abs(preview_size - built_size) < 0.01 * built_size,
          f"preview {preview_size} vs built {built_size:.4g} (scene units, median per camera)")
    # --- framing: the plan fills the part of the view the sidebar leaves free
    wr, free_w = free_view(view_mod)
    r3d.update()
    ext = projected_extent(wr, r3d, view_mod.plan_points(obj))
    fill = max(ext[0] / free_w, ext[1] / wr.height) if ext else 0.0
    timing["framing"] = {"fill": fill, "free_px": [free_w, wr.height],
                         "plan_px": list(ext[:2]) if ext else None}
    check("after the plan the plan fills the free part of the view (framed)",
          ext is not None and fill > 0.8 and ext[2] >= -2 and ext[3] <= free_w + 2
          and ext[4] >= -2 and ext[5] <= wr.height + 2,
          f"plan {ext and [round(v) for v in ext]} px in {free_w}x{wr.height}: fill {fill:.2f}")

    # --- the Results panel: the headline, then the buttons, seen together without scrolling
    panel_mod = addon_module("ui.panel")
    # the panel's first line and its buttons on one screen: seen without scrolling the panel
    head = f"Plan: {props.method}, {len(cams)} cameras"
    together, scrolled, seen = False, 0, {}
    while not together and scrolled <= 40:
        seen = find_anywhere(grab(), render, [head, "Frame Plan"])
        together = min(seen.values()) >= 0.95
        if not together:
            yield from scroll_sidebar(4)
            scrolled += 4
    screenshot("scan_2c_results.png")
    check("the Results panel's first line, its headline and its buttons fit on one screen",
          together, f"{seen}, scrolled {scrolled}")
    yield from scroll_sidebar(scrolled + 10, down=False)
    # --- every line of text the sidebar wraps, read back off the screen: drawn whole
    sections = ("show_region_list", "show_plot", "show_details", "show_other_fixes",
                "show_precision", "show_subnetworks")
    for name in sections:
        setattr(props, name, True)
    lines, best = yield from read_back_sidebar(render, panel_mod, shot="scan_2d_sections_open")
    want = outcome.status_line(oc, last.message)
    check("the Run panel's outcome line says what the Results panel says (the regions were "
          "tagged automatically: targets missed)", want in " ".join(lines), want)
    bad = {t: round(v, 3) for t, v in best.items() if v < MATCH}
    ui = region(view3d(), 'UI')
    timing["text"] = {"lines": len(lines), "sidebar_width_px": ui.width,
                      "worst_match": min(best.values(), default=None), "not_found": bad,
                      "worst_lines": sorted(best.items(), key=lambda kv: kv[1])[:3]}
    hist = entry.history()
    n_miss = sum(1 for h in hist if len(h) > 2 and h[2])
    red_px = timing["plot_red_px"]["scan_2d_sections_open"]
    check("the plot marks the generations whose best network misses a region (red on the "
          "screen) and says so", n_miss > 0 and red_px >= 100
          and any(t.startswith("red: ") for t in lines),
          f"{n_miss} of {len(hist)} generations miss a region; {red_px} red pixels")
    check("every line the sidebar wraps is on the screen whole (wrapped at words to the "
          "sidebar's width, never cut)", lines and not bad,
          f"{len(lines)} lines at {ui.width} px, worst match "
          f"{min(best.values(), default=0):.3f}; not found: {list(bad.items())[:4]}")
    # control: wrapped to three times the width, the lines are cut by Blender ("...") and the
    # read-back does not find them whole
    real_width = panel_mod.label_width
    panel_mod.label_width = lambda *a, **k: 3 * real_width(*a, **k)
    lines_c, best_c = yield from read_back_sidebar(render, panel_mod, pages=1,
                                                   shot="scan_control_text_too_wide")
    panel_mod.label_width = real_width
    # the first page shows the Tag Regions note and the Run panel's outcome: long lines
    top = [t for t in lines_c if t.startswith(("tagged '", "finished "))]
    cut = [t for t in top if best_c.get(t, -1.0) < MATCH]
    check("control: lines wrapped for a 3x wider sidebar are cut on the screen and not found "
          "whole", top and cut == top, f"{len(cut)} of {len(top)} not found: {cut[:2]}")
    for name in sections:
        setattr(props, name, False)
    yield from redraw_sidebar()

    # --- the one-click fix (the highlighted button below Plan Cameras)
    fix = next((f for f in oc["fixes"] if f.get("setting") == "elevation_min"), None)
    check("an elevation fix is suggested", fix is not None, oc["fixes"])
    def fix_buttons(shot):    # the highlighted buttons one row high (not Plan Cameras)
        return [b for b in highlighted_buttons(shot) if b[2] <= 26]
    found, scrolled = fix_buttons(img), 0
    while not found and scrolled < 30:
        yield from scroll_sidebar(5)
        scrolled += 5
        found = fix_buttons(grab())
    first_fix = next(f for f in oc["fixes"] if f.get("setting"))
    if check("fix button found on the screen", found, f"{found}, scrolled {scrolled}"):
        yield from click(*found[0][:2])
        yield 0.5
    got = getattr(props, first_fix["setting"])
    want = (math.radians(first_fix["value"]) if first_fix["setting"] in
            ("elevation_min", "elevation_max", "max_incidence") else first_fix["value"])
    check("one click applied the first fix", abs(got - want) < 1e-5,
          f"{first_fix['text']}: {first_fix['setting']} = {got} (wanted {want})")
    screenshot("scan_3_fixed.png")
    yield from scroll_sidebar(scrolled + 10, down=False)
    if fix is not None and abs(props.elevation_min - math.radians(fix["value"])) > 1e-5:
        props.elevation_min = math.radians(fix["value"])

    # --- re-plan with the fix
    entry, rep = yield from replan(scheduler, props)
    oc2 = entry.outcome()
    check("the regions Tag Regions made for the old band are tagged again for the new one",
          any("tagged automatically for elevation min" in n for n in rep.get("notes", [])),
          rep.get("notes"))
    check("after the fix no target is excluded below the band",
          "below_band" not in rep["feasibility"]["excluded_by_reason"],
          rep["feasibility"]["excluded_by_reason"])
    check("the captured count stored is the report's",
          entry.regions_captured == rep["summary"]["regions_captured"]
          and entry.n_regions == rep["object"]["n_regions"],
          f"{entry.regions_captured}/{entry.n_regions}, state {oc2['state']}")
    shown, detail, img, scrolled = yield from find_on_screen(count_on_screen)
    want = (rep["summary"]["regions_captured"], rep["object"]["n_regions"])
    check("after the fix the screenshot shows the report's captured count (read off the pixels)",
          shown == want, f"{detail}; report {want[0]}/{want[1]}")
    screenshot("scan_3b_replanned.png")
    # the reader follows the pixels: the panel made to show another count is read as that
    # count, which the comparison with the report rejects (then put back)
    k = entry.regions_captured
    entry.regions_captured = k + 1 if k < entry.n_regions else k - 1
    yield from redraw_sidebar()
    screenshot("scan_control_count.png")
    other, detail = read_count(grab(), render)
    check("control: the panel showing another count is read as that count (not the report's)",
          other == (entry.regions_captured, entry.n_regions) and other != want,
          f"panel set to {entry.regions_captured}/{entry.n_regions}: {detail}")
    entry.regions_captured = k
    yield from redraw_sidebar()
    back, detail = read_count(grab(), render)
    check("control: put back, the report's count is read again", back == want, detail)
    if scrolled:
        yield from scroll_sidebar(scrolled + 10, down=False)
    timing["captured"] = {"first": f"{sum(r['captured'] for r in oc['regions'])}/{len(oc['regions'])}",
                          "after_fix": f"{entry.regions_captured}/{entry.n_regions}"}

    # --- the precision legend: swatches on screen, range = the report's
    with ui_context():
        bpy.ops.parisian.show_colors('INVOKE_DEFAULT', mode='PRECISION')
    props.show_precision = True          # the Precision section opened
    yield from scroll_sidebar(40)
    img = grab()
    screenshot("scan_4_legend.png")
    sig = [t["sigma_total"] * rep["summary"]["mm_per_unit"] for t in rep["targets"]
           if t.get("sigma_total") is not None]
    rng = list(obj.get("parisian_sigma_range_mm", []))
    check("the legend's range is the reconstructed targets' sigma range (mm)",
          len(rng) == 2 and abs(rng[0] - min(sig)) < 1e-6 * max(sig)
          and abs(rng[1] - max(sig)) < 1e-6 * max(sig), f"{rng} vs {min(sig)}, {max(sig)}")
    ui = region(view3d(), 'UI')
    srgb = plot.linear_to_srgb(panel.legend_rgb(rng[0], rng[1]))
    counts = [colour_pixels(img, ui, [int(round(255 * v)) for v in c], 6) for c in srgb]
    check("the legend's swatches are on the screen in the scale's colours (best to worst)",
          min(counts[0], counts[-1]) >= 30, counts)
    shown, detail = read_legend(img, render)
    check("the screenshot's legend shows the report's sigma range (read off the pixels)",
          legend_matches(shown, min(sig), max(sig)),
          f"{detail}; report {min(sig):.6g} .. {max(sig):.6g} mm")
    # control: the range drawn ten times larger is read as such and rejected
    obj[attributes.SIGMA_RANGE] = [10 * rng[0], 10 * rng[1]]
    yield from redraw_sidebar()
    screenshot("scan_control_legend.png")
    other, detail = read_legend(grab(), render)
    check("control: a legend drawn 10x larger is read as such (not the report's range)",
          legend_matches(other, 10 * min(sig), 10 * max(sig))
          and not legend_matches(other, min(sig), max(sig)), detail)
    obj[attributes.SIGMA_RANGE] = rng
    yield from redraw_sidebar()
    back, detail = read_legend(grab(), render)
    check("control: put back, the report's range is read again",
          legend_matches(back, min(sig), max(sig)), detail)

    # --- a planned camera selected: the results stay those of the plan
    for o in scene.objects:
        o.select_set(False)
    cam = next(o for o in scene.objects if o.type == 'CAMERA' and o.get("parisian_subnetwork") is not None)
    cam.select_set(True)
    bpy.context.view_layer.objects.active = cam
    yield 0.6
    results = addon_module("ui.results")
    with ui_context():
        target, reason = results.checked_target(bpy.context)
    check("a planned camera selected keeps its plan as the target", target == obj and not reason,
          f"{target} {reason}")
    screenshot("scan_5_camera_selected.png")
    obj.select_set(True)
    cam.select_set(False)
    bpy.context.view_layer.objects.active = obj

    # --- render with even lighting, then the exports
    props.render_percentage, props.render_samples, props.render_engine = 5, 1, 'CYCLES'
    props.render_even_light = True
    folder = "/tmp/parisian_gui_scan_renders"
    world_before = scene.world
    with ui_context():
        bpy.ops.parisian.render_plan('INVOKE_DEFAULT', directory=folder)
    job = scheduler.active()
    lights_off = []
    while job is not None and job.running:
        lights_off.append(light.hide_render)
        yield 0.05
    data = json.load(open(os.path.join(folder, "cameras.json")))
    check("Render Images: one image per camera at 5 % size",
          len(data["images"]) == len(rep["cameras"])
          and data["images"][0]["width"] == round(rep["settings"]["resolution"][0] * 0.05),
          f"{len(data['images'])} images, {data['images'][0]['width']}x{data['images'][0]['height']}")
    check("even lighting: the scene's light off while rendering, back on and the world back after",
          any(lights_off) and not light.hide_render and scene.world == world_before,
          f"light off during {sum(lights_off)}/{len(lights_off)} polls")
    im = bpy.data.images.load(os.path.join(folder, data["images"][0]["file"]))
    px = np.array(im.pixels[:]).reshape(-1, 4)
    on = px[px[:, 3] > 0.5, :3]
    dark = float((on.mean(axis=1) < 0.1).mean()) if len(on) else 1.0
    check("even lighting: almost no black-shadow pixels on the object", len(on) and dark < 0.05,
          f"{len(on)} object pixels, {100 * dark:.1f}% darker than 0.1")
    with ui_context():
        a = bpy.ops.parisian.export_colmap(directory="/tmp/parisian_gui_scan_colmap")
        b = bpy.ops.parisian.export_nerf(filepath="/tmp/parisian_gui_scan_nerf/transforms.json")
    check("COLMAP and NeRF exports", a == b == {'FINISHED'}
          and os.path.isfile("/tmp/parisian_gui_scan_colmap/images.txt")
          and os.path.isfile("/tmp/parisian_gui_scan_nerf/transforms.json"))
    yield 0.5
    screenshot("scan_6_rendered.png")

    # --- the offered fixes in turn (the primary one, highlighted): at most three in all reach
    # every region captured or "cannot be captured from this rig: <reason>"
    steps = [first_fix["text"]]
    while oc2["state"] != "ok" and not oc2.get("cannot") and len(steps) < 3:
        primary = next((f for f in oc2["fixes"] if f.get("primary")), None)
        if not check(f"step {len(steps) + 1}: a primary fix is offered", primary is not None,
                     oc2["fixes"]):
            break
        yield from scroll_sidebar(60, down=False)
        found, scrolled = fix_buttons(grab()), 0
        while not found and scrolled < 40:
            yield from scroll_sidebar(5)
            scrolled += 5
            found = fix_buttons(grab())
        if not check("the primary fix's button found on the screen", found, found):
            break
        yield from click(*found[0][:2])
        yield 0.5
        yield from scroll_sidebar(scrolled + 10, down=False)
        steps.append(primary["text"])
        entry, rep = yield from replan(scheduler, props)
        oc2 = entry.outcome()
    timing["captured"]["fix_steps"] = steps
    check("the offered fixes, applied in turn, end in every region captured or a clear "
          "'cannot be captured from this rig' within three steps",
          oc2["state"] == "ok" or bool(oc2.get("cannot")),
          f"{len(steps)} steps {steps}: {oc2['state']} {oc2.get('cannot')}")
    shown, detail, _, scrolled = yield from find_on_screen(count_on_screen)
    want = (rep["summary"]["regions_captured"], rep["object"]["n_regions"])
    check("at the end the screenshot shows the report's captured count (read off the pixels)",
          shown == want, f"{detail}; report {want[0]}/{want[1]}")
    screenshot("scan_7_after_fixes.png")

    # --- 60 cameras around the 0.25 m object: the outlines stay small and the object visible
    props.cameras, props.population, props.generations, props.exact = 60, 20, 5, False
    entry60, rep60 = yield from replan(scheduler, props)
    cams60 = [o for o in scene.objects if o.type == 'CAMERA'
              and o.get("parisian_subnetwork") is not None]
    plan_coll = next(c for c in bpy.data.collections if c.get("parisian_plan_for") == OBJECT)
    m60, _ = yield from measure_outlines(cams60, obj, plan_coll, camera_draw)
    screenshot("scan_8_60_cameras.png")
    timing["outlines"]["cameras_60"] = m60
    check("with 60 cameras the outlines stay small beside the object and cover little of it",
          len(cams60) == 60 and m60["components"] >= 20 and m60["object_px"] > 50
          and m60["drawn_median_px"] < 0.75 * m60["object_px"]
          and abs(m60["drawn_median_px"] - m60["expected_median_px"])
          < 0.4 * m60["expected_median_px"] and m60["object_box_covered"] < 0.15,
          f"{m60['components']} outlines, median {m60['drawn_median_px']:.0f} px (expected "
          f"{m60['expected_median_px']:.0f}); object {m60['object_px']:.0f} px, its box "
          f"{100 * m60['object_box_covered']:.1f}% covered")


REC.run(script())
