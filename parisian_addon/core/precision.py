"""Precision statistics for people and the colour scale of sigma (docs/design.md, "Reports").

Figures (all over the targets that are not excluded; sigma = sqrt(trace of the covariance), the
radius of the 1-sigma error sphere, in millimetres assuming 1 scene unit = 1 m unless the report
says otherwise):
- worst / RMS sigma, overall and per region, relative precision 1 : (object size / worst sigma);
- rays per target: the number of cameras that observe it;
- intersection angle of a target: the largest angle between the rays from the target to the
  cameras that observe it (degrees); min / median / max over targets seen at least twice;
- excluded targets (no two allowed views) and targets seen by fewer than two cameras.
"""
from __future__ import annotations

import numpy as np

# viridis at 9 stops (sRGB): dark blue = small sigma, yellow = large sigma (the weak spots)
_STOPS = np.array([
    (0.267, 0.005, 0.329), (0.283, 0.141, 0.458), (0.254, 0.265, 0.530), (0.207, 0.372, 0.553),
    (0.164, 0.471, 0.558), (0.128, 0.567, 0.551), (0.135, 0.659, 0.518), (0.267, 0.749, 0.441),
    (0.478, 0.821, 0.318)])
_STOPS = np.vstack([_STOPS, [(0.741, 0.873, 0.150), (0.993, 0.906, 0.144)]])
NO_DATA_RGB = (0.5, 0.5, 0.5)          # faces or targets without information
NOT_RECONSTRUCTED_RGB = (0.85, 0.0, 0.85)  # targets seen by fewer than two cameras


