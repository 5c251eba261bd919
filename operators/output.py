"""The output frame presets: where the SDK's output poses are expressed (``imuToOutput``)."""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, StringProperty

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
                imu_to_camera, _untouched = binding.current_imu_to_camera(imu, _camera_of(scene, imu, self.camera), scene)
            offsets = (output_frame.typed_value(v) for v in (self.forward, self.lateral, self.height))
            imu_to_output = output_frame.imu_to_output_preset(self.preset, imu_to_camera, *offsets)
            output = binding.set_output_frame(context, imu, imu_to_output)
            binding.store_frd_method(output, f"{self.preset} preset", self.camera if self.preset != "IMU" else 0)
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        where = "" if self.preset == "IMU" else f" of camera {self.camera}"
        self.report({"INFO"}, f"{output.name} of rig {imu.name}: {self.preset}{where}")
        return {"FINISHED"}


def _camera_of(scene, imu, index: int):
    cameras = {o.calibration.index: o for o in binding.rig_members(scene, imu) if binding.role(o) == binding.ROLE_CAMERA}
    if index not in cameras:
        have = ", ".join(str(i) for i in sorted(cameras)) or "none"
        raise CalibrationError(f"rig {imu.name!r} has no camera {index} (cameras: {have})")
    return cameras[index]


def _angles_text(imu_to_output, imu_to_camera, camera: int) -> str:
    angles = output_frame.frd_to_camera_axes(imu_to_output, imu_to_camera)
    return (f"forward {angles['forward_to_camera_z_deg']:.3f} deg from camera {camera}'s Z, down "
            f"{angles['down_to_camera_y_deg']:.3f} deg from its Y")


class CALIBRATION_OT_output_frd_scene(bpy.types.Operator):
    """Place the rig's output frame as FRD from the CAD scene: down the scene's -Z (gravity), forward from the \
origin toward the 3D cursor or an object (made level), the origin at an object (the centre of gravity) or the IMU"""

    bl_idname = "calibration.output_frd_scene"
    bl_label = "FRD from the Scene"
    bl_options = {"REGISTER", "UNDO"}

    toward: EnumProperty(name="Forward Toward", default="CURSOR",
                         items=(("CURSOR", "3D Cursor", "Forward points from the origin toward the 3D cursor"),
                                ("OBJECT", "Object", "Forward points from the origin toward an object's origin")),
                         description="What forward points at (made level: only its heading counts)")
    toward_object: StringProperty(name="Forward Object", default="",
                                  description="With Forward Toward = Object: the object forward points at (its name)")
    origin_object: StringProperty(name="Origin", default="",
                                  description="The object at the frame's origin (the centre of gravity), by name; "
                                  "empty: the IMU")
    camera: IntProperty(name="Camera", default=0, min=0,
                        description="The camera whose axes the frame's forward and down are compared with, in the report")

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig(context))

    def invoke(self, context, _event):
        return context.window_manager.invoke_props_dialog(self, width=360)

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "toward")
        if self.toward == "OBJECT":
            layout.prop_search(self, "toward_object", context.scene, "objects")
        layout.prop_search(self, "origin_object", context.scene, "objects")
        layout.prop(self, "camera")

    def _point(self, scene, name: str, what: str):
        obj = scene.objects.get(name)
        if obj is None:
            raise CalibrationError(f"no object {name!r} in scene {scene.name!r}", what)
        return obj.matrix_world.translation

    def execute(self, context):
        scene = context.scene
        try:
            imu = binding.find_rig(scene, context.active_object)
            camera = _camera_of(scene, imu, self.camera)
            if self.toward == "CURSOR":
                toward = scene.cursor.location
            else:
                toward = self._point(scene, self.toward_object, "Forward Object")
            origin = self._point(scene, self.origin_object, "Origin") if self.origin_object else None
            imu_to_output = binding.scene_frd(scene, imu, toward, origin)
            output = binding.set_output_frame(context, imu, imu_to_output)
            binding.store_frd_method(output, "FRD from the scene", self.camera)
            imu_to_camera, _untouched = binding.current_imu_to_camera(imu, camera, scene)
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        toward_name = "the 3D cursor" if self.toward == "CURSOR" else self.toward_object
        self.report({"INFO"}, f"{output.name} of rig {imu.name}: FRD toward {toward_name}, origin at "
                    f"{self.origin_object or 'the IMU'}; {_angles_text(imu_to_output, imu_to_camera, self.camera)}")
        return {"FINISHED"}


class CALIBRATION_OT_output_frd_recording(bpy.types.Operator):
    """Place the rig's output frame as FRD from a recording, as sai-cli calibrate-frd makes it: down from the mean \
accelerometer while the device is at rest at the start, forward from a pixel's ray (made level), origin at the IMU"""

    bl_idname = "calibration.output_frd_recording"
    bl_label = "FRD from a Recording"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(name="Recording", default="", subtype="DIR_PATH",
                              description="The recording's folder (data.jsonl and calibration.json, the SDK's layout)")
    filter_folder: bpy.props.BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"},
                                          description="The file browser lists folders")
    camera: IntProperty(name="Camera", default=0, min=0, description="The camera whose pixel looks forward")
    pixel: FloatVectorProperty(name="Pixel", size=2, default=(0.0, 0.0), precision=2,
                               description="The pixel (x, y) of that camera that looks forward (pixel centres at "
                               "whole numbers, 0, 0 the top left one)")
    rest: FloatProperty(name="Rest (s)", default=1.0, min=0.01, soft_max=10.0,
                        description="The device is at rest for the first seconds of the IMU data; refused when the "
                        "gyroscope or accelerometer says it moved")

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig(context))

    def invoke(self, context, _event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        from ..addon import batch

        scene = context.scene
        try:
            imu = binding.find_rig(scene, context.active_object)
            if not self.directory:
                raise CalibrationError("give the recording's folder", "Recording")
            pixel = tuple(output_frame.typed_value(v) for v in self.pixel)
            result = batch.gravity_frd(bpy.path.abspath(self.directory), self.camera, pixel,
                                       output_frame.typed_value(self.rest))
            output = binding.set_output_frame(context, imu, result.imu_to_output)
            binding.store_frd_method(output, "FRD from a recording", self.camera)
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        imu_to_camera = result.calibration.cameras[self.camera].imu_to_camera_matrix
        self.report({"INFO"}, f"{output.name} of rig {imu.name}: FRD from gravity ({result.rest.seconds:.2f} s at "
                    f"rest) and camera {self.camera}'s pixel; {_angles_text(result.imu_to_output, imu_to_camera, self.camera)}")
        return {"FINISHED"}


classes = (CALIBRATION_OT_output_preset, CALIBRATION_OT_output_frd_scene, CALIBRATION_OT_output_frd_recording)

register, unregister = bpy.utils.register_classes_factory(classes)
