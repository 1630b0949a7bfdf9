"""The shot list of a plan (docs/design.md, section Rigs, "Shot list"): one entry per shot with
what a person sets up in the studio, written as CSV (``write_csv``), printed as a table
(``table_lines``), drawn on a printable sheet (``write_sheet``), and read back as camera entries
(``read_csv``) to evaluate what was really shot (``--cameras-from FILE.csv``).

Every shot has its pose seen from the plan's centre (azimuth, elevation, distance), the tripod's
horizontal distance from the vertical axis through the centre, the camera's height above the
centre and above the object's lowest point (the turntable's top when the object stands on it),
its tilt (degrees below the horizon), and its Blender pose (location and XYZ Euler rotation).
A turntable shot adds its ring, its stop and the turntable angle: the camera stands at azimuth
0 (on the +X side of the centre) at its ring's height, and the table is turned clockwise seen
from above by that angle from its start mark (equivalently the camera stands at that azimuth
around the unturned object). A candidate shot adds the candidate's name. numpy only; the sheet
needs matplotlib (imported lazily, as ``summary_png``).
"""
from __future__ import annotations

import csv
import math

import numpy as np

from . import camera as cam

COLUMNS = ("shot", "name", "rig", "ring", "stop", "turntable_deg", "elevation_deg",
           "azimuth_deg", "distance", "tripod_distance", "height", "height_above_base",
           "tilt_deg", "candidate", "x", "y", "z", "rx_deg", "ry_deg", "rz_deg",
           "f_number", "focus_distance")


def euler_xyz(R):
    """Blender XYZ Euler angles (degrees) of a rotation matrix (R = Rz Ry Rx)."""
    R = np.asarray(R, float)
    R = R / np.linalg.norm(R, axis=0)
    sy = -R[2, 0]
    if abs(sy) < 1.0 - 1e-12:
        ry = math.asin(sy)
        rx = math.atan2(R[2, 1], R[2, 2])
        rz = math.atan2(R[1, 0], R[0, 0])
    else:                     # gimbal lock: put the whole turn about z
        ry = math.copysign(math.pi / 2, sy)
        rx = 0.0
        rz = math.atan2(-R[0, 1], R[1, 1])
    return tuple(math.degrees(v) for v in (rx, ry, rz))


def matrix_from_euler(location, rx, ry, rz):
    """4x4 matrix_world from a location and XYZ Euler angles (degrees)."""
    a, b, c = (math.radians(v) for v in (rx, ry, rz))
    Rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    Ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    Rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    M = np.eye(4)
    M[:3, :3] = Rz @ Ry @ Rx
    M[:3, 3] = location
    return M


def shots(report, cameras, rig_info=None):
    """The report's ``shots``: one dict per camera of ``report`` (``cameras``: the plan's camera
    dicts, which carry the rig's fields: ring, stop, turntable_deg, candidate)."""
    center = np.asarray(report["object"]["center"], float)
    base = float(min(t["position"][2] for t in report["targets"])) if report["targets"] \
        else float(center[2])
    rig = (rig_info or {}).get("rig", report["settings"].get("rig", "sphere"))
    out = []
    for i, (c, src) in enumerate(zip(report["cameras"], cameras)):
        M = np.asarray(c["matrix_world"], float)
        loc = M[:3, 3]
        az, el, r = cam.angles_from_location(loc, center)
        forward = -M[:3, 2] / np.linalg.norm(M[:3, 2])
        rx, ry, rz = euler_xyz(M[:3, :3])
        row = {"shot": i + 1, "name": c["name"], "rig": rig,
               "ring": int(src["ring"]) + 1 if "ring" in src else None,
               "stop": int(src["stop"]) + 1 if "stop" in src else None,
               "turntable_deg": float(src["turntable_deg"]) if "turntable_deg" in src else None,
               "elevation_deg": el, "azimuth_deg": az, "distance": r,
               "tripod_distance": float(np.hypot(*(loc - center)[:2])),
               "height": float(loc[2] - center[2]), "height_above_base": float(loc[2] - base),
               "tilt_deg": float(-math.degrees(math.asin(np.clip(forward[2], -1, 1)))),
               "candidate": src.get("candidate"),
               "x": float(loc[0]), "y": float(loc[1]), "z": float(loc[2]),
               "rx_deg": rx, "ry_deg": ry, "rz_deg": rz,
               # the lens (core/optics.py): where to focus, along the axis
               "f_number": c.get("f_number"), "focus_distance": c.get("focus_distance")}
        out.append(row)
    return out


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(round(v, 9))
    return str(v)


