"""The built-in test object: a concave polyhedron in the spirit of the paper's Fig. 3.

A U-shaped block (1.0 x 0.6 x 0.5 scene units, standing on z = 0, open at the bottom) whose
channel makes parts of the object occlude others. Every planar face is split into a grid of quads
of ``cell`` units so there are many target points, and the faces carry the paper's R = 6 regions,
each one visible as a whole from one side so that a small subnetwork can capture it:
0 front (-Y), 1 back (+Y), 2 faces looking to +X (right outside and the channel's left inner
wall), 3 faces looking to -X (left outside and right inner wall), 4 upward faces with x < 0 (left
arm top, left half of the channel floor), 5 upward faces with x > 0.
"""
from __future__ import annotations

import numpy as np

NAME = "ParisianTestObject"
N_REGIONS = 6
# the automatic sphere radius of the published reproductions (docs/results.md): the bounding
# sphere x 1.15 / sin(half the smaller field of view) of the earlier radius rule; the experiments
# keep it so that their figures reproduce bit for bit (the automatic radius is now 3.652)
REPRODUCTION_RADIUS = 3.6760586138068407


def _rect(origin, eu, ev, cell):
    """Quads covering origin + [0,1] eu + [0,1] ev, wound so that eu x ev is the outside."""
    eu, ev, origin = np.asarray(eu, float), np.asarray(ev, float), np.asarray(origin, float)
    nu = max(1, int(round(np.linalg.norm(eu) / cell)))
    nv = max(1, int(round(np.linalg.norm(ev) / cell)))
    i, j = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
    verts = origin + (i[..., None] / nu) * eu + (j[..., None] / nv) * ev
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    quads = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return verts.reshape(-1, 3), quads


def build(cell=0.05):
    """Vertices (V, 3), quad faces (F, 4) and the region of every face (F,)."""
    X0, X1 = 0.5, 0.25             # outer half-width, channel half-width
    Y = 0.3                        # half depth
    H, HF = 0.5, 0.3               # height, channel floor height
    x, y, z = np.eye(3)
    parts = [  # (origin, eu, ev, region)
        ((-X0, -Y, 0), (X0 - X1) * x, H * z, 0), ((-X1, -Y, 0), 2 * X1 * x, HF * z, 0),
        ((X1, -Y, 0), (X0 - X1) * x, H * z, 0),
        ((-X0, Y, 0), H * z, (X0 - X1) * x, 1), ((-X1, Y, 0), HF * z, 2 * X1 * x, 1),
        ((X1, Y, 0), H * z, (X0 - X1) * x, 1),
        ((X0, -Y, 0), 2 * Y * y, H * z, 2), ((-X1, -Y, HF), 2 * Y * y, (H - HF) * z, 2),
        ((-X0, -Y, 0), H * z, 2 * Y * y, 3), ((X1, -Y, HF), (H - HF) * z, 2 * Y * y, 3),
        ((-X0, -Y, H), (X0 - X1) * x, 2 * Y * y, 4), ((-X1, -Y, HF), X1 * x, 2 * Y * y, 4),
        ((X1, -Y, H), (X0 - X1) * x, 2 * Y * y, 5), ((0, -Y, HF), X1 * x, 2 * Y * y, 5),
    ]
    verts, faces, regions, offset = [], [], [], 0
    for origin, eu, ev, region in parts:
        v, q = _rect(origin, eu, ev, cell)
        verts.append(v)
        faces.append(q + offset)
        regions.append(np.full(len(q), region))
        offset += len(v)
    verts = np.concatenate(verts)
    faces = np.concatenate(faces)
    key = np.round(verts, 9)
    unique, inverse = np.unique(key, axis=0, return_inverse=True)
    return unique, inverse.reshape(-1)[faces], np.concatenate(regions)
