"""Test objects nobody tuned the planner for (issue 9), built deterministically.

Every builder returns ``(vertices, faces)``: vertices (V, 3) float in scene units, faces (F, k)
int, each row the vertex indices of one face in its winding order (counter-clockwise seen from
the side its normal points to). ``link(name, vertices, faces)`` puts one into the current bpy
scene as a mesh object. Only ``suzanne`` needs ``bpy``; the others are numpy only.

- ``scan(frequency)``: a lumpy, bust-like blob (a geodesic sphere, 20 f^2 triangles, displaced by
  smooth seeded noise and stretched), with a seeded ~8 % of its faces wound the wrong way, as real
  scans have; ``scan(14)`` has 3920 faces, ``scan(100)`` (``dense_scan``) 200,000.
- ``open_terrain()``: a height field with a square hole and a vertical fin standing on one grid
  line (edges shared by three faces): 1048 quads, open and non-manifold.
- ``suzanne(levels)``: Blender's monkey with ``levels`` of Catmull-Clark subdivision applied.
- ``cavity_box()``: a closed box whose inner chamber opens to the outside only through a narrow
  slot (a tunnel along +X): 3032 quads.
- ``flipped_default()``: the built-in default object with every face wound the other way.
"""
from __future__ import annotations

import numpy as np

from parisian_addon.core import default_object

SCAN_FLIPPED_SHARE = 0.08


# ---------------------------------------------------------------- the scan

