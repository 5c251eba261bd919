"""File > Import / Export of calibration.json (import also reads Kalibr, ROS and OpenCV YAML),
drag-and-drop onto the 3D viewport or the Outliner, and collection exporters."""

from __future__ import annotations

import os

import bpy
from bpy.props import BoolProperty, CollectionProperty, StringProperty
from bpy.types import OperatorFileListElement
from bpy_extras.io_utils import ExportHelper, ImportHelper, poll_file_object_drop

from .. import binding, preferences
from ..addon import batch, document
from ..addon.errors import CalibrationError
from . import polls


_FORMAT_NAMES = {"kalibr": "Kalibr camchain", "ros": "ROS camera_info", "opencv": "OpenCV stereo YAML"}


def _selected_paths(op) -> list[str]:
    folder = op.directory or os.path.dirname(op.filepath)
    names = [f.name for f in op.files if f.name]
    if names:
        return [os.path.join(folder, name) for name in names]
    return [op.filepath] if op.filepath else []


class CALIBRATION_OT_import_json(bpy.types.Operator, ImportHelper):
    """Import a Spectacular AI calibration.json (or a Kalibr camchain, ROS camera_info or OpenCV stereo YAML) \
as an IMU, its cameras and the output frame"""

    bl_idname = "import_scene.calibration_json"
    bl_label = "Import Camera-IMU Calibration"
    bl_options = {"REGISTER", "UNDO", "PRESET"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json;*.yaml;*.yml", options={"HIDDEN"})
    files: CollectionProperty(type=OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"})
    directory: StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE"})
    at_cursor: BoolProperty(
        name="Place at 3D Cursor",
        description="Put the IMU (the rig's root) at the 3D cursor; otherwise at the world origin",
        default=True,
    )

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.object_mode(context))

    def invoke(self, context, event):
        if self.files and self.directory:  # dropped on the viewport or the Outliner: no file browser
            return self.execute(context)
        return ImportHelper.invoke(self, context, event)

    def execute(self, context):
        paths = _selected_paths(self)
        if not paths:
            self.report({"ERROR"}, "No file given")
            return {"CANCELLED"}
        # parse everything first: a bad file leaves the scene as it was
        calibrations = []
        for path in paths:
            try:
                calibrations.append((path, *batch.load_any(path)))
            except CalibrationError as err:
                self.report({"ERROR"}, f"{err} (nothing imported)")
                return {"CANCELLED"}
        prefs = preferences.get(context)
        if prefs is not None and not self.properties.is_property_set("at_cursor"):
            self.at_cursor = prefs.import_at_cursor  # the user's default, unless the caller chose
        location = context.scene.cursor.location.copy() if self.at_cursor else None
        built = []
        for path, calibration, _format in calibrations:
            name = os.path.splitext(os.path.basename(path))[0]
            built.append(binding.build_rig(context, calibration, name, os.path.abspath(path), location))
        for obj in context.selected_objects:
            obj.select_set(False)
        for imu in built:
            imu.select_set(True)
        context.view_layer.objects.active = built[-1]
        cameras = sum(len(c.cameras) for _, c, _ in calibrations)
        what = os.path.basename(paths[0]) if len(paths) == 1 else f"{len(paths)} files"
        if len(paths) == 1 and calibrations[0][2] != "json":
            what += f" ({_FORMAT_NAMES.get(calibrations[0][2], calibrations[0][2])})"
        self.report({"INFO"}, f"Imported {what}: {cameras} camera(s)")
        return {"FINISHED"}


class CALIBRATION_OT_export_json(bpy.types.Operator, ExportHelper):
    """Export the calibration rig of the active object (or the only rig, or a collection's) as calibration.json"""

    bl_idname = "export_scene.calibration_json"
    bl_label = "Export Camera-IMU Calibration"
    bl_options = {"REGISTER", "PRESET"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})
    rig: StringProperty(
        name="Rig",
        description="Name of an object of the rig to export (default: the active object's rig, or the only rig)",
        default="",
    )
    collection: StringProperty(
        name="Source Collection",
        description="Export the rig in this collection (Blender's collection exporters set it); the Rig option, when given, wins",
        default="",
        options={"HIDDEN", "SKIP_SAVE"},
    )

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig(context))

    def invoke(self, context, event):
        try:
            imu = binding.find_rig(context.scene, context.active_object, self.rig, self.collection)
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        if not self.filepath and imu.calibration.source_path:
            stem = os.path.splitext(os.path.basename(imu.calibration.source_path))[0]
            folder = os.path.dirname(bpy.data.filepath) or os.path.dirname(imu.calibration.source_path)
            self.filepath = os.path.join(folder, stem + "_edited.json")
        return ExportHelper.invoke(self, context, event)

    def execute(self, context):
        try:
            context.view_layer.update()
            imu = binding.find_rig(context.scene, context.active_object, self.rig, self.collection)
            calibration = binding.read_rig(imu, context.scene)
            document.dump(calibration, bpy.path.abspath(self.filepath))
        except CalibrationError as err:
            self.report({"ERROR"}, f"{err} ({os.path.basename(self.filepath)} not written)")
            return {"CANCELLED"}
        except OSError as err:
            self.report({"ERROR"}, f"{self.filepath}: cannot write: {err.strerror}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"Exported {len(calibration.cameras)} camera(s) to {os.path.basename(self.filepath)}")
        return {"FINISHED"}


class CALIBRATION_FH_json(bpy.types.FileHandler):
    bl_idname = "CALIBRATION_FH_json"
    bl_label = "Camera-IMU Calibration"
    bl_import_operator = "import_scene.calibration_json"
    bl_export_operator = "export_scene.calibration_json"
    bl_file_extensions = ".json;.yaml;.yml"

    @classmethod
    def poll_drop(cls, context):
        return poll_file_object_drop(context)  # the 3D viewport, or the Outliner's view layer


def _menu_import(self, context):
    self.layout.operator(CALIBRATION_OT_import_json.bl_idname, text="Camera-IMU Calibration (.json, .yaml)")


def _menu_export(self, context):
    self.layout.operator(CALIBRATION_OT_export_json.bl_idname, text="Camera-IMU Calibration (.json)")


classes = (CALIBRATION_OT_import_json, CALIBRATION_OT_export_json, CALIBRATION_FH_json)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_import.append(_menu_import)
    bpy.types.TOPBAR_MT_file_export.append(_menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(_menu_export)
    bpy.types.TOPBAR_MT_file_import.remove(_menu_import)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
