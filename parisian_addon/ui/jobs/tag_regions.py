"""The region tagging job: ``TagRegionsJob`` tags the regions as a plan would
(``planner.prepare_steps``: the database a slice at a time, then the k-means) and writes them on
the mesh at the end; a cancel or an abort (the object deleted, put in Edit Mode or edited
meanwhile, another file) leaves the mesh as it was.
"""
from __future__ import annotations

import time
from dataclasses import replace

import bpy

from ...blender import attributes as battr
from ...blender import mesh as bmesh
from ...core import planner
from ...core import regions as creg
from .. import results
from .base import REDRAW_EVERY_S, SLICE_S, StepsJob


class TagRegionsJob(StepsJob):
    """Tags the target's regions as a plan would (``planner.prepare_steps`` with a re-tag: the
    visibility database, then the k-means on position, normal and where each target is seen
    from, with the leftover region of the targets M cameras cannot reach) and stores them on the
    mesh with their colours. The database stays cached, so the next plan does not build it
    again. A cancel or an abort leaves the mesh as it was."""

    kind = "tag"
    label = "region tagging"
    expected_errors = (planner.PlanError, ValueError)

    def __init__(self, *, scene_name, object_name, settings, mesh, slice_s=SLICE_S):
        settings = replace(settings, retag_regions=True)
        super().__init__(scene_name, object_name,
                         planner.prepare_steps(mesh, settings, evaluator=False,
                                               mm_per_unit=bmesh.mm_per_unit(
                                                   bpy.data.scenes[scene_name])))
        self.settings = settings
        # of the object's own mesh: it must not change meanwhile
        self.n_faces = len(bpy.data.objects[object_name].data.polygons)
        self.slice_s = slice_s
        self.fraction = 0.0
        self.feasibility = None        # the feasibility section once tagged
        self.message = "tagging regions: visibility database"

    @property
    def progress(self):
        return self.fraction

    def _gone(self):
        gone = super()._gone()
        if gone is not None:
            return gone
        obj = bpy.data.objects.get(self.object_name)
        if obj is None:
            return f"object {self.object_name!r} was deleted (or renamed)"
        why = results.target_problem(obj, bpy.data.scenes[self.scene_name])   # Edit Mode...
        if why is None and len(obj.data.polygons) != self.n_faces:
            why = f"the mesh of {obj.name!r} was edited"
        return why

    def after_tick(self, more):
        """The sidebar's progress bar at most every ``REDRAW_EVERY_S[0]`` (a redraw can cost
        tenths of a second with software OpenGL), the viewports once at the end."""
        if more and time.perf_counter() - self._last_redraw < REDRAW_EVERY_S[0]:
            return
        super().after_tick(more)

    def _advance(self, t0):
        """Database chunks while the slice lasts; at the end the regions are written."""
        try:
            while True:
                built = next(self.steps)
                self.fraction = 0.9 * built
                self.message = (f"tagging regions: visibility database {100 * built:.0f}%"
                                if built < 1.0 else "tagging regions: k-means, feasibility")
                if time.perf_counter() - t0 >= self.slice_s:
                    return
        except StopIteration as stop:
            problem = stop.value
        obj = bpy.data.objects[self.object_name]    # checked at the tick's start (``_gone``)
        labels, note = problem.face_region, ""
        if len(labels) != len(obj.data.polygons):   # modifiers change the face count
            centres, _, _ = battr.object_faces(obj)
            labels = creg.nearest_labels(centres, problem.X, problem.target_region)
            note = ("; modifiers change the face count: each face of the mesh takes the region "
                    "of its nearest target")
        battr.write_tagged_regions(obj, labels, self.settings)
        self.fraction = 1.0
        self.feasibility = problem.feasibility
        self._end("FINISHED", tagging_text(obj.name, problem) + note)

    def request_cancel(self):
        if not self.running:
            return
        self.cancel_requested = True
        self._end("CANCELLED", "region tagging cancelled: the mesh's regions are as they were")

    def stopped_text(self):
        return "region tagging stopped, the mesh's regions are as they were"


def tagging_text(name, problem):
    """What a tagging did, for the status line: the regions, and how many of them the
    feasibility step's greedy network of M cameras captures together (the leftover region named
    with the size of the share it cannot reach)."""
    fe, s = problem.feasibility, problem.settings
    text = (f"tagged {name!r} into {s.regions} regions (position, normal and where each target "
            f"is seen from); a greedy network of {s.cameras} cameras captures "
            f"{fe['regions_captured_by_greedy_network']} of them together")
    left = fe["leftover_region"]
    if left is not None:
        g = fe["regions"][left]
        text += (f"; region {left} holds the {g['n_targets'] - g['n_excluded']} targets it "
                 f"leaves out, kept apart so that the others can be captured together")
    return text
