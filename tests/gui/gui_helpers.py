"""What the real-Blender GUI tests (gui_test.py, gui_scan_test.py) share: the window, its 3D view
and regions, the installed add-on's modules, screen grabs, simulated clicks and keys, waiting
inside the test's coroutine, and the test's record (log, checks, timings, screenshots, verdict)
with the timer that drives the coroutine."""
import json
import os
import subprocess
import sys
import time
import traceback

import bpy
import numpy as np

GRAB_PPM = "/tmp/parisian_gui_grab.ppm"   # the last screen grab


def win():
    return bpy.context.window_manager.windows[0]


def view3d():
    for area in win().screen.areas:
        if area.type == 'VIEW_3D':
            return area
    raise RuntimeError("no 3D viewport")


def region(area, kind):
    return next(r for r in area.regions if r.type == kind)


def addon_module(name):
    """A module of the installed extension by its name in the package ("ui.jobs.scheduler"), or
    None."""
    key = next((k for k in sys.modules if k.endswith(f".parisian_addon.{name}")), None)
    return sys.modules[key] if key else None


def grab(path=GRAB_PPM):
    """The screen as an (H, W, 3) uint8 array (top row first), through the PPM file ``path``."""
    subprocess.run(["import", "-window", "root", "-depth", "8", f"ppm:{path}"], check=True,
                   timeout=30)
    with open(path, "rb") as f:
        data = f.read()
    parts, pos = [], 0
    while len(parts) < 4:  # P6, width, height, maxval (no comments written by ImageMagick)
        while data[pos:pos + 1].isspace():
            pos += 1
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        parts.append(data[pos:end])
        pos = end
    w, h = int(parts[1]), int(parts[2])
    return np.frombuffer(data[pos + 1:pos + 1 + w * h * 3], np.uint8).reshape(h, w, 3)


def click(x, y, **mods):
    """A left click at window coordinates (a generator: yield from it)."""
    w = win()
    w.event_simulate('MOUSEMOVE', 'NOTHING', x=x, y=y)
    yield 0.25
    w.event_simulate('LEFTMOUSE', 'PRESS', x=x, y=y, **mods)
    yield 0.05
    w.event_simulate('LEFTMOUSE', 'RELEASE', x=x, y=y, **mods)
    yield 0.25


def key(kind, x, y, **mods):
    """A key pressed with the mouse at window coordinates (a generator: yield from it)."""
    w = win()
    w.event_simulate('MOUSEMOVE', 'NOTHING', x=x, y=y)
    yield 0.1
    w.event_simulate(kind, 'PRESS', x=x, y=y, **mods)
    yield 0.05
    w.event_simulate(kind, 'RELEASE', x=x, y=y, **mods)
    yield 0.4


def wait_until(cond, timeout, step=0.05):
    """Wait (seconds) until ``cond()`` holds; False after ``timeout`` (a generator: yield from
    it)."""
    t = time.perf_counter()
    while not cond():
        if time.perf_counter() - t > timeout:
            return False
        yield step
    return True


class Record:
    """A GUI test's log (lines prefixed with ``name`` and the seconds since the start), checks,
    timings and screenshots (PNG files in ``out``). At the end it writes them to ``out``/
    ``verdict`` and Blender exits with status 0 when every check passed, 1 otherwise."""

    def __init__(self, name, out, verdict):
        self.name, self.out, self.verdict = name, out, verdict
        self.checks, self.timing, self.shots = [], {}, []
        self.t0 = time.perf_counter()

    def log(self, *a):
        print(f"[{self.name} {time.perf_counter() - self.t0:6.2f}s]", *a, flush=True)

    def check(self, name, ok, detail=""):
        self.checks.append({"name": name, "ok": bool(ok), "detail": str(detail)})
        self.log("CHECK", "ok  " if ok else "FAIL", name, detail)
        return ok

    def screenshot(self, name):
        path = os.path.join(self.out, name)
        subprocess.run(["import", "-window", "root", path], check=True, timeout=30)
        self.shots.append(path)
        self.log("screenshot", path)
        return path

    def finish(self):
        passed = bool(self.checks) and all(c["ok"] for c in self.checks)
        with open(os.path.join(self.out, self.verdict), "w") as f:
            json.dump({"passed": passed, "checks": self.checks, "timing": self.timing,
                       "screenshots": self.shots,
                       "session_s": round(time.perf_counter() - self.t0, 1)}, f, indent=1)
        self.log("VERDICT", "PASS" if passed else "FAIL")
        sys.stdout.flush()
        os._exit(0 if passed else 1)  # quit_blender would return 0 whatever happened

    def run(self, coro):
        """Drive the test's coroutine (it yields the seconds to wait) from a timer, then
        finish; an exception in it is a failed check."""
        def drive():
            try:
                return max(0.0, float(next(coro)))
            except StopIteration:
                self.finish()
            except Exception:
                self.check("no exception in the test script", False, traceback.format_exc())
                self.finish()
            return None

        bpy.app.timers.register(drive, first_interval=1.0, persistent=True)
