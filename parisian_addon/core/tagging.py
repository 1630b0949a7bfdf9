"""Targets and regions of a plan (docs/design.md, "Targets" and "Regions"): the target points
of a mesh (a ``planner.MeshData``), hand-painted regions, and automatic tagging with its
staleness key.
"""
from __future__ import annotations

import numpy as np

from . import feasibility as feas
from . import regions as reg
from .settings import PlanSettings, schema


def painted_regions(mesh, s: PlanSettings):
    """Face regions 0..R-1 from the stored attribute when it has R values (hand-painted regions
    are respected) and no re-tag is asked for, else None."""
    if mesh.face_region is not None and not s.retag_regions:
        labels, values = reg.compact_regions(mesh.face_region)
        if len(values) == s.regions:
            return labels
    return None


def both_sides(target_faces, X, n, centres, max_incidence_deg):
    """Each side of the faces of an open mesh as a candidate target (docs/design.md, "Targets"):
    every point with its normal, then with the opposite normal where some allowed camera position
    (``centres`` (D, 3)) faces that side within the incidence limit. Returns (faces, X, n,
    point: the index of each side's point in ``X``)."""
    cos_limit = np.cos(np.radians(max_incidence_deg))
    back = np.zeros(len(X), bool)
    for a in range(0, len(X), 2048):                   # (chunk, D) at a time
        to = centres[None, :, :] - X[a:a + 2048, None, :]
        cos = np.einsum("tdj,tj->td", to, -n[a:a + 2048]) / np.linalg.norm(to, axis=-1)
        back[a:a + 2048] = (cos > cos_limit).any(axis=1)
    point = np.concatenate([np.arange(len(X)), np.nonzero(back)[0]])
    return target_faces[point], X[point], np.concatenate([n, -n[back]]), point


def sides_kept(point, n_seen, excluded):
    """Which sides of ``both_sides`` are targets, in order: for every point the side seen from
    more grid directions (``n_seen``; the given normal on a tie), so the winding does not
    matter, then the other sides that a network can reconstruct (not ``excluded``). Returns
    indices into the sides."""
    sides = np.arange(len(point))
    given = sides < (point.max() + 1 if len(point) else 0)
    order = np.lexsort((~given, -np.asarray(n_seen), point))       # per point: best side first
    first = np.ones(len(order), bool)
    first[1:] = point[order][1:] != point[order][:-1]
    primary, other = order[first], order[~first]
    return np.concatenate([primary, np.sort(other[~excluded[other]])])


def choose_targets(mesh, check, normals, s: PlanSettings):
    """Target faces (T,), points (T, 3) and normals (T, 3): the centroids of the usable faces (an
    area-weighted sample of ``max_targets`` of them on a dense mesh); on a mesh with fewer usable
    faces than ``min_targets``, that many points spread over the surface by area."""
    usable = check.usable
    count = min(s.min_targets, s.max_targets)
    if usable.sum() >= count:
        faces = reg.sample_targets(np.where(usable, mesh.areas, 0.0), s.max_targets, s.seed)
        faces = faces[usable[faces]]
        return faces, mesh.centroids[faces], normals[faces]
    faces, points = reg.sample_surface(mesh.vertices, mesh.polygons, mesh.areas, usable, count,
                                       s.seed)
    return faces, points, normals[faces]


VIEW_WEIGHTS = (0.0, 1.5, 3.0, 6.0)   # weights of the visibility feature tried by automatic tagging
TAGGING_ENGINE_FIELDS = ("cameras", "subnet_size", "seed", "min_camera_spacing_deg")


def tagging_settings(s: PlanSettings) -> dict:
    """The settings automatic tagging depends on (the targets, the visibility database, the
    greedy network), as plain values: regions tagged under other values are stale."""
    out = {}
    for f in schema():
        group = f.metadata.get("group")
        if (group in ("targets", "sphere", "camera") and f.name != "retag_regions") or \
                f.name in TAGGING_ENGINE_FIELDS:
            v = getattr(s, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def automatic_regions_steps(mesh, s: PlanSettings, db, target_faces, X, n, excluded,
                            greedy, keep_leftover=True):
    """Target and face regions from a k-means on position, normal and where each target is seen
    from: the first weight of the visibility feature (``VIEW_WEIGHTS``) for which a greedy
    N-camera subnetwork captures every region, else the one that captures the most.

    The targets that the greedy M-camera network of the feasibility step (the first M of
    ``greedy``, ``feasibility.greedy_sequence``) does not reconstruct form the last region by
    themselves, and the k-means tags
    the other R - 1 regions on the rest: those regions can then be captured together (that
    network does it), where a few hard targets spread over every region would leave each one
    uncaptured. ``keep_leftover`` False tags every valid target by the k-means instead (no
    region of their own: scripts/leftover_study.py measures both; docs/design.md, "Coverage
    first for automatic regions"). A generator: yields 1.0 after each weight tried (UI timers),
    returns (face_region, target_region)."""
    enough = (~excluded).sum() >= s.regions
    valid = ~excluded if enough else np.ones(len(X), bool)
    view = reg.visibility_features(db.visible, db.grid.n_azimuth, db.grid.n_elevation)
    dirs = feas.direction_vectors(db.grid)
    leftover = np.zeros(len(X), bool)
    if enough and s.regions >= 2:   # the feasibility step's M-camera network, on ~excluded
        leftover[valid] = db.visible[greedy[:s.cameras]][:, valid].sum(axis=0) < 2
    split = keep_leftover and leftover.any() and (valid & ~leftover).sum() >= s.regions - 1
    tagged = valid & ~leftover if split else valid
    n_tagged = s.regions - 1 if split else s.regions
    best = None
    for weight in VIEW_WEIGHTS:
        labels = reg.tag_targets(X[tagged], n[tagged], np.ones(int(tagged.sum())), n_tagged,
                                 s.seed, view[tagged], weight)
        captured = 0
        for r in range(n_tagged):
            vis = db.visible[:, tagged][:, labels == r]
            need = max(1, int(np.ceil(s.capture_fraction * vis.shape[1] - 1e-9)))
            captured += feas.greedy_network(vis, s.subnet_size, dirs, need,
                                            0.5 * db.grid.step_deg)[1] >= need
        if best is None or captured > best[0]:
            best = (captured, labels)
        if captured == n_tagged:
            break
        yield 1.0
    target_region = np.empty(len(X), np.int64)
    target_region[tagged] = best[1]
    target_region[valid & ~tagged] = s.regions - 1
    if (~valid).any():  # excluded targets: the region of the nearest tagged one
        target_region[~valid] = reg.nearest_labels(X[~valid], X[valid], target_region[valid])
    face_region = reg.faces_from_targets(mesh.centroids, target_faces, X, target_region)
    # several targets on one face (a mesh with fewer faces than min_targets) share its region,
    # so that the regions read back from the mesh are these
    return face_region, face_region[target_faces]
