"""The real-Blender GUI test: run inside Blender (4.2+) with its GUI under Xvfb.

    xvfb-run -a -s "-screen 0 1600x900x24" blender --enable-event-simulate scene.blend \
        --python tests/gui/gui_test.py -- EXTENSION.zip OUT_DIR SCENE.blend

(``scripts/run_gui_test.sh`` does all of it.)  A coroutine driven by ``bpy.app.timers``:
installs the extension zip, opens the sidebar's "Camera Planner" tab, selects the mesh with a
simulated click in the viewport, presses Plan Cameras with simulated mouse events (the button is
found on a screenshot: it is the sidebar's highlighted button), lets the timer-driven run finish
while a separate timer counts its own ticks (the UI stays responsive), checks the collections and
cameras, undo and redo, re-plans and cancels with the Cancel button and with Esc, loads the file
mid-run, deletes the object mid-run and disables the add-on mid-run.  Then Render Images (a tiny
resolution) from the Render and Export panel: the progress advances one image per timer tick, Esc,
the Cancel button and an undo stop it after at least one image, keep the images done and restore
the scene.  Screenshots of the screen
(ImageMagick ``import -window root``) before, during and after the run; ``verdict.json`` lists
every check.  Blender quits at the end with status 0 when everything passed.
"""
import json
import os
import subprocess
import sys
import time

import bpy
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gui_helpers import (GRAB_PPM, Record, addon_module, click, grab, key, region,  # noqa: E402
                         view3d, wait_until, win)

argv = sys.argv[sys.argv.index("--") + 1:]
ZIP, OUT, SCENE = argv[0], argv[1], argv[2]
OBJECT = "ParisianTestObject"
TAB = "Camera Planner"
REC = Record("gui_test", OUT, "verdict.json")
log, check, screenshot = REC.log, REC.check, REC.screenshot
timing, shots = REC.timing, REC.shots


# ---------------------------------------------------------------- helpers

def scheduler():
    return addon_module("ui.jobs.scheduler")


def plan_parents():
    return [c for c in bpy.data.collections if c.get("parisian_plan_for") == OBJECT]


def plan_cameras():
    return [o for c in plan_parents() for ch in c.children_recursive for o in ch.objects
            if o.type == 'CAMERA']


def find_highlighted_button(img=None):
    """Window coordinates of the centre of the topmost highlighted (blue) button in the sidebar
    (Plan Cameras, drawn with depress=True), or None."""
    img = (grab() if img is None else img).astype(int)
    H = img.shape[0]
    ui = region(view3d(), 'UI')
    x0, x1 = ui.x, ui.x + ui.width - 30           # leave out the tab strip at the right edge
    top, bottom = H - (ui.y + ui.height), H - ui.y  # screen rows (top row first)
    sub = img[top:bottom, x0:x1]
    r, g, b = sub[..., 0], sub[..., 1], sub[..., 2]
    mask = (b > 150) & (b - r > 70) & (np.abs(g - 114) < 30)
    rows = np.nonzero(mask.sum(axis=1) > 40)[0]
    if len(rows) == 0:
        return None
    breaks = np.nonzero(np.diff(rows) > 1)[0]
    first = rows[: breaks[0] + 1] if len(breaks) else rows
    cols = np.nonzero(mask[first].any(axis=0))[0]
    cy = top + int(first.mean())
    cx = x0 + int(cols.mean())
    return cx, H - cy  # window coordinates: origin bottom-left


def sidebar_text_rows(img=None):
    """(x, y) window coordinates of each line of bright text in the sidebar, top line first."""
    img = (grab() if img is None else img).astype(int)
    H = img.shape[0]
    ui = region(view3d(), 'UI')
    x0, x1 = ui.x + 4, ui.x + ui.width - 30            # not the tab strip at the right edge
    top, bottom = H - (ui.y + ui.height), H - ui.y
    bright = img[top:bottom, x0:x1].max(axis=2) > 150
    rows = np.nonzero(bright.sum(axis=1) >= 3)[0]
    if len(rows) == 0:
        return []
    lines = np.split(rows, np.nonzero(np.diff(rows) > 2)[0] + 1)
    out = []
    for line in lines:
        cols = np.nonzero(bright[line].any(axis=0))[0]
        out.append((x0 + int(np.median(cols)), H - (top + int(line.mean()))))
    return out


