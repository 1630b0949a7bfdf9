"""What the viewport draws for a plan on a real-sized object (the organic blob scaled to 0.25 m,
tests/gui/organic.py): the planned cameras' outlines at their display size, the same outline
during the run (the live preview) and after it, and the framing that fits the plan to the view."""
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest
from mathutils import Quaternion, Vector

from parisian_addon.blender import camera_draw
from parisian_addon.blender import scene as bscene
from parisian_addon.core import camera as ccam
from parisian_addon.ui.jobs import plan as jplan
from parisian_addon.ui.ops import view

from ui_helpers import props, report_of, select_only

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gui"))
import organic  # noqa: E402

SIZE = 0.125     # the blob's unit sphere scaled to about 0.25 m across


def _small_plan(plan=True, **kw):
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    ob = organic.make_blob(scale=SIZE)
    bpy.context.view_layer.update()
    select_only(ob)
    p = props()
    p.population, p.generations, p.min_targets, p.occluder_mode = 10, 5, 100, 'NONE'
    p.exact = False
    for k, v in kw.items():
        setattr(p, k, v)
    assert not plan or bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    return ob


def _extent(points):
    pts = np.asarray(points, float)
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))


def test_outlines_at_the_display_size_and_framing():
    ob = _small_plan()
    rep = report_of(ob.name)
    radius = rep["object"]["sphere_radius"]
    cams = bscene.result_cameras(ob.name)
    obj_extent = _extent([ob.matrix_world @ Vector(c) for c in ob.bound_box])
    assert 0.2 < obj_extent < 0.4                     # a real-sized object
    s = rep["settings"]
    intr = ccam.Intrinsics(lens_mm=s["lens"], sensor_width_mm=s["sensor_width"],
                           sensor_height_mm=s["sensor_height"], sensor_fit=s["sensor_fit"],
                           width=s["resolution"][0], height=s["resolution"][1])
    for cam in cams:
        ds = cam.data.display_size
        assert ds == pytest.approx(camera_draw.DISPLAY_FRACTION * radius, rel=1e-5)
        seg = np.array(camera_draw.camera_segments(cam, bpy.context.scene))
        corners = seg[0::4]
        # the frame is the display size wide (the 16:9 image: 9/16 of it high), and as deep
        # as the lens makes it: Blender's own drawing of the camera
        width = np.linalg.norm(corners[1] - corners[2])
        height = np.linalg.norm(corners[0] - corners[1])
        assert width == pytest.approx(ds, rel=1e-4)
        assert height == pytest.approx(ds * 1080 / 1920, rel=1e-4)
        origin = np.array(cam.matrix_world.translation)
        depth = np.linalg.norm(corners.mean(axis=0) - origin)
        assert depth == pytest.approx(ds * s["lens"] / s["sensor_width"], rel=1e-4)
        # a small fraction of the object: the object stays visible among the cameras
        assert _extent(seg) < 0.6 * obj_extent
        # the live preview draws the same outline for that camera
        mw = np.array([list(r) for r in cam.matrix_world])[None]
        prev = camera_draw.preview_segments(mw, intr, ds)[0]
        assert np.allclose(np.sort(prev, axis=0), np.sort(seg, axis=0), atol=1e-5)
    # framing: the plan (object, cameras and outlines) fills the part of the view the sidebar
    # leaves free
    pts = view.plan_points(ob)
    rot = Quaternion((0.78, 0.48, 0.21, 0.34)).normalized()
    tx, ty = 0.7, 0.4
    for covered in (0.0, 0.2):
        pivot, dist = view.fit_view(pts, rot, tx, ty, covered)
        m = rot.to_matrix()
        eye = pivot + m @ Vector((0, 0, dist))
        inv = m.transposed()
        ndc = []
        for p in pts:
            q = inv @ (p - eye)
            ndc.append((q.x / (-q.z * tx), q.y / (-q.z * ty)))
        ndc = np.array(ndc)
        lo, hi = ndc.min(axis=0), ndc.max(axis=0)
        # inside the free part [-1, 1 - 2 covered] x [-1, 1] ...
        assert lo[0] >= -1 - 1e-6 and hi[0] <= 1 - 2 * covered + 1e-6
        assert lo[1] >= -1 - 1e-6 and hi[1] <= 1 + 1e-6
        # ... and filling it along one axis (within the margin and the perspective)
        fill = max((hi[0] - lo[0]) / (2 - 2 * covered), (hi[1] - lo[1]) / 2)
        assert fill > 0.9
        assert np.allclose(0.5 * (lo + hi), (-covered, 0.0), atol=0.02)   # centred there


