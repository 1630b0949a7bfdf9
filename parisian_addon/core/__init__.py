"""The numpy core of the planner: camera model, criterion, visibility, optimisers, report.

Nothing in this package imports ``bpy``; the Blender layer (``parisian_addon.blender``) supplies
mesh data and a ray caster.
"""
