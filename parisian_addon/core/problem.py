"""What the planner works on: the mesh as the Blender layer hands it over (``MeshData``) and the
problem prepared from it (``Problem``: targets, regions, viewing sphere, visibility database),
built by ``planner.prepare`` (docs/design.md, "Pipeline")."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import camera as cam
from . import geometry
from . import visibility as vis
from .bundle import BUNDLE
from .fitness import NetworkEvaluator
from .optics import Optics
from .settings import PlanSettings


@dataclass
class MeshData:
    """World-space faces of the object: polygons as vertex index lists, per-face centroid, unit
    normal and area; ``face_region`` the stored region attribute or None; ``blocked`` a ray caster
    (see ``visibility.RayBlocked``) over the object and the ``occluders`` (their names);
    ``geometry_key`` a digest of that geometry, or None; ``modifiers`` the modifiers applied
    (with their viewport settings); ``blocker_vertices`` the vertices of everything ``blocked``
    tests against (the object's and the occluders'), or None when they are not known: then every
    ray is cast (``visibility.free_sides`` needs them all); ``regions_tagged`` whether the stored
    regions are the ones automatic tagging wrote, unchanged since (``attributes.regions_tagged``)."""

    name: str
    vertices: np.ndarray
    polygons: list
    centroids: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    face_region: np.ndarray | None
    blocked: object = field(repr=False, default=None)
    occluders: list = field(default_factory=list)
    modifiers: list = field(default_factory=list)
    geometry_key: str | None = None
    blocker_vertices: np.ndarray | None = field(repr=False, default=None)
    regions_tagged: bool = False   # ``face_region`` is what automatic tagging wrote (Tag
    #                                Regions or a plan), not painted over since


@dataclass
class Problem:
    """A mesh prepared for planning: targets, regions, viewing sphere and visibility database."""

    mesh: MeshData
    settings: PlanSettings
    face_region: np.ndarray      # (F,) region of every face, 0..R-1
    target_faces: np.ndarray     # (T,) face index of each target
    X: np.ndarray                # (T, 3)
    n: np.ndarray                # (T, 3)
    target_region: np.ndarray    # (T,)
    excluded: np.ndarray         # (T,) bool: no two allowed positions, the minimum camera
    #                              spacing apart, observe it (feasibility.spread_enough)
    sphere: cam.ViewingSphere
    intrinsics: cam.Intrinsics
    database: vis.VisibilityDatabase
    evaluator: NetworkEvaluator
    offset: float
    regions_source: str          # "attribute" or "automatic"
    check: geometry.MeshCheck    # unusable faces, orientation (two-sided visibility)
    sides_split: bool = False    # an open mesh: each side of a face is its own target
    sides_dropped: int = 0       # second sides faced by some camera that no network can see
    feasibility: dict = None     # ``feasibility.analyse``
    exclusion_reasons: np.ndarray = None  # (T,) ``feasibility.exclusion_reasons``
    surrogate: NetworkEvaluator = None    # bundle criterion: the fixed-pose ML evaluator
    greedy_directions: list = field(default_factory=list)  # feasibility.greedy_sequence
    free_sides: np.ndarray = None  # (T, 2) ``visibility.free_sides``: rays not cast, or None
    enclosure: tuple = None        # ``visibility.observe``'s (centre, radius) of a closed object
    optics: Optics = None          # the lens of every shot (``optics.apply``)
    leftover_region: int | None = None  # the region holding every target the feasibility
    #                              step's greedy network leaves out, the only one it misses
    #                              (feasibility.analyse; automatic tagging makes it the last)

    @property
    def searches_surrogate(self):
        """The bundle criterion searched on the fixed-pose ML ``surrogate`` (``search_problem``)."""
        s = self.settings
        return s.covariance == BUNDLE and s.bundle_search == "surrogate" and \
            self.surrogate is not None

    @property
    def two_sided(self):
        """Back sides count as observations: an inconsistently wound closed mesh (an open one
        has each side as its own target, ``sides_split``)."""
        return self.check.two_sided and not self.sides_split

    @property
    def regions_painted(self):
        """The regions are the user's hard requirements: painted (the stored attribute), not the
        ones automatic tagging wrote and left unchanged (docs/design.md, "What the plan keeps")."""
        return self.regions_source == "attribute" and not self.mesh.regions_tagged

    @property
    def regions_automatic(self):
        """The regions are the optimiser's division of the surface (tagged for this plan, or by
        Tag Regions or an earlier plan and not painted over): ranked after coverage."""
        return not self.regions_painted

    @property
    def n_regions(self):
        return self.settings.regions
