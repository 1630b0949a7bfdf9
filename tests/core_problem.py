"""Small planning problems built without Blender, for the fast core tests (tests/test_*_core.py).

The built-in object (``core.default_object``, coarse cells) with the numpy brute-force ray
caster: ``planner.prepare`` runs on it in well under a second at a coarse grid.
"""
import numpy as np

from parisian_addon.core import covariance as cov
from parisian_addon.core import default_object, planner, report, visibility
from parisian_addon.core.network_cameras import cameras_from_network
from parisian_addon.core.settings import PlanSettings


def box_mesh(cell=0.25, regions=True, name="box"):
    """``planner.MeshData`` of the built-in object, its painted regions (or none)."""
    verts, faces, face_region = default_object.build(cell=cell)
    polygons = [list(map(int, f)) for f in faces]
    P = verts[np.asarray(polygons)]
    centroids = P.mean(axis=1)
    cross = (np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
             + np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]))
    areas = 0.5 * np.linalg.norm(cross, axis=1)
    normals = cross / np.linalg.norm(cross, axis=1, keepdims=True)
    tris, tri_faces = visibility.triangulate(polygons)
    return planner.MeshData(name, verts, polygons, centroids, normals, areas,
                            face_region if regions else None,
                            visibility.BruteForceRayCaster(verts, tris, tri_faces))


def run_collecting(steps):
    """Run a generator of progress fractions to its end: (its return value, the fractions)."""
    fractions = []
    try:
        while True:
            fractions.append(next(steps))
    except StopIteration as stop:
        return stop.value, fractions


def small_settings(**kw):
    """Settings of a quick plan: 60 targets, a 30-degree grid, few generations."""
    base = dict(population=8, generations=2, grid_step=30.0, min_targets=60, max_targets=60,
                seed=1, exact=False)
    base.update(kw)
    return PlanSettings(**base)


def small_problem(mesh=None, **kw):
    return planner.prepare(mesh or box_mesh(), small_settings(**kw))


def plan_report(model=cov.LINEAR, mm=10.0, **kw):
    """(problem, cameras, report) of the greedy network of ``small_problem`` in a scene of
    ``mm`` millimetres per unit."""
    p = small_problem(covariance=model, **kw)
    net = planner.greedy_start(p)[0]
    cams = cameras_from_network(p, net)
    rep = report.build_report(p, cams, history=[1.0, 2.0], timing={"visibility_s": 0.5},
                              mm_per_unit=mm)
    return p, cams, rep
