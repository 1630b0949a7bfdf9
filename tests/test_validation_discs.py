"""The validation's discs: they face the cameras that observe their targets (blender/targets.py,
``facing_observers``): on an inconsistently wound mesh a face normal may point into the object,
and a disc lifted along it sinks under the surface (measured before the fix on the scan, 1280
faces, 200 targets: 37 of 433 observations missed, 'no_blob' and 'truncated'; after: none); and
a blob that ran into a neighbour's is not measured (``measure.flag_merged``)."""
import numpy as np

from parisian_addon.blender.targets import facing_observers
from parisian_addon.core import measure


def test_normals_turn_towards_their_observers_and_only_then():
    cams = [{"matrix_world": np.eye(4).tolist()} for _ in range(3)]
    for c, z in zip(cams, (2.0, 3.0, -0.5)):
        c["matrix_world"][2][3] = z
    X = np.zeros((3, 3))
    n = np.array([[0, 0, 1.0], [0, 0, -1.0], [0, 0, -1.0]])
    report = {"cameras": cams, "targets": [
        {"observations": [{"camera": 0}, {"camera": 1}]},     # seen from above, normal up: kept
        {"observations": [{"camera": 0}, {"camera": 1}]},     # seen from above, normal down: turned
        {"observations": []}]}                                # not observed: left as it is
    out = facing_observers(report, X, n)
    assert out.tolist() == [[0, 0, 1.0], [0, 0, 1.0], [0, 0, -1.0]]
    assert n[1].tolist() == [0, 0, -1.0]                      # the input is not changed
    # a majority decides: cameras 0 (above, 2 units) and 2 (below, 0.5): the sum of heights
    report["targets"][0]["observations"] = [{"camera": 0}, {"camera": 2}]
    assert facing_observers(report, X, -n)[0].tolist() == [0, 0, 1.0]


def test_a_blob_grown_into_a_neighbour_is_merged_and_left_out_of_detection():
    ms = [{"status": "ok", "area": a, "area_expected": 20.0} for a in
          (20.0, 21.0, 19.0, 20.0, 29.0, 33.0, 35.0)]
    ms.append({"status": "crowded", "area": 80.0, "area_expected": 20.0})
    assert measure.flag_merged(ms) == 2          # median ratio 1.0: above 1.5 are merged
    assert [m["status"] for m in ms] == ["ok"] * 5 + ["merged", "merged", "crowded"]
    result = {"observations": {"planned": 8, "measured": 5,
                               "by_status": {"ok": 5, "merged": 2, "crowded": 1}},
              "normalised_error": {"mean": 3.0, "max": 1.0, "median": 2.4, "n": 5},
              "triangulation": {"rms_ratio": 1.0}, "variance_factor": {"value": 1.0}}
    assert measure.decide(result)["checks"]["detected"]["value"] == 1.0
