"""Blender extension entry point: re-exports the add-on's register/unregister.

Blender imports this file as a package (``bl_ext.<repo>.parisian_camera_planner``). pytest, which
sees the repository as a package because of this file, may import it on its own when the
checkout's folder name is not a valid module name (``tmp.x1y2``); there is nothing to export then.
"""

if __package__:
    from .parisian_addon import register, unregister

    __all__ = ["register", "unregister"]
