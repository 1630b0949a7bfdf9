"""Blender extension entry point: re-exports the add-on's register/unregister."""

from .parisian_addon import register, unregister

__all__ = ["register", "unregister"]
