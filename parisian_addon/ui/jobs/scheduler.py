"""The active job: one at a time (module-level ``_ACTIVE``), ticked by a ``bpy.app.timers``
timer; cancel and stop; the last finished job of each kind, whose message stays on show; the
``load_pre`` handler (and those of saving and undo, which stop a render) and ``unregister`` that
stop it.
"""
from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from ...blender import draw

TICK_INTERVAL_S = 0.001   # pause between ticks: the event loop runs in between

_ACTIVE = None            # the running job (PlanRun, TagRegionsJob, RenderJob, ValidateJob), or None
_LAST = {}                # kind -> the last finished job of that kind (its message stays on show)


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
    """Make ``run`` (a PlanRun, TagRegionsJob, RenderJob or ValidateJob) the active job; with
    ``use_timer`` drive it from ``bpy.app.timers``.  One job at a time."""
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