def _icosahedron():
    t = (1.0 + 5.0 ** 0.5) / 2.0
    v = np.array([(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
                  (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)], float)
    f = np.array([(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9),
                  (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2),
                  (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
                  (8, 6, 7), (9, 8, 1)])
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


def geodesic_sphere(frequency):
    """Unit geodesic sphere: every icosahedron face split into frequency^2 triangles (20 f^2
    faces, outward winding), vertices shared between neighbouring faces."""
    f = int(frequency)
    v0, tri = _icosahedron()
    i, j = np.meshgrid(np.arange(f + 1), np.arange(f + 1), indexing="ij")
    keep = i + j <= f
    i, j = i[keep], j[keep]                     # barycentric grid points of one face
    local = -np.ones((f + 1, f + 1), np.int64)
    local[i, j] = np.arange(len(i))
    a, b = np.meshgrid(np.arange(f), np.arange(f), indexing="ij")
    up = (a + b) <= f - 1
    down = (a + b) <= f - 2
    small = np.concatenate([
        np.stack([local[a[up], b[up]], local[a[up] + 1, b[up]], local[a[up], b[up] + 1]], 1),
        np.stack([local[a[down] + 1, b[down]], local[a[down] + 1, b[down] + 1],
                  local[a[down], b[down] + 1]], 1)])
    P = v0[tri]                                  # (20, 3 corners, 3)
    w = np.stack([f - i - j, i, j], 1) / f       # (n, 3) weights of corners 0, 1, 2
    pts = np.einsum("nk,fkd->fnd", w, P).reshape(-1, 3)
    faces = (small[None] + (np.arange(20) * len(i))[:, None, None]).reshape(-1, 3)
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    _, first, inverse = np.unique(np.round(pts, 9), axis=0, return_index=True,
                                  return_inverse=True)
    order = np.argsort(first)                    # keep the vertices in first-seen order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return pts[first[order]], rank[inverse.reshape(-1)][faces]


def scan_radius(u, seed=0):
    """Radius of the scan's surface along unit directions u (N, 3): 1 plus a sum of twelve
    seeded smooth lumps (amplitude 0.03 each, spatial frequency 1.5-3.5)."""
    rng = np.random.default_rng(seed)
    k = rng.normal(size=(12, 3))
    k *= rng.uniform(1.5, 3.5, size=(12, 1)) / np.linalg.norm(k, axis=1, keepdims=True)
    phase = rng.uniform(0, 2 * np.pi, size=12)
    return 1.0 + 0.03 * np.sin(np.asarray(u) @ k.T + phase).sum(1)


SCAN_STRETCH = np.array([0.12, 0.10, 0.16])   # half sizes (scene units, ~ metres): bust-like


def scan(frequency=14, seed=0):
    """The scan-like blob (20 f^2 triangles): noise-displaced, stretched, centred at (0, 0, 0.16)
    and standing on z ~ 0, with ``SCAN_FLIPPED_SHARE`` of its faces (seeded) wound inwards."""
    u, faces = geodesic_sphere(frequency)
    verts = u * scan_radius(u, seed)[:, None] * SCAN_STRETCH + [0.0, 0.0, 0.16]
    rng = np.random.default_rng(seed + 1)
    flip = rng.random(len(faces)) < SCAN_FLIPPED_SHARE
    faces = faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return verts, faces


def scan_flipped(frequency=14, seed=0):
    """Which faces of ``scan(frequency, seed)`` are wound inwards (F,) bool."""
    rng = np.random.default_rng(seed + 1)
    return rng.random(20 * int(frequency) ** 2) < SCAN_FLIPPED_SHARE


def dense_scan(seed=0):
    """The scan at 200,000 faces (frequency 100) for the scale benchmark."""
    return scan(100, seed)


# ---------------------------------------------------------------- open, non-manifold terrain

TERRAIN_N = 32            # quads per side
TERRAIN_HOLE = (14, 18)   # the hole: quads [14, 18) x [14, 18)
TERRAIN_FIN = (4, 4, 24, 2)  # fin on grid line x index 4, along y from index 4 to 24, 2 quads high


def open_terrain():
    """A 1 x 1 height field (z = 0.08 sin(3x) cos(2y), 32 x 32 quads) with a 4 x 4-quad hole,
    and a vertical fin of 20 x 2 quads (0.05 units each) standing on a grid line: 1048 quads."""
    n = TERRAIN_N
    s = np.linspace(-0.5, 0.5, n + 1)
    X, Y = np.meshgrid(s, s, indexing="ij")
    Z = 0.08 * np.sin(3 * X) * np.cos(2 * Y)
    verts = [np.stack([X, Y, Z], -1).reshape(-1, 3)]
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1)
    h0, h1 = TERRAIN_HOLE
    keep = np.ones((n, n), bool)
    keep[h0:h1, h0:h1] = False
    faces = [quads[keep]]
    gx, y0, y1, levels = TERRAIN_FIN
    base = idx[gx, y0:y1 + 1]                       # terrain vertices the fin stands on
    rows = [base]
    for k in range(1, levels + 1):
        top = verts[0][base] + [0.0, 0.0, 0.05 * k]
        start = sum(len(v) for v in verts)
        verts.append(top)
        rows.append(np.arange(start, start + len(top)))
    for lo, hi in zip(rows[:-1], rows[1:]):
        faces.append(np.stack([lo[:-1], lo[1:], hi[1:], hi[:-1]], 1))
    return np.concatenate(verts), np.concatenate(faces)


def terrain_expected_edges():
    """(boundary edges, edges shared by three faces) of ``open_terrain`` by construction."""
    n, (h0, h1) = TERRAIN_N, TERRAIN_HOLE
    _, y0, y1, levels = TERRAIN_FIN
    fin_len = y1 - y0
    boundary = 4 * n + 4 * (h1 - h0) + (2 * levels + fin_len)   # outer, hole, fin sides and top
    return boundary, fin_len


# ---------------------------------------------------------------- the box with a hidden cavity

CELL = 0.05
OUTER, INNER = 0.5, 0.25                      # half sizes of the box and of its chamber
SLOT_Y, SLOT_Z = 0.05, 0.05                   # half sizes of the slot (tunnel along +X)


def _grid_rect(origin, eu, ev, skip=None):
    """Quads of CELL size over origin + [0,1] eu + [0,1] ev (outside = eu x ev); ``skip(u, v)``
    with cell-centre coordinates (along eu, ev, in units) drops cells (a hole)."""
    origin, eu, ev = (np.asarray(a, float) for a in (origin, eu, ev))
    nu = int(round(np.linalg.norm(eu) / CELL))
    nv = int(round(np.linalg.norm(ev) / CELL))
    i, j = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
    verts = origin + (i[..., None] / nu) * eu + (j[..., None] / nv) * ev
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1)
    if skip is not None:
        cu = (np.arange(nu) + 0.5) / nu
        cv = (np.arange(nv) + 0.5) / nv
        centres = origin + cu[:, None, None] * eu + cv[None, :, None] * ev
        quads = quads[~skip(centres)]
    return verts.reshape(-1, 3), quads.reshape(-1, 4)


