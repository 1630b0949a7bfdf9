"""Save the scan GUI test's scene with the Blender that opens it (4.3 cannot read 5.0 files).

    blender -b --factory-startup --python tests/gui/make_scan_scene.py -- SRC_DIR OUT.blend

The factory cube is replaced by the organic blob of ``tests/gui/organic.py`` at a real size
(about 0.25 m across, as an imported scan; no regions painted: the test tags them); the factory light and camera stay (the light is what even lighting must
switch off for the render). The 3D viewport is framed on the blob and its sidebar is open.
"""
import os
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
src, out = argv[0], argv[1]
sys.path.insert(0, os.path.join(src, "tests", "gui"))
import organic  # noqa: E402

scene = bpy.context.scene
for ob in list(scene.objects):
    if ob.type == 'MESH':
        bpy.data.objects.remove(ob)
obj = organic.make_blob(scale=organic.REAL_SCALE)
for ob in scene.objects:
    ob.select_set(False)
obj.select_set(True)
bpy.context.view_layer.objects.active = obj
for screen in bpy.data.screens:
    for area in screen.areas:
        if area.type == 'VIEW_3D':
            space = area.spaces.active
            space.show_region_ui = True
            space.region_3d.view_location = (0.0, 0.0, 0.0)
            space.region_3d.view_distance = 4.0 * organic.REAL_SCALE
bpy.ops.wm.save_as_mainfile(filepath=out)
print("saved", out, bpy.app.version_string)
