"""The test objects of tests/objects.py have the faces and the flaws they claim, checked by brute
force (edge counts, Newell normals, divergence-theorem volumes, Moller-Trumbore ray casts) and
closed forms, never by the planner's own code."""
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # tests/objects.py
import objects  # noqa: E402


def newell(verts, faces):
    """Unnormalised normals of planar-ish polygons from their winding (Newell's method)."""
    p = verts[faces]                                  # (F, k, 3)
    q = np.roll(p, -1, axis=1)
    return 0.5 * np.cross(p, q).sum(1)               # |.| = area of a planar polygon


def edge_use(faces):
    """Undirected edge -> number of faces using it; and how many directed edges repeat."""
    a = faces.reshape(-1)
    b = np.roll(faces, -1, axis=1).reshape(-1)
    V = int(faces.max()) + 1
    _, dcount = np.unique(a * V + b, return_counts=True)
    _, ucount = np.unique(np.minimum(a, b) * V + np.maximum(a, b), return_counts=True)
    return ucount, int((dcount > 1).sum())


def signed_volume(verts, faces):
    """Volume enclosed by a closed polygon mesh, positive for outward windings (fan triangles)."""
    v = verts[faces]
    return sum(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, i], v[:, i + 1])).sum()
               for i in range(1, faces.shape[1] - 1)) / 6.0


def segment_blocked(origins, ends, verts, tris):
    """Brute-force Moller-Trumbore: True where the segment origin -> end hits a triangle."""
    v0 = verts[tris[:, 0]]
    e1, e2 = verts[tris[:, 1]] - v0, verts[tris[:, 2]] - v0
    out = np.zeros(len(origins), bool)
    for s in range(0, len(origins), 64):
        o, d = origins[s:s + 64, None], (ends - origins)[s:s + 64, None]
        p = np.cross(d, e2)
        det = (e1 * p).sum(-1)
        ok = np.abs(det) > 1e-14
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = o - v0
        u = (tv * p).sum(-1) * inv
        q = np.cross(tv, e1)
        w = (d * q).sum(-1) * inv
        t = (e2 * q).sum(-1) * inv
        hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0) & (t < 1)
        out[s:s + 64] = hit.any(1)
    return out


def fibonacci_sphere(n):
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5 ** 0.5) * k
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def test_scan_is_closed_lumpy_and_has_inconsistent_windings():
    verts, faces = objects.scan()
    assert faces.shape == (3920, 3) and len(verts) == 10 * 14 ** 2 + 2
    assert np.all(np.isfinite(verts))
    ucount, repeated = edge_use(faces)
    assert np.all(ucount == 2) and len(ucount) == 3 * 3920 // 2   # closed 2-manifold
    assert repeated > 0                                            # windings disagree
    # star-shaped about its centre: a face wound outwards has its normal along the radius
    centre = np.array([0.0, 0.0, 0.16])
    n = newell(verts, faces)
    inward = (n * (verts[faces].mean(1) - centre)).sum(1) < 0
    assert 0.06 < inward.mean() < 0.10
    np.testing.assert_array_equal(inward, objects.scan_flipped())
    # lumpy: the radius along the unit directions varies, not a plain ellipsoid
    u = (verts - centre) / objects.SCAN_STRETCH
    r = np.linalg.norm(u, axis=1)
    assert r.max() - r.min() > 0.1


def test_dense_scan_has_200k_faces_and_is_closed():
    verts, faces = objects.dense_scan()
    assert faces.shape == (200000, 3) and np.all(np.isfinite(verts))
    ucount, _ = edge_use(faces)
    assert np.all(ucount == 2)
    # the same surface as the 4k scan: its vertices lie on the same radial function
    lo = objects.scan()[0]
    assert np.linalg.norm(verts - [0, 0, 0.16], axis=1).max() == pytest.approx(
        np.linalg.norm(lo - [0, 0, 0.16], axis=1).max(), rel=0.02)


def test_open_terrain_has_its_boundary_and_a_three_face_fin():
    verts, faces = objects.open_terrain()
    assert faces.shape == (32 * 32 - 16 + 40, 4) and np.all(np.isfinite(verts))
    ucount, repeated = edge_use(faces)
    boundary, three = objects.terrain_expected_edges()
    assert (boundary, three) == (4 * 32 + 16 + 24, 20)
    assert int((ucount == 1).sum()) == boundary
    assert int((ucount == 3).sum()) == three
    assert int((ucount > 3).sum()) == 0


