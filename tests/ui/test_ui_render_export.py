"""The Blender UI with the ``bpy`` wheel: Render Images (blocking and one image per tick, cancel, stops) and the exports and plan import."""
import json
import os

import bpy
import pytest

import parisian_addon
from parisian_addon.blender import scene as bscene

from ui_helpers import OBJ, default_object, fast, poll_message, props, result


# ---------------------------------------------------------------- render and export

def test_export_operators_refuse_without_a_plan():
    default_object()
    for op in (bpy.ops.parisian.export_colmap, bpy.ops.parisian.export_nerf,
               bpy.ops.parisian.render_plan):
        assert "no plan for" in poll_message(op)


def test_export_and_import_plan(tmp_path):
    default_object()
    fast()
    bpy.ops.parisian.plan_cameras()
    assert bpy.ops.parisian.export_colmap(directory=str(tmp_path / "colmap")) == {'FINISHED'}
    assert {"cameras.txt", "images.txt", "points3D.txt"} <= set(os.listdir(tmp_path / "colmap"))
    nerf = tmp_path / "nerf" / "transforms.json"
    assert bpy.ops.parisian.export_nerf(filepath=str(nerf)) == {'FINISHED'}
    assert len(json.load(open(nerf))["frames"]) == 9
    # relative paths need a saved file
    assert "save the file first" in str(pytest.raises(
        RuntimeError, bpy.ops.parisian.export_colmap).value)
    # the report back in: clear, import, the same cameras again
    plan = tmp_path / "plan.json"
    plan.write_text(bpy.data.texts[result(OBJ).text_name].as_string())
    names = [c.name for c in bscene.result_cameras(OBJ)]
    bpy.ops.parisian.clear_plan()
    assert bpy.ops.parisian.import_plan(filepath=str(plan)) == {'FINISHED'}
    assert [c.name for c in bscene.result_cameras(OBJ)] == names and result(OBJ) is not None


def _planned_for_render(cameras=4):
    """A plan of ``cameras`` cameras, 1 render sample; the scene's render settings to compare
    with after a render."""
    default_object()
    fast(resolution_x=32, resolution_y=24, cameras=cameras, subnet_size=2)
    props().render_samples = 1
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    return _render_state()


def _render_state():
    scene = bpy.context.scene
    r = scene.render
    return (scene.camera, r.engine, r.resolution_x, r.resolution_y, r.resolution_percentage,
            r.filepath)


def _pngs(folder):
    if not os.path.isdir(folder):
        return []
    return sorted(f for f in os.listdir(folder) if f.endswith(".png"))


def _cameras_json(folder):
    with open(os.path.join(folder, "cameras.json")) as f:
        return json.load(f)


def test_render_operator(tmp_path):
    """The blocking path (the wheel, like blender -b): every image inside execute()."""
    from parisian_addon.ui.jobs import scheduler
    before = _planned_for_render()
    out = tmp_path / "img"
    assert bpy.ops.parisian.render_plan(directory=str(out), resolution=(32, 18)) == {'FINISHED'}
    assert len(_pngs(out)) == 4
    data = _cameras_json(out)
    assert not data["cancelled"] and len(data["images"]) == 4
    assert {(i["width"], i["height"]) for i in data["images"]} == {(32, 18)}
    assert _render_state() == before and scheduler.active() is None
    job = scheduler.last("render")
    assert job.status == "FINISHED" and job.ticks == 4 and job.done == 4
    assert scheduler.last("plan") is not None  # the Run panel keeps the plan's outcome


def _start_render_job(out, cameras=4):
    from parisian_addon.ui.jobs import scheduler
    from parisian_addon.ui.jobs.render import RenderJob
    before = _planned_for_render(cameras)
    assert bpy.ops.parisian.render_plan(directory=str(out), resolution=(32, 18),
                                        mode='TIMER') == {'FINISHED'}
    job = scheduler.active()
    assert isinstance(job, RenderJob) and job.running and bpy.app.timers.is_registered(
        scheduler._timer)
    assert job.done == 0 and job.total == cameras and not _pngs(out)  # nothing before a tick
    return scheduler, job, before


