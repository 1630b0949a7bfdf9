"""The plan job: ``PlanRun`` steps ``planner.PlanPipeline`` (the visibility database, a chunk
of directions per step, then one generation per step, then the report) while its time budget
lasts, so each timer tick takes about ``SLICE_S`` and the UI handles events between ticks.  A
cancel keeps the best network found so far and builds it; an abort (the object deleted, another
file loaded, the add-on disabled, an error) builds nothing.  While it runs, the current best
network is drawn in the 3D viewports as camera frustums (``blender.draw``): nothing is added to
the file until the run ends, so nothing can be left half-built.
"""
from __future__ import annotations

import time

import bpy
import numpy as np

from ...blender import camera_draw, draw
from ...blender import scene as bscene
from ...core import planner
from ...core import report as report_mod
from .. import plot, results
from .base import REDRAW_EVERY_S, SLICE_S, Job

# Redraws are cheap on a GPU but cost a few tenths of a second with software OpenGL, so their
# rate adapts: the cost of each kind is measured (the pause before the next tick) and the interval
# is chosen so that it takes about its share of the time, within the bounds.
REDRAW_SHARE = 0.15            # the sidebar's progress bar (bounds: ``REDRAW_EVERY_S``)
PREVIEW_EVERY_S = (0.25, 2.0)  # the viewport's preview of the best network (and the sidebar)
PREVIEW_SHARE = 0.2


