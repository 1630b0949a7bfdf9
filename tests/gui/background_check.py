"""Under ``blender -b`` (real Blender 4.3, no GUI) the same operators run synchronously.

    blender -b scene.blend --python tests/gui/background_check.py -- EXTENSION.zip VERDICT.json

Installs the extension zip (BLENDER_USER_RESOURCES points at a scratch folder), plans for the
test object through ``bpy.ops`` and checks the collections exist when the operator returns.
"""
import json
import sys
import time
import traceback

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
zip_path, verdict_path = argv[0], argv[1]
checks = []


def check(name, ok, detail=""):
    checks.append({"name": name, "ok": bool(ok), "detail": str(detail)})


try:
    res = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                   enable_on_install=True)
    check("installed and enabled", res == {'FINISHED'} and hasattr(bpy.types.Scene, "parisian_planner"),
          res)
    scene = bpy.context.scene
    obj = scene.objects["ParisianTestObject"]
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    p = scene.parisian_planner
    p.population, p.generations = 10, 5
    t0 = time.perf_counter()
    res = bpy.ops.parisian.plan_cameras()
    dt = time.perf_counter() - t0
    parents = [c for c in bpy.data.collections if c.get("parisian_plan_for") == obj.name]
    cams = [o for c in parents for ch in c.children for o in ch.objects if o.type == 'CAMERA']
    check("plan ran to completion inside the operator", res == {'FINISHED'} and len(parents) == 1
          and len(cams) == 9, f"{res}, {len(parents)} parent collections, {len(cams)} cameras, "
          f"{dt:.2f} s")
    check("results entry", len(p.results) == 1 and p.results[0].generations_run == 5,
          [(r.object_name, r.generations_run) for r in p.results])
    check("user camera untouched", scene.camera is not None and scene.camera.name == "UserCamera",
          scene.camera)
except Exception:
    check("no exception", False, traceback.format_exc())
passed = all(c["ok"] for c in checks)
with open(verdict_path, "w") as f:
    json.dump({"passed": passed, "checks": checks, "blender": bpy.app.version_string}, f, indent=1)
print("BACKGROUND", "PASS" if passed else "FAIL")
sys.exit(0 if passed else 1)
