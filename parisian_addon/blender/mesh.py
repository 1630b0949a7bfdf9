"""Mesh objects to world-space numpy arrays, the region face attribute, BVH ray casting."""
from __future__ import annotations

import gc

import bpy
import numpy as np
from mathutils.bvhtree import BVHTree

from ..core import default_object
from ..core.planner import MeshData, PlanError
from ..core.regions import REGION_ATTRIBUTE


class BVHRayCaster:
    """``RayBlocked`` with Blender's BVH tree: True where a ray hits the mesh before ``distance``."""

    def __init__(self, vertices, polygons):
        self.tree = BVHTree.FromPolygons([tuple(v) for v in vertices], polygons, all_triangles=False)

    def __call__(self, origins, directions, distances, own_faces=None):
        # map() calls ray_cast from C; the collector would rescan the many result tuples
        collecting = gc.isenabled()
        gc.disable()
        try:
            origins = np.asarray(origins, float)
            directions = np.asarray(directions, float)
            distances = np.asarray(distances, float)
            hits = list(map(self.tree.ray_cast, origins.tolist(), directions.tolist(),
                            distances.tolist()))
            blocked = np.array([h[0] is not None for h in hits], dtype=bool)
            if own_faces is not None:
                # a hit on the ray's own face (non-planar faces rise above their centroid) does not
                # count: cast again from just past it, a few times at most
                own = np.asarray(own_faces)
                start, remaining = origins.copy(), distances.copy()
                for _ in range(3):
                    again = np.array([i for i in np.nonzero(blocked)[0] if hits[i][2] == own[i]],
                                     dtype=np.int64)
                    if not len(again):
                        break
                    step = np.array([hits[i][3] for i in again]) + 1e-7
                    start[again] += step[:, None] * directions[again]
                    remaining[again] -= step
                    new = list(map(self.tree.ray_cast, start[again].tolist(),
                                   directions[again].tolist(),
                                   np.maximum(remaining[again], 0.0).tolist()))
                    for k, i in enumerate(again):
                        hits[i] = new[k]
                        blocked[i] = new[k][0] is not None and remaining[i] > 0
        finally:
            if collecting:
                gc.enable()
        return blocked


def check_object(obj):
    """A one-line reason why ``obj`` cannot be planned for, or None."""
    if obj is None:
        return "no object: select a mesh object"
    if obj.type != 'MESH':
        return f"{obj.name!r} is a {obj.type.lower()}, not a mesh"
    if obj.mode == 'EDIT':
        return f"{obj.name!r} is in edit mode: switch to object mode first"
    if len(obj.data.polygons) == 0:
        return f"mesh {obj.name!r} has no faces"
    return None


def mesh_data(obj, depsgraph=None) -> MeshData:
    """World-space faces of the evaluated object (modifiers, scale and rotation applied)."""
    reason = check_object(obj)
    if reason:
        raise PlanError(reason)
    depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        me = me.copy()  # to_mesh() data is owned by the evaluated object; transform a copy
    finally:
        ev.to_mesh_clear()
    try:
        me.transform(obj.matrix_world)
        if obj.matrix_world.determinant() < 0:
            me.flip_normals()
        nv, nf = len(me.vertices), len(me.polygons)
        if nf == 0:
            raise PlanError(f"mesh {obj.name!r} has no faces after its modifiers")
        co = np.empty(nv * 3)
        me.vertices.foreach_get("co", co)
        centers, normals, areas = np.empty(nf * 3), np.empty(nf * 3), np.empty(nf)
        me.polygons.foreach_get("center", centers)
        me.polygons.foreach_get("normal", normals)
        me.polygons.foreach_get("area", areas)
        loop_total = np.empty(nf, np.int64)
        me.polygons.foreach_get("loop_total", loop_total)
        corner_verts = np.empty(len(me.loops), np.int64)
        me.loops.foreach_get("vertex_index", corner_verts)
        starts = np.concatenate([[0], np.cumsum(loop_total)[:-1]])
        polygons = [corner_verts[s:s + t].tolist() for s, t in zip(starts, loop_total)]
        region = None
        attr = me.attributes.get(REGION_ATTRIBUTE)
        if attr is not None and attr.domain == 'FACE' and len(attr.data) == nf:
            region = np.empty(nf, np.int64) if attr.data_type == 'INT' else np.empty(nf)
            attr.data.foreach_get("value", region)
            region = region.astype(np.int64)
        vertices = co.reshape(-1, 3)
        return MeshData(obj.name, vertices, polygons, centers.reshape(-1, 3),
                        normals.reshape(-1, 3), areas, region, BVHRayCaster(vertices, polygons))
    finally:
        bpy.data.meshes.remove(me)


def write_regions(obj, face_region):
    """Store face regions as the integer face attribute on the object's own mesh (when its face
    count matches; topology-changing modifiers keep the regions in memory only). Returns True if
    written."""
    me = obj.data
    if len(me.polygons) != len(face_region):
        return False
    attr = me.attributes.get(REGION_ATTRIBUTE)
    if attr is not None and (attr.domain != 'FACE' or attr.data_type != 'INT'):
        me.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = me.attributes.new(REGION_ATTRIBUTE, 'INT', 'FACE')
    attr.data.foreach_set("value", np.asarray(face_region, np.int32))
    me.update()
    return True


REGION_COLORS = [(0.90, 0.30, 0.25), (0.25, 0.60, 0.90), (0.35, 0.80, 0.35), (0.95, 0.75, 0.20),
                 (0.70, 0.40, 0.85), (0.30, 0.85, 0.80), (0.95, 0.50, 0.70), (0.60, 0.55, 0.35)]


def region_color(index):
    """A distinct RGB colour per region (cycles after eight, lighter each cycle)."""
    base = REGION_COLORS[index % len(REGION_COLORS)]
    k = index // len(REGION_COLORS)
    return tuple(min(1.0, c + 0.12 * k) for c in base)


def remove_attribute(me, name):
    """Remove every attribute called ``name`` (any domain or type)."""
    old = me.attributes.get(name)
    while old is not None:
        me.attributes.remove(old)
        old = me.attributes.get(name)


def write_face_colors(obj, name, face_rgb, active=True):
    """One colour per face (linear RGB) as a FLOAT_COLOR attribute on the face corners: Blender's
    viewport shows colour attributes of the point and corner domains only. Returns False (and
    writes nothing) when the face count differs from the mesh's."""
    me = obj.data
    F = len(me.polygons)
    if len(face_rgb) != F:
        return False
    loop_total = np.empty(F, np.int64)
    me.polygons.foreach_get("loop_total", loop_total)
    rgba = np.ones((F, 4), np.float32)
    rgba[:, :3] = face_rgb
    remove_attribute(me, name)
    attr = me.color_attributes.new(name, 'FLOAT_COLOR', 'CORNER')
    attr.data.foreach_set("color", np.repeat(rgba, loop_total, axis=0).ravel())
    if active:
        me.color_attributes.active_color = attr
    me.update()
    return True


def create_default_object(context=None, name=default_object.NAME):
    """Link the built-in concave test object (with its six regions) into the scene."""
    context = context or bpy.context
    verts, faces, regions = default_object.build()
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts.tolist(), [], faces.tolist())
    me.update()
    obj = bpy.data.objects.new(name, me)
    context.scene.collection.objects.link(obj)
    write_regions(obj, regions)
    return obj
