"""The render job: ``RenderJob`` renders one image per tick from ``blender.render.render_steps``
(a generator). A cancel or an abort closes the generator after the image in hand: the images
done stay on disk, ``cameras.json`` lists them and says cancelled, and the scene's render
settings and camera are restored.  Saving the file or an undo step also stops it first (so that
neither sees the render's temporary settings: ``scheduler``'s handlers).
"""
from __future__ import annotations

import os
import time

import bpy
import numpy as np

from .base import StepsJob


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