def test_render_job_one_image_per_tick(tmp_path):
    out = tmp_path / "img"
    scheduler, job, before = _start_render_job(out)
    # one job at a time: the other operators say why they wait
    for op in (bpy.ops.parisian.render_plan, bpy.ops.parisian.plan_cameras,
               bpy.ops.parisian.export_colmap):
        assert "a render is running (0/4 images)" in poll_message(op)
    assert "no plan is running" in poll_message(bpy.ops.parisian.cancel_plan)
    with pytest.raises(RuntimeError):
        scheduler.start(job)
    seen = []
    while scheduler.tick():
        seen.append((job.done, job.progress, len(_pngs(out))))
        assert "a render is running" in poll_message(bpy.ops.parisian.render_plan)
    assert seen == [(1, 0.25, 1), (2, 0.5, 2), (3, 0.75, 3)]
    assert job.status == "FINISHED" and job.done == 4 and job.ticks == 4
    assert scheduler.active() is None and scheduler.last("render") is job
    assert len(_pngs(out)) == 4 and not _cameras_json(out)["cancelled"]
    assert _render_state() == before
    assert len(job.image_times) == 4 and job.seconds_per_image() > 0
    assert bpy.ops.parisian.render_plan.poll()  # free again


def test_render_job_cancel_keeps_the_images_done(tmp_path):
    out = tmp_path / "img"
    scheduler, job, before = _start_render_job(out)
    scheduler.tick()
    scheduler.tick()
    assert job.done == 2 and job.running
    assert bpy.context.scene.render.resolution_x == 32  # the render's own settings meanwhile
    assert bpy.ops.parisian.cancel_render() == {'FINISHED'}
    assert job.status == "CANCELLED" and "after 2/4 images" in job.message
    assert scheduler.active() is None and scheduler.tick() is False
    assert len(_pngs(out)) == 2
    data = _cameras_json(out)
    assert data["cancelled"] and [i["file"] for i in data["images"]] == _pngs(out)
    assert _render_state() == before
    assert not [o for o in bpy.data.objects if o.get("parisian_render_temp")]
    assert "no render is running" in poll_message(bpy.ops.parisian.cancel_render)


def test_render_job_cancel_before_the_first_image(tmp_path):
    out = tmp_path / "img"
    scheduler, job, before = _start_render_job(out)
    scheduler.cancel()
    assert job.status == "CANCELLED" and "nothing was rendered" in job.message
    assert not _pngs(out) and _render_state() == before


@pytest.mark.parametrize("how", ["load", "disable", "save", "camera deleted"])
def test_render_job_stopped_cleanly_mid_render(tmp_path, how):
    out = tmp_path / "img"
    scheduler, job, before = _start_render_job(out)
    scheduler.tick()
    assert job.done == 1
    if how == "load":
        bpy.ops.wm.read_homefile(app_template="")
    elif how == "disable":
        parisian_addon.unregister()
    elif how == "save":
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "saved.blend"))
    else:
        bpy.data.objects.remove(bpy.data.objects[job.camera_names[-1]])
        assert scheduler.tick() is False
    try:
        assert job.status == "ABORTED" and "after 1/4 images" in job.message, job.message
        assert scheduler.active() is None and len(_pngs(out)) == 1
        assert _cameras_json(out)["cancelled"]
        if how in ("save", "camera deleted"):
            assert _render_state() == before  # restored before the file was written
        if how == "disable":
            assert not bpy.app.timers.is_registered(scheduler._timer)
    finally:
        if how == "disable":
            parisian_addon.register()
    if how == "save":  # the file on disk has the user's settings, not the render's
        camera = before[0].name
        bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "saved.blend"))
        assert _render_state()[0].name == camera and _render_state()[1:] == before[1:]
        assert not [o for o in bpy.data.objects if o.get("parisian_render_temp")]
