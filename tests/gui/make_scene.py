"""Save the GUI test's scene with the Blender that will open it (4.3 cannot read 5.0 files).

    blender -b --factory-startup --python tests/gui/make_scene.py -- SRC_DIR OUT.blend

The factory scene's cube is replaced by the built-in test object (``core.default_object``, with
its six painted regions); the factory camera stays as the user's own scene camera, and a user
collection with an empty is added, so the test can check that planning leaves them alone. The
3D viewport is framed on the object and its sidebar is open.
"""
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
src, out = argv[0], argv[1]
sys.path.insert(0, src)
from parisian_addon.core import default_object  # noqa: E402  (numpy only)

scene = bpy.context.scene
for ob in list(scene.objects):
    if ob.type == 'MESH':
        bpy.data.objects.remove(ob)
verts, faces, regions = default_object.build()
me = bpy.data.meshes.new(default_object.NAME)
me.from_pydata(verts.tolist(), [], faces.tolist())
attr = me.attributes.new("parisian_region", 'INT', 'FACE')
attr.data.foreach_set("value", [int(r) for r in regions])
me.update()
obj = bpy.data.objects.new(default_object.NAME, me)
scene.collection.objects.link(obj)
for ob in scene.objects:
    ob.select_set(False)
bpy.context.view_layer.objects.active = None  # the GUI test selects it with a click

user = bpy.data.collections.new("User stuff")
scene.collection.children.link(user)
empty = bpy.data.objects.new("UserEmpty", None)
user.objects.link(empty)
cam = scene.camera
cam.name = "UserCamera"

for screen in bpy.data.screens:
    for area in screen.areas:
        if area.type == 'VIEW_3D':
            space = area.spaces.active
            space.show_region_ui = True
            r3d = space.region_3d
            r3d.view_location = (0.0, 0.0, 0.25)
            r3d.view_distance = 3.2
bpy.ops.wm.save_as_mainfile(filepath=out)
print("saved", out, bpy.app.version_string)
