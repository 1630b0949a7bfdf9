"""The convergence plot of the sidebar: best local and aggregate global fitness per generation
on a log scale, rasterised in numpy into a preview icon (``bpy.utils.previews``), re-drawn only
when the history changed; and the swatches (one-colour icons) of the legends: the precision colour
bar and the region colours (docs/design.md, section "Outcomes in the sidebar").

A history row is [best local, aggregate global] or [best local, aggregate global, misses]:
``misses`` (1/0, from the plan job) says whether the best network so far misses a region; where
it is not given, an aggregate of exactly 1 (the paper's criterion) says so.  Those generations
are not part of the aggregate's log curve (the graded criterion scores an incomplete network
far below every complete one, the paper's at 1) but red marks along the bottom axis, the
generations' span shaded, so that a plot whose line rises while the plan fails says why."""
from __future__ import annotations

import time

import numpy as np

PLOT_SIZE = (200, 160)
PLOT_SCALE = 10.0          # template_icon draws in a square of scale x 20 px
LIVE_PLOT_EVERY_S = 0.5
BEST_RGB = (0.95, 0.55, 0.15)
AGGREGATE_RGB = (0.30, 0.65, 1.00)
FAILED_RGB = (0.90, 0.15, 0.15)
SWATCH_SIZE = (16, 16)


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


def history_array(history):
    """(n, 3) float array of history rows: best local, aggregate global, misses (0/1)."""
    rows = []
    for h in history or ():
        h = list(h)
        if len(h) < 2:
            continue
        miss = float(h[2]) if len(h) > 2 else float(h[1] == 1.0)
        rows.append([float(h[0]), float(h[1]), miss])
    return np.array(rows, float).reshape(-1, 3)


def plot_pixels(history, size=PLOT_SIZE):
    """RGBA float pixels (h, w, 4), bottom row first, of best local and aggregate global fitness
    per generation on a log scale; the generations whose best network misses a region marked
    in red below the axis and shaded."""
    w, h = size
    img = np.empty((h, w, 4), np.float32)
    img[:] = (0.11, 0.11, 0.11, 1.0)
    pad = 6
    img[pad - 1, pad - 1:w - pad + 1, :3] = 0.5        # x axis
    img[pad - 1:h - pad + 1, pad - 1, :3] = 0.5        # y axis
    for frac in (0.25, 0.5, 0.75):                      # faint grid
        img[pad + int(frac * (h - 2 * pad)), pad:w - pad, :3] = 0.2
    data = history_array(history)
    if len(data) == 0:
        return img
    logs, failed = _log_values(data)
    n = len(data)
    xs = pad + (np.arange(n) / max(n - 1, 1)) * (w - 2 * pad - 1)
    step = max(1, int(np.ceil((w - 2 * pad) / max(n, 1))))
    for x in xs[failed]:                               # generations whose network missed a region
        x0 = int(round(x))
        img[0:pad - 1, x0:x0 + max(step, 2), :3] = FAILED_RGB
        img[pad:h - pad, x0:x0 + step, :3] = 0.5 * img[pad:h - pad, x0:x0 + step, :3] \
            + 0.5 * np.array((0.28, 0.10, 0.10))
    finite = logs[np.isfinite(logs)]
    if finite.size == 0:
        return img
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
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


def _log_values(data):
    """log10 of the history's two fitness columns with non-positive values and the aggregates
    of failed generations as NaN; and the mask of failed generations (``history_array``
    rows)."""
    data = np.asarray(data, float)
    if data.shape[1] < 3:
        data = history_array(data)
    failed = data[:, 2] > 0.5
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.where(data[:, :2] > 0, np.log10(data[:, :2]), np.nan)
    logs[failed, 1] = np.nan
    return logs, failed


def plot_range(history):
    """(lo, hi, n_failed): the range of the plotted fitness values (None, None when nothing is
    plotted) and how many generations missed a region."""
    data = history_array(history)
    logs, failed = _log_values(data)
    finite = logs[np.isfinite(logs)]
    if finite.size == 0:
        return None, None, int(failed.sum())
    return 10.0 ** float(finite.min()), 10.0 ** float(finite.max()), int(failed.sum())


