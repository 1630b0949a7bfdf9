"""The one headline of a plan or evaluation (issue 26), the same in the sidebar, the status bar,
the command line's summary line and the report (``summary.headline``): the share of **all** the
object's targets that are reconstructed, then why the rest are not (excluded before the search,
by reason; missed by this network).  The share over the valid targets keeps its own name
(``summary.coverage``).  And the one way lengths are written for a person (``length_text``)."""
from __future__ import annotations

import math

from . import feasibility as feas

SIGMA = "\u03c3"


def length_unit(mm):
    """(name, mm per unit) a length given in mm is written in: micrometres below 0.1 mm,
    metres from 1000 mm, else millimetres."""
    if mm is not None and math.isfinite(mm) and mm >= 1000:
        return "m", 1000.0
    if mm is not None and math.isfinite(mm) and mm < 0.1:
        return "\u00b5m", 1e-3
    return "mm", 1.0


def length_text(mm, unit=None):
    """A length given in mm as text a person reads, 3 significant digits, in ``unit`` (a
    ``length_unit`` result; None: the length's own): "n/a" when None, negative or not finite."""
    if mm is None or not math.isfinite(mm) or mm < 0:
        return "n/a"
    name, scale = unit or length_unit(mm)
    return f"{sig3(mm / scale)} {name}"


def sig3(v):
    """3 significant digits, trailing zeros kept ("30.0", "0.0488", "124")."""
    return f"{v:#.3g}".rstrip(".")


def length_texts(values_mm):
    """Several lengths shown together (a range, worst and RMS) in one unit: the largest
    one's."""
    finite = [v for v in values_mm if v is not None and math.isfinite(v) and v >= 0]
    unit = length_unit(max(finite)) if finite else None
    return [length_text(v, unit) for v in values_mm]


def percent(share):
    """A share as "82.3%": never 100.0% unless all of it (nor 0.0% unless none)."""
    p = 100.0 * share
    if 0 < share < 1:
        p = min(max(p, 0.1), 99.9)
        p = math.floor(p * 10) / 10 if p > 50 else math.ceil(p * 10) / 10
    return f"{p:.1f}%"


def counts(report):
    """The headline's counts from a report: {n_targets, n_reconstructed, n_excluded,
    excluded_by_reason (reason key: count, largest first), n_missed}."""
    s, o = report["summary"], report["object"]
    n_all = int(o["n_targets"])
    n_recon = int(s.get("n_reconstructable", 0))
    n_valid = int(s.get("n_valid_targets", n_all - int(o.get("n_excluded", 0))))
    by = {}
    for t in report.get("targets", ()):
        if t.get("excluded"):
            k = t.get("exclusion_reason") or "other"
            by[k] = by.get(k, 0) + 1
    if not by and n_all > n_valid:
        by = dict((report.get("feasibility") or {}).get("excluded_by_reason") or {})
    by = dict(sorted(((k, int(v)) for k, v in by.items() if v), key=lambda kv: -kv[1]))
    return {"n_targets": n_all, "n_reconstructed": n_recon, "n_excluded": n_all - n_valid,
            "excluded_by_reason": by, "n_missed": max(n_valid - n_recon, 0)}


def reason_text(key):
    return feas.REASONS.get(key, key.replace("_", " "))


def parts(c):
    """(share line, [why the rest is not reconstructed, one text per cause]) of ``counts``."""
    n = c["n_targets"]
    share = (f"Reconstructed {percent(c['n_reconstructed'] / n if n else 0.0)} of the "
             f"object's targets ({c['n_reconstructed']} of {n})")
    rest = []
    if c["n_excluded"]:
        why = ", ".join(f"{v} {reason_text(k)}" for k, v in c["excluded_by_reason"].items())
        rest.append(f"{c['n_excluded']} excluded before the search" + (f" ({why})" if why else ""))
    if c["n_missed"]:
        rest.append(f"{c['n_missed']} missed by this network")
    return share, rest


def headline_text(c):
    """The headline as one line (the status bar, the summary line, ``summary.headline``)."""
    share, rest = parts(c)
    return share + ("; not reconstructed: " + "; ".join(rest) if rest else "")


def summary_fields(report):
    """The report's headline fields (added to ``summary``; none renamed): ``n_targets``,
    ``coverage_all`` (reconstructed / all the object's targets), ``n_excluded``,
    ``excluded_by_reason``, ``n_missed`` (valid targets this network does not reconstruct),
    ``headline``."""
    c = counts(report)
    return {"n_targets": c["n_targets"],
            "coverage_all": c["n_reconstructed"] / max(c["n_targets"], 1),
            "n_excluded": c["n_excluded"], "excluded_by_reason": c["excluded_by_reason"],
            "n_missed": c["n_missed"], "headline": headline_text(c)}


def status_text(report):
    """The one line of a result (status bar, ``--quiet``, the CLI's summary line): the share
    within the spec first when there is one, the headline, then the cameras, the worst σ and
    the regions."""
    s = report["summary"]
    c = counts(report)
    spec = (f"{percent(s['coverage_at_spec'])} within {SIGMA} \u2264 "
            f"{length_text(s['sigma_max_mm'])}. " if s.get("sigma_max_mm") else "")
    return (f"{spec}{headline_text(c)}. {len(report['cameras'])} cameras, worst {SIGMA} "
            f"{length_text(s.get('worst_sigma_total_mm'))}, regions captured "
            f"{s['regions_captured']}/{s['regions_required']}")
