"""Fast tests of the validation chain (core/measure.py) on synthetic images and points: every value
against a closed form, a brute-force recount (flood fill, all pairs) or a numerical derivative."""
import math

import numpy as np
import pytest

from parisian_addon.core import measure as me

F, CX, CY = 800.0, 320.0, 240.0
K0 = np.array([[F, 0, CX], [0, F, CY], [0, 0, 1.0]])


def test_project_closed_form():
    P = np.array([K0 @ np.hstack([np.eye(3), [[0.0], [0.0], [4.0]]])])
    X = np.array([[0.5, -0.25, 1.0], [0.0, 0.0, -4.0]])
    uv, depth = me.project(P, X)
    assert uv.shape == (2, 1, 2) and depth.shape == (2, 1)
    assert uv[0, 0] == pytest.approx([CX + F * 0.5 / 5.0, CY - F * 0.25 / 5.0])
    assert depth[:, 0] == pytest.approx([5.0, 0.0])
    assert not np.isfinite(uv[1, 0]).any()       # on the camera's plane: no warning, inf/nan


def _report(n=2, width=640, height=480):
    Mw = np.eye(4)
    Mw[:3, 3] = [0.0, 0.0, 5.0]                   # a Blender camera at z = 5 looking down -z
    return {"cameras": [{"K": K0.tolist(), "width": width, "height": height,
                         "matrix_world": Mw.tolist()} for _ in range(n)]}


def test_scaled_intrinsics_and_projections():
    rep = _report()
    K = me.scaled_intrinsics(rep)
    assert K.shape == (2, 3, 3) and np.allclose(K, K0)
    K = me.scaled_intrinsics(rep, (1280, 960), focal_scale=1.1)
    assert K[0] == pytest.approx(np.array([[2 * F * 1.1, 0, 2 * CX], [0, 2 * F * 1.1, 2 * CY],
                                           [0, 0, 1.0]]))
    K = me.scaled_intrinsics(rep, (320, 240))
    assert K[1] == pytest.approx(np.array([[F / 2, 0, CX / 2], [0, F / 2, CY / 2], [0, 0, 1]]))
    with pytest.raises(ValueError, match="resolution 640x400 does not have the plan's aspect "
                                         "ratio 640x480"):
        me.scaled_intrinsics(rep, (640, 400))
    # a point on the camera's axis projects to the principal point, one off it by f X / Z
    P1 = me.scaled_projections(rep)
    P2 = me.scaled_projections(rep, (1280, 960), 1.0)
    X = np.array([[0.3, 0.2, 1.0]])               # 4 units in front of the camera
    u1, d1 = me.project(P1, X)
    u2, _ = me.project(P2, X)
    assert u1[0, 0] == pytest.approx([CX + F * 0.3 / 4.0, CY - F * 0.2 / 4.0])
    assert u2[0, 0] == pytest.approx(2 * u1[0, 0])


def test_degrade_blur_and_noise():
    img = np.zeros((21, 21))
    img[10, 10] = 1.0
    out = me.degrade(img, blur=1.5)
    r = math.ceil(3 * 1.5)
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / 1.5) ** 2)
    k /= k.sum()
    want = np.zeros((21, 21))
    want[10 - r:11 + r, 10 - r:11 + r] = np.outer(k, k)
    assert out == pytest.approx(want, abs=1e-12)
    assert img[10, 10] == 1.0                              # a copy
    # edge padding: a constant image stays constant
    assert me.degrade(np.full((5, 7), 0.3), blur=2.0) == pytest.approx(np.full((5, 7), 0.3))
    assert np.array_equal(me.degrade(img), img)
    noisy = me.degrade(np.zeros((200, 200)), noise=0.05)
    want = np.random.default_rng(0).normal(0.0, 0.05, (200, 200))
    assert noisy == pytest.approx(want)
    noisy = me.degrade(np.zeros((200, 200)), noise=0.05, rng=np.random.default_rng(7))
    assert noisy == pytest.approx(np.random.default_rng(7).normal(0.0, 0.05, (200, 200)))


def _flood(mask):
    """8-connected components by breadth-first search: a label image (labels in scan order)."""
    h, w = mask.shape
    lab = np.zeros((h, w), int)
    n = 0
    for i in range(h):
        for j in range(w):
            if mask[i, j] and not lab[i, j]:
                n += 1
                lab[i, j] = n
                todo = [(i, j)]
                while todo:
                    a, b = todo.pop()
                    for da in (-1, 0, 1):
                        for db in (-1, 0, 1):
                            x, y = a + da, b + db
                            if 0 <= x < h and 0 <= y < w and mask[x, y] and not lab[x, y]:
                                lab[x, y] = n
                                todo.append((x, y))
    return lab, n


