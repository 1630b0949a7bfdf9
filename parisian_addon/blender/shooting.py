"""Shooting a plan in Blender (docs/design.md, section Rigs, "Shooting"): one camera animated
through the plan's shots, one frame per shot, a timeline marker named after each shot, so that
Render Animation gives the images of a session.

On a turntable the object turns instead: its rotation about the vertical axis through the
plan's centre is keyframed (the turntable angle of each shot, clockwise seen from above), and the
camera stands at azimuth 0 and moves only between rings. A static camera at azimuth a and the
object turned by -a about that axis give the same image (the whole scene of object and camera
turned together), as long as nothing else in the view or the lighting depends on the azimuth (a
uniform world, no other objects in the frame).

Nothing of the user's is changed for good: the object's animation (its action, or none) and its
location, rotation mode and rotation are saved on the shooting collection and put back by
``remove_shooting`` (also when a new shooting replaces it), with the scene's camera, frame range
and the markers added; the keyframes go to a new action, so the object's own action is kept
aside, not edited. The operators are undoable as well. Also the candidates rig's poses from a
collection (``candidate_entries``).
"""
from __future__ import annotations

import json
import math

import bpy
import numpy as np
from mathutils import Matrix

from . import scene as bscene

SHOOTING_FOR = "parisian_shooting_for"       # on the collection: the planned object's name
SAVED = "parisian_shooting_saved"            # on the collection: what to put back (JSON)


def candidate_entries(collection):
    """Pose entries (``core.rigs``) of a collection's cameras (their own pose, scale removed)
    and empties (their location, looking at the centre), ordered by name."""
    out = []
    for ob in sorted(collection.all_objects, key=lambda o: o.name):
        if ob.type == 'CAMERA':
            M = np.array([list(r) for r in ob.matrix_world], float)
            M[:3, :3] /= np.linalg.norm(M[:3, :3], axis=0)
            out.append({"name": ob.name, "matrix_world": M.tolist()})
        elif ob.type == 'EMPTY':
            out.append({"name": ob.name, "location": list(ob.matrix_world.translation)})
    return out


def shooting_collection(object_name):
    for coll in bpy.data.collections:
        if coll.get(SHOOTING_FOR) == object_name:
            return coll
    return None


