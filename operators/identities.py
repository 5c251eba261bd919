"""The manual's extrinsic identities on a rig: a per-device calibration on top of as-designed
IMU extrinsics, one camera re-posed from another by the rig's camera-to-camera extrinsic, the
stereo extrinsic copied as JSON, and the IMU-to-camera accuracy check against a reference."""

from __future__ import annotations

import json
import os

import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..blender import binding
from ..addon import batch
from ..addon.geometry import extrinsics
from ..addon.lenses import intrinsics
from ..addon.errors import CalibrationError
from . import polls

_FILTER = "*.json;*.yaml;*.yml"


def _rig(context):
    return binding.find_rig(context.scene, context.active_object)


def _rig_and_file(context, filepath: str, of_rig, check=None):
    """The active rig, ``of_rig(scene, imu)`` (one entry per camera) and the calibration at
    ``filepath``, which must have as many cameras (matched by index); ``check(calibration)``
    runs before that count. CalibrationError naming the file otherwise."""
    context.view_layer.update()
    imu = _rig(context)
    per_camera = of_rig(context.scene, imu)
    calibration, _fmt = batch.load_any(bpy.path.abspath(filepath))
    if check is not None:
        check(calibration)
    if len(calibration.cameras) != len(per_camera):
        raise CalibrationError(f"has {len(calibration.cameras)} camera(s), rig {imu.name!r} has {len(per_camera)}: "
                               "cameras are matched by index", "cameras", os.path.basename(filepath))
    return imu, per_camera, calibration


class CALIBRATION_OT_apply_device_calibration(bpy.types.Operator, ImportHelper):
    """Apply a per-device calibration to the rig: every camera's intrinsics and the camera-to-camera \
extrinsics from the file, the reference camera's imuToCamera as designed in the scene (T_IMU->k = T_ref->k . T_IMU->ref)"""

    bl_idname = "calibration.apply_device_calibration"
    bl_label = "Apply Device Calibration"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".json"
    filter_glob: StringProperty(default=_FILTER, options={"HIDDEN"}, description="The files the file browser lists")
    reference: IntProperty(
        name="Reference Camera",
        description="The camera whose imuToCamera stays as designed (its pose in the scene); the others follow it "
        "by the device file's camera-to-camera extrinsics",
        default=0, min=0,
    )

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig(context))

    def execute(self, context):
        name = os.path.basename(self.filepath)
        try:
            imu, cameras, device = _rig_and_file(context, self.filepath, binding.rig_cameras,
                                                 intrinsics.check_blender_rig)
            if not 0 <= self.reference < len(cameras):
                raise CalibrationError(f"rig {imu.name!r} has no camera {self.reference} to use as the reference")
            reference = cameras[self.reference]
            designed, _untouched = binding.current_imu_to_camera(imu, reference, context.scene)
            matrices = extrinsics.imu_to_cameras_from_device(
                designed, [c.imu_to_camera_matrix for c in device.cameras], self.reference)
            entries = {obj: camera.with_changes(imu_to_camera=matrix)
                       for obj, camera, matrix in zip(cameras, device.cameras, matrices)}
        except CalibrationError as err:
            self.report({"ERROR"}, f"{err} (nothing changed)")
            return {"CANCELLED"}
        binding.set_camera_entries(context, imu, entries, unmoved=[reference])
        self.report({"INFO"}, f"{name} applied to rig {imu.name}: intrinsics of {len(cameras)} camera(s), "
                              f"T_{self.reference}->k on {reference.name} as designed")
        return {"FINISHED"}


_WHICH = (
    ("T_0_TO_1", "T_0->1", "The stereo extrinsic: cam0's frame to cam1's (imuToCamera_1 . imuToCamera_0^-1)"),
    ("T_1_TO_0", "T_1->0", "cam1's frame to cam0's (T_0->1^-1)"),
)


