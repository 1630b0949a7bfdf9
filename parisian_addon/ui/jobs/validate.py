"""The validation job: ``ValidateJob`` renders the plan's targets and measures them, one render
per tick (``blender.targets.validate_steps``); a cancel removes the targets and restores the
scene.
"""
from __future__ import annotations

import os

from .base import StepsJob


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

        from ...core import export, summary_png, validation_plot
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
