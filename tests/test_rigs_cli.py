"""The rigs from the command line (scripts/plan_cameras.py): a turntable plan writes its shot
list and sheet and prints the table, the shot list is read back by --cameras-from to evaluate
what was shot, and bad rig input ends with one line, exit status 2 and no output file."""
import csv
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "plan_cameras.py")
FAST = ["--grid-step", "30", "--max-targets", "60", "--min-targets", "60", "--no-exact"]


def run(*args):
    return subprocess.run([sys.executable, SCRIPT, *FAST, *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=300)


def test_turntable_shot_list_sheet_and_evaluation(tmp_path):
    out, shots, sheet = tmp_path / "plan.json", tmp_path / "shots.csv", tmp_path / "sheet.png"
    r = run("--rig", "turntable", "--rings", "2", "--stops", "4", "--out", str(out),
            "--shot-list", str(shots), "--shot-sheet", str(sheet))
    assert r.returncode == 0, r.stderr
    report = json.loads(out.read_text())
    lines = [ln for ln in shots.read_text().splitlines() if not ln.startswith("#")]
    rows = list(csv.DictReader(lines))
    assert [row["name"] for row in rows] == [s["name"] for s in report["shots"]]
    assert "shot list (8 shots):" in r.stdout and "R2_S04" in r.stdout
    assert sheet.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # what was really shot: the last stop missed
    kept = tmp_path / "shot.csv"
    kept.write_text("\n".join(shots.read_text().splitlines()[:-1]) + "\n")
    again = tmp_path / "again.json"
    r = run("--rig", "turntable", "--rings", "2", "--stops", "4", "--method", "none",
            "--cameras-from", str(kept), "--out", str(again))
    assert r.returncode == 0, r.stderr
    got = json.loads(again.read_text())
    assert [c["name"] for c in got["cameras"]] == [s["name"] for s in report["shots"][:-1]]
    assert got["summary"]["n_reconstructable"] <= report["summary"]["n_reconstructable"]


@pytest.mark.parametrize("args, words", [
    (["--rig", "candidates"], "needs the user's poses"),
    (["--rig", "turntable", "--rings", "5", "--cameras", "6"], "more rings (5)"),
    (["--rig", "candidates", "--candidates", "INSIDE"], "is inside the object"),
])
def test_bad_rig_input_one_line_no_output(tmp_path, args, words):
    if "INSIDE" in args:
        path = tmp_path / "poses.json"
        path.write_text(json.dumps([{"name": "in the wall", "location": [0.4, 0.0, 0.2]},
                                    {"name": "outside", "location": [3.0, 1.0, 2.0]},
                                    {"name": "above", "location": [0.0, 0.5, 3.5]}]))
        args = [str(path) if a == "INSIDE" else a for a in args]
    out = tmp_path / "plan.json"
    r = run(*args, "--out", str(out), "--shot-list", str(tmp_path / "s.csv"))
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("plan_cameras: error:") and words in err[0], err
    assert sorted(os.listdir(tmp_path)) == sorted(
        ["poses.json"] if any(a.endswith("poses.json") for a in args) else [])
