"""Fast tests of what the feasibility step tells a user (core/feasibility.py) on problems built
without Blender: the reason each excluded target has (also the lens's), the suggested fixes of each
reason and their limits and rounding, more cameras and regions, the lens suggestions checked with
the thin lens, and the warning lines."""
import math
import os
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from parisian_addon.core import feasibility as fe

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import core_problem  # noqa: E402


def _fake_problem(normal_z, n_vis, n_unocc, n_view, excluded=None, **settings):
    s = dict(max_incidence=60.0, elevation_min=-30.0, elevation_max=30.0)
    s.update(settings)
    T = len(normal_z)
    z = np.asarray(normal_z, float)
    n = np.stack([np.sqrt(1 - z ** 2), np.zeros(T), z], axis=1)
    visible = np.zeros((3, T), bool)
    for t, k in enumerate(n_vis):
        visible[:k, t] = True
    db = SimpleNamespace(visible=visible, n_unoccluded=np.asarray(n_unocc),
                         n_in_view=np.asarray(n_view))
    excluded = np.asarray(n_vis) < 2 if excluded is None else np.asarray(excluded)
    return SimpleNamespace(database=db, settings=SimpleNamespace(**s), X=np.zeros((T, 3)), n=n,
                           excluded=excluded)


def test_exclusion_reasons_branch_by_branch():
    # elevation of the normal: -90 (z = -1), 0 (z = 0), 90 (z = 1)
    p = _fake_problem(
        normal_z=[0, 0, -1, 1, 0, 0, 0, 0],
        n_vis=[3, 2, 0, 1, 1, 0, 0, 2],
        n_unocc=[3, 2, 0, 0, 2, 0, 1, 2],
        n_view=[3, 2, 0, 0, 0, 2, 1, 2],
        excluded=[False, False, True, True, True, True, True, True],
        elevation_min=-20.0, elevation_max=20.0)
    got = list(fe.exclusion_reasons(p))
    assert got == [None, None, "below_band", "above_band", "occluded", "grazing",
                   "out_of_view", "narrow"]
    # the band's edges: a normal exactly max_incidence below the band is not below it
    p = _fake_problem([-1, -1], [0, 0], [0, 0], [0, 2], elevation_min=-30.0,
                      max_incidence=60.0)
    assert list(fe.exclusion_reasons(p)) == ["out_of_view", "grazing"]
    p = _fake_problem([-1], [0], [0], [0], elevation_min=-29.0, max_incidence=60.0)
    assert list(fe.exclusion_reasons(p)) == ["below_band"]
    p = _fake_problem([1, 1], [1, 1], [1, 1], [1, 2], elevation_max=30.0, max_incidence=60.0)
    assert list(fe.exclusion_reasons(p)) == ["out_of_view", "grazing"]
    p = _fake_problem([1], [1], [1], [1], elevation_max=29.0, max_incidence=60.0)
    assert list(fe.exclusion_reasons(p)) == ["above_band"]
    # normals out of [-1, 1] by rounding are clipped (no NaN elevation)
    p = _fake_problem([-1, 1], [0, 0], [0, 0], [0, 0], elevation_min=-29.0, elevation_max=29.0)
    p.n[0, 2], p.n[1, 2] = -1.0000000001, 1.0000000001
    assert list(fe.exclusion_reasons(p)) == ["below_band", "above_band"]


def test_exclusion_reasons_of_the_lens():
    """Seen from two directions before the lens tests but not after: coarse when fewer than two
    of them pass the image-scale limit, else blurred; seen from fewer than two without the lens,
    the other reasons."""
    p = _fake_problem(normal_z=[0, 0, 0, 0, 0, 0], n_vis=[0, 1, 0, 1, 0, 3],
                      n_unocc=[0, 0, 0, 2, 0, 3], n_view=[0, 0, 0, 0, 2, 3])
    p.database.n_pinhole = np.array([2, 2, 3, 1, 1, 3])
    p.database.n_fine = np.array([2, 1, 0, 1, 0, 3])
    assert list(fe.exclusion_reasons(p)) == ["blurred", "coarse", "coarse", "occluded",
                                             "grazing", None]
    p.database.n_pinhole = None                         # a database without the lens
    assert list(fe.exclusion_reasons(p)) == ["out_of_view", "out_of_view", "out_of_view",
                                             "occluded", "grazing", None]
    assert {"blurred", "coarse"} <= set(fe.REASONS)