class PlanRun(Job):
    """One plan for one object: steps a ``core.planner.PlanPipeline`` (database chunks, then one
    generation per step, then the report) while the slice's time lasts, and builds the result
    with ``results.finish_plan`` when it ends. Bad settings or mesh raise from the constructor
    (``PlanError``, ValueError)."""

    kind = "plan"
    label = "a plan"
    expected_errors = (planner.PlanError,)

    def __init__(self, *, scene_name, object_name, settings, mesh, mm_per_unit=1000.0,
                 slice_s=SLICE_S, notes=()):
        super().__init__(scene_name, object_name)
        candidates = None
        if settings.rig == "candidates":   # the rig's poses: a collection (blender/shooting.py)
            from ...blender.shooting import candidate_entries
            coll = bpy.data.collections.get(settings.candidates)
            if coll is None:
                raise planner.PlanError("the candidates rig needs a collection of cameras or "
                                        "empties (Capture Rig > Candidates)")
            candidates = candidate_entries(coll)
        self.pipeline = planner.PlanPipeline(mesh, settings, mm_per_unit=mm_per_unit,
                                             candidates=candidates)
        self.settings = settings
        self.slice_s = slice_s
        self.message = "building the visibility database"
        self.pipeline.notes.extend(notes)   # what the operator decided: in the report, and after
        self.report = None
        self.best_fitness = None
        self.worst_sigma_mm = None
        self._best_key = None
        self.t_prepare = None
        self.t_optimise_start = None
        self.gaps = []                   # time the UI had between two slices
        self.redraw_cost = {"ui": 0.0, "view": 0.0}  # measured cost of a redraw (seconds)
        self._last_tick_end = None
        self._tagged = None
        self.step_times = []
        self._last_preview = 0.0
        self._preview_due = False
        self.best_misses = []            # per generation: the best network so far misses a region
        self._best_misses = None

    # ------------------------------------------------------------ progress for the panel
    @property
    def generation(self):
        return self.pipeline.generation

    @property
    def total_generations(self):
        return self.pipeline.total_generations

    @property
    def progress(self):
        return self.pipeline.progress

    @property
    def history(self):
        return self.pipeline.history

    def generations_per_second(self):
        if not self.step_times:
            return 0.0
        return len(self.step_times) / max(sum(self.step_times), 1e-12)

    def stats(self):
        st = np.array(self.slice_times) if self.slice_times else np.zeros(1)
        gp = np.array(self.gaps) if self.gaps else np.zeros(1)
        return {"ticks": self.ticks, "slice_mean_s": float(st.mean()),
                "slice_median_s": float(np.median(st)), "slice_max_s": float(st.max()),
                "gap_median_s": float(np.median(gp)), "gap_p95_s": float(np.percentile(gp, 95)),
                "sidebar_redraw_s": float(self.redraw_cost["ui"]),
                "viewport_redraw_s": float(self.redraw_cost["view"]),
                "generations": self.generation,
                "optimise_generations_per_s_engine": self.generations_per_second(),
                "wall_s": (self.t_end or time.perf_counter()) - self.t_start,
                "prepare_s": self.t_prepare,
                "optimise_wall_s": ((self.t_end or time.perf_counter()) - self.t_optimise_start
                                    if self.t_optimise_start else None)}

    # ------------------------------------------------------------ work
    def _object_gone(self):
        scene = bpy.data.scenes.get(self.scene_name)
        if scene is None:
            return f"scene {self.scene_name!r} was deleted"
        obj = scene.objects.get(self.object_name)
        if obj is None:
            return f"object {self.object_name!r} was deleted (or renamed)"
        return None

    def _one_step(self):
        pipe = self.pipeline
        phase = pipe.phase
        t0 = time.perf_counter()
        pipe.step()
        if phase == "prepare":
            self.message = f"visibility database {100 * pipe.db_fraction:.0f}%"
            if pipe.phase != "prepare":
                self.t_prepare = time.perf_counter() - self.t_start
                self.t_optimise_start = time.perf_counter()
                self.message = f"optimising ({self.settings.method})"
        elif phase == "optimise":
            self.step_times.append(time.perf_counter() - t0)
            self._update_best()
            self.best_misses.extend([self._best_misses] * (len(pipe.history)
                                                            - len(self.best_misses)))
        if pipe.phase == "count":
            self.message = "the fewest cameras (exact solver)"
        elif pipe.phase == "refine":
            self.message = "refining the network"
        elif pipe.phase == "exact":
            self.message = "exact stage (HiGHS): proving the bound"
        elif pipe.phase == "rig":
            self.message = f"the {self.settings.rig} rig's plan {100 * pipe.rig_fraction:.0f}%"
        if pipe.done:
            self._finish()

    def _update_best(self):
        best = self.pipeline.best_network()
        if best is None:
            return
        key = (float(best.fitness), tuple(np.round(best.azimuth_deg, 6)),
               tuple(np.round(best.elevation_deg, 6)))
        if key == self._best_key:
            return
        self._best_key = key
        self._best_misses = self._misses_region()
        self.best_fitness = float(best.fitness)
        self.worst_sigma_mm = (report_mod.estimated_worst_sigma(self.pipeline.problem, best)
                               * self.pipeline.mm_per_unit)
        self._preview_due = True

    def _misses_region(self):
        """Whether the engine's best network so far misses a region (at its grid directions, as
        the search scored it), or None where the engine does not say."""
        eng = self.pipeline.engine
        genes = getattr(getattr(eng, "record", None), "best_genes", None)
        if genes is None or not hasattr(eng, "directions"):
            return None
        try:
            ev = eng.evaluator
            acc, cnt = ev.sums(eng.directions(np.atleast_2d(genes)))
            done = ev.evaluate_sums(acc, cnt, penalise_incomplete=True).complete
        except (AttributeError, ValueError, IndexError, TypeError):
            return None
        return None if done is None else not bool(done[0])

    def tick(self, budget=None):
        """Work for about ``budget`` seconds (``slice_s``); False once the run has ended."""
        if not self.running:
            return False
        t0 = time.perf_counter()
        if self._last_tick_end is not None and budget is None:
            gap = t0 - self._last_tick_end
            self.gaps.append(gap)
            if self._tagged:  # the pause after a redraw was asked for: what it cost
                old = self.redraw_cost[self._tagged]
                self.redraw_cost[self._tagged] = gap if not old else 0.5 * (old + gap)
                self._tagged = None
        budget = self.slice_s if budget is None else budget
        try:
            if self._stop_if_asked(self._object_gone()):
                return False
            obj = bpy.data.scenes[self.scene_name].objects[self.object_name]
            if obj.mode == 'EDIT':    # its mesh takes no attributes now: wait for object mode
                if budget == float("inf"):
                    raise planner.PlanError(f"{obj.name!r} is in edit mode: switch to object "
                                            f"mode first")
                self.message = f"paused: {obj.name!r} is in edit mode (object mode goes on)"
                return self.running
            estimate = 0.0
            while self.running:
                s0 = time.perf_counter()
                self._one_step()
                estimate = max(estimate * 0.5, time.perf_counter() - s0)
                if time.perf_counter() - t0 + estimate > budget:
                    break
        except Exception as exc:  # a timer must never raise: report and clean up
            self.fail(exc)
        finally:
            self.ticks += 1
            self._last_tick_end = time.perf_counter()
            self.slice_times.append(self._last_tick_end - t0)
        return self.running

    def preview_interval(self):
        lo, hi = PREVIEW_EVERY_S
        return min(hi, max(lo, self.redraw_cost["view"] / PREVIEW_SHARE))

    def redraw_interval(self):
        lo, hi = REDRAW_EVERY_S
        return min(hi, max(lo, self.redraw_cost["ui"] / REDRAW_SHARE))

    def run_to_end(self):
        """The blocking path (``blender -b``, the ``bpy`` wheel, redo)."""
        while self.tick(budget=float("inf")):
            pass
        return self.status

    # ------------------------------------------------------------ ending
    def request_cancel(self):
        """Stop and keep the best network so far (built at once when there is one)."""
        if not self.running:
            return
        self.cancel_requested = True
        try:
            if not self.pipeline.cancel():
                self._end("CANCELLED", "cancelled before the first generation: nothing was "
                          "created")
                return
            self._finish()
        except Exception as exc:
            self.fail(exc)

    def _finish(self):
        """Build the finished (or cancelled) pipeline's report into the scene."""
        self.t_end = time.perf_counter()
        report = self.pipeline.report
        report["timing"]["ui"] = {k: v for k, v in self.stats().items()
                                  if k not in ("wall_s", "optimise_wall_s")}
        for h, missed in zip(report["history"], self.best_misses):
            if missed is not None:      # for the plot: the generations whose best misses a region
                h["best_misses_region"] = bool(missed)
        scene = bpy.data.scenes.get(self.scene_name)
        obj = scene.objects.get(self.object_name) if scene else None
        if obj is None:
            raise planner.PlanError(f"object {self.object_name!r} disappeared before its plan "
                                    f"was built")
        if obj.mode == 'EDIT':
            raise planner.PlanError(f"{obj.name!r} is in edit mode: the plan was not built "
                                    f"(switch to object mode and plan again)")
        try:
            _, notes = results.finish_plan(scene, obj, self.pipeline.problem, report,
                                           generations_total=self.total_generations,
                                           context=bpy.context)
        except Exception:
            # nothing half-built: take away what this plan had made so far
            bscene.clear_result(self.object_name)
            results.remove_result(scene, self.object_name, "PLAN")
            raise
        # what the plan decided (the report's notes, the operator's among them), then the scene's
        self.notes = list(report.get("notes", [])) + list(notes)
        self.report = report  # only once the result is built (a failure there builds nothing)
        g, n = self.generation, len(report["cameras"])
        if report["cancelled"]:
            self._end("CANCELLED", f"cancelled at generation {g}/{self.total_generations}: kept the "
                      f"best network so far ({n} cameras)")
        else:
            self._end("FINISHED", f"finished {g} generations: {n} cameras")

    def stopped_text(self):
        return "plan stopped, nothing was created"  # an abort builds nothing

    def _close(self):
        self.pipeline.close()

    def after_tick(self, more):
        """The sidebar (and the live plot) at an adaptive rate, the viewport's preview when the
        best network changed."""
        now = time.perf_counter()
        redraw_due = (now - self._last_redraw > self.redraw_interval()
                      or (self._preview_due and now - self._last_preview > self.preview_interval()))
        if more and redraw_due and not bpy.app.background:
            plot.update_live_plot(self)
        if more and self._preview_due and now - self._last_preview > self.preview_interval():
            self._preview_due = False
            draw.set_preview(preview_lines(self.pipeline.problem, self.pipeline.best_network()))
            self._last_preview = self._last_redraw = now
            draw.redraw(viewport=True)
            self._tagged = "view"
        elif not more or now - self._last_redraw > self.redraw_interval():
            draw.redraw(viewport=not more)
            self._last_redraw = now
            self._tagged = "ui"


def preview_lines(problem, network):
    """[(subnetwork, (2k, 3) float32 segment end points)] of a network's camera outlines: the
    outline each planned camera is drawn with once the plan is built (``blender.camera_draw``,
    at the display size ``DISPLAY_FRACTION`` x the sphere radius), so the cameras keep their
    size when the run ends."""
    intr = problem.intrinsics
    Mw, _ = problem.sphere.cameras(network.azimuth_deg, network.elevation_deg, intr.K())
    seg = camera_draw.preview_segments(Mw, intr,
                                       camera_draw.DISPLAY_FRACTION * problem.sphere.radius)
    lines = {}
    for i in range(len(Mw)):
        lines.setdefault(int(network.subnetwork[i]), []).append(seg[i])
    return [(s, np.concatenate(p).astype(np.float32)) for s, p in sorted(lines.items())]
