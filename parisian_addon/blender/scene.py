"""Camera objects and collections for a plan, and loading meshes from files."""
from __future__ import annotations

import os

import bpy
from mathutils import Matrix

from . import camera_draw
from .attributes import (CAMERA_INDEX, COLOR_TAGS, PLAN_FOR, RESOLUTION, SUBNETWORK,
                         subnetwork_rgba)

CAMERA_DISPLAY_FRACTION = camera_draw.DISPLAY_FRACTION   # display size / sphere radius


def result_collections(object_name):
    return [c for c in bpy.data.collections if c.get(PLAN_FOR) == object_name]


def clear_result(object_name):
    """Delete the cameras and collections of a previous plan for this object (only ours)."""
    removed = 0
    for parent in result_collections(object_name):
        for coll in [parent, *parent.children_recursive]:
            for ob in list(coll.objects):
                if ob.get(SUBNETWORK) is not None and ob.type == 'CAMERA':
                    data = ob.data
                    bpy.data.objects.remove(ob)
                    if data.users == 0:
                        bpy.data.cameras.remove(data)
                    removed += 1
        for coll in list(parent.children_recursive) + [parent]:
            if coll.get(PLAN_FOR) == object_name or coll.get(SUBNETWORK) is not None:
                if len(coll.objects) == 0 and len(coll.children) == 0:
                    bpy.data.collections.remove(coll)
    return removed


def set_camera_data(cam_data, settings):
    cam_data.lens = settings["lens"]
    cam_data.sensor_width = settings["sensor_width"]
    cam_data.sensor_height = settings["sensor_height"]
    cam_data.sensor_fit = settings["sensor_fit"]
    cam_data.shift_x = settings.get("shift_x", 0.0)
    cam_data.shift_y = settings.get("shift_y", 0.0)
    radius = settings.get("_sphere_radius")
    if radius:
        cam_data.clip_end = max(cam_data.clip_end, 4.0 * radius)
        cam_data.display_size = CAMERA_DISPLAY_FRACTION * radius


def set_camera_lens(cam_data, camera, mm_per_unit=1000.0):
    """Depth of field of a plan's camera entry (``focus_distance``, ``f_number``: lens optics on)
    on Blender camera data; off for a pinhole plan. Blender makes the aperture lens / f-stop
    reading the lens's millimetres as thousandths of a scene unit, so the f-stop given to it is
    the plan's times mm_per_unit / 1000 (the same aperture in scene units)."""
    f_number = camera.get("f_number")
    cam_data.dof.use_dof = bool(f_number)
    if f_number:
        cam_data.dof.focus_object = None
        cam_data.dof.focus_distance = float(camera["focus_distance"])
        cam_data.dof.aperture_fstop = float(f_number) * float(mm_per_unit) / 1000.0
        cam_data.dof.aperture_blades = 0          # a round aperture, as the blur model's


def build_result(scene, object_name, report):
    """One parent collection for the object, a child per subnetwork holding its camera objects.

    Replaces that object's previous result; the user's own objects are not touched. Writes the
    Blender object names back into ``report['cameras']``. Returns the parent collection.
    """
    clear_result(object_name)
    settings = dict(report["settings"])
    settings["_sphere_radius"] = report["object"]["sphere_radius"]
    parent = bpy.data.collections.new(f"Camera plan: {object_name}")
    parent[PLAN_FOR] = object_name
    parent[RESOLUTION] = list(settings["resolution"])
    scene.collection.children.link(parent)
    children = {}
    for i, c in enumerate(report["cameras"]):
        sub = int(c["subnetwork"])
        if sub not in children:
            label = f"subnetwork {sub}" if sub >= 0 else "given cameras"
            child = bpy.data.collections.new(f"{object_name}: {label}")
            child[SUBNETWORK] = sub
            child.color_tag = COLOR_TAGS[sub % 8] if sub >= 0 else 'NONE'
            parent.children.link(child)
            children[sub] = child
        data = bpy.data.cameras.new(c["name"])
        set_camera_data(data, settings)
        set_camera_lens(data, c, report.get("summary", {}).get("mm_per_unit", 1000.0))
        ob = bpy.data.objects.new(c["name"], data)
        ob.matrix_world = Matrix(c["matrix_world"])
        ob[SUBNETWORK] = sub
        ob[CAMERA_INDEX] = i
        ob.color = subnetwork_rgba(sub)
        children[sub].objects.link(ob)
        c["name"] = ob.name
    camera_draw.add_handler()      # planned cameras drawn in their subnetwork's colour
    return parent


def result_cameras(object_name):
    """Camera objects of the current plan for an object, in report order."""
    cams = []
    for parent in result_collections(object_name):
        for coll in parent.children_recursive:
            cams.extend(o for o in coll.objects if o.type == 'CAMERA' and o.get(SUBNETWORK) is not None)
    return sorted(cams, key=lambda o: o.get(CAMERA_INDEX, 0))


IMPORTERS = {
    ".obj": lambda p: bpy.ops.wm.obj_import(filepath=p),
    ".ply": lambda p: bpy.ops.wm.ply_import(filepath=p),
    ".stl": lambda p: bpy.ops.wm.stl_import(filepath=p),
    ".glb": lambda p: bpy.ops.import_scene.gltf(filepath=p),
    ".gltf": lambda p: bpy.ops.import_scene.gltf(filepath=p),
}


def load_mesh_file(path):
    """Open a .blend or import a mesh file into an empty scene. Raises ValueError with a
    one-line message."""
    if not os.path.isfile(path):
        raise ValueError(f"mesh file not found: {path}")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".blend":
        try:
            bpy.ops.wm.open_mainfile(filepath=path)
        except RuntimeError as exc:
            raise ValueError(f"cannot open {path}: {str(exc).strip().splitlines()[-1]}") from None
        return
    if ext not in IMPORTERS:
        raise ValueError(f"unsupported mesh format {ext!r} (.obj .ply .stl .glb .gltf .blend)")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        IMPORTERS[ext](path)
    except (RuntimeError, AttributeError) as exc:
        raise ValueError(f"cannot import {path}: {str(exc).strip().splitlines()[-1]}") from None
    if not any(o.type == 'MESH' for o in bpy.context.scene.objects):
        raise ValueError(f"{path} contains no mesh")


def pick_object(scene, name=None):
    """The object to plan for and a note saying which one was taken among several meshes (or
    None): by name, else the only mesh, else the active mesh. Raises ValueError naming the
    meshes there are."""
    meshes = sorted(o.name for o in scene.objects if o.type == 'MESH')
    listing = ", ".join(meshes[:20]) + (", ..." if len(meshes) > 20 else "") or "none"
    if name:
        ob = scene.objects.get(name)
        if ob is None:
            raise ValueError(f"no object named {name!r} in the scene (meshes: {listing})")
        return ob, None
    if len(meshes) == 1:
        return scene.objects[meshes[0]], None
    if not meshes:
        raise ValueError("the scene has no mesh object")
    active = bpy.context.view_layer.objects.active if bpy.context.view_layer else None
    if active is not None and active.type == 'MESH':
        return active, (f"planning for the active mesh {active.name!r} of {len(meshes)} "
                        f"(pass --object NAME for another: {listing})")
    raise ValueError(f"the scene has {len(meshes)} meshes and none is active: pass --object NAME "
                     f"(one of: {listing})")
