"""The jobs of the UI: a slice of work at a time from ``bpy.app.timers``, or all at once.

The jobs share the machinery of this module (one active job at a time, module-level
``_ACTIVE``; the timer; cancel; the ``load_pre`` handler and ``unregister`` that stop it; the
sidebar redraws):

- ``PlanRun`` steps ``planner.PlanPipeline`` (the visibility database, a chunk of directions per
  step, then one generation per step, then the report) while its time budget lasts, so each timer
  tick takes about ``SLICE_S`` and the UI handles events between ticks.  A cancel keeps the best
  network found so far and builds it; an abort (the object deleted, another file loaded, the
  add-on disabled, an error) builds nothing.  While it runs, the current best network is drawn in
  the 3D viewports as camera frustums (``blender.draw``): nothing is added to the file until the
  run ends, so nothing can be left half-built.
- ``TagRegionsJob`` tags the regions as a plan would (``planner.prepare_steps``: the database a
  slice at a time, then the k-means) and writes them on the mesh at the end; a cancel or an
  abort (the object deleted, put in Edit Mode or edited meanwhile, another file) leaves the
  mesh as it was.
- ``ValidateJob`` renders the plan's targets and measures them, one render per tick
  (``blender.targets.validate_steps``); a cancel removes the targets and restores the scene.
- ``RenderJob`` renders one image per tick from ``blender.render.render_steps`` (a generator).
  A cancel or an abort closes the generator after the image in hand: the images done stay on
  disk, ``cameras.json`` lists them and says cancelled, and the scene's render settings and
  camera are restored.  Saving the file or an undo step also stops it first (so that neither
  sees the render's temporary settings).

Under ``blender -b`` and in the ``bpy`` wheel timers never fire: ``run_to_end`` does the same
work in a loop.
"""
from __future__ import annotations

import os
import time
from dataclasses import replace

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ..blender import attributes as battr
from ..blender import draw
from ..blender import scene as bscene
from ..core import camera as cam
from ..core import regions as creg
from ..core import planner
from ..core import report as report_mod
from . import plot, results

SLICE_S = 0.03            # work per timer tick (seconds)
TICK_INTERVAL_S = 0.001   # pause between ticks: the event loop runs in between
# Redraws are cheap on a GPU but cost a few tenths of a second with software OpenGL, so their
# rate adapts: the cost of each kind is measured (the pause before the next tick) and the interval
# is chosen so that it takes about its share of the time, within the bounds.
REDRAW_EVERY_S = (0.2, 1.0)    # the sidebar's progress bar
REDRAW_SHARE = 0.15
PREVIEW_EVERY_S = (0.25, 2.0)  # the viewport's preview of the best network (and the sidebar)
PREVIEW_SHARE = 0.2

_ACTIVE = None            # the running job (PlanRun, TagRegionsJob, RenderJob, ValidateJob), or None
_LAST = {}                # kind -> the last finished job of that kind (its message stays on show)


