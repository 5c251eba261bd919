"""Sidebar > Calibration > Report: write the review page of the rig."""

from __future__ import annotations

import bpy

from .rig_sub_panel import RigSubPanel


class CALIBRATION_PT_report(RigSubPanel, bpy.types.Panel):
    bl_idname = "CALIBRATION_PT_report"
    bl_label = "Report"

    def draw(self, context):
        layout = self.layout
        layout.label(text="One HTML page: field of view, distortion, rig, changes")
        row = layout.row(align=True)
        row.operator("calibration.write_report", icon="FILE_TEXT").indoor = False
        row.operator("calibration.write_report", text="Indoor", icon="FILE_TEXT").indoor = True


classes = (CALIBRATION_PT_report,)

register, unregister = bpy.utils.register_classes_factory(classes)