@pytest.mark.parametrize("seed", range(6))
def test_label_components_against_flood_fill(seed):
    rng = np.random.default_rng(seed)
    mask = rng.random((17, 23)) < [0.1, 0.3, 0.45, 0.55, 0.7, 0.2][seed]
    lab, n = me.label_components(mask)
    ref, m = _flood(mask)
    assert n == m
    assert np.array_equal(lab > 0, mask)
    # the same partition (labels may be numbered otherwise)
    pairs = {(int(a), int(b)) for a, b in zip(lab[mask], ref[mask])}
    assert len(pairs) == n and len({a for a, _ in pairs}) == n
    assert sorted({int(a) for a, _ in pairs}) == list(range(1, n + 1))


def test_label_components_edges_and_empty():
    lab, n = me.label_components(np.zeros((3, 4), bool))
    assert n == 0 and lab.shape == (3, 4) and not lab.any()
    # diagonal neighbours join; pixels in the last column do not wrap to the next row
    mask = np.array([[1, 0, 0, 1], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]], bool)
    lab, n = me.label_components(mask)
    ref, m = _flood(mask)
    assert n == m == 3
    assert lab[0, 0] == lab[1, 1] == lab[2, 0] != lab[0, 3] != lab[3, 3]
    mask = np.array([[0, 1], [1, 0]], bool)        # anti-diagonal
    assert me.label_components(mask)[1] == 1


def test_dilate_is_the_manhattan_ball():
    m = np.zeros((9, 9), bool)
    m[4, 4] = True
    m[0, 8] = True
    for r in range(4):
        out = me._dilate(m, r)
        i, j = np.mgrid[:9, :9]
        want = ((abs(i - 4) + abs(j - 4)) <= r) | ((abs(i - 0) + abs(j - 8)) <= r)
        assert np.array_equal(out, want), r
    assert m.sum() == 2                       # not changed


def _square_image(size=(40, 50), blocks=(((10, 12), 3),), value=1.0, bg=0.0):
    img = np.full(size, bg)
    for (r, c), s in blocks:
        img[r:r + s, c:c + s] = value
    return img


def test_measure_target_on_flat_blobs():
    img = _square_image(blocks=(((10, 12), 3), ((10, 30), 2)))
    # the 3x3 block covers columns 12..14, rows 10..12: centroid (13.5, 11.5)
    res = me.measure_target(img, (13.0, 11.0), 6)
    assert res == {"status": "ok", "uv": [13.5, 11.5], "area": 9.0, "n_blobs": 1}
    # both blocks in a wider window: the nearest is measured, the other shrinks its grown rim
    res = me.measure_target(img, (29.0, 12.0), 18)
    assert res["n_blobs"] == 2 and res["uv"] == [31.0, 11.0] and res["area"] == 4.0
    assert res["status"] == "ok"
    # a weighted centroid: intensity above the background
    img2 = img * 0.5 + 0.2
    img2[10, 12] = 0.9
    res = me.measure_target(img2, (13.0, 11.0), 6)
    w = np.full((3, 3), 0.5)
    w[0, 0] = 0.7
    jj, ii = np.meshgrid(np.arange(12, 15) + 0.5, np.arange(10, 13) + 0.5)
    assert res["uv"] == pytest.approx([(w * jj).sum() / w.sum(), (w * ii).sum() / w.sum()])
    assert res["area"] == pytest.approx(w.sum() / 0.7)


def test_measure_target_statuses():
    img = _square_image()
    assert me.measure_target(img, (np.nan, 11.0), 6) == {"status": "no_blob", "uv": None,
                                                         "area": 0.0, "n_blobs": 0}
    assert me.measure_target(img, (13.0, np.inf), 6)["status"] == "no_blob"
    assert me.measure_target(np.zeros((40, 50)), (13.0, 11.0), 6)["status"] == "no_blob"
    # contrast below the minimum, and just above it
    assert me.measure_target(img * 0.09, (13.0, 11.0), 6)["status"] == "no_blob"
    assert me.measure_target(img * 0.11, (13.0, 11.0), 6)["status"] == "ok"
    assert me.measure_target(img * 0.3, (13.0, 11.0), 6, min_contrast=0.31)["status"] == "no_blob"
    # a window cut to fewer than 3 pixels by the image edge (u = -1.5: columns 0..1)
    assert me.measure_target(img, (-1.5, 11.0), 3)["status"] == "no_blob"
    assert me.measure_target(img, (13.0, 41.5), 3)["status"] == "no_blob"
    # the blob reaches the window's edge (the grown rim included): truncated
    assert me.measure_target(img, (13.0, 11.0), 3)["status"] == "truncated"
    assert me.measure_target(img, (13.0, 11.0), 5)["status"] == "ok"
    # its centroid 2.5 px from the prediction: far beyond max_offset 2
    res = me.measure_target(img, (11.0, 11.5), 8, max_offset=2.0)
    assert res["status"] == "far" and res["uv"] == [13.5, 11.5]
    assert me.measure_target(img, (11.0, 11.5), 8, max_offset=2.6)["status"] == "ok"
    # at the image's corner: the window is clipped, the blob still found
    img = _square_image(blocks=(((0, 0), 3),))
    res = me.measure_target(img, (1.0, 1.0), 8)
    assert res["uv"] == [1.5, 1.5]


