"""Mesh hygiene before planning (docs/design.md, "Real meshes").

Scans and exported CAD models come with faces that cannot carry a target (a vertex that is NaN
or infinite, zero area, the same face twice) and with normals that do not say which side is
outside (flipped or inconsistent windings). ``inspect`` finds both without changing the mesh:

- unusable faces are masked (and counted by kind) so that they carry no target and no region;
- the orientation decides how visibility treats a face's back: a closed mesh whose windings are
  consistent has a well-defined outside, so a face's back side is never visible (back faces are
  culled before any ray is cast, and an all-inward mesh has its normals flipped); on an open or
  inconsistently wound mesh the winding means nothing, so both sides are candidates and the ray
  decides (the incidence angle is measured to the surface line, not to the normal's side).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class MeshCheck:
    """What ``inspect`` found. ``usable``: (F,) faces that can carry a target; counts of the
    others; ``closed_consistent``: every edge shared by exactly two faces wound against each
    other; ``flipped``: closed and consistent with the normals pointing inwards (negative
    volume); ``two_sided``: back sides are candidates for observation; ``closed_mod2``: the
    faces a ray caster holds (those without a non-finite vertex) form a closed surface for the
    parity of crossings, whatever their winding (``is_closed_mod2``)."""

    usable: np.ndarray
    n_nonfinite: int
    n_zero_area: int
    n_duplicate: int
    closed_consistent: bool
    flipped: bool
    closed_mod2: bool = False

    @property
    def two_sided(self):
        return not self.closed_consistent

    def orientation(self):
        """The orientation in words, for the report."""
        if not self.closed_consistent:
            return "two-sided (open or inconsistently wound mesh)"
        return "flipped to point outwards" if self.flipped else "outwards"

    def to_dict(self):
        return {"dropped_nonfinite": self.n_nonfinite, "dropped_zero_area": self.n_zero_area,
                "dropped_duplicate": self.n_duplicate, "normals": self.orientation()}


def _directed_edges(polygons):
    """(E, 2) directed edges (a -> b) of every polygon and the polygon of each."""
    sizes = np.fromiter((len(p) for p in polygons), np.int64, len(polygons))
    flat = np.fromiter((v for p in polygons for v in p), np.int64, int(sizes.sum()))
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    nxt = np.arange(len(flat)) + 1
    last = starts + sizes - 1
    nxt[last] = starts
    owner = np.repeat(np.arange(len(polygons)), sizes)
    return np.stack([flat, flat[nxt]], axis=1), owner


def _uses(edges):
    """How many times each distinct edge (E, 2) of vertex indices occurs (one integer key per
    edge: a 1-D sort instead of ``np.unique(axis=0)``'s rows)."""
    key = edges[:, 0] * (int(edges.max()) + 1) + edges[:, 1]
    return np.unique(key, return_counts=True)[1]


def _closed_consistent(edges):
    """Every edge of the directed edges (E, 2) used by exactly two faces, once each way."""
    return bool(len(edges)) and bool(np.all(_uses(np.sort(edges, axis=1)) == 2)) and \
        bool(np.all(_uses(edges) == 1))


def _closed_mod2(edges):
    """Every edge of the directed edges (E, 2) used an even number of times, either way."""
    return bool(len(edges)) and bool(np.all(_uses(np.sort(edges, axis=1)) % 2 == 0))


def _faces_with_nonfinite_vertex(vertices, edges, owner, n_faces):
    """(F,) bool: the faces with a non-finite vertex (those a ray caster leaves out)."""
    bad = np.zeros(n_faces, bool)
    bad[owner[~np.isfinite(np.asarray(vertices, float)).all(axis=1)[edges[:, 0]]]] = True
    return bad


def is_closed_mod2(polygons, vertices):
    """True when every edge of the faces whose vertices (V, 3) are finite (those a ray caster
    holds) is used by an even number of them, whatever their winding: a closed surface for the
    parity of ray crossings (``visibility.observe``; ``inspect`` gives it as
    ``MeshCheck.closed_mod2``)."""
    edges, owner = _directed_edges(polygons)
    bad = _faces_with_nonfinite_vertex(vertices, edges, owner, len(polygons))
    return _closed_mod2(edges[~bad[owner]])


def signed_volume(centroids, normals, areas):
    """Volume enclosed by a closed surface from its faces (divergence theorem, exact for planar
    faces): positive when the normals point outwards."""
    return float(np.sum(np.einsum("fi,fi->f", centroids, normals) * areas) / 3.0)


def inspect(vertices, polygons, centroids, normals, areas) -> MeshCheck:
    """Unusable faces and the orientation of a world-space mesh (see the module text)."""
    F = len(polygons)
    finite_v = np.isfinite(np.asarray(vertices, float)).all(axis=1)
    edges, owner = _directed_edges(polygons)
    bad_vertex = _faces_with_nonfinite_vertex(vertices, edges, owner, F)
    nonfinite = bad_vertex | ~np.isfinite(centroids).all(1)
    size = np.nanmax(np.abs(np.where(finite_v[:, None], vertices, np.nan))) if finite_v.any() else 1.0
    normal_ok = np.isfinite(normals).all(1) & (np.linalg.norm(np.nan_to_num(normals), axis=1) > 0.5)
    zero = ~nonfinite & ~((np.nan_to_num(areas) > 1e-14 * max(size, 1e-300) ** 2) & normal_ok)
    keys = [tuple(sorted(p)) for p in polygons]
    seen, duplicate = {}, np.zeros(F, bool)
    for i, k in enumerate(keys):
        if nonfinite[i] or zero[i]:
            continue
        if k in seen:
            duplicate[i] = True
        else:
            seen[k] = i
    usable = ~(nonfinite | zero | duplicate)
    closed = _closed_consistent(edges[usable[owner]])
    flipped = closed and signed_volume(centroids[usable], normals[usable], areas[usable]) < 0
    return MeshCheck(usable, int(nonfinite.sum()), int(zero.sum()), int(duplicate.sum()),
                     closed, bool(flipped), _closed_mod2(edges[~bad_vertex[owner]]))