def open_only_the_last_panel():
    """Ctrl+click on the sidebar's first panel header (the others close), then Ctrl+click on the
    last one (Render and Export: its header is then the lowest line of text)."""
    rows = sidebar_text_rows()
    if not rows:
        return False
    yield from click(*rows[0], ctrl=True)
    yield 0.5
    rows = sidebar_text_rows()
    if not rows:
        return False
    yield from click(*rows[-1], ctrl=True)
    yield 0.6
    return True


def viewport_point():
    area = view3d()
    wr = region(area, 'WINDOW')
    return wr.x + wr.width // 3, wr.y + wr.height // 2


# an independent timer: its ticks keep coming while the plan runs if the UI stays responsive
TICKS = {"on": False, "times": []}


def tick_counter():
    if TICKS["on"]:
        TICKS["times"].append(time.perf_counter())
    return 0.02


def tick_stats(times):
    t = np.array(times)
    if len(t) < 2:
        return {"ticks": len(t)}
    gaps = np.diff(t)
    return {"ticks": int(len(t)), "span_s": round(float(t[-1] - t[0]), 3),
            "gap_median_s": round(float(np.median(gaps)), 4),
            "gap_p95_s": round(float(np.percentile(gaps, 95)), 4),
            "gap_max_s": round(float(gaps.max()), 4)}


def start_run_by_click(button, move_away=True):
    yield from click(*button)
    ok = yield from wait_until(lambda: scheduler().active() is not None, 3.0)
    if move_away:  # like a user who looks at the viewport: no tooltip over the Cancel button
        win().event_simulate('MOUSEMOVE', 'NOTHING', x=viewport_point()[0], y=viewport_point()[1])
    return ok


# ---------------------------------------------------------------- the test

