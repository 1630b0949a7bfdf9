"""Suggested fixes on an open, real-sized mesh (Suzanne, tests/objects.py, about 0.25 m across;
her eyes and the back of her head are open): the offered fixes are ranked (one primary, first),
none that would not change the outcome is offered, and applying the primary fix and planning
again, in turn, reaches every region captured or a clear "cannot be captured from this rig:
<reason>" within three steps, each step changing the outcome and none offered twice."""
import sys
from pathlib import Path

import bpy
import numpy as np

from ui_helpers import props, report_of, result, select_only

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import objects  # noqa: E402


def _suzanne():
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    v, f = objects.suzanne()
    ob = objects.link("Suzanne", np.asarray(v) * 0.125, f)
    bpy.context.view_layer.update()
    select_only(ob)
    p = props()
    p.population, p.generations, p.min_targets, p.occluder_mode = 10, 12, 300, 'NONE'
    p.max_targets = 800
    p.exact = False
    return ob


def test_fixes_in_turn_reach_capture_or_a_clear_reason_within_three_steps():
    ob = _suzanne()
    assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    rep = report_of(ob.name)
    assert rep["object"]["sides_split"]             # an open mesh
    size = rep["object"]["size"]
    assert 0.2 < size < 0.5                          # real-sized (the box diagonal, m)
    applied, history = [], []
    for step in range(4):
        entry = result(ob.name)
        oc = entry.outcome()
        rep = report_of(ob.name)
        history.append((oc["state"], entry.regions_captured, oc["headline"]["n_reconstructed"],
                        oc["cannot"]))
        if oc["state"] == "ok" or oc["cannot"]:
            break
        fixes = oc["fixes"]
        primary = [f for f in fixes if f.get("primary")]
        # one primary fix, first; no camera count that is not more; no more automatic regions
        assert len(primary) == 1 and fixes[0] == primary[0], fixes
        assert not any(f.get("setting") == "cameras" and f["value"] <= rep["settings"]["cameras"]
                       for f in fixes)
        assert not any(f.get("setting") == "regions" for f in fixes)   # automatic regions
        gains = [tuple(f["gain"]) for f in fixes if f.get("setting")]
        assert gains == sorted(gains, reverse=True)                    # best first
        assert step < 3, f"not done after three fixes: {applied}, {history}"
        fix = primary[0]
        key = (fix["setting"], float(fix["value"]))
        assert key not in applied, f"the fix {key} is offered again: a loop ({applied})"
        applied.append(key)
        assert bpy.ops.parisian.apply_fix(setting=fix["setting"], value=fix["value"]) \
            == {'FINISHED'}
        assert bpy.ops.parisian.plan_cameras() == {'FINISHED'}
    state, _, _, cannot = history[-1]
    assert state == "ok" or cannot, history
    assert applied                                   # the first plan missed: fixes were needed
    for line in cannot:
        head, _, reason = line.partition(" cannot be captured from this rig: ")
        assert head.startswith("Region ") and len(reason) > 20, line
        # and no fix left that would gain anything for the missed regions
        assert not any(f.get("setting") and f["gain"][0] > 0
                       for f in result(ob.name).outcome()["fixes"])
    print("fixes applied:", applied, "outcomes:", history)
    # each fix applied changed the outcome: more targets reconstructed or more regions captured
    for before, after in zip(history[:-1], history[1:]):
        assert (after[2], after[1]) > (before[2], before[1]), history
