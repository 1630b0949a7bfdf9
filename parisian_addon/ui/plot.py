"""The convergence plot of the sidebar: best local and aggregate global fitness per generation
on a log scale, rasterised in numpy into a preview icon (``bpy.utils.previews``), re-drawn only
when the history changed."""
from __future__ import annotations

import time

import numpy as np

PLOT_SIZE = (200, 160)
PLOT_SCALE = 10.0          # template_icon draws in a square of scale x 20 px
LIVE_PLOT_EVERY_S = 0.5
BEST_RGB = (0.95, 0.55, 0.15)
AGGREGATE_RGB = (0.30, 0.65, 1.00)


_PREVIEWS = None
_PLOT_KEYS = {}


def _previews():
    global _PREVIEWS
    if _PREVIEWS is None:
        import bpy.utils.previews
        _PREVIEWS = bpy.utils.previews.new()
    return _PREVIEWS


def free_previews():
    global _PREVIEWS
    if _PREVIEWS is not None:
        import bpy.utils.previews
        bpy.utils.previews.remove(_PREVIEWS)
        _PREVIEWS = None
    _PLOT_KEYS.clear()


def plot_pixels(history, size=PLOT_SIZE):
    """RGBA float pixels (h, w, 4), bottom row first, of best local and aggregate global fitness
    per generation on a log scale."""
    w, h = size
    img = np.empty((h, w, 4), np.float32)
    img[:] = (0.11, 0.11, 0.11, 1.0)
    pad = 6
    img[pad - 1, pad - 1:w - pad + 1, :3] = 0.5        # x axis
    img[pad - 1:h - pad + 1, pad - 1, :3] = 0.5        # y axis
    for frac in (0.25, 0.5, 0.75):                      # faint grid
        img[pad + int(frac * (h - 2 * pad)), pad:w - pad, :3] = 0.2
    data = np.asarray(history, float).reshape(-1, 2) if len(history) else np.zeros((0, 2))
    if len(data) == 0:
        return img
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.where(data > 0, np.log10(data), np.nan)
    finite = logs[np.isfinite(logs)]
    if finite.size == 0:
        return img
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    n = len(data)
    xs = pad + (np.arange(n) / max(n - 1, 1)) * (w - 2 * pad - 1)
    for col, rgb in ((1, AGGREGATE_RGB), (0, BEST_RGB)):
        ys = pad + (logs[:, col] - lo) / (hi - lo) * (h - 2 * pad - 1)
        pts = [(x, y) for x, y in zip(xs, ys) if np.isfinite(y)]
        if len(pts) == 1:
            pts = pts * 2
        for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:]):
            k = int(max(abs(x1 - x0), abs(y1 - y0)) * 2) + 2
            t = np.linspace(0.0, 1.0, k)
            px = np.rint(x0 + t * (x1 - x0)).astype(int)
            py = np.rint(y0 + t * (y1 - y0)).astype(int)
            for dy in (0, 1):
                img[np.clip(py + dy, 0, h - 1), np.clip(px, 0, w - 1), :3] = rgb
    return img


def plot_icon(key, history, min_interval=0.0):
    """icon_id of a preview showing the plot (re-drawn only when the history changed, and at most
    every ``min_interval`` seconds)."""
    pcoll = _previews()
    stamp = (len(history), tuple(history[-1]) if len(history) else None)
    pv = pcoll.get(key) or pcoll.new(key)
    old = _PLOT_KEYS.get(key)
    now = time.perf_counter()
    if old is None or (old[0] != stamp and now - old[1] >= min_interval):
        pix = plot_pixels(history).ravel()
        if tuple(pv.image_size) != tuple(PLOT_SIZE):
            pv.image_size = (PLOT_SIZE[0], PLOT_SIZE[1])
        try:
            pv.image_pixels_float.foreach_set(pix)
        except (AttributeError, TypeError):
            pv.image_pixels_float[:] = pix.tolist()
        _PLOT_KEYS[key] = (stamp, now)
    return pv.icon_id


def live_key(run):
    return f"live:{run.object_name}"


def live_history(run):
    return [[h["best_local"], h["aggregate_global"]] for h in run.history]


def update_live_plot(run):
    """Re-draw the running plan's plot before its sidebar redraw is asked for (so the icon's
    change does not cost a redraw of its own)."""
    hist = live_history(run)
    if hist:
        plot_icon(live_key(run), hist, LIVE_PLOT_EVERY_S)


def draw_plot(layout, key, history, live=False):
    if not history:
        return
    col = layout.column(align=True)
    # the live plot is updated by the run itself (update_live_plot); a panel draw only makes it
    # when it is missing
    icon = plot_icon(key, history, float("inf") if live else 0.0)
    col.template_icon(icon_value=icon, scale=PLOT_SCALE)
    col.label(text="orange: best individual (local)")
    col.label(text="blue: aggregate (global)")
    vals = [v for pair in history for v in pair if v > 0]
    lo, hi = (min(vals), max(vals)) if vals else (0.0, 0.0)
    col.label(text=f"fitness, log scale {lo:.3g} .. {hi:.3g}")