def script():
    yield 0.5
    w = win()
    # --- install the zip built by Blender's own builder
    with bpy.context.temp_override(window=w):
        res = bpy.ops.extensions.package_install_files(filepath=ZIP, repo="user_default",
                                                       enable_on_install=True)
    module = next((k for k in bpy.context.preferences.addons.keys()
                   if k.endswith("parisian_camera_planner")), None)
    if not check("extension installed and enabled", res == {'FINISHED'} and module
                 and hasattr(bpy.types.Scene, "parisian_planner"), f"{res} {module}"):
        return
    timing["blender"] = bpy.app.version_string
    # Software OpenGL (llvmpipe) takes a few tenths of a second per viewport redraw, and the
    # viewport's anti-aliasing redraws it several times after every change: turn that off, so
    # that the timings measure the planner rather than the software renderer (GUI_TEST_AA=1
    # keeps Blender's default).
    timing["viewport_aa_default"] = bpy.context.preferences.system.viewport_aa
    if os.environ.get("GUI_TEST_AA") != "1":
        bpy.context.preferences.system.viewport_aa = 'OFF'
    timing["viewport_aa"] = bpy.context.preferences.system.viewport_aa

    # --- the sidebar's tab
    area = view3d()
    area.spaces.active.show_region_ui = True
    yield 1.0
    ui = region(area, 'UI')
    ui.active_panel_category = TAB
    area.tag_redraw()
    yield 0.5
    ui = region(view3d(), 'UI')
    log("sidebar width", ui.width)
    check("sidebar tab shown", ui.active_panel_category == TAB, ui.active_panel_category)
    # the paper's settings; seed 3 is one of the 19 in 20 seeds whose run captures every region
    bpy.context.scene.parisian_planner.seed = 3

    # --- select the mesh with a click in the viewport
    from bpy_extras.view3d_utils import location_3d_to_region_2d
    area = view3d()
    wr = region(area, 'WINDOW')
    obj = bpy.data.objects[OBJECT]
    centre = sum((obj.matrix_world @ __import__("mathutils").Vector(c) for c in obj.bound_box),
                 __import__("mathutils").Vector()) / 8
    p = location_3d_to_region_2d(wr, area.spaces.active.region_3d, centre)
    if p is not None:
        # the front face of the test object, a little below the centre
        yield from click(int(wr.x + p.x), int(wr.y + p.y - 10))
    active = bpy.context.view_layer.objects.active
    if not check("mesh selected by a click in the viewport", active is not None
                 and active.name == OBJECT, active):
        obj.select_set(True)
        bpy.context.view_layer.objects.active = obj
    yield 0.5
    screenshot("1_before.png")

    user_cam = bpy.context.scene.camera
    user_cam_matrix = [list(r) for r in user_cam.matrix_world]
    user_colls = sorted(c.name for c in bpy.data.collections)

    # --- the test timer's ticks when the UI is idle (the baseline)
    TICKS["times"].clear()
    TICKS["on"] = True
    yield 2.0
    TICKS["on"] = False
    timing["test_timer_idle"] = tick_stats(TICKS["times"])

    # --- run 1: Plan Cameras, to the end
    button = find_highlighted_button()
    if not check("Plan Cameras button found on screen", button is not None, button):
        return
    TICKS["times"].clear()
    TICKS["on"] = True
    started = yield from start_run_by_click(button)
    if not check("Plan Cameras started by a click", started):
        return
    run = scheduler().active()
    during_taken = False
    t_run = time.perf_counter()
    while scheduler().active() is run and time.perf_counter() - t_run < 120:
        if not during_taken and run.generation >= 0.4 * run.total_generations:
            screenshot("2_during.png")
            during_taken = True
        yield 0.05
    TICKS["on"] = False
    yield from wait_until(lambda: len(plan_parents()) == 1, 3.0)
    yield 0.5
    screenshot("3_after.png")
    # the rest of the results panel (plot, subnetworks): scroll the sidebar, then back
    ui = region(view3d(), 'UI')
    sx, sy = ui.x + ui.width // 2, ui.y + ui.height // 2
    w.event_simulate('MOUSEMOVE', 'NOTHING', x=sx, y=sy)
    yield 0.1
    for _ in range(12):
        w.event_simulate('WHEELDOWNMOUSE', 'PRESS', x=sx, y=sy)
        yield 0.03
    yield 0.6
    screenshot("3b_after_results.png")
    for _ in range(20):
        w.event_simulate('WHEELUPMOUSE', 'PRESS', x=sx, y=sy)
        yield 0.03
    yield 0.4
    stats = run.stats()
    ts = tick_stats(TICKS["times"])
    check("run 1 finished", run.status == "FINISHED", f"{run.status}: {run.message}")
    parents = plan_parents()
    children = parents[0].children if parents else []
    cams = plan_cameras()
    check("one parent collection with a child per subnetwork", len(parents) == 1
          and len(children) == 3 and all(len(ch.objects) == 3 for ch in children),
          f"{[p.name for p in parents]} {[ch.name for ch in children]}")
    check("9 camera objects", len(cams) == 9, [c.name for c in cams])
    p = bpy.context.scene.parisian_planner
    entry = next((r for r in p.results if r.object_name == OBJECT and r.kind == 'PLAN'), None)
    check("results entry with fitness and sigma", entry is not None and entry.global_fitness > 1
          and entry.worst_sigma_mm > 0 and entry.generations_run == 100,
          entry and (entry.global_fitness, entry.worst_sigma_mm, entry.generations_run))
    check("user camera, collections and scene camera untouched",
          bpy.context.scene.camera == user_cam
          and [list(r) for r in user_cam.matrix_world] == user_cam_matrix
          and all(n in bpy.data.collections for n in user_colls),
          bpy.context.scene.camera)
    check("precision colour attribute on the mesh",
          obj.data.color_attributes.get("parisian_sigma") is not None,
          [a.name for a in obj.data.color_attributes])
    # the test's timer asks for a tick every 20 ms; with software OpenGL on a busy 2-core
    # machine a redraw alone can take a few tenths of a second, hence the bounds
    check("UI responsive: the test's own timer kept ticking during the run",
          # the worst gap holds the final slice (collections) plus a software-GL redraw: 0.3-1.0 s
          # measured; a blocking run would leave no ticks at all during its 2 s
          ts.get("ticks", 0) >= 20 and ts.get("gap_median_s", 9) < 0.1
          and ts.get("gap_p95_s", 9) < 0.5 and ts.get("gap_max_s", 9) < 2.0, ts)
    opt_wall = stats.get("optimise_wall_s") or 0.0
    timing["ui_run"] = {k: (round(v, 4) if isinstance(v, float) else v) for k, v in stats.items()}
    timing["ui_generations_per_s_wall"] = round(run.generation / opt_wall, 1) if opt_wall else None
    timing["test_timer_during_run"] = ts

    # --- undo and redo of the plan
    vx, vy = viewport_point()
    yield from key('Z', vx, vy, ctrl=True)
    yield from wait_until(lambda: len(plan_parents()) == 0, 3.0)
    undone = len(plan_parents()) == 0 and len([o for o in bpy.data.objects if o.type == 'CAMERA']) == 1
    check("undo removes the whole plan in one step", undone,
          f"{len(plan_parents())} parents, cameras {[o.name for o in bpy.data.objects if o.type == 'CAMERA']}")
    yield from key('Z', vx, vy, ctrl=True, shift=True)
    yield from wait_until(lambda: len(plan_parents()) == 1, 3.0)
    check("redo brings it back", len(plan_parents()) == 1 and len(plan_cameras()) == 9,
          f"{len(plan_parents())} parents, {len(plan_cameras())} cameras")

    # --- run 2: re-plan, then the Cancel button (it takes the Plan button's place)
    # (more generations, so that the run is still going when the click lands)
    bpy.context.scene.parisian_planner.seed = 1
    bpy.context.scene.parisian_planner.generations = 1000
    yield 0.3
    button = find_highlighted_button() or button
    started = yield from start_run_by_click(button)
    check("re-plan started", started)
    run = scheduler().active()
    yield from wait_until(lambda: run.generation >= 15 or not run.running, 30.0)
    yield from click(*button)
    yield from wait_until(lambda: scheduler().active() is None, 3.0)
    yield 0.3
    entry = next((r for r in bpy.context.scene.parisian_planner.results
                  if r.object_name == OBJECT and r.kind == 'PLAN'), None)
    check("Cancel button stops the run and keeps the best network",
          run.status == "CANCELLED" and len(plan_parents()) == 1 and len(plan_cameras()) == 9
          and entry is not None and entry.cancelled and 15 <= entry.generations_run < 1000,
          f"{run.status}: {run.message}; {len(plan_parents())} parents, "
          f"{entry and entry.generations_run} generations")
    screenshot("4_after_cancel.png")

    # --- run 3: Esc
    button = find_highlighted_button() or button
    started = yield from start_run_by_click(button)
    run = scheduler().active()
    yield from wait_until(lambda: run is None or run.generation >= 10 or not run.running, 30.0)
    yield from key('ESC', vx, vy)
    yield from wait_until(lambda: scheduler().active() is None, 3.0)
    check("Esc stops the run and keeps the best network",
          started and run.status == "CANCELLED" and len(plan_parents()) == 1
          and len(plan_cameras()) == 9, f"{run and run.status}: {run and run.message}")

    # --- the blocking path in the same session, for the timing comparison
    with bpy.context.temp_override(window=w, area=view3d(), region=region(view3d(), 'WINDOW')):
        bpy.context.scene.parisian_planner.seed = 0
        bpy.context.scene.parisian_planner.generations = 100
        t = time.perf_counter()
        res = bpy.ops.parisian.plan_cameras(mode='BLOCKING')
        blocking = scheduler().last()
    check("blocking plan inside the GUI", res == {'FINISHED'} and blocking.status == "FINISHED",
          res)
    bst = blocking.stats()
    timing["blocking_in_gui"] = {"generations": blocking.generation,
                                 "optimise_wall_s": round(bst["optimise_wall_s"], 4),
                                 "generations_per_s": round(blocking.generation / bst["optimise_wall_s"], 1),
                                 "total_s": round(time.perf_counter() - t, 3)}

    # --- Render Images: progress one image per timer tick; Esc, Cancel and undo mid-render
    yield from render_steps(w)

    # --- run 4: another file loaded mid-run
    def invoke_plan():
        area = view3d()  # windows, areas and regions are looked up afresh after a file load
        with bpy.context.temp_override(window=win(), area=area, region=region(area, 'UI')):
            return bpy.ops.parisian.plan_cameras('INVOKE_DEFAULT')

    res = invoke_plan()
    run = scheduler().active()
    yield from wait_until(lambda: run.generation >= 5 or not run.running, 30.0)
    bpy.ops.wm.open_mainfile(filepath=SCENE)
    yield 1.0
    check("loading a file mid-run stops it, nothing built",
          res == {'RUNNING_MODAL'} and run.status == "ABORTED" and scheduler().active() is None
          and len(plan_parents()) == 0, f"{res} {run.status}: {run.message}")
    obj = bpy.data.objects[OBJECT]
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj

    # --- run 5: the object deleted mid-run
    res = invoke_plan()
    run = scheduler().active()
    yield from wait_until(lambda: run.generation >= 5 or not run.running, 30.0)
    bpy.data.objects.remove(bpy.data.objects[OBJECT])
    yield from wait_until(lambda: scheduler().active() is None, 3.0)
    yield 0.3
    check("deleting the object mid-run stops it, nothing built",
          run.status == "ABORTED" and len(plan_parents()) == 0
          and not [o for o in bpy.data.objects if o.get("parisian_subnetwork") is not None],
          f"{run.status}: {run.message}")
    screenshot("5_object_deleted.png")

    # --- run 6: the add-on disabled mid-run
    bpy.ops.wm.open_mainfile(filepath=SCENE)
    yield 1.0
    obj = bpy.data.objects[OBJECT]
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    res = invoke_plan()
    sched = scheduler()
    run = sched.active()
    yield from wait_until(lambda: run.generation >= 5 or not run.running, 30.0)
    bpy.ops.preferences.addon_disable(module=module)
    yield 1.0
    check("disabling the add-on mid-run stops it, nothing built, unregistered",
          run.status == "ABORTED" and len(plan_parents()) == 0
          and not hasattr(bpy.types.Scene, "parisian_planner")
          and not bpy.app.timers.is_registered(sched._timer),
          f"{run.status}: {run.message}")


