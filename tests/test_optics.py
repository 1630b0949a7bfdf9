"""Lens optics (core/optics.py) against closed forms, a ray simulation and brute force; no bpy."""
import math

import numpy as np
import pytest

from parisian_addon.core import camera as cam
from parisian_addon.core import optics as opt

LENS_MM, SENSOR_MM, WIDTH = 50.0, 36.0, 1920
F_PX = LENS_MM / SENSOR_MM * WIDTH


def textbook_limits(s_mm, f_mm, n, c_mm):
    """Near and far limits of the depth of field, the photographers' closed form with the
    hyperfocal distance H = f^2 / (N c): near = s H / (H + s), far = s H / (H - s)."""
    H = f_mm * f_mm / (n * c_mm)
    far = s_mm * H / (H - s_mm) if s_mm < H else math.inf
    return s_mm * H / (H + s_mm), far


@pytest.mark.parametrize("n, s_mm, coc_px", [(8, 500.0, 2.0), (2.8, 300.0, 1.0), (16, 4000.0, 3.0),
                                             (22, 9000.0, 2.0)])
def test_depth_of_field_limits_match_the_textbook_closed_form(n, s_mm, coc_px):
    pitch_mm = SENSOR_MM / WIDTH
    near, far = opt.dof_limits(s_mm / 1000.0, F_PX, LENS_MM / n / 1000.0, coc_px)
    want_near, want_far = textbook_limits(s_mm, LENS_MM, n, coc_px * pitch_mm)
    assert near * 1000 == pytest.approx(want_near, rel=1e-9)
    if math.isinf(want_far):
        assert math.isinf(far)
    else:
        assert far * 1000 == pytest.approx(want_far, rel=1e-9)
    # and the blur is exactly the limit there
    aperture = LENS_MM / n / 1000.0
    assert opt.blur_px(near, s_mm / 1000, F_PX, aperture) == pytest.approx(coc_px, rel=1e-9)
    if math.isfinite(far):
        assert opt.blur_px(far, s_mm / 1000, F_PX, aperture) == pytest.approx(coc_px, rel=1e-9)


def test_blur_matches_rays_traced_through_the_aperture():
    """Rays from points of the aperture disc through a point at depth d cross the focal plane
    (depth s) at points whose pinhole images spread over the blur disc: its diameter is the
    largest distance between them."""
    aperture = 0.05 / 4.0                         # f/4, metres
    s = 0.6
    for d in (0.3, 0.55, 0.6, 0.8, 3.0):
        X = np.array([0.01, -0.02, d])            # camera frame, z along the axis
        phi = np.linspace(0, 2 * np.pi, 721)
        L = np.stack([0.5 * aperture * np.cos(phi), 0.5 * aperture * np.sin(phi), 0 * phi], 1)
        F = L + (X - L) * (s / d)                 # where each ray meets the focal plane
        img = F_PX * F[:, :2] / s
        spread = np.max(np.linalg.norm(img[:, None] - img[None], axis=2))
        assert opt.blur_px(d, s, F_PX, aperture) == pytest.approx(spread, rel=1e-4, abs=1e-9)


def _camera_looking_down(height):
    """A camera at (0, 0, height) looking at the origin (straight down), its P (1, 3, 4)."""
    K = cam.Intrinsics(LENS_MM, SENSOR_MM, 24.0, "AUTO", WIDTH, 1080).K()
    right, up, forward = cam.look_at_rotation([0, 0, height], [0, 0, 0])
    M = cam.matrix_world([0, 0, height], right, up, forward)
    return cam.projection_matrix(K, M)[None], K


def test_a_target_just_inside_the_depth_of_field_counts_and_just_outside_does_not():
    height, s, n, coc = 0.5, 0.5, 8.0, 2.0
    P, K = _camera_looking_down(height)
    optics = opt.Optics(f_number=n, coc_px=coc, focus="distance", focus_distance=s,
                        lens_mm=LENS_MM, mm_per_unit=1000.0)
    near, far = opt.dof_limits(s, K[0, 0], optics.aperture, coc)
    # targets on the axis facing the camera at depths just inside / outside the limits
    depths = np.array([near * (1 + 1e-6), near * (1 - 1e-6), far * (1 - 1e-6), far * (1 + 1e-6)])
    X = np.stack([np.zeros(4), np.zeros(4), height - depths], 1)
    N = np.tile([0.0, 0.0, 1.0], (4, 1))
    out = opt.apply(optics, P, X, N, np.ones((4, 1), bool), K[0, 0])
    assert out.mask[:, 0].tolist() == [True, False, True, False]
    assert out.focus[0] == pytest.approx(s)
    assert out.blur_px[:, 0] == pytest.approx([coc, coc, coc, coc], rel=1e-4)


def test_a_pinhole_keeps_every_observation():
    P, K = _camera_looking_down(0.5)
    X = np.array([[0, 0, 0.45], [0, 0, -5.0]])
    N = np.tile([0.0, 0.0, 1.0], (2, 1))
    out = opt.apply(opt.Optics(), P, X, N, np.ones((2, 1), bool), K[0, 0])
    assert out.mask.all() and (out.blur_px == 0).all()


def sharp_count(depth, usable, s, f_px, aperture, coc):
    return int(np.sum(usable & (opt.blur_px(depth, s, f_px, aperture) <= coc * (1 + 1e-9))))


