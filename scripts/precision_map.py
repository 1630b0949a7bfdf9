"""Picture of a plan's precision on the mesh: the object coloured by target sigma, with the
planned cameras, rendered with Workbench from two sides.

    python scripts/precision_map.py [--seed 3] [--out docs/precision_map.png] [PLAN ARGS...]

Plans for the built-in object (or ``--mesh``) with ``scripts/plan_cameras.py``'s options, writes
the per-face sigma colours (``blender/attributes.py``) and renders them; the colour scale (log,
viridis: dark = precise, yellow = weakest) and its range in millimetres are in the title.
"""
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from mathutils import Matrix  # noqa: E402

from parisian_addon import cli  # noqa: E402
from parisian_addon.blender import attributes  # noqa: E402
from parisian_addon.blender import scene as bscene  # noqa: E402
from parisian_addon.core import camera as cam  # noqa: E402


def view(scene, obj, azimuth, elevation, path, size=(640, 480)):
    """Workbench render of the active colour attribute from a camera on a wide sphere."""
    lo, hi = np.array(obj.bound_box).min(0), np.array(obj.bound_box).max(0)
    M = np.array(obj.matrix_world)
    center = M[:3, :3] @ (0.5 * (lo + hi)) + M[:3, 3]
    data = bpy.data.cameras.new("precision_view")
    data.lens = 35.0
    data.clip_end = 1000.0
    ob = bpy.data.objects.new("precision_view", data)
    scene.collection.objects.link(ob)
    radius = 12.0 * float(np.linalg.norm(hi - lo))
    sphere = cam.ViewingSphere(tuple(center), radius, -90, 90)
    Mw, _ = sphere.cameras([azimuth], [elevation], cam.Intrinsics().K())
    ob.matrix_world = Matrix(Mw[0].tolist())
    data.lens = 35.0 * radius / (1.3 * float(np.linalg.norm(hi - lo)))
    scene.camera = ob
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.display.shading.light = 'STUDIO'
    scene.display.shading.color_type = 'VERTEX'
    scene.display.shading.show_object_outline = True
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    bpy.data.objects.remove(ob)
    bpy.data.cameras.remove(data)


def main():
    argv = sys.argv[1:]
    out = "docs/precision_map.png"
    if "--out" in argv:
        i = argv.index("--out")
        out = argv[i + 1]
        del argv[i:i + 2]
    if "--seed" not in argv:
        argv += ["--seed", "3"]
    report = cli.run(argv + ["--quiet"])
    scene = bpy.context.scene
    obj = scene.objects[report["object"]["name"]]
    bscene.build_result(scene, obj.name, report)
    attributes.write_sigma_colors(obj, report)
    lo_mm, hi_mm = obj["parisian_sigma_range_mm"]
    tmp = tempfile.mkdtemp()
    views = [os.path.join(tmp, f"view{i}.png") for i in range(2)]
    view(scene, obj, 300.0, 35.0, views[0])
    view(scene, obj, 120.0, 50.0, views[1])
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, path, title in zip(axes, views, ["azimuth 300, elevation 35", "azimuth 120, elevation 50"]):
        ax.imshow(plt.imread(path))
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    s = report["summary"]
    fig.suptitle(f"{obj.name}: target sigma on the mesh, {lo_mm:.4f} mm (dark) to {hi_mm:.4f} mm "
                 f"(yellow), log scale; {len(report['cameras'])} cameras, "
                 f"RMS {s['rms_sigma_total_mm']:.4f} mm", fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig.savefig(out, dpi=100)
    print(out)


if __name__ == "__main__":
    main()
