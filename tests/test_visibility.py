"""Targets, regions and visibility on real Blender meshes, checked against brute force."""
import dataclasses
import os
import sys

import bpy
import numpy as np
import pytest

from parisian_addon.blender import attributes
from parisian_addon.blender import mesh as bm
from parisian_addon.core import camera as cam
from parisian_addon.core import default_object, geometry, planner, refine, regions, report
from parisian_addon.core import visibility as vis
from parisian_addon.core.engines import Network

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # tests/objects.py
import objects  # noqa: E402


@pytest.fixture(autouse=True)
def empty_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _object_from(verts, faces, name="m"):
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(v) for v in verts], [], [tuple(f) for f in faces])
    me.update()
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def _tris(md):
    return vis.triangulate(md.polygons)[0]


def test_bvh_ray_cast_agrees_with_brute_force():
    ob = bm.create_default_object()
    md = bm.mesh_data(ob)
    brute = vis.BruteForceRayCaster(md.vertices, _tris(md))
    rng = np.random.default_rng(0)
    o = rng.normal(size=(3000, 3))
    o = 1.5 * o / np.linalg.norm(o, axis=1, keepdims=True) + np.array([0, 0, 0.25])
    aim = rng.uniform([-0.6, -0.4, -0.1], [0.6, 0.4, 0.6], (3000, 3))  # around the object
    d = aim - o
    dist = np.linalg.norm(d, axis=1) * rng.uniform(0.5, 1.5, 3000)   # some stop short
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    a, b = md.blocked(o, d, dist), brute(o, d, dist)
    assert 0.1 < a.mean() < 0.9                  # a meaningful mix of hits and misses
    assert np.count_nonzero(a != b) <= 2        # at most grazing edge cases differ


def test_database_agrees_with_brute_force_visibility():
    verts, faces, _ = default_object.build(cell=0.125)
    ob = _object_from(verts, faces)
    md = bm.mesh_data(ob)
    s = planner.PlanSettings(grid_step=20.0)
    problem = planner.prepare(md, s)
    db = problem.database
    tris, tri_faces = vis.triangulate(md.polygons)
    brute = vis.BruteForceRayCaster(md.vertices, tris, tri_faces)
    # the default object is open at the bottom: each side of a face is its own target, seen
    # from its side only
    assert problem.sides_split and not problem.two_sided
    ref = vis.build_database(db.grid, problem.sphere, problem.intrinsics, problem.X, problem.n,
                             s.max_incidence, brute, problem.offset,
                             target_faces=problem.target_faces, two_sided=False)
    assert db.visible.sum() > 0.15 * db.visible.size
    assert np.count_nonzero(db.visible != ref.visible) <= 2
    # culling happened before ray casting: fewer rays than pairs
    assert db.rays < db.visible.size
    # an independent check of the geometric culling for one direction and all targets
    az, el = db.grid.angles()
    i = 7
    C = problem.sphere.positions(az[i], el[i])
    to_c = C - problem.X
    inc = np.degrees(np.arccos(np.sum(to_c * problem.n, 1) / np.linalg.norm(to_c, axis=1)))
    assert not np.any(db.visible[i] & (inc >= s.max_incidence))
    np.testing.assert_allclose(db.incidence_deg[i], inc, atol=1e-3)


def test_occluded_target_is_not_observed():
    # a small floor tile at the origin facing up, and a tall wall at x = 0.5 between it and +X
    tile = [(-0.05, -0.05, 0), (0.05, -0.05, 0), (0.05, 0.05, 0), (-0.05, 0.05, 0)]
    wall = [(0.5, -2, -0.1), (0.5, 2, -0.1), (0.5, 2, 3), (0.5, -2, 3)]
    ob = _object_from(tile + wall, [(0, 1, 2, 3), (4, 5, 6, 7)])
    md = bm.mesh_data(ob)
    X, n = md.centroids[:1], md.normals[:1]
    sphere = cam.ViewingSphere((0, 0, 0), 6.0, 0, 90)
    intr = cam.Intrinsics(lens_mm=20)
    az = np.array([0.0, 180.0, 90.0])
    el = np.array([45.0, 45.0, 45.0])
    _, P = sphere.cameras(az, el, intr.K())
    C = sphere.positions(az, el)
    mask, inc, rays = vis.observe(P, C, X, n, intr.width, intr.height, 70.0, md.blocked, 1e-5)
    assert list(mask[0]) == [False, True, True]   # behind the wall: hidden; elsewhere: seen
    assert rays == 3
    np.testing.assert_allclose(inc[0], 45.0, atol=1e-9)