def _sugg_problem(**kw):
    s = dict(max_incidence=60.0, elevation_min=0.0, elevation_max=70.0,
             min_camera_spacing_deg=7.0, cameras=6, subnet_size=3, regions=4)
    s.update(kw)
    return SimpleNamespace(settings=SimpleNamespace(**s), n=None)


def _normals(el_deg):
    e = np.radians(el_deg)
    return np.stack([np.cos(e), np.zeros_like(e), np.sin(e)], axis=1)


def test_suggestions_of_each_reason():
    p = _sugg_problem()
    # normals at -50 and -30 degrees: floor((-50 + 60 - 15) / 10) * 10 = -10, below 0 - 10
    p.n = _normals(np.array([-50.0, -30.0, 0.0, 80.0, 0.0, 0.0, 0.0]))
    reasons = np.array(["below_band", "below_band", "grazing", "above_band", "narrow",
                        "occluded", None], object)
    out = fe.suggestions(p, reasons, [], None)
    assert out == [
        {"text": "lower the elevation limit to -10 degrees: 2 targets face below the band",
         "setting": "elevation_min", "value": -10.0},
        {"text": "raise the elevation limit to 80 degrees: 1 targets face above the band",
         "setting": "elevation_max", "value": 80.0},
        {"text": "raise the incidence limit to 70 degrees: 1 targets are seen only at grazing "
                 "angles", "setting": "max_incidence", "value": 70.0},
        {"text": "lower the minimum camera spacing to 3 degrees: 1 targets are seen only from "
                 "directions closer together than 7 degrees",
         "setting": "min_camera_spacing_deg", "value": 3},
        {"text": "1 targets are occluded from every allowed direction but one: they cannot be "
                 "reconstructed from this sphere (a smaller radius, another centre, or removing "
                 "occluders may help)"}]


def test_suggestion_limits():
    # the lowered limit is at most the band's minimum less 10, and never below -90
    p = _sugg_problem(elevation_min=-20.0, max_incidence=10.0)
    p.n = _normals(np.array([10.0]))       # floor((10 + 10 - 15) / 10) * 10 = 0 -> -30
    got = fe.suggestions(p, np.array(["below_band"], object), [], None)
    assert got[0]["value"] == -30.0
    p = _sugg_problem(elevation_min=-75.0, max_incidence=10.0)
    p.n = _normals(np.array([-89.0]))      # -100 -> -90, and -85 below that
    assert fe.suggestions(p, np.array(["below_band"], object), [], None)[0]["value"] == -90.0
    p = _sugg_problem(elevation_min=-85.0, max_incidence=5.0)
    p.n = _normals(np.array([-89.0]))      # max(-90, -100) = -90, min(-90, -95) = -95
    assert fe.suggestions(p, np.array(["below_band"], object), [], None)[0]["value"] == -95.0
    p = _sugg_problem(elevation_max=85.0)
    assert fe.suggestions(p, np.array(["above_band"], object), [], None)[0]["value"] == 90.0
    p = _sugg_problem(max_incidence=79.0)
    assert fe.suggestions(p, np.array(["grazing"], object), [], None)[0]["value"] == 85.0
    p = _sugg_problem(max_incidence=74.0)
    assert fe.suggestions(p, np.array(["grazing"], object), [], None)[0]["value"] == 84.0
    p = _sugg_problem(max_incidence=80.0)                  # no raise from 80 up
    assert fe.suggestions(p, np.array(["grazing"], object), [], None) == []
    p = _sugg_problem(min_camera_spacing_deg=2.5)
    assert fe.suggestions(p, np.array(["narrow"], object), [], None)[0]["value"] == 1


def _region(i, n, capturable_net, capturable_sub=True, greedy=None):
    return {"index": i, "n_targets": n, "capturable_by_network": capturable_net,
            "capturable_by_subnetwork": capturable_sub, "greedy_cameras": greedy}


