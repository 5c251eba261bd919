"""View3D > Sidebar > Calibration > Output Frame: the presets of ``calibration.output_preset``."""

from __future__ import annotations

import bpy

from .rig_sub_panel import RigSubPanel


class CALIBRATION_PT_output(RigSubPanel, bpy.types.Panel):
    bl_idname = "CALIBRATION_PT_output"
    bl_label = "Output Frame"

    def draw(self, context):
        layout = self.layout
        layout.label(text="Set imuToOutput from:")
        grid = layout.grid_flow(columns=2, align=True)
        for preset, text in (("FRD", "FRD (PX4)"), ("FLU", "FLU (ROS)"), ("CAMERA", "Camera"), ("IMU", "IMU")):
            grid.operator("calibration.output_preset", text=text).preset = preset
        layout.label(text="Offsets: in the Adjust Last Operation panel", icon="INFO")


classes = (CALIBRATION_PT_output,)

register, unregister = bpy.utils.register_classes_factory(classes)
