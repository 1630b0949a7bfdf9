"""A one-page PNG summary of a plan's precision (matplotlib, imported lazily: a real Blender has
no matplotlib, and the caller then skips the PNG, see ``MatplotlibMissing``)."""
from __future__ import annotations

import numpy as np

from .precision import intersection_angles, precision_summary


class MatplotlibMissing(RuntimeError):
    """matplotlib cannot be imported (for instance inside a real Blender)."""


def write_summary_png(report, path, dpi=100):
    """A one-page PNG: worst and RMS sigma per region (mm), the convergence curve, and the
    histograms of sigma and of intersection angles. Raises ``MatplotlibMissing`` without
    matplotlib. Uses no pyplot state (safe inside Blender and in threads)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise MatplotlibMissing(f"matplotlib is not available ({exc})") from None
    p = (report.get("summary") or {}).get("precision") or precision_summary(report)
    fig = Figure(figsize=(11, 7.5), dpi=dpi)
    FigureCanvasAgg(fig)
    axs = fig.subplots(2, 2)
    o = report.get("object", {})
    fig.suptitle(f"{o.get('name', '?')}: {len(report['cameras'])} cameras "
                 f"({report.get('settings', {}).get('method', '?')}), worst sigma "
                 f"{_fmt(p['worst_sigma_mm'])} mm, RMS {_fmt(p['rms_sigma_mm'])} mm, 1:"
                 f"{_fmt(p['relative_precision'], '.0f')}")
    ax = axs[0, 0]
    regs = p["regions"]
    x = np.arange(len(regs))
    worst = [r["worst_sigma_mm"] or 0.0 for r in regs]
    rms = [r["rms_sigma_mm"] or 0.0 for r in regs]
    ax.bar(x - 0.2, worst, 0.4, label="worst", color="#d95f02")
    ax.bar(x + 0.2, rms, 0.4, label="RMS", color="#1b9e77")
    for xi, r in zip(x, regs):
        if not r["captured"]:
            ax.annotate("not captured", (xi, 0), ha="center", va="bottom", rotation=90, fontsize=8)
    ax.set_xticks(x, [str(r["index"]) for r in regs])
    ax.set_xlabel("region")
    ax.set_ylabel("target sigma (mm)")
    ax.set_title("precision per region")
    ax.legend()
    ax = axs[0, 1]
    hist = report.get("history") or []
    if hist:
        g = [h["generation"] for h in hist]
        for key, lab in (("best_local", "best local"), ("mean_local", "mean local"),
                         ("aggregate_global", "aggregate global")):
            y = [h.get(key) for h in hist]
            y = [v if v is not None and v > 0 else np.nan for v in y]
            if np.isfinite(y).any():
                ax.plot(g, y, label=lab)
        ax.set_yscale("log")
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no optimisation history", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness")
    ax.set_title("convergence")
    ax = axs[1, 0]
    sig = np.array([t["sigma_total"] for t in report["targets"]
                    if t.get("covariance") is not None and "sigma_total" in t], float)
    sig = sig[np.isfinite(sig)] * p["mm_per_unit"]
    if len(sig):
        ax.hist(sig, bins=40, color="#7570b3")
    ax.set_xlabel("target sigma (mm)")
    ax.set_ylabel("targets")
    ax.set_title(f"{p['n_reconstructed']} reconstructed, {p['n_excluded']} excluded")
    ax = axs[1, 1]
    ang = intersection_angles(report)
    ang = ang[np.isfinite(ang)]
    if len(ang):
        ax.hist(ang, bins=36, range=(0, 180), color="#e7298a")
    ax.set_xlabel("largest intersection angle (deg)")
    ax.set_ylabel("targets")
    ax.set_title("ray intersection angles")
    fig.tight_layout()
    fig.savefig(path, format="png")
    return path


def _fmt(v, spec=".4f"):
    return "-" if v is None else format(v, spec)
