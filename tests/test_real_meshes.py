"""Plans on meshes the planner was not tuned for, checked against independent computations:
units, an occluding wall, a box whose underside faces below the elevation band, flipped
normals."""
import bpy
import numpy as np
import pytest

from parisian_addon.blender import mesh as bm
from parisian_addon.core import default_object, planner
from parisian_addon.core.settings import PlanSettings

RING = [{"azimuth_deg": float(a), "elevation_deg": float(e)}
        for a, e in zip(np.arange(0, 360, 40), [5, 35, 60] * 3)]


def _object(verts, faces, name):
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(map(float, v)) for v in verts], [], [tuple(map(int, f)) for f in faces])
    me.update()
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


@pytest.fixture(autouse=True)
def empty_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)


def test_millimetre_and_metre_copies_report_the_same_sigma_in_mm():
    verts, faces, regions = default_object.build(cell=0.1)
    reports = []
    for scale, mm_per_unit in ((1.0, 1000.0), (1000.0, 1.0)):
        ob = _object(verts * scale, faces, f"m{scale:g}")
        md = bm.mesh_data(ob)
        s = PlanSettings(method="none", min_targets=1, retag_regions=True, regions=3)
        _, rep = planner.plan(md, s, RING, mm_per_unit=mm_per_unit)
        reports.append(rep)
        bpy.data.objects.remove(ob)
    a, b = reports
    assert a["object"]["unit"] == "m" and b["object"]["unit"] == "mm"
    assert a["summary"]["worst_sigma_total_mm"] == pytest.approx(b["summary"]["worst_sigma_total_mm"], rel=1e-6)
    sa = np.array([t.get("sigma_total", np.nan) for t in a["targets"]]) * 1000.0
    sb = np.array([t.get("sigma_total", np.nan) for t in b["targets"]])
    assert np.isfinite(sa).sum() > 50
    np.testing.assert_allclose(sa, sb, rtol=1e-6)


def _wall_hits(X, C, x0, y_range, z_range):
    """True where the segment X -> C crosses the rectangle x = x0, y in y_range, z in z_range."""
    t = (x0 - X[:, None, 0]) / (C[None, :, 0] - X[:, None, 0])
    P = X[:, None, :] + t[..., None] * (C[None] - X[:, None])
    return ((t > 0) & (t < 1) & (P[..., 1] > y_range[0]) & (P[..., 1] < y_range[1])
            & (P[..., 2] > z_range[0]) & (P[..., 2] < z_range[1]))


def test_a_wall_beside_the_object_removes_exactly_the_views_it_hides():
    verts, faces, _ = default_object.build(cell=0.1)
    target = _object(verts, faces, "target")
    _object([(0.9, -1.5, -0.5), (0.9, 1.5, -0.5), (0.9, 1.5, 0.6), (0.9, -1.5, 0.6)],
                   [(0, 1, 2, 3)], "wall")
    s = PlanSettings(method="none", min_targets=1, retag_regions=True, regions=3, occluders="all")
    occ = bm.scene_occluders(bpy.context.scene, target, "all")
    assert [o.name for o in occ] == ["wall"]
    _, free = planner.plan(bm.mesh_data(target), s, RING)
    _, walled = planner.plan(bm.mesh_data(target, occluders=occ), s, RING)
    assert walled["object"]["occluders"] == ["wall"] and free["object"]["occluders"] == []

    def seen(rep):
        m = np.zeros((len(rep["targets"]), len(rep["cameras"])), bool)
        for i, t in enumerate(rep["targets"]):
            for o in t["observations"]:
                m[i, o["camera"]] = True
        return m

    X = np.array([t["position"] for t in free["targets"]])
    C = np.array([c["location"] for c in free["cameras"]])
    hidden = _wall_hits(X, C, 0.9, (-1.5, 1.5), (-0.5, 0.6))
    a, b = seen(free), seen(walled)
    assert (a & hidden).sum() > 20                 # the wall does hide some observations
    assert not (b & ~a).any()                      # it adds none
    assert np.count_nonzero((a & ~hidden) != b) <= 2   # and removes exactly the hidden ones


def test_underside_below_the_band_is_explained_and_the_fix_works():
    bpy.ops.mesh.primitive_cube_add(size=1.0)
    cube = bpy.context.active_object
    bpy.ops.object.modifier_add(type='SUBSURF')    # a plain 8 x 8 grid of quads per side
    cube.modifiers[0].subdivision_type = 'SIMPLE'
    cube.modifiers[0].levels = cube.modifiers[0].render_levels = 3
    md = bm.mesh_data(cube)
    s = PlanSettings(regions=6, retag_regions=True, generations=1, population=4)
    p = planner.prepare(md, s)
    assert not p.two_sided and not p.check.flipped        # closed, consistent, outwards
    down = p.n[:, 2] < -0.99
    assert down.sum() > 10 and p.excluded[down].all() and not p.excluded[~down].any()
    feas = p.feasibility
    assert feas["excluded_by_reason"] == {"below_band": int(down.sum())}
    fix = [f for f in feas["suggestions"] if f.get("setting") == "elevation_min"]
    assert fix and fix[0]["value"] < 0
    q = planner.prepare(md, PlanSettings(regions=6, retag_regions=True, generations=1,
                                         population=4, elevation_min=fix[0]["value"]))
    assert not q.excluded.any()


def test_flipped_normals_give_the_same_observations():
    verts, faces, regions = default_object.build(cell=0.1)
    reports = []
    for fl in (False, True):
        ob = _object(verts, [f[::-1] for f in faces] if fl else faces, f"o{fl}")
        s = PlanSettings(method="none", min_targets=1, regions=3, retag_regions=True)
        reports.append(planner.plan(bm.mesh_data(ob), s, RING)[1])
        bpy.data.objects.remove(ob)
    a, b = ([[o["camera"] for o in t["observations"]] for t in r["targets"]] for r in reports)
    assert a == b and sum(map(len, a)) > 100
