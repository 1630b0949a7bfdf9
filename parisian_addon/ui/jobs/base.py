"""What the jobs share: ``Job`` (status, message, cancel, abort, failure, the redraws after a
tick, the blocking path) and ``StepsJob``, a job that advances a generator by one ``next`` per
tick."""
from __future__ import annotations

import time

import bpy

from ...blender import draw

SLICE_S = 0.03                 # work per timer tick (seconds)
REDRAW_EVERY_S = (0.2, 1.0)    # the sidebar's progress bar: between these intervals (seconds)


class Job:
    """What the scheduler needs of a job: ``tick()`` (False once it has ended), ``request_cancel``,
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