def test_suggestions_of_more_cameras_and_regions():
    p = _sugg_problem(cameras=6, subnet_size=3, regions=4)
    none = np.array([None, None], object)
    # a region the network cannot capture, whose greedy network needs 7: 9 cameras (multiple of N)
    regions = [_region(0, 5, False, False, 7), _region(1, 5, True), _region(2, 0, False, False, 9)]
    out = fe.suggestions(p, none, regions, None, 0.8)
    assert out == [{"text": "use more cameras: a greedy network of 9 reconstructs every region "
                            "(6 now; no network of 6 reconstructs more than 80.0% of the targets)",
                    "setting": "cameras", "value": 9}]
    # the greedy network for all targets, larger than M, and a full bound: no limit in the text
    out = fe.suggestions(p, none, [_region(0, 5, True)], 10, 1.0)
    assert out == [{"text": "use more cameras: a greedy network of 12 reconstructs every region "
                            "(6 now)", "setting": "cameras", "value": 12}]
    # one of at most M cameras: nothing to say
    assert fe.suggestions(p, none, [_region(0, 5, True)], 6, 0.5) == []
    # ... also where M is not a multiple of N (7 would round up to 9)
    assert fe.suggestions(_sugg_problem(cameras=7), none, [_region(0, 5, True)], 7, 0.5) == []
    assert fe.suggestions(p, none, [_region(0, 5, False, False, 4)], None, 0.5) == []
    # a greedy network that stalled after 8 cameras with 3 targets left
    out = fe.suggestions(p, none, [_region(0, 5, True)], None, 0.9, stalled=(8, 3))
    assert out == [{"text": "use more cameras: a greedy network of 9 reconstructs all but 3 of "
                            "the targets (6 now; no network of 6 reconstructs more than 90.0% "
                            "of the targets)", "setting": "cameras", "value": 9}]
    out = fe.suggestions(p, none, [_region(0, 5, True)], None, 1.0, stalled=(7, 1))
    assert out[0]["text"].endswith("all but 1 of the targets (6 now)")
    assert fe.suggestions(p, none, [_region(0, 5, True)], None, 0.9, stalled=(6, 3)) == []
    # regions the network captures but no subnetwork does
    regions = [_region(0, 5, True, False), _region(1, 5, True, True), _region(2, 4, True, False),
               _region(3, 0, True, False)]
    out = fe.suggestions(p, none, regions, None)
    assert out == [{"text": "regions 0, 2 need more than one subnetwork of 3: use more regions "
                            "(R) or larger subnetworks (N)", "setting": "regions", "value": 6}]


def test_warning_lines():
    feas = {"regions": [
        {"index": 0, "n_targets": 4, "n_excluded": 1, "capturable_by_network": True},
        {"index": 1, "n_targets": 5, "n_excluded": 2, "capturable_by_network": False,
         "excluded_by_reason": {"grazing": 2, "narrow": 1}},
        {"index": 2, "n_targets": 0, "n_excluded": 0, "capturable_by_network": False,
         "excluded_by_reason": {}},
        {"index": 3, "n_targets": 3, "n_excluded": 0, "capturable_by_network": False,
         "excluded_by_reason": {}},
        {"index": 4, "n_targets": 7, "n_excluded": 2, "capturable_by_network": False,
         "excluded_by_reason": {}, "leftover": True}],
        "suggestions": [{"text": "do this"}, {"text": "and that"}]}
    assert fe.warning_lines(feas) == [
        f"warning: region 1 (5 targets) cannot be captured by this network: 2 "
        f"{fe.REASONS['grazing']}; 1 {fe.REASONS['narrow']}",
        "warning: region 3 (3 targets) cannot be captured by this network",
        "warning: region 4 holds the 5 targets that the greedy network of this many cameras "
        "leaves out (automatic tagging keeps them apart so that the other regions can be "
        "captured together)",
        "  fix: do this", "  fix: and that"]