def test_preview_lines_of_a_run_are_the_built_outlines():
    _small_plan(plan=False)
    from parisian_addon.ui.jobs import scheduler
    assert bpy.ops.parisian.plan_cameras(mode='TIMER') == {'FINISHED'}
    run = scheduler.active()
    while scheduler.tick() and not (run.pipeline.phase == "optimise" and run.generation >= 2):
        pass
    best = run.pipeline.best_network()
    lines = jplan.preview_lines(run.pipeline.problem, best)
    run.request_cancel()
    pts = np.concatenate([p for _, p in lines]).reshape(-1, 16, 3)
    assert len(pts) == props().cameras
    ds = camera_draw.DISPLAY_FRACTION * run.pipeline.problem.sphere.radius
    for cam_pts in pts:
        # the apex is the camera; the frame as wide as a built camera's at that display size
        apex, corners = cam_pts[0], cam_pts[1:8:2]
        assert np.linalg.norm(corners[1] - corners[0]) == pytest.approx(ds, rel=1e-4)
        assert np.linalg.norm(corners.mean(axis=0) - apex) == pytest.approx(
            ds * 50.0 / 36.0, rel=1e-4)


def test_framing_keeps_every_point_inside_under_perspective():
    """Random clouds (an object and cameras up to five times as far out, some close to the
    eye's side), random view rotations, fields and sidebar overlaps: every point projects inside
    the free part, the extent is centred there, and it fills the free part (within the margin)
    unless the eye had to stay out of the cloud. A pivot shifted sideways under perspective (the
    earlier framing) left near cameras outside: 290 of 2000 such cases."""
    rng = np.random.default_rng(7)
    fills = []
    for _ in range(300):
        pts = [Vector(tuple(rng.normal(size=3) * 0.1)) for _ in range(8)]
        for _ in range(int(rng.integers(3, 12))):
            d = rng.normal(size=3)
            pts.append(Vector(tuple(d / np.linalg.norm(d) * rng.uniform(0.5, 1.0))))
        rot = Quaternion(tuple(rng.normal(size=4))).normalized()
        tx, ty = rng.uniform(0.3, 0.8), rng.uniform(0.2, 0.6)
        covered = float(rng.choice([0.0, 0.25]))
        pivot, dist = view.fit_view(pts, rot, tx, ty, covered)
        m = rot.to_matrix()
        eye, inv = pivot + m @ Vector((0, 0, dist)), m.transposed()
        q = [inv @ (p - eye) for p in pts]
        assert all(v.z < 0 for v in q)                          # in front of the eye
        ndc = np.array([(v.x / (-v.z * tx), v.y / (-v.z * ty)) for v in q])
        lo, hi = ndc.min(axis=0), ndc.max(axis=0)
        assert lo[0] >= -1 - 1e-6 and hi[0] <= 1 - 2 * covered + 1e-6
        assert lo[1] >= -1 - 1e-6 and hi[1] <= 1 + 1e-6
        assert np.allclose(0.5 * (lo + hi), (-covered, 0.0), atol=1e-4)
        fills.append(max((hi[0] - lo[0]) / (2 - 2 * covered), (hi[1] - lo[1]) / 2))
    assert np.median(fills) == pytest.approx(1 / view.FRAME_MARGIN, rel=1e-3)
    assert np.mean(np.array(fills) > 0.9) > 0.98


def test_framing_a_single_point_or_a_view_under_the_sidebar_ends():
    rot = Quaternion((0.9, 0.1, 0.3, 0.2)).normalized()
    pivot, dist = view.fit_view([Vector((1.0, 2.0, 3.0))], rot, 0.5, 0.4)
    assert dist > 0 and (pivot - Vector((1.0, 2.0, 3.0))).length < 1e-3
    pts = [Vector((0, 0, 0)), Vector((1, 0, 0)), Vector((0, 1, 0))]
    pivot, dist = view.fit_view(pts, rot, 0.5, 0.4, covered=1.0)   # clamped: the 10 % left
    assert 0 < dist < 100