class CALIBRATION_OT_copy_transform(bpy.types.Operator):
    """Copy the camera-to-camera extrinsic of the rig's first two cameras (as they are now) as a 4x4 JSON matrix"""

    bl_idname = "calibration.copy_transform"
    bl_label = "Copy Transform"
    bl_options = {"REGISTER", "UNDO"}

    which: EnumProperty(name="Transform", items=_WHICH, default="T_0_TO_1", description="Which transform to copy")

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig(context))

    def execute(self, context):
        try:
            imu = _rig(context)
            imu_to_cameras = binding.current_imu_to_cameras(context.scene, imu)
            if len(imu_to_cameras) < 2:
                raise CalibrationError(f"rig {imu.name!r} has fewer than two cameras")
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        a, b = (0, 1) if self.which == "T_0_TO_1" else (1, 0)
        a_to_b = extrinsics.camera_to_camera(imu_to_cameras[a], imu_to_cameras[b])
        text = json.dumps(a_to_b.tolist())
        context.window_manager.clipboard = text
        self.report({"INFO"}, f"Copied T_{a}->{b} of rig {imu.name}: {text}")  # headless Blender has no clipboard
        return {"FINISHED"}


class CALIBRATION_OT_camera_from_pair(bpy.types.Operator):
    """Re-pose the target camera from the source camera's current pose and the rig's stored \
camera-to-camera extrinsic (T_IMU->target = T_source->target . T_IMU->source)"""

    bl_idname = "calibration.camera_from_pair"
    bl_label = "Camera from Pair"
    bl_options = {"REGISTER", "UNDO"}

    source: IntProperty(name="Source", description="Index of the camera whose current pose is kept", default=0, min=0)
    target: IntProperty(name="Target", description="Index of the camera to re-pose", default=1, min=0)

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig(context))

    def execute(self, context):
        try:
            context.view_layer.update()
            imu = _rig(context)
            cameras = binding.rig_cameras(context.scene, imu)
            for index in (self.source, self.target):
                if not 0 <= index < len(cameras):
                    raise CalibrationError(f"rig {imu.name!r} has no camera {index}")
            if self.source == self.target:
                raise CalibrationError("source and target are the same camera")
            source, target = cameras[self.source], cameras[self.target]
            source_entry, target_entry = binding.camera_entry(source), binding.camera_entry(target)
            # the stored pair (as imported or applied): the accurate stereo extrinsic
            source_to_target = extrinsics.camera_to_camera(source_entry.imu_to_camera_matrix, target_entry.imu_to_camera_matrix)
            imu_to_source, _untouched = binding.current_imu_to_camera(imu, source, context.scene)
            imu_to_target = extrinsics.imu_to_camera_via(source_to_target, imu_to_source)
            entries = {source: source_entry.with_changes(imu_to_camera=imu_to_source),
                       target: target_entry.with_changes(imu_to_camera=imu_to_target)}
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        # the source's entry becomes its current pose, so that the stored pair stays the same
        binding.set_camera_entries(context, imu, entries, unmoved=[source])
        self.report({"INFO"}, f"{target.name} re-posed from {source.name} by T_{self.source}->{self.target}")
        return {"FINISHED"}


class CALIBRATION_OT_check_tolerance(bpy.types.Operator, ImportHelper):
    """Compare the rig's IMU-to-camera extrinsics with a reference calibration against the manual's limits \
(1 degree, or 3 indoors; 5 % or 3 mm, whichever is greater)"""

    bl_idname = "calibration.check_tolerance"
    bl_label = "Check Tolerance"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".json"
    filter_glob: StringProperty(default=_FILTER, options={"HIDDEN"}, description="The files the file browser lists")
    indoor: BoolProperty(name="Indoor", description="Indoor use: allow 3 degrees of rotation error instead of 1",
                         default=False)

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig(context))

    def execute(self, context):
        name = os.path.basename(self.filepath)
        try:
            imu, imu_to_cameras, reference = _rig_and_file(context, self.filepath, binding.current_imu_to_cameras)
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        cameras = extrinsics.tolerance_report(imu_to_cameras, [c.imu_to_camera_matrix for c in reference.cameras], self.indoor)
        binding.store_tolerance(context.scene, imu, {"reference": name, "indoor": self.indoor, "cameras": cameras})
        ok = all(c["ok"] for c in cameras)
        text = "; ".join(f"cam{c['camera']}: {c['rotationDeg']:.3f} deg, {c['translationMm']:.2f} mm "
                         f"{'ok' if c['ok'] else 'OUT OF TOLERANCE'}" for c in cameras)
        self.report({"INFO"} if ok else {"WARNING"}, f"Against {name}{' (indoor)' if self.indoor else ''}: {text}")
        return {"FINISHED"}


classes = (CALIBRATION_OT_apply_device_calibration, CALIBRATION_OT_copy_transform, CALIBRATION_OT_camera_from_pair,
           CALIBRATION_OT_check_tolerance)

register, unregister = bpy.utils.register_classes_factory(classes)