def test_a_non_planar_face_does_not_hide_its_own_target():
    # a warped quad: its centroid lies below the lifted corner, so rays towards that side start
    # under the face itself; a wall at x = 3 is a real occluder for comparison
    quad = [(0, 0, 0), (1, 0, 0), (1, 1, 0.6), (0, 1, 0)]
    wall = [(3, -5, -1), (3, 5, -1), (3, 5, 5), (3, -5, 5)]
    ob = _object_from(quad + wall, [(0, 1, 2, 3), (4, 5, 6, 7)])
    md = bm.mesh_data(ob)
    tris, tri_faces = vis.triangulate(md.polygons)
    brute = vis.BruteForceRayCaster(md.vertices, tris, tri_faces)
    rng = np.random.default_rng(2)
    d = rng.normal(size=(400, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.05
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.repeat(md.centroids[:1] + 1e-6 * md.normals[:1], 400, axis=0)
    dist = np.full(400, 20.0)
    own = np.zeros(400, int)
    naive = md.blocked(o, d, dist)
    fixed = md.blocked(o, d, dist, own)
    assert naive.sum() > fixed.sum() + 10              # the face itself blocked some rays
    np.testing.assert_array_equal(fixed, brute(o, d, dist, own))
    towards_wall = (d[:, 0] > 0) & (np.abs(o[:, 1] + d[:, 1] * (3 - o[:, 0]) / np.maximum(d[:, 0], 1e-9)) < 5) \
        & ((o[:, 2] + d[:, 2] * (3 - o[:, 0]) / np.maximum(d[:, 0], 1e-9)) < 5)
    np.testing.assert_array_equal(fixed, towards_wall)  # only the wall blocks


def test_evaluated_world_space_mesh_with_modifier_rotation_and_scale():
    verts, faces, _ = default_object.build(cell=0.25)
    ob = _object_from(verts, faces)
    sub = ob.modifiers.new("sub", "SUBSURF")
    sub.subdivision_type, sub.levels = 'SIMPLE', 1
    ob.rotation_euler = (0.3, -0.2, 1.1)
    ob.scale = (2.0, 0.5, 1.5)
    ob.location = (1.0, 2.0, -0.5)
    bpy.context.view_layer.update()
    md = bm.mesh_data(ob)
    assert len(md.polygons) == 4 * len(faces)        # the modifier is applied
    ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
    M = np.array(ob.matrix_world)
    local = np.array([v.co[:] for v in ev.vertices])
    world = local @ M[:3, :3].T + M[:3, 3]
    np.testing.assert_allclose(md.vertices, world, atol=1e-5)
    # face normals are unit, perpendicular to their faces in world space
    for f in range(0, len(md.polygons), 37):
        p = md.vertices[md.polygons[f]]
        assert abs(np.dot(p[1] - p[0], md.normals[f])) < 1e-4
        np.testing.assert_allclose(np.linalg.norm(md.normals[f]), 1.0, atol=1e-5)
    # areas scale with the transform: total world area from the triangles themselves
    tri = md.vertices[_tris(md)]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert md.areas.sum() == pytest.approx(area, rel=1e-3)


def test_area_weighted_target_sampling():
    areas = np.concatenate([np.full(500, 1.0), np.full(500, 9.0)])
    picks = np.concatenate([regions.sample_targets(areas, 100, seed) for seed in range(40)])
    big = np.mean(picks >= 500)
    # without replacement from 10 x 1 : 9 weights; far more from the big faces than the small
    assert 0.8 < big < 0.95
    assert len(regions.sample_targets(areas, 100, 3)) == 100
    np.testing.assert_array_equal(regions.sample_targets(areas, 100, 3), regions.sample_targets(areas, 100, 3))
    np.testing.assert_array_equal(regions.sample_targets(areas, 2000, 3), np.arange(1000))


def test_automatic_regions_on_a_subdivided_cube_are_its_sides():
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    ob = bpy.context.object
    ob.modifiers.new("sub", "SUBSURF").subdivision_type = 'SIMPLE'
    ob.modifiers["sub"].levels = 2
    md = bm.mesh_data(ob)
    labels = regions.tag_targets(md.centroids, md.normals, md.areas, 6, seed=0)
    assert np.bincount(labels, minlength=6).tolist() == [16] * 6
    for r in range(6):
        nr = md.normals[labels == r]
        np.testing.assert_allclose(nr, np.repeat(nr[:1], len(nr), 0), atol=1e-6)  # one side each
    np.testing.assert_array_equal(labels, regions.tag_targets(md.centroids, md.normals, md.areas, 6, seed=0))


def test_hand_painted_regions_are_respected_and_stored_as_face_attribute():
    ob = bm.create_default_object()
    attr = ob.data.attributes["parisian_region"]
    assert attr.domain == 'FACE' and attr.data_type == 'INT'
    painted = (np.arange(len(ob.data.polygons)) % 3) * 10 + 5    # values 5, 15, 25
    attributes.write_regions(ob, painted)
    md = bm.mesh_data(ob)
    problem = planner.prepare(md, planner.PlanSettings(regions=3, generations=1))
    assert problem.regions_source == "attribute"
    np.testing.assert_array_equal(problem.face_region, (painted - 5) // 10)
    # asking for another R re-tags automatically
    other = planner.prepare(md, planner.PlanSettings(regions=4, generations=1))
    assert other.regions_source == "automatic" and len(np.unique(other.face_region)) == 4


def test_unobservable_targets_are_excluded_and_counted():
    verts, faces, _ = default_object.build(cell=0.1)
    # a face inside the hollow block (open only at the bottom), facing down: no camera above the
    # horizon can see either of its sides
    n0 = len(verts)
    verts = np.vstack([verts, [(-0.1, -0.1, 0.1), (-0.1, 0.1, 0.1), (0.1, 0.1, 0.1), (0.1, -0.1, 0.1)]])
    ob = _object_from(verts, [*faces.tolist(), (n0, n0 + 1, n0 + 2, n0 + 3)])
    md = bm.mesh_data(ob)
    assert md.normals[-1][2] < -0.99
    problem = planner.prepare(md, planner.PlanSettings(regions=6, retag_regions=True, min_targets=1))
    assert problem.excluded.sum() == 1
    assert problem.excluded[-1]
    assert problem.evaluator.n_targets == len(problem.X) - 1


def test_free_sides_are_the_planes_that_support_all_the_geometry():
    # an L-shaped prism: the outer faces support it, the two faces of the inner corner do not
    L = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]
    verts = [(x, y, z) for z in (0.0, 1.0) for x, y in L]
    sides = [(i, (i + 1) % 6, 6 + (i + 1) % 6, 6 + i) for i in range(6)]
    md = bm.mesh_data(_object_from(verts, sides + [(5, 4, 3, 2, 1, 0), (6, 7, 8, 9, 10, 11)]))
    X, n = md.centroids, md.normals
    free = vis.free_sides(X, n, md.vertices, 1e-9)
    inner = np.zeros(len(X), bool)
    inner[[2, 3]] = True                     # the faces along (2,1)-(1,1) and (1,1)-(1,2)
    assert np.array_equal(free[:, 0], ~inner)    # outwards, as Blender winds them
    assert not free[:, 1].any()                  # the inward side of a solid supports nothing
    # independently: a ray from an inner-corner face outwards towards the other wing is blocked
    brute = vis.BruteForceRayCaster(md.vertices, *vis.triangulate(md.polygons))
    o = X[2] + 1e-6 * n[2]
    to_wing = np.array([-1.0, 1.5, 0.5]) - o
    d = to_wing / np.linalg.norm(to_wing)
    assert n[2] @ d > 0 and brute(o[None], d[None], np.array([5.0]))[0]
    # a flat plate supports itself on both sides; a sample of the vertices may not decide alone
    plate = np.array([(x, y, 0.0) for x in range(40) for y in range(40)], float)
    both = vis.free_sides(np.array([[3.0, 4.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]), plate, 1e-9,
                          chunk=7, sample=10)
    assert both.tolist() == [[True, True]]
    plate[1234, 2] = 1e-3                        # one vertex off the plane decides one side
    one = vis.free_sides(np.array([[3.0, 4.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]), plate, 1e-9,
                         chunk=7, sample=10)
    assert one.tolist() == [[False, True]]


def test_rays_not_cast_are_exactly_those_nothing_blocks():
    # the default object beside a wall (an occluder): a database without casting the rays that
    # leave a supporting plane equals the one that casts every ray
    verts, faces, _ = default_object.build(cell=0.125)
    target = _object_from(verts, faces, "target")
    _object_from([(0.9, -1.5, -0.5), (0.9, 1.5, -0.5), (0.9, 1.5, 0.4), (0.9, -1.5, 0.4)],
                 [(0, 1, 2, 3)], "wall")         # lower than the object's top (z 0.5)
    md = bm.mesh_data(target, occluders=bm.scene_occluders(bpy.context.scene, target, "all"))
    s = planner.PlanSettings(grid_step=15.0)
    problem = planner.prepare(md, s)
    assert problem.free_sides is not None and problem.free_sides[:, 0].sum() > 50

    def database(free):
        return vis.build_database(problem.database.grid, problem.sphere, problem.intrinsics,
                                  problem.X, problem.n, s.max_incidence, md.blocked,
                                  problem.offset, target_faces=problem.target_faces,
                                  two_sided=problem.two_sided, free=free)

    every, skipping = database(None), database(problem.free_sides)
    assert skipping.rays < 0.8 * every.rays
    for db in (skipping, problem.database):
        np.testing.assert_array_equal(db.visible, every.visible)
        np.testing.assert_array_equal(db.terms, every.terms)
    # the occluder's vertices belong to the test: without them the wall's planes are missed and
    # rays it blocks would count as free
    wrong = database(vis.free_sides(problem.X, problem.n, md.vertices[:len(verts)],
                                    0.1 * problem.offset))
    assert (wrong.visible & ~every.visible).sum() > 10
    # the exact paths skip the same rays: the report's fresh casts, the refinement's terms
    blind = dataclasses.replace(problem, free_sides=None)
    ring = Network(np.arange(0.0, 360.0, 40.0), np.full(9, 30.0), np.zeros(9, int), 0.0)
    cams = planner.cameras_from_network(problem, ring)
    a, b = report.evaluate_cameras(problem, cams), report.evaluate_cameras(blind, cams)
    assert a["rays"] < 0.9 * b["rays"] and a["mask"].sum() > 1000
    np.testing.assert_array_equal(a["mask"], b["mask"])
    (ta, ma), (tb, mb) = refine._Exact(problem).camera(50.0, 20.0), \
        refine._Exact(blind).camera(50.0, 20.0)
    assert ma.sum() > 100
    np.testing.assert_array_equal(ma, mb)
    np.testing.assert_array_equal(ta, tb)


def test_a_far_occluder_does_not_coarsen_the_object_in_the_ray_caster():
    # the BVH holds single floats relative to the object's own centre: a small occluder 3,000
    # units away (out of every view) changes no observation, with or without the rays not cast
    verts, faces, _ = default_object.build(cell=0.125)
    target = _object_from(verts, faces, "target")
    s = planner.PlanSettings(grid_step=15.0)
    alone = planner.prepare(bm.mesh_data(target), s).database.visible.copy()
    planner._DATABASE_CACHE.clear()
    _object_from([(3000, 3000, -50), (3001, 3000, -50), (3000, 3001, -50)], [(0, 1, 2)], "far")
    md = bm.mesh_data(target, occluders=bm.scene_occluders(bpy.context.scene, target, "all"))
    assert md.occluders == ["far"]
    problem = planner.prepare(md, s)
    every = vis.build_database(problem.database.grid, problem.sphere, problem.intrinsics,
                               problem.X, problem.n, s.max_incidence, md.blocked, problem.offset,
                               target_faces=problem.target_faces, two_sided=problem.two_sided)
    assert alone.sum() > 10000
    np.testing.assert_array_equal(problem.database.visible, alone)
    np.testing.assert_array_equal(every.visible, alone)


def test_nearest_labels_agree_with_brute_force_on_a_surface_with_ties():
    # points on a wavy sheet (a surface, as face centroids are) on a 0.01 lattice, so that many
    # points are exactly as far from two references; a few non-finite points count as 0
    rng = np.random.default_rng(4)
    xy = np.round(rng.uniform(-1, 1, (6000, 2)), 2)
    P = np.column_stack([xy, np.round(0.2 * np.sin(3 * xy[:, 0]), 2)])
    P[:5] = np.nan
    P[5:8] = np.inf
    R = P[8:][rng.choice(len(P) - 8, 300, replace=False)] + 0.025
    labels = rng.integers(0, 6, len(R))
    got = regions.nearest_labels(P, R, labels, chunk=64)
    Q = np.nan_to_num(P, nan=0.0, posinf=0.0, neginf=0.0)
    d2 = ((Q[:, None, :] - R[None]) ** 2).sum(axis=2)
    assert (np.sort(d2, axis=1)[:, 1] == d2.min(axis=1)).sum() > 10       # ties do occur
    np.testing.assert_array_equal(got, labels[np.argmin(d2, axis=1)])


def test_a_closed_object_blocks_the_far_side_of_a_free_face_only_for_cameras_outside_it():
    # a unit cube with one face wound the other way (closed, two-sided): every face is free on
    # its outer side; rays leaving the inner side are blocked for a camera outside the ball
    # around the cube (not cast), but a camera at the centre sees every inner side (cast)
    V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float) - 0.5
    F = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [3, 7, 5, 1]]
    X = np.array([V[f].mean(0) for f in F])
    n = np.array([np.cross(V[f[1]] - V[f[0]], V[f[2]] - V[f[0]]) for f in F])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    outer = np.sign((X * n).sum(axis=1))            # +1 where the winding points outwards
    assert list(outer) == [-1, -1, -1, -1, -1, 1] or list(outer) == [1, 1, 1, 1, 1, -1]
    assert geometry.is_closed_mod2(F, V)
    tris, tri_faces = vis.triangulate(F)
    brute = vis.BruteForceRayCaster(V, tris, tri_faces)
    free = vis.free_sides(X, n, V, 1e-9)
    assert np.array_equal(free[:, 0], outer > 0) and np.array_equal(free[:, 1], outer < 0)
    C = np.array([[0.0, 0.0, 0.0], [5.0, 0.1, 0.2]])     # the centre; outside, towards +X
    everything = (np.ones((6, 2), bool), np.zeros((6, 2)))
    args = (None, C, X, n, 1, 1, 80.0, brute, 1e-6, np.arange(6), True, everything)
    cast_all = vis.observe(*args)
    skipped = vis.observe(*args, free=free, enclosure=(np.zeros(3), np.sqrt(0.75)))
    assert cast_all[0][:, 0].all()                    # the centre sees every inner side
    assert list(np.nonzero(cast_all[0][:, 1])[0]) == [int(np.argmax(X[:, 0]))]  # +X face only
    np.testing.assert_array_equal(skipped[0], cast_all[0])
    assert (cast_all[2], skipped[2]) == (12, 6)       # only the centre's six rays were cast
    # the enclosure is what decides: a ball that wrongly leaves the centre outside blinds it
    wrong = vis.observe(*args, free=free, enclosure=(np.array([3.0, 0.0, 0.0]), 1.0))
    assert not wrong[0][:, 0].any()


def test_the_closed_scan_is_built_without_casting_a_ray():
    # the scan fixture is closed with 8 % of its faces wound inwards (two-sided): each target is
    # free on its outer side and blocked on the other, so no ray is cast, and the database is the
    # one that casts every ray
    v, f = objects.scan()
    md = bm.mesh_data(objects.link("scan", v, f))
    s = planner.PlanSettings(grid_step=15.0)
    problem = planner.prepare(md, s)
    assert problem.two_sided and problem.enclosure is not None
    every = vis.build_database(problem.database.grid, problem.sphere, problem.intrinsics,
                               problem.X, problem.n, s.max_incidence, md.blocked, problem.offset,
                               target_faces=problem.target_faces, two_sided=True)
    assert problem.database.rays == 0 and every.rays > 100000
    assert every.visible.sum() > 0.2 * every.visible.size
    np.testing.assert_array_equal(problem.database.visible, every.visible)


def test_tables_are_allocated_without_the_huge_page_advice_which_is_restored(monkeypatch):
    from parisian_addon.core import tables
    switch = tables._set_madvise_hugepage
    assert switch is not None, "the pinned numpy (and Blender's) has the huge-page switch"

    def advice():
        state = switch(False)
        switch(state)
        return state

    seen = []

    class Recording:       # numpy as tables sees it, noting the advice at each allocation
        def __getattr__(self, name):
            def allocate(*args, **kwargs):
                seen.append(advice())
                if args[0] == "fail":
                    raise MemoryError("no room")
                return getattr(np, name)(*args, **kwargs)
            return allocate

    previous = switch(True)
    try:
        monkeypatch.setattr(tables, "np", Recording())
        a = tables.table((3, 4), np.float32)
        b = tables.table((2,), bool, zeroed=False)
        with pytest.raises(MemoryError):
            tables.table("fail", np.float32)
        assert seen == [False, False, False] and advice() is True
        assert a.shape == (3, 4) and a.dtype == np.float32 and not a.any()
        assert b.shape == (2,) and b.dtype == bool
    finally:
        switch(previous)