def sigma_range(values):
    """(lo, hi) of the finite positive values, for a log colour scale; None when there are none."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v) & (v > 0)]
    if not len(v):
        return None
    return float(v.min()), float(v.max())


def precision_colors(values, value_range=None, missing_rgb=NOT_RECONSTRUCTED_RGB):
    """sRGB colours (n, 3) in [0, 1] of sigma values on a log scale between ``value_range`` (the
    finite values' min and max by default); non-finite or NaN values get ``missing_rgb``."""
    v = np.asarray(values, float)
    rng = value_range or sigma_range(v)
    out = np.tile(np.asarray(missing_rgb, float), (len(v), 1))
    ok = np.isfinite(v) & (v > 0)
    if rng is None or not ok.any():
        return out
    lo, hi = np.log(rng[0]), np.log(rng[1])
    s = np.zeros(ok.sum()) if hi <= lo else np.clip((np.log(v[ok]) - lo) / (hi - lo), 0.0, 1.0)
    x = s * (len(_STOPS) - 1)
    i = np.minimum(x.astype(int), len(_STOPS) - 2)
    f = (x - i)[:, None]
    out[ok] = (1 - f) * _STOPS[i] + f * _STOPS[i + 1]
    return out


def srgb_to_linear(rgb):
    """sRGB [0, 1] to linear (Blender's float colour attributes are linear)."""
    c = np.asarray(rgb, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def mm_per_unit(report):
    return (report.get("summary") or {}).get("mm_per_unit", 1000.0)


def _stats(values):
    v = np.asarray(values, float)
    if not len(v):
        return {"min": None, "median": None, "max": None, "mean": None}
    return {"min": float(v.min()), "median": float(np.median(v)), "max": float(v.max()),
            "mean": float(v.mean())}


def intersection_angles(report):
    """Largest angle (degrees) between the rays of each target to its observing cameras; NaN for
    targets seen by fewer than two cameras. Returns an array over ``report['targets']``."""
    C = np.array([c["location"] if "location" in c else np.asarray(c["matrix_world"])[:3, 3]
                  for c in report["cameras"]], float).reshape(-1, 3)
    out = np.full(len(report["targets"]), np.nan)
    for ti, t in enumerate(report["targets"]):
        idx = [o["camera"] for o in t["observations"]]
        if len(idx) < 2:
            continue
        d = C[idx] - np.asarray(t["position"], float)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        cos = np.clip(d @ d.T, -1.0, 1.0)
        out[ti] = float(np.degrees(np.arccos(cos.min())))
    return out


def precision_summary(report):
    """The figures for people (see the module text) as a dict of plain values."""
    mm = mm_per_unit(report)
    targets = report["targets"]
    excluded = np.array([bool(t.get("excluded", False)) for t in targets], bool)
    sig = target_sigmas(report)
    rays = np.array([len(t["observations"]) for t in targets], int)
    region = np.array([int(t["region"]) for t in targets], int)
    angles = intersection_angles(report)
    valid = ~excluded
    ok = valid & np.isfinite(sig)
    size = (report.get("object") or {}).get("size")
    regions = []
    for r in report.get("regions", []):
        m = valid & (region == r["index"])
        s = sig[m & np.isfinite(sig)]
        regions.append({"index": int(r["index"]), "n_targets": int(m.sum()),
                        "n_reconstructed": int(len(s)), "captured": bool(r.get("captured")),
                        "worst_sigma_mm": float(s.max() * mm) if len(s) else None,
                        "rms_sigma_mm": float(np.sqrt(np.mean(s ** 2)) * mm) if len(s) else None,
                        "relative_precision": float(size / s.max()) if len(s) and size else None,
                        "min_intersection_angle_deg": float(np.nanmin(angles[m]))
                        if np.isfinite(angles[m]).any() else None})
    a = angles[valid & np.isfinite(angles)]
    return {"mm_per_unit": mm,
            "n_targets": int(len(targets)), "n_excluded": int(excluded.sum()),
            "n_seen_fewer_than_twice": int((valid & (rays < 2)).sum()),
            "n_reconstructed": int(ok.sum()),
            "worst_sigma_mm": float(sig[ok].max() * mm) if ok.any() else None,
            "rms_sigma_mm": float(np.sqrt(np.mean(sig[ok] ** 2)) * mm) if ok.any() else None,
            "relative_precision": float(size / sig[ok].max()) if ok.any() and size else None,
            "rays_per_target": _stats(rays[valid]),
            "intersection_angle_deg": _stats(a),
            "regions": regions}


def add_precision_summary(report):
    """Store ``precision_summary`` in ``report['summary']`` (keys ``precision``,
    ``rays_per_target``, ``intersection_angle_deg``, ``n_excluded``). Returns the figures."""
    p = precision_summary(report)
    s = report.setdefault("summary", {})
    s["precision"] = p
    s["rays_per_target"] = p["rays_per_target"]
    s["intersection_angle_deg"] = p["intersection_angle_deg"]
    s["n_excluded"] = p["n_excluded"]
    return p


def precision_lines(report):
    """Extra printed lines: rays per target, intersection angles, excluded targets."""
    p = (report.get("summary") or {}).get("precision") or precision_summary(report)
    f = lambda v, spec=".1f": "-" if v is None else format(v, spec)
    r, a = p["rays_per_target"], p["intersection_angle_deg"]
    return [f"rays per target: min {f(r['min'], 'g')}, median {f(r['median'], 'g')}, "
            f"mean {f(r['mean'], '.2f')}, max {f(r['max'], 'g')}",
            f"intersection angle (largest between a target's rays): min {f(a['min'])} deg, "
            f"median {f(a['median'])} deg, max {f(a['max'])} deg",
            f"excluded targets: {p['n_excluded']} of {p['n_targets']} (no two allowed views); "
            f"seen by fewer than two cameras: {p['n_seen_fewer_than_twice']}"]


def face_sigma_colors(face_centers, report, by_face=True):
    """Linear RGB (F, 3) per face, the sigma range (scene units) and the target each face shows
    (F,) from the report's targets: with ``by_face`` a face that carries a target gets the colour
    of that target's sigma (of its best-measured one when it carries two) (``precision_colors``' log scale; magenta when not reconstructed),
    every other face that of the nearest target (``face_centers`` (F, 3), world space); without
    it (the report's faces are not these, e.g. after a topology-changing modifier) every face
    takes the nearest target's. Grey, no range and no targets when the plan has no targets."""
    F = len(face_centers)
    targets = report.get("targets") or []
    if not targets:
        return np.tile(srgb_to_linear(NO_DATA_RGB), (F, 1)), None, np.full(F, -1)
    sig = target_sigmas(report)
    rng = sigma_range(sig)
    target_rgb = precision_colors(sig, rng)
    face_target = np.full(F, -1)
    if by_face:   # a face with two targets (the sides of an open mesh) shows the better one
        faces = np.array([int(t.get("face", -1)) for t in targets])
        inside = np.nonzero((faces >= 0) & (faces < F))[0]
        order = inside[np.lexsort((np.nan_to_num(sig[inside], nan=np.inf), faces[inside]))]
        first = np.ones(len(order), bool)
        first[1:] = faces[order][1:] != faces[order][:-1]
        face_target[faces[order[first]]] = order[first]
    missing = np.nonzero(face_target < 0)[0]
    if len(missing):
        X = np.array([t["position"] for t in targets], float)
        XX = (X ** 2).sum(1)
        for s in range(0, len(missing), 1024):
            chunk = missing[s:s + 1024]
            d = XX[None, :] - 2.0 * face_centers[chunk] @ X.T  # + |c|^2, the same per row
            face_target[chunk] = np.argmin(d, axis=1)
    return srgb_to_linear(target_rgb[face_target]), rng, face_target


def target_sigmas(report):
    """sigma_total (scene units) of every report target; NaN where it has no covariance."""
    return np.array([t["sigma_total"] if t.get("covariance") is not None and "sigma_total" in t
                     else np.nan for t in report.get("targets") or []], float)
