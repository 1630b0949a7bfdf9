"""The thin Blender layer: mesh access, BVH ray casting, scene building, file loading."""