def turn(center, degrees):
    """4x4 rotation by ``degrees`` about the vertical axis through ``center`` (numpy)."""
    a = math.radians(degrees)
    R = np.eye(4)
    R[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    c = np.asarray(center, float)
    R[:3, 3] = c - R[:3, :3] @ c
    return R


def _rotation_path(ob):
    return {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
        ob.rotation_mode, "rotation_euler")


def _constant(action_owner):
    ad = action_owner.animation_data
    if ad is None or ad.action is None:
        return
    for fc in _fcurves(ad.action):
        for k in fc.keyframe_points:
            k.interpolation = 'CONSTANT'


def _fcurves(action):
    """The F-curves of an action (Blender 4.4+ layered actions too)."""
    curves = list(getattr(action, "fcurves", []) or [])
    for layer in getattr(action, "layers", []):
        for strip in layer.strips:
            for bag in getattr(strip, "channelbags", []):
                curves.extend(bag.fcurves)
    return curves


def build_shooting(scene, obj, report, frame_start=1):
    """The shooting camera of a plan for ``obj`` (see the module text); replaces an earlier
    shooting of that object (restoring it first). Returns the camera object."""
    remove_shooting(scene, obj.name)
    shots = report.get("shots") or []
    cams = report["cameras"]
    if not shots or len(shots) != len(cams):
        raise ValueError("the plan has no shot list (plan it again)")
    turntable = all(s.get("turntable_deg") is not None for s in shots)
    center = np.asarray(report["object"]["center"], float)
    settings = dict(report["settings"])
    settings["_sphere_radius"] = report["object"]["sphere_radius"]
    coll = bpy.data.collections.new(f"Shooting: {obj.name}")
    coll[SHOOTING_FOR] = obj.name
    scene.collection.children.link(coll)
    data = bpy.data.cameras.new(f"Shoot: {obj.name}")
    bscene.set_camera_data(data, settings)
    cam = bpy.data.objects.new(f"Shoot: {obj.name}", data)
    coll.objects.link(cam)
    saved = {"scene_camera": scene.camera.name if scene.camera else None,
             "frame_start": scene.frame_start, "frame_end": scene.frame_end,
             "frame_current": scene.frame_current, "markers": [], "object": None}
    if turntable:
        ad = obj.animation_data
        path = _rotation_path(obj)
        saved["object"] = {"name": obj.name, "action": ad.action.name if ad and ad.action else None,
                           "had_animation_data": ad is not None,
                           "location": list(obj.location), "rotation_mode": obj.rotation_mode,
                           "rotation_path": path, "rotation": list(getattr(obj, path))}
        if ad is None:
            obj.animation_data_create()
        obj.animation_data.action = bpy.data.actions.new(f"Shooting turntable: {obj.name}")
        M0 = np.array([list(r) for r in obj.matrix_world], float)
    for i, (shot, c) in enumerate(zip(shots, cams)):
        f = frame_start + i
        Mc = np.asarray(c["matrix_world"], float)
        if turntable:   # object and camera turned together by -angle: the same image
            T = turn(center, -float(shot["turntable_deg"]))
            obj.matrix_world = Matrix((T @ M0).tolist())
            obj.keyframe_insert("location", frame=f)
            obj.keyframe_insert(_rotation_path(obj), frame=f)
            Mc = T @ Mc
        cam.matrix_world = Matrix(Mc.tolist())
        cam.keyframe_insert("location", frame=f)
        cam.keyframe_insert("rotation_euler", frame=f)
        m = scene.timeline_markers.new(shot["name"], frame=f)
        m.camera = cam
        saved["markers"].append(m.name)
    _constant(cam)
    if turntable:
        _constant(obj)
    coll[SAVED] = json.dumps(saved)
    scene.camera = cam
    scene.frame_start, scene.frame_end = frame_start, frame_start + len(shots) - 1
    scene.frame_set(frame_start)
    return cam


def remove_shooting(scene, object_name):
    """Put back what ``build_shooting`` changed for ``object_name`` and remove its camera;
    True when there was one."""
    coll = shooting_collection(object_name)
    if coll is None:
        return False
    saved = json.loads(coll.get(SAVED, "{}"))
    for m in list(scene.timeline_markers):
        if m.name in saved.get("markers", []) and m.camera is not None and \
                m.camera.name in coll.objects:
            scene.timeline_markers.remove(m)
    o = saved.get("object")
    obj = bpy.data.objects.get(o["name"]) if o else None
    if obj is not None:
        made = obj.animation_data.action if obj.animation_data else None
        if o["action"]:
            obj.animation_data.action = bpy.data.actions.get(o["action"])
        elif obj.animation_data is not None:
            obj.animation_data.action = None
            if not o["had_animation_data"]:
                obj.animation_data_clear()
        if made is not None and made.name.startswith("Shooting turntable:") and \
                made.users == 0:
            bpy.data.actions.remove(made)
        obj.rotation_mode = o["rotation_mode"]
        obj.location = o["location"]
        setattr(obj, o["rotation_path"], o["rotation"])
    for ob in list(coll.objects):
        data = ob.data
        act = ob.animation_data.action if ob.animation_data else None
        bpy.data.objects.remove(ob)
        if data is not None and data.users == 0:
            bpy.data.cameras.remove(data)
        if act is not None and act.users == 0:
            bpy.data.actions.remove(act)
    bpy.data.collections.remove(coll)
    cam = bpy.data.objects.get(saved["scene_camera"]) if saved.get("scene_camera") else None
    scene.camera = cam
    if "frame_start" in saved:
        scene.frame_start, scene.frame_end = saved["frame_start"], saved["frame_end"]
        scene.frame_set(saved["frame_current"])
    return True