def _cube(h, outward, skip_px=None):
    """Six faces of the cube [-h, h]^3 (normals outward or inward), the +X face with a hole."""
    x, y, z = np.eye(3) * 2 * h
    o = np.full(3, -h)
    sides = [(o, z, y), (o, x, z), (o, y, x),                          # -X, -Y, -Z
             (o + x, y, z), (o + y, z, x), (o + z, x, y)]              # +X, +Y, +Z
    out = []
    for k, (origin, eu, ev) in enumerate(sides):
        if not outward:
            eu, ev = ev, eu
        out.append(_grid_rect(origin, eu, ev, skip_px if k == 3 else None))
    return out


def _in_slot(p):
    return (np.abs(p[..., 1]) < SLOT_Y) & (np.abs(p[..., 2]) < SLOT_Z)


def cavity_box():
    """A closed 1 x 1 x 1 box centred at the origin with a 0.5-unit inner chamber (normals into
    the chamber) joined to the +X face by a 0.1 x 0.1 x 0.25 tunnel: 3032 quads, a watertight
    surface. A straight line through the tunnel is at most atan(sqrt(0.1^2 + 0.1^2) / 0.25) =
    29.5 degrees from +X, so the chamber is seen from nowhere else."""
    parts = _cube(OUTER, True, _in_slot) + _cube(INNER, False, _in_slot)
    L = OUTER - INNER
    ex = np.array([L, 0, 0])
    ey, ez = np.array([0, 2 * SLOT_Y, 0]), np.array([0, 0, 2 * SLOT_Z])
    o = np.array([INNER, -SLOT_Y, -SLOT_Z])
    # tunnel walls, normals towards the tunnel's axis
    parts += [_grid_rect(o, ez, ex), _grid_rect(o + ey, ex, ez),
              _grid_rect(o, ex, ey), _grid_rect(o + ez, ey, ex)]
    return _merge(parts)


def _merge(parts):
    verts, faces, offset = [], [], 0
    for v, q in parts:
        verts.append(v)
        faces.append(q + offset)
        offset += len(v)
    verts, faces = np.concatenate(verts), np.concatenate(faces)
    unique, inverse = np.unique(np.round(verts, 9), axis=0, return_inverse=True)
    return unique, inverse.reshape(-1)[faces]


def in_box_material(p):
    """True where points p (N, 3) lie inside the cavity box's material (closed form)."""
    p = np.asarray(p)
    a = np.abs(p)
    in_outer = (a < OUTER).all(-1)
    in_chamber = (a < INNER).all(-1)
    in_tunnel = (p[..., 0] >= INNER) & _in_slot(p)
    return in_outer & ~in_chamber & ~in_tunnel


# ---------------------------------------------------------------- flipped default object

def flipped_default():
    """The built-in default object (896 quads) with every face's winding reversed, so every
    normal points into the material."""
    verts, faces, _ = default_object.build()
    return verts, faces[:, ::-1].copy()


