"""The jobs of the UI: a slice of work at a time from ``bpy.app.timers``, or all at once.

``base``: what the jobs share (``Job``, and ``StepsJob``: a job that advances a generator); one
module per job (``plan``, ``tag_regions``, ``validate``, ``render``); ``scheduler``: the active
job (one at a time), its timer, cancel, and the handlers and ``unregister`` that stop it. Under
``blender -b`` and in the ``bpy`` wheel timers never fire: ``run_to_end`` does the same work in
a loop.
"""
