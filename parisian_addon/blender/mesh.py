"""Mesh objects to world-space numpy arrays (``core.planner.MeshData``), BVH ray casting, the
scene's unit scale and the built-in test object."""
from __future__ import annotations

import gc
import hashlib
import itertools

import bpy
import numpy as np
from mathutils.bvhtree import BVHTree

from ..core import default_object
from ..core.network_cameras import PlanError
from ..core.problem import MeshData
from . import attributes


class BVHRayCaster:
    """``RayBlocked`` with Blender's BVH tree: True where a ray hits the mesh before ``distance``.
    Faces with a non-finite vertex are left out of the tree (they block nothing). ``centre``:
    the point the tree's single floats are relative to (default the vertices' bounding-box
    centre; ``mesh_data`` gives the target object's own, so that occluders far away do not
    coarsen the object's geometry)."""

    def __init__(self, vertices, polygons, all_triangles=False, centre=None):
        vertices = np.asarray(vertices, float)
        finite = np.isfinite(vertices).all(axis=1)
        self.face_ids = None   # tree face -> polygon index, when faces were left out
        if not finite.all():
            keep = [i for i, f in enumerate(polygons) if finite[f].all()]
            self.face_ids = np.asarray(keep, np.int64)
            polygons = [polygons[i] for i in keep]
            vertices = np.where(finite[:, None], vertices, vertices[finite][0] if finite.any() else 0.0)
        # the tree holds single floats: relative to the bounding-box centre they keep the
        # precision of the object's size wherever it sits (at 1e6 units a float's step is 1/16)
        self.origin = _box_centre(vertices) if centre is None else np.asarray(centre, float)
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
            face = _hit_faces(hits)           # the face each ray hits first, -1 for none
            blocked = face >= 0
            if own_faces is not None:
                # a hit on the ray's own face (non-planar faces rise above their centroid) does not
                # count: cast again from just past it, a few times at most
                own = np.asarray(own_faces)
                ids = self.face_ids
                start, remaining = origins.copy(), distances.copy()
                depth = np.zeros(len(hits))   # distance to the hit, for the rays cast again
                for k in range(3):
                    polygon = face if ids is None else np.where(blocked, ids[np.maximum(face, 0)], -1)
                    again = np.nonzero(blocked & (polygon == own))[0]
                    if not len(again):
                        break
                    if k == 0:
                        depth[again] = [hits[i][3] for i in again]
                    step = depth[again] + 1e-7
                    start[again] += step[:, None] * directions[again]
                    remaining[again] -= step
                    new = list(map(self.tree.ray_cast, start[again].tolist(),
                                   directions[again].tolist(),
                                   np.maximum(remaining[again], 0.0).tolist()))
                    face[again] = _hit_faces(new)
                    depth[again] = [0.0 if h[3] is None else h[3] for h in new]
                    blocked[again] = (face[again] >= 0) & (remaining[again] > 0)
        finally:
            if collecting:
                gc.enable()
        return blocked


def _hit_faces(hits):
    """The face index of each ``BVHTree.ray_cast`` result (-1 where the ray hit nothing)."""
    return np.fromiter((-1 if h[2] is None else h[2] for h in hits), np.int64, len(hits))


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


def mesh_data(obj, depsgraph=None, occluders=()) -> MeshData:
    """World-space faces of the evaluated object (modifiers, scale and rotation applied); rays
    are blocked by the object and by the ``occluders`` (mesh objects, see ``scene_occluders``)."""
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
        blocker_v, blocker_p = _with_occluders(vertices, polygons, occluders, depsgraph)
        triangles = bool(np.all(loop_total == 3)) and all(len(f) == 3 for f in
                                                            blocker_p[len(polygons):])
        return MeshData(obj.name, vertices, polygons, centers, normals, areas,
                        attributes.read_regions(me),
                        BVHRayCaster(blocker_v, blocker_p, triangles, _box_centre(vertices)),
                        occluders=[o.name for o in occluders],
                        modifiers=[m.name for m in obj.modifiers if m.show_viewport],
                        geometry_key=_geometry_key(blocker_v, blocker_p),
                        blocker_vertices=blocker_v,
                        regions_tagged=attributes.regions_tagged(obj))
    finally:
        bpy.data.meshes.remove(me)


def _box_centre(vertices):
    """The centre of the bounding box of the finite vertices (V, 3), or the origin."""
    v = vertices[np.isfinite(vertices).all(axis=1)]
    return 0.5 * (v.min(0) + v.max(0)) if len(v) else np.zeros(3)


def scene_occluders(scene, target, spec="all"):
    """The mesh objects that block rays besides ``target``: "all" every other mesh visible in the
    view layer, "none" nothing, else the meshes of the collection of that name. Raises ValueError
    for an unknown collection."""
    if spec == "none":
        return []
    if spec == "all":
        objs = [o for o in scene.objects if o.visible_get()]
    else:
        coll = bpy.data.collections.get(spec)
        if coll is None:
            names = ", ".join(sorted(c.name for c in bpy.data.collections)) or "none"
            raise ValueError(f"no collection named {spec!r} for --occluders (all, none or one "
                             f"of: {names})")
        objs = list(coll.all_objects)
    return [o for o in objs if o.type == 'MESH' and o is not target and len(o.data.polygons)
            and not o.get(attributes.RENDER_TEMP)]


def _world_polygons(obj, depsgraph):
    """World-space vertices (V, 3) and polygons (vertex index lists) of an evaluated object."""
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        co = np.empty(len(me.vertices) * 3)
        me.vertices.foreach_get("co", co)
        M = np.array([list(r) for r in obj.matrix_world], float)
        v = co.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3]
        loop_total = np.empty(len(me.polygons), np.int64)
        me.polygons.foreach_get("loop_total", loop_total)
        corners = np.empty(len(me.loops), np.int64)
        me.loops.foreach_get("vertex_index", corners)
        return v, _polygon_lists(corners, loop_total)
    finally:
        ev.to_mesh_clear()


def _with_occluders(vertices, polygons, occluders, depsgraph):
    """The target's faces first (so a hit's face index below len(polygons) is the target's), then
    every occluder's."""
    if not occluders:
        return vertices, polygons
    vs, ps, base = [vertices], list(polygons), len(vertices)
    for o in occluders:
        v, p = _world_polygons(o, depsgraph)
        vs.append(v)
        ps.extend([[i + base for i in f] for f in p])
        base += len(v)
    return np.concatenate(vs), ps


def _geometry_key(vertices, polygons):
    """A digest of the ray-blocking geometry (keys the visibility database cache)."""
    h = hashlib.sha1(np.ascontiguousarray(vertices, np.float64).tobytes())
    h.update(np.asarray([len(f) for f in polygons], np.int64).tobytes())
    h.update(np.fromiter(itertools.chain.from_iterable(polygons), np.int64).tobytes())
    return h.hexdigest()


def _polygon_lists(corner_verts, loop_total):
    """Vertex index lists of the faces from the corners' vertices and the face sizes; one
    ``tolist`` of a reshaped array when every face has the same size (a 200k-face scan)."""
    k = int(loop_total[0])
    if np.all(loop_total == k):
        return corner_verts.reshape(-1, k).tolist()
    return [p.tolist() for p in np.split(corner_verts, np.cumsum(loop_total)[:-1])]


def mm_per_unit(scene):
    """Millimetres per scene unit (the scene's unit scale: 1 unit = scale_length metres), without
    the float32 noise of the stored scale (0.001 -> 1.0 mm, not 1.0000000475)."""
    return float(f"{float(scene.unit_settings.scale_length) * 1000.0:.7g}")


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
