"""The numpy core imports and plans without Blender: a fresh interpreter in which ``bpy`` and
``mathutils`` cannot be imported runs the whole pipeline on the built-in object with the numpy
brute-force ray caster."""
import json
import subprocess
import sys
from pathlib import Path

from parisian_addon.core.settings import PlanSettings

REPO = Path(__file__).resolve().parent.parent

SCRIPT = r"""
import importlib, json, pkgutil, sys
sys.modules["bpy"] = None          # "import bpy" now raises ImportError
sys.modules["mathutils"] = None
sys.path.insert(0, sys.argv[1])
import numpy as np
import parisian_addon.core as core
names = [m.name for m in pkgutil.iter_modules(core.__path__)]
for name in names:
    importlib.import_module(f"parisian_addon.core.{name}")
from parisian_addon.core import default_object, planner, visibility
from parisian_addon.core.settings import PlanSettings
verts, faces, regions = default_object.build(cell=0.125)
polygons = [list(map(int, f)) for f in faces]
P = verts[np.asarray(polygons)]
centroids = P.mean(axis=1)
cross = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]) + np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 0])
areas = 0.5 * np.linalg.norm(cross, axis=1)
normals = cross / np.linalg.norm(cross, axis=1, keepdims=True)
tris, tri_faces = visibility.triangulate(polygons)
mesh = planner.MeshData("box", verts, polygons, centroids, normals, areas, regions,
                        visibility.BruteForceRayCaster(verts, tris, tri_faces))
s = PlanSettings(population=10, generations=4, grid_step=20.0, seed=1)
problem, report = planner.plan(mesh, s)
print("RESULT" + json.dumps({"modules": names, "bpy_loaded": sys.modules.get("bpy") is not None,
                             "n_cameras": len(report["cameras"]), "n_targets": len(report["targets"]),
                             "coverage": report["summary"]["coverage"],
                             "generations": len(report["history"])}))
"""


def test_core_imports_and_plans_without_bpy():
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(REPO)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.split("RESULT", 1)[1])
    assert not out["bpy_loaded"]
    assert {"planner", "report", "settings", "engines", "fitness", "visibility"} <= set(out["modules"])
    assert out["n_cameras"] == 9 and out["generations"] == 4
    # 148 faces, fewer than min_targets: 500 points spread over the surface
    assert out["n_targets"] == PlanSettings().min_targets == 500
    assert 0.3 < out["coverage"] <= 1.0