def test_subdivided_suzanne():
    v1, f1 = objects.suzanne(1)
    v2, f2 = objects.suzanne(2)
    assert len(f2) == 4 * len(f1) == 7872           # Catmull-Clark: every quad into four
    assert np.all(np.isfinite(v2))
    # Suzanne is mirror-symmetric in x: the mirrored vertex set is the same set
    mirrored = v2 * [-1, 1, 1]
    sq = (v2 ** 2).sum(1)
    for s in range(0, len(v2), 1000):
        m = mirrored[s:s + 1000]
        d2 = (m ** 2).sum(1)[:, None] + sq[None] - 2 * m @ v2.T
        assert d2.min(1).max() < 1e-10


def test_cavity_box_is_closed_and_its_chamber_is_seen_only_through_the_slot():
    verts, faces = objects.cavity_box()
    assert faces.shape == (6 * 400 - 4 + 6 * 100 - 4 + 4 * 10, 4) and np.all(np.isfinite(verts))
    ucount, repeated = edge_use(faces)
    assert np.all(ucount == 2) and repeated == 0       # closed and consistently wound
    assert signed_volume(verts, faces) == pytest.approx(1.0 - 0.5 ** 3 - 0.25 * 0.1 * 0.1)
    n = newell(verts, faces)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    c = verts[faces].mean(1)
    # every normal points out of the material (closed form of the solid)
    assert not objects.in_box_material(c + 1e-3 * n).any()
    assert objects.in_box_material(c - 1e-3 * n).all()
    chamber = np.nonzero((np.abs(c) <= 0.25 + 1e-9).all(1))[0]
    assert len(chamber) == 596
    rng = np.random.default_rng(0)
    wall = chamber[np.argmin(np.linalg.norm(c[chamber] - [-0.25, 0.025, 0.025], axis=1))]
    pick = np.append(rng.choice(chamber, 24, replace=False), wall)
    dirs = np.vstack([fibonacci_sphere(100), [1.0, 0.0, 0.0]])
    tris = np.vstack([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])
    T, D = np.meshgrid(pick, np.arange(len(dirs)), indexing="ij")
    T, D = T.ravel(), D.ravel()
    front = (n[T] * dirs[D]).sum(1) > 0
    T, D = T[front], D[front]
    o = c[T] + 1e-6 * n[T]
    blocked = segment_blocked(o, o + 3.0 * dirs[D], verts, tris)
    off_axis = np.degrees(np.arccos(np.clip(dirs[D, 0], -1, 1))) > 30.0
    assert off_axis.sum() > 500 and blocked[off_axis].all()
    assert not blocked[(T == wall) & (D == len(dirs) - 1)].any()   # along the slot: open


def test_flipped_default_points_every_normal_into_the_material():
    verts, faces = objects.flipped_default()
    assert faces.shape == (896, 4) and np.all(np.isfinite(verts))
    n = newell(verts, faces)
    area = np.linalg.norm(n, axis=1)
    n = n / area[:, None]
    c = verts[faces].mean(1)
    assert objects.in_default_material(c + 1e-3 * n).all()
    assert not objects.in_default_material(c - 1e-3 * n).any()
    # divergence theorem, the open bottom lying at z = 0: V = sum z n_z A = -(block - channel)
    assert (c[:, 2] * n[:, 2] * area).sum() == pytest.approx(-(1.0 * 0.6 * 0.5 - 0.5 * 0.6 * 0.2))


def test_link_puts_the_mesh_in_the_scene_with_its_windings():
    import bpy
    verts, faces = objects.scan()
    obj = objects.link("scan_link_test", verts, faces)
    try:
        me = obj.data
        assert len(me.polygons) == 3920 and len(me.vertices) == len(verts)
        nb = np.empty(3 * len(me.polygons))
        me.polygons.foreach_get("normal", nb)
        n = newell(verts, faces)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        # Blender keeps each face's winding: its normals agree with Newell's, flipped faces too
        assert (np.einsum("ij,ij->i", nb.reshape(-1, 3), n) > 0.99).all()
    finally:
        me = obj.data
        bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(me)