def write_csv(shot_list, path, unit=""):
    """The shot list as CSV, one row per shot (``COLUMNS``; lengths in scene units, ``unit``
    in a comment line first when given)."""
    with open(path, "w", newline="") as fh:
        if unit:
            fh.write(f"# parisian shot list; lengths in {unit}; angles in degrees\n")
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for s in shot_list:
            w.writerow([_cell(s.get(k)) for k in COLUMNS])
    return path


class ShotListError(ValueError):
    """A shot list that cannot be read (one line)."""


def read_csv(path):
    """Camera entries (for ``--cameras-from``) of a shot list CSV: a turntable row (a ring)
    from its turntable angle, elevation and distance (the camera at that azimuth around the
    unturned object, looking at the centre), any other row from its location and rotation."""
    try:
        with open(path, newline="") as fh:
            lines = [ln for ln in fh if not ln.startswith("#")]
    except OSError as exc:
        raise ShotListError(f"cannot read {path}: {exc.strerror or exc}") from None
    rows = list(csv.DictReader(lines))
    if not rows:
        raise ShotListError(f"{path} holds no shots")
    out = []
    num = lambda row, k: float(row[k]) if row.get(k) not in (None, "") else None
    for i, row in enumerate(rows):
        try:
            name = row.get("name") or f"Shot_{i + 1:03d}"
            if row.get("ring"):
                e = {"name": name, "subnetwork": int(row["ring"]) - 1,
                     "azimuth_deg": num(row, "turntable_deg"),
                     "elevation_deg": num(row, "elevation_deg"), "distance": num(row, "distance"),
                     "ring": int(row["ring"]) - 1}
                if row.get("stop"):
                    e["stop"] = int(row["stop"]) - 1
                e["turntable_deg"] = e["azimuth_deg"]
                if None in (e["azimuth_deg"], e["elevation_deg"], e["distance"]):
                    raise ValueError("a turntable shot needs turntable_deg, elevation_deg and "
                                     "distance")
            else:
                loc = [num(row, k) for k in ("x", "y", "z")]
                rot = [num(row, k) for k in ("rx_deg", "ry_deg", "rz_deg")]
                if None in loc or None in rot:
                    raise ValueError("a shot needs x, y, z and rx_deg, ry_deg, rz_deg")
                e = {"name": name, "subnetwork": -1,
                     "matrix_world": matrix_from_euler(loc, *rot).tolist()}
                if row.get("candidate"):
                    e["candidate"] = row["candidate"]
        except (ValueError, KeyError) as exc:
            raise ShotListError(f"{path}, shot {i + 1}: {exc}") from None
        out.append(e)
    return out


def table_lines(shot_list, unit=""):
    """The shot list as a printed table (the columns that matter for its rig)."""
    if not shot_list:
        return []
    rig = shot_list[0]["rig"]
    u = f" ({unit})" if unit else ""
    f = lambda v, d=1: "" if v is None else f"{v:.{d}f}"
    if rig == "turntable":
        head = ["shot", "name", "ring", "stop", "table deg", "elev deg", f"tripod{u}",
                f"height{u}", "tilt deg"]
        rows = [[str(s["shot"]), s["name"], str(s["ring"] or ""), str(s["stop"] or ""),
                 f(s["turntable_deg"]), f(s["elevation_deg"]), f(s["tripod_distance"], 3),
                 f(s["height"], 3), f(s["tilt_deg"])] for s in shot_list]
    else:
        head = ["shot", "name", "azim deg", "elev deg", f"distance{u}", f"tripod{u}",
                f"height{u}", "tilt deg"]
        rows = [[str(s["shot"]), s["candidate"] or s["name"], f(s["azimuth_deg"]),
                 f(s["elevation_deg"]), f(s["distance"], 3), f(s["tripod_distance"], 3),
                 f(s["height"], 3), f(s["tilt_deg"])] for s in shot_list]
    if any(s.get("focus_distance") is not None for s in shot_list):   # a lens: where to focus
        head.append(f"focus{u}")
        for r, s in zip(rows, shot_list):
            r.append(f(s.get("focus_distance"), 3))
    widths = [max(len(h), *(len(r[j]) for r in rows)) for j, h in enumerate(head)]
    fmt = lambda cells: "  " + "  ".join(c.rjust(w) if j != 1 else c.ljust(w)
                                         for j, (c, w) in enumerate(zip(cells, widths)))
    return [f"shot list ({len(shot_list)} shots):", fmt(head)] + [fmt(r) for r in rows]


