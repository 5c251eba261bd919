"""The output frame presets: where the SDK's output poses are expressed (``imuToOutput``)."""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty

from ..blender import binding
from ..addon.geometry import output_frame
from ..addon.errors import CalibrationError
from . import polls

_PRESET_ITEMS = (
    ("FRD", "FRD (PX4)", "Forward-right-down body frame of a front-facing camera (the manual's PX4 example): "
     "out X = camera Z + forward, out Y = camera X + lateral, out Z = camera Y + height"),
    ("FLU", "FLU (ROS)", "Forward-left-up body frame: the FRD frame turned 180 degrees about its X axis"),
    ("CAMERA", "Camera", "The camera's own OpenCV frame (X right, Y down, Z forward): imuToOutput = imuToCamera, "
     "what outputCameraPose: true gives; the offsets are not used"),
    ("IMU", "IMU", "The IMU's frame (imuToOutput = identity, the core SDK's default); the offsets are not used"),
)


class CALIBRATION_OT_output_preset(bpy.types.Operator):
    """Place the rig's output frame (imuToOutput) by a preset: FRD or FLU body frame from a camera and measured \
offsets, the camera's own frame, or the IMU's"""

    bl_idname = "calibration.output_preset"
    bl_label = "Output Frame Preset"
    bl_options = {"REGISTER", "UNDO"}

    preset: EnumProperty(name="Preset", items=_PRESET_ITEMS, default="FRD",
                         description="The frame the SDK's output poses are expressed in")
    camera: IntProperty(name="Camera", default=0, min=0,
                        description="The front-facing camera the frame is measured from (its index, cam0 = 0)")
    forward: FloatProperty(name="Forward (m)", default=0.0, precision=4, step=0.1,
                           description="FRD/FLU: from the camera to the reference point along the camera's optical "
                           "axis, in metres (the manual's d)")
    lateral: FloatProperty(name="Lateral (m)", default=0.0, precision=4, step=0.1,
                           description="FRD/FLU: to the right of the camera, in metres (the manual's lateral distance)")
    height: FloatProperty(name="Height (m)", default=0.0, precision=4, step=0.1,
                          description="FRD/FLU: below the camera (image down), in metres (the manual's h)")

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig(context))

    def execute(self, context):
        scene = context.scene
        try:
            imu = binding.find_rig(scene, context.active_object)
            imu_to_camera = None
            if self.preset != "IMU":
                cameras = {o.calibration.index: o for o in binding.rig_members(scene, imu)
                           if binding.role(o) == binding.ROLE_CAMERA}
                if self.camera not in cameras:
                    have = ", ".join(str(i) for i in sorted(cameras)) or "none"
                    raise CalibrationError(f"rig {imu.name!r} has no camera {self.camera} (cameras: {have})")
                imu_to_camera, _untouched = binding.current_imu_to_camera(imu, cameras[self.camera], scene)
            offsets = (output_frame.typed_value(v) for v in (self.forward, self.lateral, self.height))
            imu_to_output = output_frame.imu_to_output_preset(self.preset, imu_to_camera, *offsets)
            output = binding.set_output_frame(context, imu, imu_to_output)
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        where = "" if self.preset == "IMU" else f" of camera {self.camera}"
        self.report({"INFO"}, f"{output.name} of rig {imu.name}: {self.preset}{where}")
        return {"FINISHED"}


classes = (CALIBRATION_OT_output_preset,)

register, unregister = bpy.utils.register_classes_factory(classes)