@pytest.mark.parametrize("seed", range(6))
def test_auto_focus_keeps_as_many_targets_sharp_as_a_brute_force_search(seed):
    rng = np.random.default_rng(seed)
    T, C = 40, 5
    depth = rng.uniform(0.3, 1.2, (T, C))
    depth[:, 1] = rng.choice([0.35, 0.9], T) + rng.normal(0, 0.01, T)   # two clusters
    usable = rng.random((T, C)) < 0.8
    aperture = 0.05 / 5.6
    coc = 1.5
    focus = opt.auto_focus(depth, usable, F_PX, aperture, coc, np.full(C, 0.7))
    k = coc / (F_PX * aperture)
    for c in range(C):
        # every candidate focus: a fine grid and every interval end (the optimum is at one)
        inv = 1 / depth[usable[:, c], c]
        cands = np.concatenate([np.linspace(0.2, 5.0, 4001), 1 / (inv + k),
                                1 / np.maximum(inv - k, 1e-9)])
        best = max(sharp_count(depth[:, c], usable[:, c], s, F_PX, aperture, coc) for s in cands)
        assert sharp_count(depth[:, c], usable[:, c], focus[c], F_PX, aperture, coc) == best


def test_auto_focus_without_targets_falls_back():
    focus = opt.auto_focus(np.ones((3, 2)), np.zeros((3, 2), bool), F_PX, 0.01, 2.0, [0.4, 0.9])
    assert focus.tolist() == [0.4, 0.9]


@pytest.mark.parametrize("tilt_deg", [0.0, 30.0, 60.0, 75.0])
def test_pixel_footprint_on_a_tilted_plane_matches_the_closed_form(tilt_deg):
    """At the image centre, a plane tilted by t from facing the camera at distance d has a
    pixel footprint of d / f_px across the tilt and d / (f_px cos t) along it."""
    d = 0.4
    P, K = _camera_looking_down(d)
    t = math.radians(tilt_deg)
    n = np.array([[math.sin(t), 0.0, math.cos(t)]])
    gsd = opt.pixel_footprint(P, np.zeros((1, 3)), n)[0, 0]
    assert gsd == pytest.approx(d / K[0, 0] / math.cos(t), rel=1e-9)


def test_pixel_footprint_off_axis_matches_projected_neighbours():
    """Off the axis: the longest footprint of a pixel equals the surface step that moves the
    image by one pixel along the worst direction, found by projecting a ring of nearby points."""
    P, K = _camera_looking_down(0.5)
    X = np.array([[0.08, -0.05, 0.02]])
    t = math.radians(40)
    n = np.array([[0.0, math.sin(t), math.cos(t)]])
    gsd = opt.pixel_footprint(P, X, n)[0, 0]
    t1 = np.cross(n[0], [1.0, 0, 0]); t1 /= np.linalg.norm(t1)
    t2 = np.cross(n[0], t1)
    eps = 1e-6
    worst = 0.0
    for phi in np.linspace(0, np.pi, 3601):
        step = eps * (math.cos(phi) * t1 + math.sin(phi) * t2)
        a = P[0] @ np.append(X[0], 1.0)
        b = P[0] @ np.append(X[0] + step, 1.0)
        moved = np.linalg.norm(b[:2] / b[2] - a[:2] / a[2])
        worst = max(worst, eps / moved)
    assert gsd == pytest.approx(worst, rel=1e-4)


def test_gsd_limit_drops_coarse_observations():
    P, K = _camera_looking_down(0.5)
    X = np.zeros((2, 3))
    t = math.radians(70)
    N = np.array([[0.0, 0.0, 1.0], [math.sin(t), 0.0, math.cos(t)]])
    face_on = 0.5 / K[0, 0] * 1000       # mm per pixel
    optics = opt.Optics(gsd_max_mm=1.5 * face_on, mm_per_unit=1000.0)
    out = opt.apply(optics, P, X, N, np.ones((2, 1), bool), K[0, 0])
    assert out.mask[:, 0].tolist() == [True, False]      # 1 / cos 70 = 2.9 > 1.5
    assert out.gsd_mm[:, 0] == pytest.approx([face_on, face_on / math.cos(t)], rel=1e-9)


def test_command_line_focus_and_bad_lens_input():
    from parisian_addon import cli

    def settings(*argv):
        return cli.settings_from_args(cli.build_parser().parse_args(list(argv)))

    s = settings("--f-number", "8", "--focus", "0.45", "--gsd-max", "0.2", "--coc-px", "1.5")
    assert (s.f_number, s.focus, s.focus_distance, s.gsd_max, s.coc_px) == (8.0, "distance",
                                                                            0.45, 0.2, 1.5)
    assert settings("--focus", "center").focus == "centre"
    assert settings().f_number == 0 and settings().focus == "auto"
    for bad in (["--focus", "near"], ["--focus", "0"], ["--focus", "-1"]):
        with pytest.raises(cli.UsageError, match="focus must be auto, centre or a distance"):
            settings(*bad)
    with pytest.raises(ValueError, match="f number must be at least 0"):
        settings("--f-number", "-2")
    with pytest.raises(ValueError, match="coc px must be above 0"):
        settings("--coc-px", "0")