def in_default_material(p):
    """True where points p (N, 3) lie inside the default object's material (closed form: the
    block [-0.5, 0.5] x [-0.3, 0.3] x [0, 0.5] minus the channel |x| < 0.25, z > 0.3)."""
    p = np.asarray(p)
    block = ((np.abs(p[..., 0]) < 0.5) & (np.abs(p[..., 1]) < 0.3)
             & (p[..., 2] > 0) & (p[..., 2] < 0.5))
    channel = (np.abs(p[..., 0]) < 0.25) & (p[..., 2] > 0.3)
    return block & ~channel


# ---------------------------------------------------------------- Suzanne (needs bpy)

def suzanne(levels=2):
    """Blender's monkey (500 faces) with ``levels`` of Catmull-Clark subdivision applied: 1968
    quads at level 1, 7872 at level 2. Builds and removes a temporary object."""
    import bpy
    import bmesh  # importable once bpy is

    bm = bmesh.new()
    bmesh.ops.create_monkey(bm)
    me = bpy.data.meshes.new("_suzanne_tmp")
    bm.to_mesh(me)
    bm.free()
    obj = bpy.data.objects.new("_suzanne_tmp", me)
    bpy.context.scene.collection.objects.link(obj)
    try:
        mod = obj.modifiers.new("subsurf", 'SUBSURF')
        mod.levels = levels
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        out = ev.to_mesh()
        try:
            return _read_mesh(out)
        finally:
            ev.to_mesh_clear()
    finally:
        bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(me)


def _read_mesh(me):
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    total = np.empty(len(me.polygons), np.int64)
    me.polygons.foreach_get("loop_total", total)
    corner = np.empty(len(me.loops), np.int64)
    me.loops.foreach_get("vertex_index", corner)
    if not np.all(total == total[0]):
        raise ValueError("faces of mixed sizes")
    return co.reshape(-1, 3), corner.reshape(-1, int(total[0]))


# ---------------------------------------------------------------- into the scene

def link(name, vertices, faces, context=None):
    """A new mesh object ``name`` with these faces, linked to the scene's collection (foreach_set,
    so a 200k-face mesh takes well under a second)."""
    import bpy

    context = context or bpy.context
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(vertices))
    me.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    me.loops.add(faces.size)
    me.loops.foreach_set("vertex_index", faces.astype(np.int32).ravel())
    me.polygons.add(len(faces))
    me.polygons.foreach_set("loop_start", (np.arange(len(faces)) * faces.shape[1]).astype(np.int32))
    me.update(calc_edges=True)   # no validate(): it would turn NaN coordinates into 0
    obj = bpy.data.objects.new(name, me)
    context.scene.collection.objects.link(obj)
    return obj


def write_obj(path, vertices, faces):
    """Write an OBJ file (1-based indices, full float precision) in the OBJ convention, +Y up:
    (x, y, z) is written as (x, z, -y), so Blender's importer gives back (x, y, z)."""
    with open(path, "w") as f:
        f.write("o mesh\n")
        for x, y, z in np.asarray(vertices, float):
            f.write("v %r %r %r\n" % (float(x), float(z), float(-y)))
        for face in np.asarray(faces):
            f.write("f " + " ".join(str(int(i) + 1) for i in face) + "\n")


def open_cup(radius=0.04, height=0.09, segments=32):
    """An open cup (scene units ~ metres): a cylinder wall and a bottom disc, open at the top,
    every face wound outwards; an open mesh, so each side of a face is its own target. Returns
    (vertices (V, 3), triangles (F, 3))."""
    a = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(segments)], 1)
    top = ring + [0.0, 0.0, height]
    vertices = np.vstack([ring, top, [[0.0, 0.0, 0.0]]])
    centre = 2 * segments
    faces = []
    for i in range(segments):
        j = (i + 1) % segments
        faces += [[i, j, segments + j], [i, segments + j, segments + i]]   # wall, outwards
        faces.append([centre, j, i])                                       # bottom, down
    return vertices, np.array(faces)


BUILDERS = {"scan": scan, "open_terrain": open_terrain, "suzanne": suzanne,
            "cavity_box": cavity_box, "flipped_default": flipped_default,
            "dense_scan": dense_scan, "open_cup": open_cup}