class Job:
    """What the runner needs of a job: ``tick()`` (False once it has ended), ``request_cancel``,
    ``abort(reason)``, ``after_tick(more)`` (redraws), a status and a message."""

    kind = "job"            # PlanRun: "plan", TagRegionsJob: "tag", RenderJob: "render", ...
    label = "a job"         # poll messages: "<label> is running: ..."
    expected_errors = ()    # reported without a traceback

    def __init__(self, scene_name, object_name):
        self.scene_name = scene_name
        self.object_name = object_name
        self.status = "RUNNING"         # RUNNING, FINISHED, CANCELLED, ABORTED, FAILED
        self.message = ""
        self.notes = []
        self.cancel_requested = False
        self.t_start = time.perf_counter()
        self.t_end = None
        self.ticks = 0
        self.slice_times = []
        self._last_redraw = 0.0

    @property
    def running(self):
        return self.status == "RUNNING"

    def busy_text(self):
        """Why the other operators wait (their poll message)."""
        return f"{self.label} is running: wait for it, or Cancel (Esc)"

    def stopped_text(self):
        """What an abort leaves (after its reason)."""
        return "stopped"

    def _stop_if_asked(self, gone):
        """At the start of a tick: abort when ``gone`` (why the job cannot go on) is set, cancel
        when a cancel was asked for; True when the job stopped."""
        if gone:
            self.abort(gone)
            return True
        if self.cancel_requested:
            self.request_cancel()
            return True
        return False

    def abort(self, reason):
        """Stop at once (another file, the add-on disabled, something it needs deleted)."""
        if self.running:
            self._end("ABORTED", f"{reason}: {self.stopped_text()}")

    def fail(self, exc):
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        if not isinstance(exc, self.expected_errors):
            import traceback
            traceback.print_exc()
            msg = f"{type(exc).__name__}: {msg}"
        self._end("FAILED", self.failed_text(msg))

    def failed_text(self, msg):
        return msg

    def _end(self, status, message):
        self.t_end = self.t_end or time.perf_counter()
        self.status = status
        self.message = message
        self._close()

    def _close(self):
        """Release what the job holds (called once, whatever the ending)."""

    def after_tick(self, more):
        """Redraws after a tick (the timer's, not the blocking loop's)."""
        draw.redraw(viewport=not more)
        self._last_redraw = time.perf_counter()

    def run_to_end(self):
        """The blocking path (``blender -b``, the ``bpy`` wheel, scripts)."""
        while self.tick():
            pass
        return self.status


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
        self.pipeline = planner.PlanPipeline(mesh, settings, mm_per_unit=mm_per_unit)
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
        self.best_fitness = float(best.fitness)
        self.worst_sigma_mm = (report_mod.estimated_worst_sigma(self.pipeline.problem, best)
                               * self.pipeline.mm_per_unit)
        self._preview_due = True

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
    """[(subnetwork, (2k, 3) float32 segment end points)] of a network's camera frustums (a
    quarter of the sphere radius deep) and a line from each camera to the centre."""
    intr = problem.intrinsics
    K = intr.K()
    Mw, _ = problem.sphere.cameras(network.azimuth_deg, network.elevation_deg, K)
    seg = cam.frustum_segments(Mw, K, intr.width, intr.height, 0.25 * problem.sphere.radius)
    centre = np.broadcast_to(np.asarray(problem.sphere.center, float), (len(Mw), 1, 3))
    seg = np.concatenate([seg, Mw[:, None, :3, 3], centre], axis=1)
    lines = {}
    for i in range(len(Mw)):
        lines.setdefault(int(network.subnetwork[i]), []).append(seg[i])
    return [(s, np.concatenate(p).astype(np.float32)) for s, p in sorted(lines.items())]


class StepsJob(Job):
    """A job that advances a generator (``steps``) by one ``next`` per tick: the shared tick
    frame (checks, cancel, errors reported, timing) and the closing of the generator (which
    restores the scene). Subclasses give ``_advance(t0)`` and may give ``_gone()``."""

    def __init__(self, scene_name, object_name, steps):
        super().__init__(scene_name, object_name)
        self.steps = steps

    def _gone(self):
        """Why the job cannot go on (something it needs was deleted), or None."""
        if bpy.data.scenes.get(self.scene_name) is None:
            return f"scene {self.scene_name!r} was deleted"
        return None

    def tick(self, budget=None):
        """One ``next`` of the generator; False once the job has ended (``budget`` is not used:
        a slice cannot be split)."""
        if not self.running:
            return False
        t0 = time.perf_counter()
        try:
            if self._stop_if_asked(self._gone()):
                return False
            self._advance(t0)
        except Exception as exc:  # a timer must never raise: report and clean up
            self.fail(exc)
        finally:
            self.ticks += 1
            self.slice_times.append(time.perf_counter() - t0)
        return self.running

    def _close(self):
        try:
            self.steps.close()
        except Exception:  # the scene went away: nothing left to restore
            import traceback
            traceback.print_exc()