def write_sheet(report, path, dpi=100):
    """A printable sheet of the shot list: a top view (the object, the rings or poses and the
    numbered stops), the table, and the expected coverage and precision. Raises
    ``summary_png.MatplotlibMissing`` without matplotlib."""
    from .summary_png import MatplotlibMissing
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise MatplotlibMissing(f"matplotlib is not available ({exc})") from None
    sl = report.get("shots") or []
    s = report["summary"]
    unit = report["object"].get("unit", "")
    center = np.asarray(report["object"]["center"], float)
    fig = Figure(figsize=(11.7, 8.3), dpi=dpi)   # A4 landscape
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0.04, 0.1, 0.42, 0.75])
    X = np.array([t["position"] for t in report["targets"]]).reshape(-1, 3)
    if len(X):
        ax.plot(X[:, 0] - center[0], X[:, 1] - center[1], ".", ms=1, color="#999999")
    rig = sl[0]["rig"] if sl else "sphere"
    colors = ["#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02"]
    for sh in sl:
        k = (sh["ring"] or 1) - 1
        a = math.radians(sh["turntable_deg"] if sh["turntable_deg"] is not None
                         else sh["azimuth_deg"])
        d = sh["tripod_distance"]
        x, y = d * math.cos(a), d * math.sin(a)
        ax.plot([x], [y], "o", color=colors[k % len(colors)], ms=5)
        ax.annotate(str(sh["shot"]), (x, y), fontsize=7, xytext=(3, 3),
                    textcoords="offset points")
    if rig == "turntable":
        for r in report.get("rig", {}).get("rings", []):
            t = np.linspace(0, 2 * np.pi, 200)
            ax.plot(r["tripod_distance"] * np.cos(t), r["tripod_distance"] * np.sin(t), "-",
                    lw=0.6, color=colors[r["ring"] % len(colors)],
                    label=f"ring {r['ring'] + 1}: {r['elevation_deg']:g} deg, {r['stops']} stops "
                          f"every {r['step_deg']:.4g} deg from {r['start_deg']:.4g}")
        ax.legend(loc="lower left", fontsize=7)
        ax.set_title("top view, object unturned: a stop's position around it\n(the camera "
                     "stands at azimuth 0, +X; turn the table clockwise by the stop's angle)",
                     fontsize=9)
    else:
        ax.set_title("top view: camera positions (shot numbers)", fontsize=9)
    ax.plot([0], [0], "+", color="k")
    ax.set_aspect("equal")
    ax.set_xlabel(f"x from the centre ({unit})")
    ax.set_ylabel(f"y from the centre ({unit})")
    mm = lambda v: "n/a" if v is None else f"{v:.4f} mm"
    spec = (f", within {s['sigma_max_mm']:g} mm: {100 * s['coverage_at_spec']:.1f}%"
            if s.get("sigma_max_mm") else "")
    fig.suptitle(f"{report['object']['name']}: {len(sl)} shots ({rig}); expected coverage "
                 f"{100 * s['coverage']:.1f}%{spec}; sigma worst {mm(s['worst_sigma_total_mm'])}, "
                 f"RMS {mm(s['rms_sigma_total_mm'])}", fontsize=10)
    tab = fig.add_axes([0.47, 0.05, 0.52, 0.85])
    tab.axis("off")
    lines = table_lines(sl, unit)[1:]
    rows = lines[:60]
    tab.text(0, 1, "\n".join(rows) + ("\n  ..." if len(lines) > 60 else ""), va="top",
             family="monospace", fontsize=max(4.5, min(7.5, 400 / max(len(rows), 1) / 1.2)))
    fig.savefig(path, format="png")
    return path