def _set_icon(key, pixels, size, small=False):
    """A preview icon ``key`` showing ``pixels`` (h, w, 4 float, bottom row first): its image
    (what ``template_icon`` draws) and with ``small`` also its icon (what a label's
    ``icon_value`` draws)."""
    pcoll = _previews()
    pv = pcoll.get(key) or pcoll.new(key)
    pix = np.ascontiguousarray(pixels, np.float32).ravel()
    for kind in ("image", "icon") if small else ("image",):
        if tuple(getattr(pv, f"{kind}_size")) != tuple(size):
            setattr(pv, f"{kind}_size", (size[0], size[1]))
        buf = getattr(pv, f"{kind}_pixels_float")
        try:
            buf.foreach_set(pix)
        except (AttributeError, TypeError):
            buf[:] = pix.tolist()
    return pv


def plot_icon(key, history, min_interval=0.0):
    """icon_id of a preview showing the plot (re-drawn only when the history changed, and at most
    every ``min_interval`` seconds)."""
    pcoll = _previews()
    stamp = (len(history), tuple(history[-1]) if len(history) else None)
    old = _PLOT_KEYS.get(key)
    now = time.perf_counter()
    if old is None or key not in pcoll or (old[0] != stamp and now - old[1] >= min_interval):
        _set_icon(key, plot_pixels(history), PLOT_SIZE)
        _PLOT_KEYS[key] = (stamp, now)
    return pcoll[key].icon_id


def live_key(run):
    return f"live:{run.object_name}"


def live_history(run):
    misses = getattr(run, "best_misses", [])
    return [[h["best_local"], h["aggregate_global"]]
            + ([int(misses[i])] if i < len(misses) and misses[i] is not None else [])
            for i, h in enumerate(run.history)]


def update_live_plot(run):
    """Re-draw the running plan's plot before its sidebar redraw is asked for (so the icon's
    change does not cost a redraw of its own)."""
    hist = live_history(run)
    if hist:
        plot_icon(live_key(run), hist, LIVE_PLOT_EVERY_S)


def plot_caption(history):
    """What the plot shows, in the user's terms (the lines under it)."""
    lo, hi, n_failed = plot_range(history)
    n = len(history_array(history))
    lines = [f"The search's progress over {n} generations (higher is better, log scale):",
             "orange: the best subnetwork's score; blue: the whole network's score"]
    if n_failed:
        lines.append(f"red: {n_failed} of {n} generations whose best network misses a region"
                     + (" (every one: no network found captures them all)" if n_failed == n
                        else ""))
    if lo is None:
        lines.append("nothing to plot yet")
    return lines


def draw_plot(layout, key, history, live=False, context=None):
    if not history:
        return
    col = layout.column(align=True)
    # the live plot is updated by the run itself (update_live_plot); a panel draw only makes it
    # when it is missing
    icon = plot_icon(key, history, float("inf") if live else 0.0)
    col.template_icon(icon_value=icon, scale=PLOT_SCALE)
    from .panel import wrapped_label
    n_failed = plot_range(history)[2]
    for i, line in enumerate(plot_caption(history)):
        if context is not None:
            wrapped_label(col, context, line, icon='ERROR' if line.startswith("red:") else 'NONE',
                          alert=line.startswith("red:"), boxes=1)
        else:
            col.label(text=line)
    return n_failed


# ---------------------------------------------------------------- legends

def linear_to_srgb(rgb):
    """Linear RGB (Blender's colour attributes) to sRGB (what an icon shows), in [0, 1]."""
    c = np.clip(np.asarray(rgb, float), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def swatch_icon(linear_rgb):
    """icon_id of a square of one colour (a region's linear RGB, shown as the viewport does)."""
    srgb = tuple(float(v) for v in np.round(linear_to_srgb(linear_rgb), 4))
    key = "swatch:%.4f,%.4f,%.4f" % srgb
    if key not in _previews():
        img = np.ones((SWATCH_SIZE[1], SWATCH_SIZE[0], 4), np.float32)
        img[:, :, :3] = srgb
        _set_icon(key, img, SWATCH_SIZE, small=True)
    return _previews()[key].icon_id