def test_flag_partial():
    ms = [{"status": "ok", "area": a, "area_expected": 10.0} for a in (10.0, 9.0, 8.0, 7.0, 9.5)]
    ms.append({"status": "ok", "area": 1.0})                       # no expected area: kept
    ms.append({"status": "far", "area": 1.0, "area_expected": 10.0})
    # median ratio 0.9: below 0.85 * 0.9 = 0.765 is 0.7 only
    assert me.flag_partial(ms) == 1
    assert [m["status"] for m in ms] == ["ok", "ok", "ok", "partial", "ok", "ok", "far"]
    ms = [{"status": "ok", "area": a, "area_expected": 10.0} for a in (10.0, 9.0, 8.0, 7.0, 9.5)]
    assert me.flag_partial(ms, share=0.95) == 2                   # 0.8 and 0.7 < 0.855
    assert me.flag_partial([{"status": "far", "area": 1.0, "area_expected": 1.0}]) == 0
    assert me.flag_partial([]) == 0


def test_bright_blobs():
    img = _square_image(blocks=(((10, 12), 3), ((20, 30), 2), ((35, 5), 1)), value=0.8)
    c, a = me.bright_blobs(img, 0.5)
    assert a.tolist() == [9.0, 4.0]
    assert c.tolist() == [[13.5, 11.5], [31.0, 21.0]]
    c, a = me.bright_blobs(img, 0.5, min_area=1)
    assert a.tolist() == [9.0, 4.0, 1.0] and c[2].tolist() == [5.5, 35.5]
    c, a = me.bright_blobs(img, 0.9)
    assert c.shape == (0, 2) and a.shape == (0,)


def test_edge_and_nearest_distance():
    V = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0], [5, 5, 5]], float)
    assert me.edge_distance(V, [0, 1, 2, 3], np.array([0.5, 0.4, 0.0])) == pytest.approx(0.4)
    assert me.edge_distance(V, [0, 1, 2, 3], np.array([1.8, 0.5, 0.0])) == pytest.approx(0.2)
    # beyond a corner: the distance to the vertex; off the plane: the height counts
    assert me.edge_distance(V, [0, 1, 2, 3], np.array([3.0, 2.0, 0.0])) == pytest.approx(
        math.sqrt(2))
    assert me.edge_distance(V, [0, 1, 2, 3], np.array([1.0, 0.5, 1.0])) == pytest.approx(
        math.sqrt(1.25))
    # a degenerate edge (a repeated vertex) is a point
    assert me.edge_distance(V, [0, 0, 1], np.array([-1.0, 0.0, 0.0])) == pytest.approx(1.0)
    rng = np.random.default_rng(2)
    X = rng.normal(size=(37, 3))
    d = me.nearest_distance(X, chunk=5)
    want = [min(np.linalg.norm(X[i] - X[j]) for j in range(37) if j != i) for i in range(37)]
    assert d == pytest.approx(want)
    assert me.nearest_distance(X[:1]).tolist() == [math.inf]


