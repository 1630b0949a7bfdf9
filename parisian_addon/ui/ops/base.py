"""What the operators share: poll checks that say why an operator is disabled
(``poll_message_set``: the button's tooltip), output paths, the modal job base that drives a
job (``ui.jobs``) from the UI, the Cancel base, and the base of operators that need a plan."""
from __future__ import annotations

import os

import bpy
from bpy.props import EnumProperty

from ...blender import mesh as bmesh
from ...core import planner
from .. import props as uprops
from .. import results
from ..jobs import scheduler


def fail(cls, message):
    cls.poll_message_set(message)
    return False


def poll_idle(cls, context):
    if context.scene is None or not hasattr(context.scene, "parisian_planner"):
        return fail(cls, "no scene")
    job = scheduler.active()
    if job is not None and job.running:
        return fail(cls, job.busy_text())
    return True


def poll_target(cls, context):
    if not poll_idle(cls, context):
        return False
    _, reason = results.checked_target(context)
    if reason:
        return fail(cls, reason)
    return True


def plan_entry(context):
    """(object name, results entry) of the target's plan, or (name or None, None)."""
    obj, _ = results.resolve_target(context)
    if obj is None:
        return None, None
    _, entry = uprops.find_result(uprops.get(context.scene), obj.name, "PLAN")
    return obj.name, entry


def poll_plan(cls, context, what):
    if not poll_idle(cls, context):
        return False
    name, entry = plan_entry(context)
    if name is None:
        return fail(cls, "no active object: select the planned mesh (or set Target)")
    if entry is None or results.load_report(entry) is None:
        return fail(cls, f"no plan for {name!r} yet: run Plan Cameras first (needed to {what})")
    return True


def settings_and_mesh(operator, context, obj, **overrides):
    """(PlanSettings, MeshData) of the scene's settings with ``overrides`` and ``obj`` (evaluated,
    with the scene's occluders), or None after reporting why not (bad settings, an unusable
    mesh)."""
    scene = context.scene
    settings = uprops.plan_settings(uprops.get(scene), **overrides)
    try:
        settings.validate()
        mesh = bmesh.mesh_data(obj, context.evaluated_depsgraph_get(),
                               bmesh.scene_occluders(scene, obj, settings.occluders))
    except (planner.PlanError, ValueError) as exc:
        operator.report({'ERROR'}, str(exc))
        return None
    return settings, mesh


def abs_path(path):
    """An absolute path for a property path, or (None, reason)."""
    if not path:
        return None, "no path given"
    if path.startswith("//") and not bpy.data.filepath:
        return None, f"{path!r} is relative to the .blend: save the file first or use an absolute path"
    return os.path.abspath(bpy.path.abspath(path)), None


MODE = EnumProperty(
    name="Mode", options={'HIDDEN', 'SKIP_SAVE'}, default="AUTO",
    items=[("AUTO", "Auto", "Timer-driven when invoked from the UI, else blocking"),
           ("BLOCKING", "Blocking", "Run to completion inside the operator"),
           ("TIMER", "Timer", "Start the timer-driven job and return at once")])


class JobOperator:
    """Invoke, modal and cancel of the operators that start a job (``ui.jobs``) from the UI: the
    job runs from ``bpy.app.timers``; the operator stays modal only to catch Esc (everything else
    passes through) and to report the end.  Subclasses give ``_make_run`` and ``_report_end``."""

    _run = None
    _timer = None

    def execute(self, context):
        run = self._make_run(context)
        if run is None:
            return {'CANCELLED'}
        if self.mode == 'TIMER':
            scheduler.start(run, use_timer=True)
            return {'FINISHED'}
        run.run_to_end()
        scheduler.set_last(run)
        return self._report_end(run)

    def invoke(self, context, event):
        if bpy.app.background or self.mode != 'AUTO' or context.window is None:
            return self.execute(context)
        run = self._make_run(context)
        if run is None:
            return {'CANCELLED'}
        scheduler.start(run, use_timer=True)
        self._run = run
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        scheduler.set_watch_timer(wm, self._timer)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        run = self._run
        if run is None:
            return self._end(context, {'CANCELLED'})
        if run.running and scheduler.active() is run:
            if event.type == 'ESC' and event.value == 'PRESS':
                scheduler.cancel()
            else:
                return {'PASS_THROUGH'}
        # the job has ended (finished, cancelled, aborted or failed)
        return self._end(context, self._report_end(run))

    def _end(self, context, result):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            scheduler.set_watch_timer(None, None)
            self._timer = None
        self._run = None
        return result

    def cancel(self, context):
        # the window manager ends the operator (another file loaded, window closed)
        if self._run is not None and scheduler.active() is self._run:
            scheduler.stop("interrupted")
        self._end(context, {'CANCELLED'})


class CancelJob:
    """Shared by the Cancel buttons: stop the running job of ``kind``."""

    kind = ""
    what = ""      # the job in the poll message ("no <what> is running"); empty: ``kind``

    @classmethod
    def poll(cls, context):
        if not scheduler.is_running(cls.kind):
            return fail(cls, f"no {cls.what or cls.kind} is running")
        return True

    def execute(self, context):
        run = scheduler.cancel()
        if run is not None:
            self.report({'WARNING'}, run.message)
        return {'FINISHED'}


class PlanFileOperator:
    """Operators that work on the target's plan: ``what`` names the job in poll messages."""

    what = ""

    @classmethod
    def poll(cls, context):
        return poll_plan(cls, context, cls.what)

    def plan_report(self, context):
        """(object name, report dict) of the target's plan; reports an error when there is
        none."""
        name, entry = plan_entry(context)
        report = results.load_report(entry)
        if report is None:
            self.report({'ERROR'}, f"no plan for {name!r}")
        return name, report

    def plan_and_folder(self, context, path):
        """(object name, report, absolute folder) for a job on the target's plan writing into
        ``path`` (a property path), or None after reporting why not."""
        name, report = self.plan_report(context)
        if report is None:
            return None
        out, reason = abs_path(path)
        if reason:
            self.report({'ERROR'}, reason)
            return None
        return name, report, out
