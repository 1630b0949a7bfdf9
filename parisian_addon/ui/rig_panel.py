"""The capture rig's fields (a sub-panel of Viewing Sphere and Camera) and the shooting buttons
(a sub-panel of Render and Export): docs/design.md, section Rigs."""
from __future__ import annotations

import bpy

from . import props as uprops
from .panel import _Panel


class PARISIAN_PT_rig(_Panel, bpy.types.Panel):
    bl_idname = "PARISIAN_PT_rig"
    bl_label = "Capture Rig"
    bl_parent_id = "PARISIAN_PT_sphere"
    bl_order = 0

    def draw(self, context):
        layout = self.layout
        props = uprops.get(context.scene)
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(props, "rig")
        col = layout.column()
        if props.rig == "turntable":
            col.prop(props, "ring_elevations")
            sub = col.column()
            sub.active = not props.ring_elevations.strip()
            sub.prop(props, "rings")
            col.prop(props, "stops")
            if props.stops == 0:
                col.label(text="Stops: Cameras shared among the rings")
        elif props.rig == "candidates":
            col.prop(props, "candidates_collection")
            col.label(text="Cameras keep their pose; empties look at the centre")
        else:
            col.prop(props, "use_band")
            sub = col.column(align=True)
            sub.active = props.use_band
            sub.prop(props, "radius_min", text="Distance Min")
            sub.prop(props, "radius_max", text="Max")
            sub.prop(props, "shells")


class PARISIAN_PT_shooting(_Panel, bpy.types.Panel):
    bl_idname = "PARISIAN_PT_shooting"
    bl_label = "Shooting"
    bl_parent_id = "PARISIAN_PT_export"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        col = self.layout.column(align=True)
        col.operator("parisian.shooting_camera", icon='CAMERA_DATA')
        col.operator("parisian.remove_shooting", icon='LOOP_BACK')
        self.layout.operator("parisian.write_shot_list", icon='TEXT')


CLASSES = (PARISIAN_PT_rig, PARISIAN_PT_shooting)
