"""The validation figure (docs/validation.md): predicted sigma vs measured error per target
(log-log), the histogram of e against the chi-square(3) density, the image residuals vs
incidence angle with the fitted noise model, and the same per-target comparison for the bundle
adjustment from approximate poses (the result's "bundle" section; its e histogram is drawn over
the second panel's). numpy at import, matplotlib lazily (no pyplot state), like ``summary_png``."""
from __future__ import annotations

import textwrap

import numpy as np

from . import covariance as cov
from .measure import chi2_3_pdf
from .summary_png import MatplotlibMissing

__all__ = ["write_validation_png", "MatplotlibMissing"]


def _error_scatter(ax, targets, mm, color, xlabel, ylabel):
    """Log-log scatter of the targets' measured 3D error against their predicted sigma (mm:
    millimetres per scene unit), with the line error = sigma."""
    from matplotlib.ticker import NullFormatter
    s = np.array([x["sigma_predicted"] for x in targets]) * mm
    err = np.maximum(np.array([x["error"] for x in targets]) * mm, 1e-9)
    ax.loglog(s, err, ".", ms=3, alpha=0.6, color=color)
    lo, hi = min(s.min(), err.min()) / 1.3, max(s.max(), err.max()) * 1.3
    ax.plot([lo, hi], [lo, hi], "k-", lw=1, label="error = sigma")
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)


def write_validation_png(result, path, dpi=100):
    """Write the three-panel PNG of a validation result; raises ``MatplotlibMissing``."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.ticker import NullFormatter
    except ImportError as exc:
        raise MatplotlibMissing(f"matplotlib is not available ({exc})") from None
    mm = result["mm_per_unit"]
    tg = result["targets"]
    fig = Figure(figsize=(20, 4.6), dpi=dpi)
    FigureCanvasAgg(fig)
    axs = fig.subplots(1, 4)
    b = result.get("bundle") or {"status": "failed", "message": "not run"}
    done = b["status"] != "failed"
    t, e, d = result["triangulation"], result["normalised_error"], result["decision"]
    plan = result.get("plan", {})
    fig.suptitle(f"{plan.get('object', '')} ({plan.get('method', '')}, {plan.get('cameras', '?')} "
                 f"cameras): measured RMS {t['rms_error_mm']:.4f} mm, predicted "
                 f"{t['predicted_rms_mm']:.4f} mm, mean e {e['mean']:.2f}: "
                 f"{'PASS' if d['pass'] else 'FAIL'}")
    ax = axs[0]
    _error_scatter(ax, tg, mm, "#1b9e77", "predicted sigma = sqrt(trace Sigma) (mm)",
                   "measured 3D error |d| (mm)")
    ax.set_title("per target")
    ax.legend(loc="upper left")
    ax = axs[1]
    ev = np.array([x["e"] for x in tg])
    top = max(15.0, float(np.quantile(ev, 0.99)))
    ax.hist(np.clip(ev, 0, top), bins=40, range=(0, top), density=True, color="#7570b3",
            alpha=0.7, label=f"e (n = {len(ev)}, mean {ev.mean():.2f})")
    xs = np.linspace(0, top, 300)
    if done:
        be = np.array([x["e"] for x in b["targets"]])
        ax.hist(np.clip(be, 0, top), bins=40, range=(0, top), density=True, histtype="step",
                color="#e7298a", lw=1.5, label=f"e, bundle adjustment (mean {be.mean():.2f})")
    ax.plot(xs, chi2_3_pdf(xs), "k-", lw=1.5, label="chi-square(3)")
    ax.set_xlabel("e = d^T Sigma^-1 d (clipped at the right edge)")
    ax.set_ylabel("density")
    ax.set_title(f"normalised error, KS {e['ks']:.3f}")
    ax.legend()
    ax = axs[2]
    ms = [m for m in result.get("measurements", []) if m.get("residual") is not None]
    if ms:
        x = np.array([m["incidence_deg"] for m in ms])
        r = np.linalg.norm(np.array([m["residual"] for m in ms]), axis=1) / np.sqrt(2)
        ax.semilogy(x, np.maximum(r, 1e-5), ".", ms=2, alpha=0.3, color="#999999",
                    label="|r| / sqrt 2 per observation")
    bins = result["noise"]["bins"]
    fit = result["noise"]["fit"]
    bx = np.array([b["x"] for b in bins])
    ax.errorbar(bx, [b["sigma"] for b in bins], yerr=[b["se"] for b in bins], fmt="o",
                color="#d95f02", label="sigma per bin (robust)")
    xs = np.linspace(0, max(bx.max() + 5, 10), 200)
    ax.plot(xs, cov.sigma_incidence(xs, fit["a"], fit["b"], fit["g"]), "k-",
            label=f"fit a={fit['a']:.1f}{'' if fit['a_free'] else ' (fixed)'}, "
                  f"b={fit['b']:.2g}, g={fit['g']:.2g}")
    ax.plot(xs, cov.sigma_incidence(xs), "k:", label="paper's model")
    ax.set_xlabel("incidence angle (degrees)")
    ax.set_ylabel("image residual to the true projection (px)")
    ax.set_title("image noise")
    ax.legend(fontsize=8)
    _bundle_panel(axs[3], b, mm, NullFormatter)
    fig.tight_layout()
    fig.savefig(path)


def _bundle_panel(ax, b, mm, NullFormatter):
    """Predicted (bundle criterion) sigma vs the error after the bundle adjustment from
    approximate poses and the alignment to the truth, per target; the message when not done."""
    ax.set_title("bundle adjustment from approximate poses")
    if b["status"] == "failed":
        ax.text(0.5, 0.5, "not done:\n" + textwrap.fill(b["message"], 45), ha="center",
                va="center", transform=ax.transAxes, fontsize=9)
        ax.set_axis_off()
        return
    _error_scatter(ax, b["targets"], mm, "#e7298a", "predicted sigma, bundle criterion (mm)",
                   "3D error after adjustment and alignment (mm)")
    e, j = b["normalised_error"], b["joint_error"]
    ax.legend(loc="upper left", title=(
        f"start {b['start']['rotation_deg']:g} deg, {100 * b['start']['centre_share']:g} %: "
        f"{b['iterations']} iterations\nRMS {b['rms_error_mm']:.4f} mm, predicted "
        f"{b['predicted_rms_mm']:.4f} mm\nmean e {e['mean']:.2f} (model sd {e['mean_sd']:.2f}), "
        f"joint {j['ratio']:.3f}\n{'PASS' if b['decision']['pass'] else 'FAIL'}"),
        title_fontsize=8, fontsize=8)
