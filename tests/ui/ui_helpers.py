"""Helpers of the UI tests: the built-in object, selection, poll messages, stored results."""
import json

import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bmesh

OBJ = "ParisianTestObject"


def props():
    return bpy.context.scene.parisian_planner


def fast(**kw):
    """A quick plan's settings; the exact solve gets 2 s (the UI tests of the exact stage give
    their own limit)."""
    p = props()
    p.population, p.generations = 10, 5
    kw.setdefault("exact_time_limit_s", 2.0)
    for k, v in kw.items():
        setattr(p, k, v)
    return p


def select_only(*objs):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objs[0] if objs else None


def default_object(name=OBJ, select=True):
    """The built-in object at the origin, inside the start-up file's 2 m cube: the cube would
    block every view, so only the target blocks rays (test_ui_plan checks the cube's effect)."""
    props().occluder_mode = 'NONE'
    obj = bmesh.create_default_object(bpy.context, name)
    if select:
        select_only(obj)
    return obj


def one_face_plane(select=True):
    """A one-face plane in the scene (fewer faces than the default R = 6), selected."""
    me = bpy.data.meshes.new("Plane")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [], [(0, 1, 2, 3)])
    ob = bpy.data.objects.new("Plane", me)
    bpy.context.scene.collection.objects.link(ob)
    if select:
        select_only(ob)
    return ob


def poll_message(op):
    """The message of a refused operator (its poll() failed)."""
    with pytest.raises(RuntimeError) as err:
        op()
    return str(err.value)


def result(name, kind="PLAN"):
    return next((r for r in props().results if r.object_name == name and r.kind == kind), None)


def report_of(name, kind="PLAN"):
    r = result(name, kind)
    return json.loads(bpy.data.texts[r.text_name].as_string())


def matrices(objs):
    return [np.array([list(r) for r in o.matrix_world]) for o in objs]