def test_suggestion_rounding_and_clipping():
    p = _sugg_problem(elevation_min=30.0, max_incidence=25.0)
    # (0 + 25 - 15) / 10 = 1 exactly: 10 degrees (min(10, 30 - 10))
    p.n = _normals(np.array([0.0]))
    assert fe.suggestions(p, np.array(["below_band"], object), [], None)[0]["value"] == 10.0
    # normals off the unit sphere by rounding are clipped, both ways
    p = _sugg_problem(elevation_min=30.0, max_incidence=25.0)
    p.n = np.array([[0.0, 0.0, -1.0000001], [0.0, 0.0, 1.0000001]])
    got = fe.suggestions(p, np.array(["below_band", "below_band"], object), [], None)
    assert got[0]["value"] == max(-90.0, 10.0 * math.floor((-90 + 25 - 15) / 10))
    # a region the network captures asks for nothing, whatever its greedy count
    p = _sugg_problem(cameras=6, subnet_size=3)
    none = np.array([None], object)
    assert fe.suggestions(p, none, [_region(0, 5, True, True, 12)], None) == []
    assert fe.suggestions(p, none, [_region(0, 0, False, False, 12)], None) == []


def test_warning_lines_go_on_after_a_leftover_region():
    feas = {"regions": [
        {"index": 0, "n_targets": 3, "n_excluded": 1, "capturable_by_network": False,
         "excluded_by_reason": {}, "leftover": True},
        {"index": 1, "n_targets": 2, "n_excluded": 0, "capturable_by_network": False,
         "excluded_by_reason": {}}], "suggestions": []}
    lines = fe.warning_lines(feas)
    assert len(lines) == 2 and lines[0].startswith("warning: region 0 holds the 2 targets")
    assert lines[1] == "warning: region 1 (2 targets) cannot be captured by this network"


def _blur(f_px, aperture, depth, focus):
    """Thin-lens blur (pixels) of a point at ``depth`` in a shot focused at ``focus``."""
    return f_px * aperture * abs(depth - focus) / (depth * focus)


def _sharp_everywhere(f_px, aperture, coc, R, b):
    """Whether every depth in [R - b, R + b] is sharp in a shot focused at their harmonic mean."""
    s = 2.0 / (1.0 / (R - b) + 1.0 / (R + b))
    return max(_blur(f_px, aperture, R - b, s), _blur(f_px, aperture, R + b, s)) <= coc * (1 + 1e-9)


@pytest.mark.parametrize("focus", ["auto", "centre"])
def test_lens_suggestions_for_blurred_targets(focus):
    """The suggested f-number, sphere radius and blur limit each make the whole bounding ball
    sharp (checked with the thin lens at the harmonic-mean focus), and are the tightest such
    values at their rounding; with a fixed focus, auto focus is suggested."""
    from parisian_addon.core import camera as cam
    from parisian_addon.core.optics import Optics
    intr = cam.Intrinsics()
    f_px = intr.K()[0, 0]
    o = Optics(f_number=2.0, coc_px=2.0, focus=focus, mm_per_unit=1000.0, lens_mm=intr.lens_mm)
    V = np.array([[0.3, 0.0, 0.0], [-0.1, 0.2, 0.1], [0.0, 0.0, -0.25], [np.nan, 0.0, 0.0]])
    R, centre = 1.5, np.array([0.05, 0.0, 0.0])
    p = SimpleNamespace(settings=SimpleNamespace(), optics=o, intrinsics=intr,
                        sphere=SimpleNamespace(radius=R, center=tuple(centre)),
                        mesh=SimpleNamespace(vertices=V))
    reasons = np.array([None, "blurred", "blurred", "narrow"], object)
    out = fe.lens_suggestions(p, reasons)
    b = math.sqrt(0.15 ** 2 + 0.2 ** 2 + 0.1 ** 2)     # the finite vertex farthest from the centre
    what = "2 targets are outside the depth of field of every shot that sees them (f/2, blur " \
           "limit 2 px)"
    if focus != "auto":
        assert out == [{"text": f"focus each shot automatically: {what}", "setting": "focus",
                        "value": "auto"}]
        return
    assert [g["setting"] for g in out] == ["f_number", "radius", "coc_px"]
    N, radius, coc = (g["value"] for g in out)
    ap = lambda n: intr.lens_mm / n / 1000.0
    assert not _sharp_everywhere(f_px, ap(2.0), 2.0, R, b)
    assert _sharp_everywhere(f_px, ap(N), 2.0, R, b)
    assert not _sharp_everywhere(f_px, ap(N - 0.1), 2.0, R, b)
    assert _sharp_everywhere(f_px, ap(2.0), 2.0, radius, b)
    assert not _sharp_everywhere(f_px, ap(2.0), 2.0, radius * 0.999, b)
    assert _sharp_everywhere(f_px, ap(2.0), coc, R, b)
    assert not _sharp_everywhere(f_px, ap(2.0), coc - 0.01, R, b)
    assert out[0]["text"] == (f"stop down to f/{N:g}: {what}; at f/{N:g} the whole object is "
                              f"sharp in every shot")
    assert out[1]["text"] == (f"move back to a sphere radius of {radius:.4g}: at that distance "
                              f"f/2 keeps the whole object sharp")
    assert out[2]["text"] == f"accept a blur of {coc:g} px (blur limit): {what}"
    # no lens, a pinhole, or nothing blurred: nothing to suggest
    assert fe.lens_suggestions(SimpleNamespace(**{**vars(p), "optics": None}), reasons) == []
    assert fe.lens_suggestions(SimpleNamespace(**{**vars(p), "optics": Optics()}), reasons) == []
    assert fe.lens_suggestions(p, np.array([None, "narrow"], object)) == []