def test_measure_target_window_edges_and_contrast_limits():
    img = np.zeros((40, 50))
    img[10:13, 47:50] = 1.0                          # a blob against the right border
    img[37:40, 10:13] = 1.0                          # one against the bottom border
    # u = 51.5, half-window 3: columns 48..49 only (2 < 3): nothing measured
    assert me.measure_target(img, (51.5, 11.5), 3)["status"] == "no_blob"
    assert me.measure_target(img, (50.5, 11.5), 3)["status"] != "no_blob"   # 3 columns
    assert me.measure_target(img, (11.5, 41.5), 3)["status"] == "no_blob"
    assert me.measure_target(img, (11.5, 40.5), 3)["status"] != "no_blob"
    # a raised background: the contrast is the peak over the background, not their sum
    img = np.full((40, 50), 0.5)
    img[10:13, 12:15] = 0.55
    assert me.measure_target(img, (13.0, 11.0), 6)["status"] == "no_blob"
    # exactly the minimum contrast is enough
    img = np.zeros((40, 50))
    img[10:13, 12:15] = 0.1
    assert me.measure_target(img, (13.0, 11.0), 6, min_contrast=0.1)["status"] == "ok"
    # a pixel exactly at the threshold (half the contrast) is not a blob
    img = np.zeros((40, 50))
    img[10:13, 12:15] = 1.0
    img[11, 18] = 0.5
    res = me.measure_target(img, (13.0, 11.0), 8)
    assert res["n_blobs"] == 1 and res["status"] == "ok"


def test_measure_target_picks_the_nearest_blob():
    img = np.zeros((40, 50))
    img[10:12, 16:18] = 1.0                          # small, centroid (17, 11)
    img[8:14, 26:32] = 1.0                           # large, centroid (29, 11)
    assert me.measure_target(img, (25.0, 11.0), 12)["uv"] == [29.0, 11.0]
    assert me.measure_target(img, (21.0, 11.0), 12)["uv"] == [17.0, 11.0]
    # by the distance in both image axes: above-left against straight left
    img = np.zeros((40, 50))
    img[4:6, 19:21] = 1.0                            # centroid (20, 5): 6 px above
    img[10:12, 16:18] = 1.0                          # centroid (17, 11): 3 px left
    assert me.measure_target(img, (20.0, 11.0), 10)["uv"] == [17.0, 11.0]
    # equally far: the first found (raster order) is kept
    img = np.zeros((40, 50))
    img[10:12, 16:18] = 1.0                          # centroid (17, 11)
    img[10:12, 24:26] = 1.0                          # centroid (25, 11)
    assert me.measure_target(img, (21.0, 11.0), 10)["uv"] == [17.0, 11.0]


def test_measure_target_keeps_the_rim_of_its_own_blob_only():
    # two blobs one empty column apart: the rim grown around the chosen one stops short of the
    # other (dilated by one pixel), and keeps its own pixels
    img = np.zeros((40, 50))
    img[10:13, 10:13] = 1.0                          # label 1
    img[10:13, 14:17] = 1.0                          # label 2, the one measured
    res = me.measure_target(img, (15.5, 11.5), 8)
    assert res["n_blobs"] == 2 and res["uv"] == [15.5, 11.5] and res["area"] == 9.0


@pytest.mark.parametrize("uv,edge", [((14.0, 11.5), "left"), ((12.0, 11.5), "right"),
                                     ((13.5, 12.0), "top"), ((13.5, 10.0), "bottom")])
def test_measure_target_truncated_at_each_window_edge(uv, edge):
    """The 3x3 blob at columns 12-14, rows 10-12, grown by two pixels, reaches one edge of the
    window of half-size 4 around ``uv`` and no other."""
    img = _square_image()
    assert me.measure_target(img, uv, 4)["status"] == "truncated", edge
    assert me.measure_target(img, (13.5, 11.5), 5)["status"] == "ok"


def test_measure_target_far_in_each_axis():
    img = _square_image()                            # centroid (13.5, 11.5)
    assert me.measure_target(img, (13.5, 14.5), 8, max_offset=2.0)["status"] == "far"
    assert me.measure_target(img, (11.0, 11.5), 8, max_offset=2.5)["status"] == "ok"


