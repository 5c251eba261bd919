"""Operators that work on an imported rig."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, StringProperty

from ..blender import binding, stereo_overlap as overlap_mesh
from ..addon.errors import CalibrationError
from . import polls


class CALIBRATION_OT_look_through(bpy.types.Operator):
    """Look through this camera: make it the scene camera with its calibrated resolution and pixel aspect"""

    bl_idname = "calibration.look_through"
    bl_label = "Look Through"
    bl_options = {"REGISTER", "UNDO"}

    camera: StringProperty(name="Camera", description="Camera object (default: the active object)", default="")

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.camera(context))

    def execute(self, context):
        obj = bpy.data.objects.get(self.camera) if self.camera else context.active_object
        if obj is None or obj.type != "CAMERA":
            self.report({"ERROR"}, f"{repr(self.camera) if self.camera else 'the active object'} is not a camera")
            return {"CANCELLED"}
        binding.look_through(context.scene, obj)
        for area in context.screen.areas if context.screen else ():
            if area.type == "VIEW_3D":
                area.spaces.active.region_3d.view_perspective = "CAMERA"
        render = context.scene.render
        self.report({"INFO"}, f"Looking through {obj.name} ({render.resolution_x}x{render.resolution_y})")
        return {"FINISHED"}


class CALIBRATION_OT_reset_camera(bpy.types.Operator):
    """Set the Blender camera's lens, sensor and shift back to what the calibration says"""

    bl_idname = "calibration.reset_camera"
    bl_label = "Reset Blender Camera"
    bl_options = {"REGISTER", "UNDO"}

    camera: StringProperty(name="Camera", description="Camera object (default: the active object)", default="")

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig_camera(context))

    def execute(self, context):
        obj, why_not = polls.chosen_rig_camera(context, self.camera)
        if obj is None:
            self.report({"ERROR"}, why_not)
            return {"CANCELLED"}
        binding.apply_intrinsics(obj, scene=context.scene if context.scene.camera == obj else None)
        self.report({"INFO"}, f"{obj.name}: Blender camera set from its calibration")
        return {"FINISHED"}


class CALIBRATION_OT_make_rig(bpy.types.Operator):
    """Make a calibration rig of objects placed by hand: the active empty is the IMU, the selected cameras \
become cam0, cam1, ... (by name) with their as-designed extrinsics and the pinhole their lens gives"""

    bl_idname = "calibration.make_rig"
    bl_label = "Make Rig from Selection"
    bl_options = {"REGISTER", "UNDO"}

    output: StringProperty(name="Output Frame", description="An empty to use as the output frame (optional)", default="")

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.new_rig(context))

    def execute(self, context):
        imu = context.active_object
        cameras = sorted((o for o in context.selected_objects if o.type == "CAMERA"), key=lambda o: o.name)
        output = bpy.data.objects.get(self.output) if self.output else None
        try:
            binding.make_rig(context, imu, cameras, output)
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Rig {imu.name}: {', '.join(o.name for o in cameras)}")
        return {"FINISHED"}


class CALIBRATION_OT_add_output(bpy.types.Operator):
    """Add an output frame (imuToOutput) to the active rig, at the IMU: move it where the output should be"""

    bl_idname = "calibration.add_output"
    bl_label = "Add Output Frame"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.imu_without_output(context))

    def execute(self, context):
        imu = context.active_object
        try:
            output = binding.add_output_frame(context, imu)
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Added {output.name} to rig {imu.name}")
        return {"FINISHED"}


class CALIBRATION_OT_stereo_lock(bpy.types.Operator):
    """Lock or unlock the stereo pair of the active object's rig: locked, moving cam0 or cam1 carries the other, keeping T_0->1"""

    bl_idname = "calibration.stereo_lock"
    bl_label = "Lock Stereo Pair"
    bl_options = {"REGISTER", "UNDO"}

    lock: BoolProperty(name="Lock", description="Lock (keep T_0->1 as the pair is now) or unlock (each camera moves alone)",
                       default=True)
    rig: StringProperty(name="Rig", description="An object of the rig (default: the active object's rig, or the only rig)",
                        default="")

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig(context))

    def execute(self, context):
        try:
            imu = binding.find_rig(context.scene, context.active_object, self.rig)
            binding.set_stereo_lock(context.scene, imu, self.lock)
            overlap_mesh.sync_overlap(context.scene, imu)  # now, not at the next update
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Rig {imu.name}: stereo pair {'locked' if self.lock else 'unlocked'}")
        return {"FINISHED"}


classes = (CALIBRATION_OT_look_through, CALIBRATION_OT_reset_camera, CALIBRATION_OT_make_rig, CALIBRATION_OT_add_output,
           CALIBRATION_OT_stereo_lock)

register, unregister = bpy.utils.register_classes_factory(classes)
