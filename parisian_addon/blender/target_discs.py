"""The validation's targets: a disc (``SEGMENTS``-gon fan) per plan target, on the plane of its
face through the target point, lifted along the normal onto the surface under it plus ``LIFT``
times its radius (``disc_lifts``: no depth fighting, no part sunk into a curved surface; the
lifted centre is the reference position the errors are measured from), sized by
``measure.disc_radii``, kept inside its face (but not below half its size: small faces would
give invisible discs; a disc that overhangs onto a rising surface is lifted, one partly hidden
is not measured) and at most a quarter of the distance to the nearest other target
(neighbouring blobs stay apart at low resolutions). All discs are one mesh object in their own
collection (``add_targets``, ``remove_targets``). Lengths are in scene units.
"""
from __future__ import annotations

import bpy
import numpy as np

from ..core import measure

COLLECTION = "Parisian validation targets"
TAG = "parisian_validation_temp"
SEGMENTS = 32
LIFT = 0.05            # disc lift along the normal, in disc radii
EDGE_SHARE = 0.8       # a disc's radius at most this share of its distance to the face's edges
SPACING_SHARE = 0.25   # ... and this share of the distance to the nearest other target
MIN_SHARE = 0.5        # the face-edge cap never makes a disc smaller than this share of its size;
                       # a disc the spacing cap makes smaller is not measured ("crowded")
WHITE = (1.0, 1.0, 1.0, 1.0)


