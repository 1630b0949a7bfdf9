"""The screenshot text reader of the real-GUI test (tests/gui/screen_text.py) on synthetic
panels with known text: drawn with another font (DejaVu Sans, matplotlib's, through Pillow) in
the panel's colours, with noise; the reader must give back exactly the digits drawn, which
change from case to case (a reader that finds what it expects, or a fixed string, fails)."""
import os
import sys
from pathlib import Path

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
PIL = pytest.importorskip("PIL")
from PIL import Image, ImageDraw, ImageFont  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent / "gui"))
import screen_text as st  # noqa: E402

FONT = ImageFont.truetype(os.path.join(matplotlib.get_data_path(), "fonts", "ttf",
                                       "DejaVuSans.ttf"), 14)
BG, FG, ALERT = (61, 61, 61), (221, 221, 221), (255, 96, 96)
LEGEND = "0123456789.\u00b5m ()bestwor"


def render(texts, shape, pen):
    """The reader's renderer protocol with Pillow: coverage 0..1, pen at (x, baseline row)."""
    out = np.zeros((len(texts),) + tuple(shape))
    for i, t in enumerate(texts):
        im = Image.new("L", (shape[1], shape[0]), 0)
        ImageDraw.Draw(im).text(pen, t, fill=255, font=FONT, anchor="ls")
        out[i] = np.asarray(im, float) / 255.0
    return out


def panel(lines, rng, size=(220, 300)):
    """A sidebar-like RGB image: each line (x, baseline, text, colour) blended over the
    background, plus Gaussian noise (sd 4 of 255)."""
    h, w = size
    img = np.empty((h, w, 3))
    img[:] = BG
    for x, y, text, colour in lines:
        a = render([text], (h, w), (x, y))[0][..., None]
        img = img * (1 - a) + a * np.asarray(colour, float)
    return np.clip(img + rng.normal(0, 4, img.shape), 0, 255)


def mm_text(v):
    """3 significant digits in mm or micrometres, as the panel writes lengths."""
    return f"{v * 1000:.3g} \u00b5m" if v < 0.1 else f"{v:.3g} mm"


@pytest.mark.parametrize("seed", range(4))
def test_reads_the_count_and_the_legend_drawn(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 40))
    k = int(rng.integers(0, n + 1))
    lo = float(10 ** rng.uniform(-2.5, 0.5))
    hi = lo * float(10 ** rng.uniform(0.2, 1.5))
    best, worst = f"{mm_text(lo)} (best)", f"{mm_text(hi)} (worst)"
    img = panel([(6, 30, "Worst \u03c3 0.136 mm, RMS 73 \u00b5m", FG),
                 (6, 52, "Coverage 96.7% (231/239 targets)", FG),
                 (6, 74, f"Regions captured {k}/{n}", ALERT if k < n else FG),
                 (6, 96, "Relative precision 1:21,232", FG),
                 (6, 150, "Precision colours (\u03c3, log):", FG),
                 (6, 180, best, FG), (150, 180, worst, FG)], rng)

    score, sig, top, pen = st.find_line(img, render, "Regions captured ")
    assert score > 0.95 and 60 < top + pen[1] < 80
    text, scores = st.read(sig, render, pen, "Regions captured ", "0123456789/")
    assert text == f"{k}/{n}"
    assert all(s > r for s, r in scores)

    # mid-line the label's glyphs sit at other sub-pixel offsets than drawn alone (Pillow
    # keeps fractional advances; Blender's pen does not): the line is found, not matched exactly
    score, sig, top, pen = st.find_line(img, render, "(best)")
    assert 170 < top + pen[1] < 190
    cl = st.clusters(sig, 12)
    assert len(cl) == 2
    assert [st.read_cluster(sig, render, c, LEGEND, pen[1])[0] for c in cl] == [best, worst]


def test_no_line_matches_a_label_that_is_not_drawn():
    rng = np.random.default_rng(7)
    img = panel([(6, 30, "Coverage 96.7% (231/239 targets)", FG),
                 (6, 52, "Relative precision 1:21,232", FG)], rng)
    score, *_ = st.find_line(img, render, "Regions captured ")
    found, *_ = st.find_line(img, render, "Coverage ")
    assert found > 0.95 > score


def test_ink_is_the_coverage_times_a_constant():
    a = np.zeros((20, 10))
    a[5:10] = np.linspace(0, 1, 50).reshape(5, 10)     # most pixels are the background
    rgb = np.asarray(BG, float) * (1 - a[..., None]) + a[..., None] * np.asarray(ALERT, float)
    sig = st.ink(rgb)
    assert np.allclose(sig, a * np.abs(np.subtract(ALERT, BG)).sum())
    assert st.ncc(sig, a) == pytest.approx(1.0)