class RenderJob(StepsJob):
    """Renders a plan's images, one per tick, from ``steps``: a ``render.render_steps``
    generator (yields (done, total, path); returns the result dict).  ``camera_names``: the
    planned camera objects it renders (checked by name every tick; empty when it renders
    temporary cameras of its own)."""

    kind = "render"
    label = "a render"
    expected_errors = (ValueError, OSError, RuntimeError)

    def __init__(self, *, scene_name, object_name, steps, total, out_dir, camera_names=()):
        super().__init__(scene_name, object_name, steps)
        self.total = int(total)
        self.out_dir = out_dir
        self.camera_names = list(camera_names)
        self.done = 0
        self.images = []                # paths written so far
        self.image_times = []           # seconds per image (the tick that rendered it)
        self.image_done_at = []         # perf_counter when each image was written
        self.result = None              # render_steps' dict once finished
        self.started = False            # the generator has run (set the scene up)
        self.message = f"rendering {self.total} images"

    @property
    def progress(self):
        return self.done / max(self.total, 1)

    def busy_text(self):
        return (f"a render is running ({self.done}/{self.total} images): wait for it, or "
                f"Cancel (Esc)")

    def seconds_per_image(self):
        return float(np.mean(self.image_times)) if self.image_times else None

    def stats(self):
        """Render time per image (the tick's work; the first one sets the scene up as well) and
        the wall-clock time from one image to the next (the tick plus what the UI does between
        ticks: events and redraws)."""
        gaps = np.diff(self.image_done_at) if len(self.image_done_at) > 1 else None
        return {"ticks": self.ticks, "images": self.done, "total": self.total,
                "image_mean_s": self.seconds_per_image(),
                "image_median_s": (float(np.median(self.image_times)) if self.image_times
                                   else None),
                "first_image_s": self.image_times[0] if self.image_times else None,
                "image_to_image_wall_median_s": (float(np.median(gaps)) if gaps is not None
                                                 else None),
                "wall_s": (self.t_end or time.perf_counter()) - self.t_start}

    def _kept(self):
        if not self.started:
            return "before the first image: nothing was rendered"
        return (f"after {self.done}/{self.total} images: kept them in {self.out_dir} "
                f"(cameras.json says cancelled)")

    def stopped_text(self):
        return f"render stopped {self._kept()}"

    def failed_text(self, msg):
        return f"render failed after {self.done}/{self.total} images: {msg}"

    def _gone(self):
        gone = super()._gone()
        if gone:
            return gone
        missing = [n for n in self.camera_names if bpy.data.objects.get(n) is None]
        if missing:
            return f"planned camera {missing[0]!r} was deleted (or renamed)"
        return None

    def _advance(self, t0):
        """Render one image (the last ``next`` writes cameras.json and restores the scene)."""
        self.started = True
        try:
            self.done, self.total, path = next(self.steps)
            self.images.append(path)
            self.image_done_at.append(time.perf_counter())
            self.image_times.append(self.image_done_at[-1] - t0)
            self.message = f"last image: {os.path.basename(path)}"
            if self.done >= self.total:
                next(self.steps)
        except StopIteration as stop:
            self.result = stop.value
            self.t_end = time.perf_counter()
            self._end("FINISHED", f"rendered {len(self.result['images'])} images into "
                      f"{self.out_dir} in {self.t_end - self.t_start:.1f} s")

    def request_cancel(self):
        """Stop after the image in hand (between ticks there is none): keep the images done."""
        if not self.running:
            return
        self.cancel_requested = True
        try:
            self.steps.close()  # cameras.json (cancelled), the scene restored
        except Exception as exc:
            self.fail(exc)
            return
        self._end("CANCELLED", f"cancelled {self._kept()}")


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
                         planner.prepare_steps(mesh, settings, evaluator=False))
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


def _bundle_note(bundle):
    """The end of a validation's message: the bundle adjustment from approximate poses."""
    if bundle is None:
        return ""
    if bundle["status"] == "failed":
        return f"; no bundle adjustment ({bundle['message']})"
    return (f"; bundle adjustment from approximate poses: mean e "
            f"{bundle['normalised_error']['mean']:.2f}, "
            f"{'agrees' if bundle['decision']['pass'] else 'disagrees'}")


class ValidateJob(StepsJob):
    """Validates a plan (``blender.targets.validate_steps``: a calibration render, the targets
    added, then one render and its measurements per tick, then the analysis). A cancel or an
    abort closes the generator: the targets are removed and the scene restored. At the end the
    result is written as validation.json (and validation.png where matplotlib exists) into
    ``out_dir``."""

    kind = "validate"
    label = "a validation"
    expected_errors = (ValueError, OSError, RuntimeError)

    def __init__(self, *, scene_name, object_name, steps, out_dir):
        super().__init__(scene_name, object_name, steps)
        self.out_dir = out_dir
        self.fraction = 0.0
        self.result = None
        self.message = "validating: calibration render"

    @property
    def progress(self):
        return self.fraction

    def _advance(self, t0):
        """One slice (a render and its measurements); at the end the result is written."""
        try:
            self.fraction, label = next(self.steps)
            self.message = f"validating: {label}"
        except StopIteration as stop:
            self.result = stop.value
            self._write()
            d = self.result["decision"]
            failed = [k for k, c in d["checks"].items() if not c["pass"]]
            self._end("FINISHED", ("validation passed: the measured errors agree with the "
                      "prediction" if d["pass"] else
                      f"validation FAILED ({', '.join(failed)}): see validation.json")
                      + _bundle_note(self.result.get("bundle")))

    def _write(self):
        import json

        from ..core import export, summary_png, validation_plot
        os.makedirs(self.out_dir, exist_ok=True)
        with open(os.path.join(self.out_dir, "validation.json"), "w") as f:
            json.dump(export.plain(self.result), f, indent=1)
        try:
            validation_plot.write_validation_png(self.result,
                                                 os.path.join(self.out_dir, "validation.png"))
        except summary_png.MatplotlibMissing as exc:
            self.notes.append(f"validation.png skipped: {exc}")

    def request_cancel(self):
        if not self.running:
            return
        self.cancel_requested = True
        self.steps.close()   # removes the targets, restores the scene
        self._end("CANCELLED", "validation cancelled: the targets were removed")

    def stopped_text(self):
        return "validation stopped, the targets were removed"


