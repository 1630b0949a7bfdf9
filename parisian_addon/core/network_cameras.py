"""Camera dicts of a plan (name, subnetwork, angles, location, matrix_world): from an optimised
network on the viewing sphere, and from the ``cameras`` entries of a plan JSON (docs/design.md,
"Reports")."""
from __future__ import annotations

import numpy as np

from . import camera as cam


class PlanError(ValueError):
    """Bad input for a plan: a one-line message for the user."""


def cameras_from_network(problem: Problem, network: Network):
    """Camera dicts (name, subnetwork, angles, location, matrix_world) of an optimised network."""
    sphere = problem.sphere
    Mw, _ = sphere.cameras(network.azimuth_deg, network.elevation_deg, problem.intrinsics.K())
    out = []
    for i in range(len(network.azimuth_deg)):
        out.append({"name": f"Cam_{int(network.subnetwork[i]):02d}_{i:02d}",
                    "subnetwork": int(network.subnetwork[i]),
                    "azimuth_deg": float(np.mod(network.azimuth_deg[i], 360.0)),
                    "elevation_deg": float(network.elevation_deg[i]), "matrix_world": Mw[i]})
    return out


def cameras_from_entries(problem: Problem, entries):
    """Camera dicts from a plan JSON's ``cameras`` list: each entry gives azimuth/elevation (on
    the sphere), a location (it then looks at the centre) or a matrix_world."""
    sphere = problem.sphere
    out = []
    for i, e in enumerate(entries):
        name = str(e.get("name", f"Cam_user_{i:02d}"))
        sub = int(e.get("subnetwork", -1))
        if "matrix_world" in e:
            Mw = np.asarray(e["matrix_world"], float)
            if Mw.shape != (4, 4) or not np.all(np.isfinite(Mw)):
                raise PlanError(f"camera {i}: matrix_world must be 4 rows of 4 numbers")
        elif "location" in e:
            loc = np.asarray(e["location"], float)
            if loc.shape != (3,) or np.linalg.norm(loc - sphere.center) < 1e-12:
                raise PlanError(f"camera {i}: location must be 3 numbers away from the centre")
            Mw = cam.matrix_world(loc, *cam.look_at_rotation(loc, sphere.center))
        elif "azimuth_deg" in e and "elevation_deg" in e:
            on = sphere if e.get("distance") is None else cam.ViewingSphere(   # a shot list's
                sphere.center, float(e["distance"]), -90.0, 90.0)
            Mw, _ = on.cameras([float(e["azimuth_deg"])], [float(e["elevation_deg"])],
                               problem.intrinsics.K())
            Mw = Mw[0]
        else:
            raise PlanError(f"camera {i} needs azimuth_deg/elevation_deg, location or matrix_world")
        az, el, _ = cam.angles_from_location(Mw[:3, 3], sphere.center)
        out.append({"name": name, "subnetwork": sub, "azimuth_deg": az, "elevation_deg": el,
                    "matrix_world": Mw,
                    # a shot list's rig fields (core/shots.py), kept for the report's shots
                    **{k: e[k] for k in ("ring", "stop", "turntable_deg", "candidate") if k in e}})
    return out
