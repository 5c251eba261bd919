"""Write the review report of the active object's rig: one self-contained HTML page."""

from __future__ import annotations

import os

import bpy
from bpy.props import BoolProperty, FloatProperty, StringProperty

from ..blender import binding
from ..addon.errors import CalibrationError
from . import polls

NOT_IN_RIG = "the active object is not part of a calibration rig: make an object of the rig active"


def _typed(value: float) -> float:
    """The number typed into a float property (Blender keeps it as float32: 0.05 reads back as
    0.0500000007), so the SDK report's limits are its own to the last digit."""
    return float(f"{value:.7g}")


class CALIBRATION_OT_write_report(bpy.types.Operator):
    """Write a review report of the active object's rig: one self-contained HTML page (field of view, distortion plots, the rig's picture, extrinsics, baseline, vergence, and the changes against a base calibration with a verdict)"""

    bl_idname = "calibration.write_report"
    bl_label = "Write Report"
    bl_options = {"REGISTER", "UNDO"}  # one undo step, though the scene is left as it was

    filepath: StringProperty(name="File", description="The page to write (.html)", default="", subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.html", options={"HIDDEN"}, description="The files the file browser lists")
    base: StringProperty(name="Base Calibration",
                         description="Check the changes against this calibration (as-designed, last month's); empty: none",
                         default="", subtype="FILE_PATH")
    indoor: BoolProperty(name="Indoor", description="The manual's indoor limit: 3 degrees instead of 1", default=False)
    # the SDK calibration report's checks, shown beside the manual's (its option names and defaults)
    sdk_camera_max_rel_position_change: FloatProperty(
        name="SDK: Pair Position Change", description="The SDK report's camera_max_rel_position_change: each pair's "
        "cam1ToCam0 translation change, a fraction of the base baseline", default=0.05, min=1e-6, soft_max=1.0)
    sdk_imu_max_rel_position_change: FloatProperty(
        name="SDK: Camera Position Change", description="The SDK report's imu_max_rel_position_change: each camera's "
        "position change in the IMU frame, a fraction of its base distance from the IMU", default=0.2, min=1e-6,
        soft_max=1.0)
    sdk_camera_max_angle_change_degrees: FloatProperty(
        name="SDK: Angle Change", description="The SDK report's camera_max_angle_change_degrees: each camera's and "
        "each pair's angle change, degrees", default=1.0, min=1e-6, soft_max=10.0)
    require_sdk_report: BoolProperty(
        name="Require SDK Report Checks", description="The SDK report's checks decide the verdict too (default: the "
        "manual's limits decide it, the SDK report's verdict is shown beside)", default=False)

    @classmethod
    def poll(cls, context):
        reason = polls.rig(context) or polls.not_rendering(context)
        if not reason and binding.imu_of(context.active_object, context.scene) is None:
            reason = NOT_IN_RIG
        return polls.answer(cls, reason)

    def invoke(self, context, _event):
        if not self.filepath:
            imu = binding.imu_of(context.active_object, context.scene)
            self.filepath = f"{imu.users_collection[0].name if imu and imu.users_collection else 'calibration'}-report.html"
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        from ..blender import report as report_render
        from ..addon import batch
        from ..addon.calibration import files
        from ..addon.review.report import numbers as report, page as report_page

        scene = context.scene
        imu = binding.imu_of(context.active_object, scene)
        if imu is None:
            self.report({"ERROR"}, NOT_IN_RIG)
            return {"CANCELLED"}
        path = bpy.path.abspath(self.filepath)
        if not path:
            self.report({"ERROR"}, "give the file to write the report to")
            return {"CANCELLED"}
        try:
            calibration = binding.read_rig(imu, scene)
            base = None
            if self.base:
                base, _format = batch.load_any(bpy.path.abspath(self.base))
            picture = report_render.rig_picture(scene, imu, 640, 400)
            name = imu.users_collection[0].name if imu.users_collection else imu.name
            numbers, page = report_page.make(
                calibration, source=f"rig {name!r} in {os.path.basename(bpy.data.filepath) or 'an unsaved scene'}",
                command="Blender: Sidebar > Calibration > Report > Write Report (calibration.write_report)",
                blender=bpy.app.version_string, base=base,
                base_name=os.path.basename(self.base) if self.base else "",
                thresholds=report.Thresholds(
                    indoor=self.indoor, require_sdk_report=self.require_sdk_report,
                    sdk=report.SdkThresholds(
                        camera_max_rel_position_change=_typed(self.sdk_camera_max_rel_position_change),
                        imu_max_rel_position_change=_typed(self.sdk_imu_max_rel_position_change),
                        camera_max_angle_change_degrees=_typed(self.sdk_camera_max_angle_change_degrees))),
                rig_picture=picture, picture_made=report_page.RENDERED_WITH_WORKBENCH)
            files.write_text_atomic(path, page)
        except CalibrationError as err:
            self.report({"ERROR"}, f"no report: {err}")
            return {"CANCELLED"}
        except OSError as err:
            self.report({"ERROR"}, f"{path}: cannot write: {err.strerror or err}")
            return {"CANCELLED"}
        self.report({"WARNING"} if not numbers["passed"] else {"INFO"},
                    f"Report written to {path}: {report_page.verdict_text(numbers)}")
        return {"FINISHED"}


classes = (CALIBRATION_OT_write_report,)

register, unregister = bpy.utils.register_classes_factory(classes)
