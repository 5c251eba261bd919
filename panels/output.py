"""View3D > Sidebar > Calibration > Output Frame: the presets of ``calibration.output_preset``."""

from __future__ import annotations

import bpy

from ..blender import binding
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
        layout.label(text="FRD from gravity:")
        row = layout.row(align=True)
        row.operator("calibration.output_frd_scene", text="From the Scene", icon="ORIENTATION_GLOBAL")
        row.operator("calibration.output_frd_recording", text="From a Recording", icon="FILE_FOLDER")
        angles = binding.output_frame_angles(context.scene, binding.imu_of(context.active_object, context.scene))
        if angles is not None:
            box = layout.box()
            box.label(text=angles["method"] or "Output frame")
            box.label(text=f"Forward: {angles['forward_to_camera_z_deg']:.3f}\u00b0 from cam{angles['camera']} Z")
            box.label(text=f"Down: {angles['down_to_camera_y_deg']:.3f}\u00b0 from cam{angles['camera']} Y")


classes = (CALIBRATION_PT_output,)

register, unregister = bpy.utils.register_classes_factory(classes)
