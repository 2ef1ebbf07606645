"""Sidebar panel (3D view > N panel > Metric Coarsen) and menu entries."""

import bpy

from .properties import OPTION_NAMES


class VIEW3D_PT_metric_coarsen(bpy.types.Panel):
    bl_label = "Metric Coarsen"
    bl_idname = "VIEW3D_PT_metric_coarsen"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Metric Coarsen"

    def draw(self, context):
        layout = self.layout
        s = context.scene.metric_coarsen
        col = layout.column()
        for name in OPTION_NAMES:
            col.prop(s, name)
        op = col.operator("mesh.metric_coarsen", icon="MOD_DECIM")
        for name in OPTION_NAMES:
            setattr(op, name, getattr(s, name))
        obj = context.active_object
        if obj is not None and obj.type == "MESH":
            layout.label(text=f"{len(obj.data.polygons)} faces")


def _menu(self, context):
    self.layout.operator("mesh.metric_coarsen", icon="MOD_DECIM")


_classes = (VIEW3D_PT_metric_coarsen,)


def register():
    for c in _classes:
        bpy.utils.register_class(c)
    bpy.types.VIEW3D_MT_object_cleanup.append(_menu)
    bpy.types.VIEW3D_MT_edit_mesh_clean.append(_menu)


def unregister():
    bpy.types.VIEW3D_MT_edit_mesh_clean.remove(_menu)
    bpy.types.VIEW3D_MT_object_cleanup.remove(_menu)
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