def test_more_limits_of_the_helpers():
    # flag_partial: ratios to each disc's own expected area; exactly the limit is kept
    ms = [{"status": "ok", "area": a, "area_expected": e}
          for a, e in ((4.0, 4.0), (1.0, 1.0), (9.0, 9.0), (0.5, 1.0), (2.0, 2.0))]
    assert me.flag_partial(ms, share=0.5) == 0
    assert [m["status"] for m in ms] == ["ok"] * 5
    assert me.flag_partial(ms, share=0.6) == 1 and ms[3]["status"] == "partial"
    # bright blobs: 3 pixels is the default minimum; a pixel at the threshold is not above it
    img = np.zeros((20, 20))
    img[2, 2:5] = 1.0                                # 3 pixels
    img[10, 10] = 0.5
    c, a = me.bright_blobs(img, 0.5)
    assert a.tolist() == [3.0] and c.tolist() == [[3.5, 2.5]]
    c, a = me.bright_blobs(img, 0.5, min_area=0)
    assert a.tolist() == [3.0] and c.shape == (1, 2)
    c, a = me.bright_blobs(img, 0.4, min_area=0)
    assert a.tolist() == [3.0, 1.0] and c.tolist() == [[3.5, 2.5], [10.5, 10.5]]
    # edge distance of a small polygon away from the origin
    V = np.array([[5.0, 5.0, 0], [5.4, 5.0, 0], [5.4, 5.2, 0], [5.0, 5.2, 0]])
    assert me.edge_distance(V, [0, 1, 2, 3], np.array([5.3, 5.15, 0.0])) == pytest.approx(0.05)
    assert me.edge_distance(V, [0, 1, 2, 3], np.array([5.1, 5.08, 0.0])) == pytest.approx(0.08)
    assert me.nearest_distance(V).dtype == np.float64
    # disc radii: the default 10 px; a target without observations has none
    P = np.array([K0 @ np.hstack([np.eye(3), [[0.0], [0.0], [4.0]]])])
    rep = {"targets": [{"position": [0.0, 0.0, 0.0], "observations": [{"camera": 0}]},
                       {"position": [0.0, 0.0, 1.0]}]}
    r = me.disc_radii(rep, P)
    assert r[0] == pytest.approx(5.0 * 4.0 / F) and np.isnan(r[1])
    # a blur below one pixel still blurs; scaled projections take the focal scale
    img = np.zeros((9, 9))
    img[4, 4] = 1.0
    assert me.degrade(img, blur=0.8)[4, 4] < 1.0
    rep = _report()
    P1 = me.scaled_projections(rep, None, 1.1)
    u, _ = me.project(P1, np.array([[0.3, 0.2, 1.0]]))
    assert u[0, 0] == pytest.approx([CX + 1.1 * F * 0.3 / 4.0, CY - 1.1 * F * 0.2 / 4.0])


def test_flag_merged():
    """'merged': an ok measurement whose area over its expected area is above share times the
    median of that ratio (exactly at the limit is kept); others untouched."""
    ms = [{"status": "ok", "area": a, "area_expected": 10.0}
          for a in (10.0, 11.0, 12.0, 20.0, 9.5)]
    ms.append({"status": "ok", "area": 100.0})                     # no expected area: kept
    ms.append({"status": "far", "area": 100.0, "area_expected": 10.0})
    # the median of the ratios (1.0, 1.1, 1.2, 2.0, 0.95) is 1.1: above 1.5 * 1.1 = 1.65 is 2.0
    assert me.flag_merged(ms) == 1
    assert [m["status"] for m in ms] == ["ok", "ok", "ok", "merged", "ok", "ok", "far"]
    ms = [{"status": "ok", "area": a, "area_expected": e}
          for a, e in ((4.0, 4.0), (2.0, 1.0), (9.0, 9.0), (1.0, 1.0), (6.0, 2.0))]
    # ratios 1, 2, 1, 1, 3, median 1: share 2 keeps 2 (at the limit), flags 3
    assert me.flag_merged(ms, share=2.0) == 1
    assert [m["status"] for m in ms] == ["ok", "ok", "ok", "ok", "merged"]
    ms[4]["status"] = "ok"
    assert me.flag_merged(ms, share=1.9) == 2
    assert [m["status"] for m in ms] == ["ok", "merged", "ok", "ok", "merged"]
    assert me.flag_merged([{"status": "far", "area": 1.0, "area_expected": 1.0}]) == 0
    assert me.flag_merged([{"status": "ok", "area": 1.0, "area_expected": 0.0}]) == 0
    assert me.flag_merged([]) == 0


@pytest.mark.parametrize("corner", [(3, 9), (9, 3), (15, 9), (9, 15)])
def test_measure_target_two_pixels_short_of_the_window_edge(corner):
    """A 3x3 blob three pixels in from a window edge: grown by two pixels it reaches the
    second row (column) of the window, not the edge itself: measured, not truncated. One
    pixel nearer, it is truncated."""
    img = _square_image(size=(21, 21), blocks=((corner, 3),))
    res = me.measure_target(img, (10.5, 10.5), 10)          # the window is the whole image
    assert res["status"] == "ok" and res["n_blobs"] == 1
    r, c = corner
    assert res["uv"] == pytest.approx([c + 1.5, r + 1.5])
    nearer = (r - (r == 3) + (r == 15), c - (c == 3) + (c == 15))
    res = me.measure_target(_square_image(size=(21, 21), blocks=((nearer, 3),)), (10.5, 10.5), 10)
    assert res["status"] == "truncated"