# ---------------------------------------------------------------- the active run

def active(kind=None):
    """The active job (of ``kind``: "plan", "tag", "render", "validate"; None: any), or None."""
    if _ACTIVE is not None and kind is not None and _ACTIVE.kind != kind:
        return None
    return _ACTIVE


def last(kind="plan"):
    """The last finished job of ``kind`` (its status stays on show), or None."""
    return _LAST.get(kind)


def is_running(kind=None):
    run = active(kind)
    return run is not None and run.running


def _retire(run):
    global _ACTIVE
    if _ACTIVE is run:
        _ACTIVE = None
    _LAST[run.kind] = run


def start(run, use_timer=True):
    """Make ``run`` (a PlanRun, TagRegionsJob, RenderJob or ValidateJob) the active job; with ``use_timer`` drive it from
    ``bpy.app.timers``.  One job at a time."""
    global _ACTIVE
    if is_running():
        raise RuntimeError(f"{_ACTIVE.label} is already running")
    _ACTIVE = run
    _LAST.pop(run.kind, None)
    if use_timer:
        if not bpy.app.timers.is_registered(_timer):
            bpy.app.timers.register(_timer, first_interval=0.0)
    return run


def tick():
    """One slice of the active job (the timer's body; tests call it directly)."""
    run = _ACTIVE
    if run is None:
        return False
    more = run.tick()
    run.after_tick(more)
    if not more:
        _retire(run)
        draw.remove_handler()
    return more


def _timer():
    try:
        return TICK_INTERVAL_S if tick() else None
    except Exception:  # never let the timer raise
        import traceback
        traceback.print_exc()
        stop("internal error")
        return None


def cancel():
    """Cancel from the UI (button, Esc): a plan keeps the best network so far, a render the
    images done."""
    run = _ACTIVE
    if run is None:
        return None
    run.request_cancel()
    _retire(run)
    draw.remove_handler()
    draw.redraw(viewport=True)
    return run


def stop(reason):
    """Abort the active job (file load, disable, errors): a plan builds nothing, a render keeps
    the images done and restores the scene.  The job's message is "<reason>: <what it left>"."""
    run = _ACTIVE
    if run is not None:
        run.abort(reason)
        _retire(run)
    if bpy.app.timers.is_registered(_timer):
        bpy.app.timers.unregister(_timer)
    draw.remove_handler()
    return run


def forget(kind=None):
    """Drop the last jobs' status (a new file), or the last job of ``kind`` only."""
    if kind is None:
        _LAST.clear()
    else:
        _LAST.pop(kind, None)


def set_last(run):
    """Show a job that ran outside the timer (the blocking path) as the last one."""
    _LAST[run.kind] = run


_WATCH = None  # (window manager, event timer) of the Plan Cameras modal operator


def set_watch_timer(wm, timer):
    global _WATCH
    _WATCH = (wm, timer) if timer is not None else None


def _drop_watch_timer():
    global _WATCH
    if _WATCH is not None:
        wm, timer = _WATCH
        try:
            wm.event_timer_remove(timer)
        except (ReferenceError, RuntimeError, ValueError):
            pass
        _WATCH = None


# ---------------------------------------------------------------- handlers

@persistent
def _on_load_pre(*_args):
    stop("another file was loaded")
    forget()


@persistent
def _on_save_pre(*_args):
    # a render changes the scene's camera and render settings while it runs: restore them
    # before they are written (a plan changes nothing until it ends)
    if is_running("render"):
        stop("the file was saved")


@persistent
def _on_undo_pre(*_args):
    # undo and redo replace the data the render's generator holds: close it first
    if is_running("render"):
        stop("undo")


_HANDLERS = (("load_pre", _on_load_pre), ("save_pre", _on_save_pre),
             ("undo_pre", _on_undo_pre), ("redo_pre", _on_undo_pre))


def register():
    for name, fn in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if fn not in handlers:
            handlers.append(fn)


def unregister():
    stop("the add-on was disabled")
    _drop_watch_timer()
    forget()
    for name, fn in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        while fn in handlers:
            handlers.remove(fn)
