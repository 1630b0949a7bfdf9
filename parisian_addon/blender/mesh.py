"""Mesh objects to world-space numpy arrays (``core.planner.MeshData``), BVH ray casting, the
scene's unit scale and the built-in test object."""
from __future__ import annotations

import gc

import bpy
import numpy as np
from mathutils.bvhtree import BVHTree

from ..core import default_object
from ..core.planner import MeshData, PlanError
from . import attributes


class BVHRayCaster:
    """``RayBlocked`` with Blender's BVH tree: True where a ray hits the mesh before ``distance``."""

    def __init__(self, vertices, polygons, all_triangles=False):
        # the tree holds single floats: relative to the bounding-box centre they keep the
        # precision of the object's size wherever it sits (at 1e6 units a float's step is 1/16)
        vertices = np.asarray(vertices, float)
        self.origin = 0.5 * (vertices.min(0) + vertices.max(0))
        # plain nested lists convert fastest (numpy rows go through the sequence protocol)
        self.tree = BVHTree.FromPolygons((vertices - self.origin).tolist(), polygons,
                                         all_triangles=all_triangles)

    def __call__(self, origins, directions, distances, own_faces=None):
        # map() calls ray_cast from C; the collector would rescan the many result tuples
        collecting = gc.isenabled()
        gc.disable()
        try:
            origins = np.asarray(origins, float) - self.origin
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
        centers, normals, areas = attributes.face_geometry(me, np.eye(4))
        loop_total = np.empty(nf, np.int64)
        me.polygons.foreach_get("loop_total", loop_total)
        corner_verts = np.empty(len(me.loops), np.int64)
        me.loops.foreach_get("vertex_index", corner_verts)
        polygons = _polygon_lists(corner_verts, loop_total)
        vertices = co.reshape(-1, 3)
        triangles = bool(np.all(loop_total == 3))
        return MeshData(obj.name, vertices, polygons, centers, normals, areas,
                        attributes.read_regions(me), BVHRayCaster(vertices, polygons, triangles))
    finally:
        bpy.data.meshes.remove(me)


def _polygon_lists(corner_verts, loop_total):
    """Vertex index lists of the faces from the corners' vertices and the face sizes; one
    ``tolist`` of a reshaped array when every face has the same size (a 200k-face scan)."""
    k = int(loop_total[0])
    if np.all(loop_total == k):
        return corner_verts.reshape(-1, k).tolist()
    return [p.tolist() for p in np.split(corner_verts, np.cumsum(loop_total)[:-1])]


def mm_per_unit(scene):
    """Millimetres per scene unit (the scene's unit scale: 1 unit = scale_length metres)."""
    return float(scene.unit_settings.scale_length) * 1000.0


def create_default_object(context=None, name=default_object.NAME):
    """Link the built-in concave test object (with its six regions) into the scene."""
    context = context or bpy.context
    verts, faces, regions = default_object.build()
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts.tolist(), [], faces.tolist())
    me.update()
    obj = bpy.data.objects.new(name, me)
    context.scene.collection.objects.link(obj)
    attributes.write_regions(obj, regions)
    return obj
