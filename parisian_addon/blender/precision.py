"""Per-target precision on the mesh: a colour attribute ``parisian_sigma`` (one colour per face).

Each face that carries a target gets the colour of that target's sigma (sqrt of the covariance
trace) on a log scale from the smallest to the largest sigma of the plan (viridis: dark blue =
precise, yellow = the weak spots); a target seen by fewer than two cameras is magenta; a face
without a target takes the colour of the nearest target (face centroids, world space); grey when
the plan has no targets. The range in millimetres is stored on the object as
``parisian_sigma_range_mm`` for a legend.
"""
from __future__ import annotations

import numpy as np

from ..core import summary_plot as sp
from . import mesh as bmesh

ATTRIBUTE = "parisian_sigma"


def face_sigma_colors(face_centers, report):
    """Linear RGB (F, 3) per face from the report's targets (see the module text)."""
    F = len(face_centers)
    targets = report.get("targets") or []
    if not targets:
        return np.tile(sp.srgb_to_linear(sp.NO_DATA_RGB), (F, 1)), None
    sig = np.array([t["sigma_total"] if t.get("covariance") is not None and "sigma_total" in t
                    else np.nan for t in targets], float)
    rng = sp.sigma_range(sig)
    target_rgb = sp.precision_colors(sig, rng)
    faces = np.array([int(t.get("face", -1)) for t in targets])
    face_target = np.full(F, -1)
    inside = (faces >= 0) & (faces < F)
    face_target[faces[inside]] = np.nonzero(inside)[0]
    missing = np.nonzero(face_target < 0)[0]
    if len(missing):
        X = np.array([t["position"] for t in targets], float)
        XX = (X ** 2).sum(1)
        for s in range(0, len(missing), 1024):
            chunk = missing[s:s + 1024]
            d = XX[None, :] - 2.0 * face_centers[chunk] @ X.T  # + |c|^2, the same per row
            face_target[chunk] = np.argmin(d, axis=1)
    return sp.srgb_to_linear(target_rgb[face_target]), rng


def write_sigma_colors(obj, report, name=ATTRIBUTE, units_to_mm=None):
    """Colour the object's own mesh by target sigma (see the module text).

    Writes ``name`` as a colour attribute (FLOAT_COLOR on face corners, every corner of a face
    with the face's colour: Blender's viewport shows colour attributes of the point and corner
    domains only) and makes it the active colour attribute, and ``name + "_mm"`` as a FACE float
    attribute with the sigma of each face's target in mm (NaN: no target on that face, or not
    reconstructed). Returns False (and writes nothing) when the mesh's face count differs from
    the plan's (a topology-changing modifier)."""
    me = obj.data
    F = len(me.polygons)
    if F != int(report["object"]["n_faces"]):
        return False
    centers = np.empty(F * 3)
    me.polygons.foreach_get("center", centers)
    centers = centers.reshape(-1, 3)
    M = np.array([list(r) for r in obj.matrix_world], float)
    centers = centers @ M[:3, :3].T + M[:3, 3]
    rgb, rng = face_sigma_colors(centers, report)
    mm = units_to_mm or sp._mm_per_unit(report)
    bmesh.write_face_colors(obj, name, rgb)
    face_mm = np.full(F, np.nan, np.float32)
    for t in report.get("targets") or []:
        f = int(t.get("face", -1))
        if 0 <= f < F and t.get("covariance") is not None and "sigma_total" in t:
            face_mm[f] = t["sigma_total"] * mm
    bmesh.remove_attribute(me, name + "_mm")
    me.attributes.new(name + "_mm", 'FLOAT', 'FACE').data.foreach_set("value", face_mm)
    me.update()
    if rng is not None:
        obj["parisian_sigma_range_mm"] = [rng[0] * mm, rng[1] * mm]
    return True