@pytest.mark.parametrize("limit", [1.5, 0.9])
def test_lens_suggestion_for_coarse_targets(limit):
    """The GSD limit suggested for targets the image-scale limit excludes: for each, the second
    finest pixel footprint over the grid directions that see it within the incidence limit (a
    numerical Jacobian from its plane to the image), the largest of these, rounded up to 1e-4."""
    p = core_problem.small_problem(gsd_max=limit)
    coarse = np.nonzero(p.exclusion_reasons == "coarse")[0]
    assert len(coarse) > 0
    got = [g for g in p.feasibility["suggestions"] if g.get("setting") == "gsd_max"]
    az, el = p.database.grid.angles()
    _, P = p.sphere.cameras(az, el, p.intrinsics.K())
    C = p.sphere.positions(az, el)
    W, H = p.intrinsics.width, p.intrinsics.height
    worst = 0.0
    for t in coarse:
        X, n = p.X[t], p.n[t]
        basis = np.linalg.svd(n[None, :])[2][1:]
        fine = []
        for j in range(len(P)):
            x = P[j] @ np.append(X, 1.0)
            ray = (C[j] - X) / np.linalg.norm(C[j] - X)
            cos = n @ ray
            if p.two_sided:
                cos = abs(cos)
            if x[2] <= 0 or not (0 <= x[0] / x[2] <= W and 0 <= x[1] / x[2] <= H):
                continue
            if math.degrees(math.acos(min(1.0, cos))) >= p.settings.max_incidence:
                continue
            proj = lambda Y: (P[j] @ np.append(Y, 1.0))[:2] / (P[j] @ np.append(Y, 1.0))[2]
            J = np.array([(proj(X + 1e-6 * b) - proj(X - 1e-6 * b)) / 2e-6 for b in basis]).T
            fine.append(1000.0 / np.linalg.svd(J, compute_uv=False).min())
        worst = max(worst, sorted(fine)[1])
    want = math.ceil(1e4 * worst) / 1e4
    assert got == [{"text": f"raise the GSD limit to at least {want:g} mm (or use a longer lens "
                            f"or a closer sphere): {len(coarse)} targets are seen only at a "
                            f"coarser image scale than {limit:g} mm per pixel",
                    "setting": "gsd_max", "value": pytest.approx(want, abs=1.01e-4)}]
    # below it, some of these targets have fewer than two views fine enough: still excluded
    q = core_problem.small_problem(gsd_max=want - 2e-4)
    assert q.excluded[coarse].any()
