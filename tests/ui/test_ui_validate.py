"""Validate Plan in the UI (the bpy wheel): blocking and one slice per tick, cancel, the scene
left as it was."""
import json

import bpy

from ui_helpers import default_object, fast, poll_message


def _small_plan():
    bpy.data.objects["Cube"].hide_render = True   # the start-up cube would enclose the object
    default_object()
    fast(resolution_x=480, resolution_y=270, cameras=6, subnet_size=3, max_targets=150,
         generations=4, population=12, seed=3)
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}


def _state():
    return (sorted(o.name for o in bpy.data.objects), sorted(c.name for c in bpy.data.collections),
            sorted(m.name for m in bpy.data.materials), bpy.context.scene.render.engine,
            bpy.context.scene.camera.name if bpy.context.scene.camera else None)


def test_validate_refuses_without_a_plan():
    default_object()
    assert "no plan for" in poll_message(bpy.ops.parisian.validate_plan)


def test_validate_plan_writes_its_verdict_and_restores_the_scene(tmp_path):
    _small_plan()
    before = _state()
    out = tmp_path / "val"
    assert bpy.ops.parisian.validate_plan(directory=str(out), target_px=6.0) == {'FINISHED'}
    res = json.loads((out / "validation.json").read_text())
    assert res["decision"]["pass"] is True
    assert res["observations"]["measured"] > 0.9 * res["observations"]["planned"]
    assert res["bundle"]["status"] in ("ok", "not converged", "failed")  # reported either way
    assert _state() == before


def test_validation_job_one_slice_per_tick_and_cancel(tmp_path):
    from parisian_addon.ui.jobs import scheduler
    _small_plan()
    before = _state()
    assert bpy.ops.parisian.validate_plan(mode='TIMER', directory=str(tmp_path / "v")) == {'FINISHED'}
    job = scheduler.active("validate")
    assert job is not None and job.running
    scheduler.tick()
    scheduler.tick()
    assert 0 < job.progress < 1 and "validating" in job.message
    assert "validation is running" in poll_message(bpy.ops.parisian.plan_cameras)
    assert bpy.ops.parisian.cancel_validation() == {'FINISHED'}
    assert job.status == "CANCELLED" and scheduler.active() is None
    assert _state() == before
    assert not (tmp_path / "v" / "validation.json").exists()
