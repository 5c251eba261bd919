"""File > Import / Export of calibration.json (import also reads Kalibr, ROS and OpenCV YAML),
drag-and-drop onto the 3D viewport or the Outliner, and collection exporters."""

from __future__ import annotations

import os

import bpy
from bpy.props import BoolProperty, CollectionProperty, StringProperty
from bpy.types import OperatorFileListElement
from bpy_extras.io_utils import ExportHelper, ImportHelper, poll_file_object_drop

from ..blender import binding, preferences
from ..addon import batch
from ..addon.calibration import json_text, files
from ..addon.lenses import intrinsics
from ..addon.geometry import output_frame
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
    filter_glob: StringProperty(default="*.json;*.yaml;*.yml", options={"HIDDEN"},
                                description="The files the file browser lists")
    files: CollectionProperty(type=OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"},
                              description="The files to import, in the directory (several files, or dropped ones)")
    directory: StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE"},
                              description="The folder of the files to import")
    at_cursor: BoolProperty(
        name="Place at 3D Cursor",
        description="Put the IMU (the rig's root) at the 3D cursor; otherwise at the world origin "
        "(a rig updated in place stays where it is)",
        default=True,
    )
    update_existing: BoolProperty(
        name="Update Existing Rig",
        description="When a collection named like the file already holds a rig, update its values and poses "
        "in place (it stays where it is, with its parenting to CAD parts); otherwise import a new rig",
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
        # parse everything and find the rigs to update first: a bad file leaves the scene as it was
        work = []
        # what a Kalibr, ROS or OpenCV file has that calibration.json cannot hold, and a calibration.json's
        # coefficients the SDK does not read (brown-conrady 4, 5 or 12: imported and exported as they are)
        dropped = []
        for path in paths:
            name = os.path.splitext(os.path.basename(path))[0]
            try:
                warnings = []
                calibration, found, text = batch.load_any_with_text(path, warnings=warnings)
                dropped += [f"{os.path.basename(path)}: {w}" for w in warnings]
                intrinsics.check_blender_rig(calibration)  # what a Blender rig cannot hold
                existing = binding.rig_to_update(context.scene, name) if self.update_existing else None
            except CalibrationError as err:
                self.report({"ERROR"}, f"{err if err.file else err.with_file(os.path.basename(path))} (nothing imported)")
                return {"CANCELLED"}
            work.append((path, name, calibration, found, existing, text))
        prefs = preferences.get(context)
        if prefs is not None and not self.properties.is_property_set("at_cursor"):
            self.at_cursor = prefs.import_at_cursor  # the user's default, unless the caller chose
        location = context.scene.cursor.location.copy() if self.at_cursor else None
        imus = []
        for path, name, calibration, _found, existing, text in work:
            if existing is not None:
                imus.append(binding.update_rig(context, existing, calibration, os.path.abspath(path), text))
            else:
                imus.append(binding.build_rig(context, calibration, name, os.path.abspath(path), location, text))
        for obj in context.selected_objects:
            obj.select_set(False)
        for imu in imus:
            imu.select_set(True)
        context.view_layer.objects.active = imus[-1]
        cameras = sum(len(calibration.cameras) for _, _, calibration, *_ in work)
        updated = sum(existing is not None for *_, existing, _text in work)
        if len(paths) == 1:
            what = os.path.basename(paths[0])
            if work[0][3] != "json":
                what += f" ({_FORMAT_NAMES.get(work[0][3], work[0][3])})"
            if updated:
                what += f", updating rig {imus[0].name!r} in place"
        else:
            what = f"{len(paths)} files" + (f" ({updated} rig(s) updated in place)" if updated else "")
        for warning in dropped:
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, f"Imported {what}: {cameras} camera(s)")
        return {"FINISHED"}


class CALIBRATION_OT_export_json(bpy.types.Operator, ExportHelper):
    """Export the calibration rig of the active object (or the only rig, or a collection's) as calibration.json"""

    bl_idname = "export_scene.calibration_json"
    bl_label = "Export Camera-IMU Calibration"
    bl_options = {"REGISTER", "PRESET"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"}, description="The files the file browser lists")
    rig: StringProperty(
        name="Rig",
        description="Name of an object of the rig to export (default: the active object's rig, or the only rig)",
        default="",
    )
    keep_text: BoolProperty(
        name="Keep Unchanged Text",
        description="Write every value that did not change as the imported calibration.json spelled it, with its "
        "spacing, so that a file kept in git shows a diff only where something changed (off: this add-on's own layout)",
        default=True,
    )
    collection: StringProperty(
        name="Source Collection",
        description="Export the rig in this collection (Blender's collection exporters set it); the Rig option, when given, wins",
        default="",
        options={"HIDDEN", "SKIP_SAVE"},
    )
    write_vio_config: BoolProperty(
        name="Write vio_config.yaml",
        description="Also set outputCameraPose in the vio_config.yaml beside the file (made if missing, its other "
        "settings kept): true when the output frame is camera 0's (or there is none), false for any other imuToOutput",
        default=False,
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
            keep = binding.export_text_of(imu) if self.keep_text else None
            path = bpy.path.abspath(self.filepath)
            vio = None
            if self.write_vio_config:  # read and checked first: a bad vio_config.yaml writes nothing
                vio = os.path.join(os.path.dirname(os.path.abspath(path)), output_frame.VIO_CONFIG_NAME)
                vio_text = output_frame.prepare_vio_config(vio, output_frame.output_camera_pose_for(calibration))
            json_text.dump(calibration, path, keep_text=keep)
            if vio is not None:
                files.write_text_atomic(vio, vio_text)
        except CalibrationError as err:
            self.report({"ERROR"}, f"{err} ({os.path.basename(self.filepath)} not written)")
            return {"CANCELLED"}
        except OSError as err:
            self.report({"ERROR"}, f"{self.filepath}: cannot write: {err.strerror}")
            return {"CANCELLED"}
        also = f" and {output_frame.VIO_CONFIG_NAME}" if self.write_vio_config else ""
        self.report({"INFO"}, f"Exported {len(calibration.cameras)} camera(s) to {os.path.basename(self.filepath)}{also}")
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