def tangents(n):
    """Two unit vectors spanning the plane normal to n."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def disc_limits(md, report):
    """Per target, EDGE_SHARE times the distance from its point to its face's edges (world
    units) on the mesh data ``md``; inf where the report gives no face index."""
    out = np.full(len(report["targets"]), np.inf)
    for i, t in enumerate(report["targets"]):
        f = t.get("face")
        if f is not None and 0 <= f < len(md.polygons):
            out[i] = EDGE_SHARE * measure.edge_distance(md.vertices, md.polygons[f], t["position"])
    return out


def disc_lifts(md, report, centers, normals, radii, points=8):
    """Per disc, how far (scene units) to lift it along its normal so that it lies on top of the
    surface under it: the highest point of the mesh above the disc's plane under its centre and
    ``points`` points on each of two rings (half and full radius), found by casting rays down
    the normal from one radius above, and at least the highest vertex of its own face above that
    plane (a twisted quad is rendered along a diagonal that the BVH may not share), plus LIFT
    radii. Curved or non-planar faces would otherwise hide part of a flat disc."""
    tree = md.blocked.tree
    ang = 2 * np.pi * np.arange(points) / points
    out = np.zeros(len(centers))
    for i, (c, n, r) in enumerate(zip(centers, normals, radii)):
        if not np.isfinite(r):
            continue
        t1, t2 = tangents(n)
        ring = np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2
        pts = np.vstack([c[None], c + 0.5 * r * ring, c + r * ring]) + r * n
        f = report["targets"][i].get("face")
        top = 0.0
        if f is not None and 0 <= f < len(md.polygons):
            top = max(0.0, float(np.max((md.vertices[md.polygons[f]] - c) @ n)))
        for p in pts:
            hit = tree.ray_cast(tuple(p), tuple(-n), 2 * r)
            if hit[0] is not None:
                top = max(top, r - hit[3])
        out[i] = top + LIFT * r
    return out


def disc_sizes(md, report, P_true, X, n, target_px):
    """Per target, in scene units: the nominal disc radius (``target_px`` pixels across at the
    median depth of its cameras, ``measure.disc_radii``), the radius drawn (capped by its face's
    edges, though not below ``MIN_SHARE`` of nominal, and by ``SPACING_SHARE`` of the distance
    to the nearest other target) and the lift along its unit normal n (``disc_lifts``)."""
    nominal = measure.disc_radii(report, P_true, target_px)
    edge = np.maximum(disc_limits(md, report), MIN_SHARE * nominal)
    radii = np.minimum(nominal, np.minimum(edge, SPACING_SHARE * measure.nearest_distance(X)))
    return nominal, radii, disc_lifts(md, report, X, n, radii)


def rim_hidden(md, report, centers, normals, radii, camera_centers, points=8):
    """(T, C) bool: True where a ray from one of ``points`` points on the disc's rim (lifted
    like the disc, plus the planner's ray offset) to the camera centre hits the mesh. The plan
    checks the target point only; a disc whose rim is hidden is partly covered, and its
    centroid is biased, so such observations are not measured ("partial")."""
    T = len(centers)
    out = np.zeros((T, len(camera_centers)), bool)
    size = float(np.linalg.norm(np.ptp(md.vertices, axis=0)))
    ang = 2 * np.pi * np.arange(points) / points
    orig, dirs, dist, own, where = [], [], [], [], []
    for i, t in enumerate(report["targets"]):
        if not np.isfinite(radii[i]):
            continue
        t1, t2 = tangents(normals[i])
        rim = (centers[i] + 1e-5 * size * normals[i]
               + radii[i] * (np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2))
        for o in t.get("observations", []):
            c = int(o["camera"])
            d = camera_centers[c] - rim
            L = np.linalg.norm(d, axis=1)
            orig.append(rim)
            dirs.append(d / L[:, None])
            dist.append(L)
            own.append(np.full(points, t.get("face", -1)))
            where.append((i, c))
    if not where:
        return out
    hit = np.asarray(md.blocked(np.concatenate(orig), np.concatenate(dirs), np.concatenate(dist),
                                np.concatenate(own)), bool).reshape(len(where), points)
    for (i, c), h in zip(where, hit.any(axis=1)):
        out[i, c] = h
    return out


def add_targets(scene, centers, normals, radii, engine="BLENDER_WORKBENCH"):
    """One mesh object of discs (centre (T, 3), normal (T, 3), radius (T,), NaN radius: none) in
    a new collection linked to the scene; returns the collection."""
    verts, faces = [], []
    ang = 2 * np.pi * np.arange(SEGMENTS) / SEGMENTS
    for c, n, r in zip(centers, normals, radii):
        if not np.isfinite(r):
            continue
        t1, t2 = tangents(n)
        k = len(verts)
        ring = c + r * (np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2)
        verts.append(np.asarray(c, float))
        verts.extend(ring)
        faces.extend((k, k + 1 + j, k + 1 + (j + 1) % SEGMENTS) for j in range(SEGMENTS))
    coll = bpy.data.collections.new(COLLECTION)
    coll[TAG] = True
    scene.collection.children.link(coll)
    me = bpy.data.meshes.new(COLLECTION)
    me.from_pydata([tuple(v) for v in verts], [], faces)
    me.update()
    mat = bpy.data.materials.new(COLLECTION)
    mat[TAG] = True
    mat.diffuse_color = WHITE
    if engine == "CYCLES":
        mat.use_nodes = True
        nodes = mat.node_tree.nodes
        out = next(n for n in nodes if n.type == 'OUTPUT_MATERIAL')
        emit = nodes.new("ShaderNodeEmission")
        emit.inputs["Strength"].default_value = 1.0  # Raw view: white, linear in coverage
        mat.node_tree.links.new(emit.outputs[0], out.inputs["Surface"])
    me.materials.append(mat)
    ob = bpy.data.objects.new(COLLECTION, me)
    ob[TAG] = True
    ob.color = WHITE
    coll.objects.link(ob)
    return coll


def remove_targets(coll):
    """Delete a collection made by ``add_targets`` with its object, mesh and material."""
    for ob in list(coll.objects):
        me = ob.data
        bpy.data.objects.remove(ob)
        if me is not None and me.users == 0:
            mats = [m for m in me.materials if m is not None]
            bpy.data.meshes.remove(me)
            for m in mats:
                if m.get(TAG) and m.users == 0:
                    bpy.data.materials.remove(m)
    bpy.data.collections.remove(coll)
