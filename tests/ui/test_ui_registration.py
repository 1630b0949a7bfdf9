"""The Blender UI with the ``bpy`` wheel: Registration, the settings generated from the schema, and persistence through save and reload."""
import dataclasses
import math

import bpy
import pytest

import parisian_addon
from parisian_addon.blender import scene as bscene
from parisian_addon.core.settings import PlanSettings

from ui_helpers import OBJ, default_object, fast, props, report_of, result


# ---------------------------------------------------------------- registration and settings

def test_register_unregister_is_clean():
    from parisian_addon.ui import ops, panel, props as uprops, results_panel, rig_panel
    from parisian_addon.ui.jobs import scheduler
    classes = (uprops.CLASSES + ops.CLASSES + panel.CLASSES + results_panel.CLASSES
               + rig_panel.CLASSES)
    assert all(c.is_registered for c in classes)
    assert hasattr(bpy.types.Scene, "parisian_planner")
    assert scheduler._on_load_pre in bpy.app.handlers.load_pre
    assert all(fn in getattr(bpy.app.handlers, name) for name, fn in scheduler._HANDLERS)
    assert bpy.ops.parisian.plan_cameras.idname() == "PARISIAN_OT_plan_cameras"
    parisian_addon.unregister()
    try:
        assert not any(c.is_registered for c in classes)
        assert not hasattr(bpy.types.Scene, "parisian_planner")
        assert scheduler._on_load_pre not in bpy.app.handlers.load_pre
        assert not any(fn in getattr(bpy.app.handlers, name) for name, fn in scheduler._HANDLERS)
        assert not hasattr(bpy.types, "PARISIAN_OT_plan_cameras")
        assert not hasattr(bpy.types, "PARISIAN_PT_run")
    finally:
        parisian_addon.register()
    assert all(c.is_registered for c in classes)
    bpy.context.view_layer.objects.active = None
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    assert not bpy.ops.parisian.plan_cameras.poll()        # no mesh to plan for...
    bpy.context.view_layer.objects.active = bpy.data.objects["Cube"]
    assert bpy.ops.parisian.plan_cameras.poll()            # ...until the cube is active


def test_package_imports_without_registering():
    import importlib
    mod = importlib.import_module("parisian_addon")
    assert callable(mod.register) and callable(mod.unregister)


def test_default_properties_are_plan_settings_defaults():
    from parisian_addon.ui import props as uprops
    s = uprops.plan_settings(props())
    assert s.to_dict() == PlanSettings().to_dict()
    names = {f.name for f in dataclasses.fields(PlanSettings)}
    assert names == set(uprops.settings_dict(props()))


def test_every_setting_has_a_tooltip():
    from parisian_addon.ui.props import ParisianPlannerSettings
    for prop in ParisianPlannerSettings.bl_rna.properties:
        if prop.identifier in ("rna_type", "name", "results"):
            continue
        assert len(prop.description) > 15, prop.identifier
    # units and paper values where there are some
    d = {p.identifier: p.description for p in ParisianPlannerSettings.bl_rna.properties}
    assert "Paper: 30" in d["population"] and "Paper: 0.75" in d["sharing_radius"]
    assert "millimetres" in d["lens"] and "degrees" in d["max_incidence"]


# ---------------------------------------------------------------- persistence

def test_settings_and_results_survive_save_and_reload(tmp_path):
    obj = default_object()
    p = fast(seed=11, lambda2=0.5, cameras=6, subnet_size=2, lens=35.0, resolution_x=1280,
             resolution_y=960, covariance="ml")
    p.max_incidence = math.radians(60)
    p.auto_radius, p.radius = False, 4.0
    p.target = obj
    bpy.ops.parisian.plan_cameras()
    from parisian_addon.ui import props as uprops
    before = uprops.settings_dict(p)
    summary = (result(OBJ).global_fitness, result(OBJ).worst_sigma_mm, result(OBJ).history_json)
    cams = [c.name for c in bscene.result_cameras(OBJ)]
    path = str(tmp_path / "saved.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(app_template="")
    assert len(props().results) == 0
    bpy.ops.wm.open_mainfile(filepath=path)
    p = props()
    assert uprops.settings_dict(p) == before
    assert p.target is not None and p.target.name == OBJ
    r = result(OBJ)
    assert (r.global_fitness, r.worst_sigma_mm, r.history_json) == summary
    assert report_of(OBJ)["settings"]["seed"] == 11
    assert [c.name for c in bscene.result_cameras(OBJ)] == cams
    assert bscene.result_cameras(OBJ)[0].data.lens == pytest.approx(35.0)