def render_state():
    scene = bpy.context.scene
    r = scene.render
    return (scene.camera.name if scene.camera else None, r.engine, r.resolution_x,
            r.resolution_y, r.resolution_percentage, r.filepath, r.film_transparent)


def pngs(folder):
    if not os.path.isdir(folder):
        return []
    return sorted(f for f in os.listdir(folder) if f.endswith(".png"))


def render_steps(w):
    p = bpy.context.scene.parisian_planner
    p.render_samples = int(os.environ.get("GUI_TEST_RENDER_SAMPLES", "1"))
    size = (32, 18)
    opened = yield from open_only_the_last_panel()
    check("Render and Export panel opened (Ctrl+click on its header)", opened)
    before = render_state()
    vx, vy = viewport_point()

    def invoke_render(folder):
        import shutil
        shutil.rmtree(folder, ignore_errors=True)
        area = view3d()
        with bpy.context.temp_override(window=win(), area=area, region=region(area, 'UI')):
            return bpy.ops.parisian.render_plan('INVOKE_DEFAULT', directory=folder,
                                                resolution=size)

    def cameras_json(folder):
        try:
            with open(os.path.join(folder, "cameras.json")) as f:
                return json.load(f)
        except (OSError, ValueError):
            return None

    def stopped_cleanly(job, folder, how, restored=True):
        data = cameras_json(folder)
        files = pngs(folder)
        temps = [o.name for o in bpy.data.objects if o.get("parisian_render_temp")]
        return check(f"{how} stops the render after >= 1 image, keeps the images done, "
                     f"restores the scene",
                     job.status in ("CANCELLED", "ABORTED") and scheduler().active() is None
                     and 1 <= job.done < job.total and len(files) == job.done
                     and data is not None and data["cancelled"]
                     and [i["file"] for i in data["images"]] == files
                     and (render_state() == before or not restored) and not temps,
                     f"{job.status}: {job.message}; {len(files)} images on disk of {job.total}; "
                     f"cameras.json {data and (data['cancelled'], len(data['images']))}; "
                     f"scene {render_state()} (before {before}); temporary objects {temps}")

    # --- render 1: progress across timer ticks, a screenshot of the bar, Esc
    folder = "/tmp/parisian_gui_renders/esc"
    TICKS["times"].clear()
    TICKS["on"] = True
    res = invoke_render(folder)
    job = scheduler().active()
    if not check("Render Images started from the panel's context (timer-driven)",
                 res == {'RUNNING_MODAL'} and job is not None and job.kind == "render",
                 f"{res} {job}"):
        return
    seen = []
    t = time.perf_counter()
    while job.running and job.done < 2 and time.perf_counter() - t < 60:
        seen.append((round(time.perf_counter() - t, 3), job.ticks, job.done))
        yield 0.01
    seen.append((round(time.perf_counter() - t, 3), job.ticks, job.done))
    img = grab()   # the progress bar and the Cancel button that took the Render button's place
    subprocess.run(["convert", f"ppm:{GRAB_PPM}",
                    os.path.join(OUT, "6_rendering.png")], check=True, timeout=30)
    shots.append(os.path.join(OUT, "6_rendering.png"))
    cancel_button = find_highlighted_button(img)
    yield from key('ESC', vx, vy)
    yield from wait_until(lambda: scheduler().active() is None, 30.0)
    TICKS["on"] = False
    dones = [d for _, _, d in seen]
    check("render progress advances one image per timer tick while the UI keeps running",
          len(set(dones)) >= 2 and dones[-1] >= 2 and dones == sorted(dones)
          and all(tk == d for _, tk, d in seen) and len(TICKS["times"]) >= 2,
          f"(s, ticks, done): {seen if len(seen) < 12 else seen[:5] + ['...'] + seen[-5:]}; "
          f"test timer ticks {tick_stats(TICKS['times'])}")
    check("Cancel button shown in the Render and Export panel while rendering",
          cancel_button is not None, cancel_button)
    stopped_cleanly(job, folder, "Esc")
    timing["render_gui"] = {"size": list(size), "samples": p.render_samples,
                            "engine": "CYCLES", **{k: (round(v, 4) if isinstance(v, float) else v)
                                                   for k, v in job.stats().items()},
                            "image_s": [round(v, 3) for v in job.image_times],
                            "image_done_at_s": [round(v - job.t_start, 3)
                                                for v in job.image_done_at],
                            "test_timer_during_render": tick_stats(TICKS["times"])}
    yield 0.5
    screenshot("7_render_cancelled.png")

    # --- render 2: the Cancel button (found on the screenshot above)
    folder = "/tmp/parisian_gui_renders/button"
    res = invoke_render(folder)
    job = scheduler().active()
    yield from wait_until(lambda: job.done >= 1 or not job.running, 30.0)
    if cancel_button is not None:
        yield from click(*cancel_button)
    yield from wait_until(lambda: scheduler().active() is None, 30.0)
    stopped_cleanly(job, folder, "the Cancel button")

    # --- render 3: an undo (Ctrl+Z) mid-render stops it before the undo step is loaded
    folder = "/tmp/parisian_gui_renders/undo"
    res = invoke_render(folder)
    job = scheduler().active()
    yield from wait_until(lambda: job.done >= 1 or not job.running, 30.0)
    yield from key('Z', vx, vy, ctrl=True)
    yield from wait_until(lambda: scheduler().active() is None, 30.0)
    stopped_cleanly(job, folder, "an undo", restored=False)
    check("the undo stopped the render (not the end of it)", job.status == "ABORTED"
          and "undo" in job.message, f"{job.status}: {job.message}")
    # the undo loaded the file as it was before the last plan: the user's settings again
    check("after the undo the scene has the user's render settings", render_state() == before,
          f"{render_state()} (before {before})")


bpy.app.timers.register(tick_counter, first_interval=0.0, persistent=True)
REC.run(script())
