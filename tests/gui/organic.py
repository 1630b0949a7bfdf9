"""An organic test object (a scan-like blob): a lumpy closed surface with a flat underside that
faces straight down, as a scanned object standing on a table has. With the default elevation
band (0 to 80 degrees) the underside cannot be captured; lowering the elevation limit fixes it.
Used by the UI tests (``bpy`` wheel) and the real-GUI test (Blender 4.3)."""
import math

import bpy
import numpy as np

NAME = "Scan"
FLOOR_Z = -0.45          # the underside: z clipped at this height (metres), a flat disc
REAL_SCALE = 0.125       # make_blob(scale=REAL_SCALE): about 0.25 m across, a real scan's size


def blob_geometry(n_lon=24, n_lat=14, seed=3):
    """(vertices (V, 3), faces [tuple]) of the blob: a unit sphere with low-frequency bumps
    (a few per hemisphere, up to 6 % of the radius), squashed in z and clipped flat below."""
    rng = np.random.default_rng(seed)
    k = rng.normal(size=(4, 3))
    ph = rng.uniform(0, 2 * math.pi, 4)
    verts = [(0.0, 0.0, 1.0)]
    for i in range(1, n_lat):
        th = math.pi * i / n_lat
        for j in range(n_lon):
            phi = 2 * math.pi * j / n_lon
            verts.append((math.sin(th) * math.cos(phi), math.sin(th) * math.sin(phi), math.cos(th)))
    verts.append((0.0, 0.0, -1.0))
    v = np.array(verts)
    bump = 1.0 + 0.06 * np.tanh(np.sin(v @ k.T * 2.0 + ph).sum(1) / 2.0)
    v = v * bump[:, None] * np.array([1.0, 0.85, 0.8])
    v[:, 2] = np.maximum(v[:, 2], FLOOR_Z)
    faces = [(0, 1 + (j + 1) % n_lon, 1 + j) for j in range(n_lon)]
    for i in range(n_lat - 2):
        a, b = 1 + i * n_lon, 1 + (i + 1) * n_lon
        faces += [(a + j, a + (j + 1) % n_lon, b + (j + 1) % n_lon, b + j) for j in range(n_lon)]
    last, base = len(v) - 1, 1 + (n_lat - 2) * n_lon
    faces += [(base + j, base + (j + 1) % n_lon, last) for j in range(n_lon)]
    return v, faces


def make_blob(context=None, name=NAME, scale=1.0):
    """Add the blob to the scene as a mesh object ``name`` (returned); ``scale`` scales the
    vertices (0.125: a real-sized 0.25 m object, as an OBJ import gives it)."""
    context = context or bpy.context
    v, faces = blob_geometry()
    v = v * scale
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(p) for p in v], [], faces)
    me.validate()
    me.update()
    ob = bpy.data.objects.new(name, me)
    context.scene.collection.objects.link(ob)
    return ob
