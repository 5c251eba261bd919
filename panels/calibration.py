"""View3D > Sidebar > Calibration: what the active object's calibration is, exactly."""

from __future__ import annotations

import bpy

from ..blender import binding
from ..addon.errors import CalibrationError


def _draw_stereo_lock(layout, imu) -> None:
    locked = imu.calibration.stereo_locked
    row = layout.row()
    row.label(text="Stereo pair locked: cam0 and cam1 move as one" if locked else "Stereo pair unlocked",
              icon="LOCKED" if locked else "UNLOCKED")
    op = row.operator("calibration.stereo_lock", text="Unlock" if locked else "Lock")
    op.lock = not locked
    op.rig = imu.name


def _draw_matrix(layout, title: str, matrix, untouched: bool) -> None:
    box = layout.box()
    row = box.row()
    row.label(text=title)
    row.label(text="as imported" if untouched else "edited in scene", icon="LOCKED" if untouched else "GREASEPENCIL")
    column = box.column(align=True)
    for values in matrix:
        column.label(text="  ".join(f"{float(v): .9f}" for v in values))


class CALIBRATION_PT_sidebar(bpy.types.Panel):
    bl_idname = "CALIBRATION_PT_sidebar"
    bl_label = "Camera-IMU Calibration"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Calibration"

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        obj = context.active_object
        imu = binding.imu_of(obj, scene)
        row = layout.row(align=True)
        row.operator("import_scene.calibration_json", text="Import", icon="IMPORT")
        row.operator("export_scene.calibration_json", text="Export", icon="EXPORT")
        if imu is None:
            layout.label(text="Select an object of a calibration rig", icon="INFO")
            layout.label(text="or an empty (the IMU) and cameras placed by hand:")
            layout.operator("calibration.make_rig", icon="OUTLINER_OB_EMPTY")
            return
        props = obj.calibration
        layout.label(text=f"Rig: {imu.name}  ({props.role.lower()})", icon="OUTLINER_OB_EMPTY")
        if imu.calibration.source_path:
            layout.label(text=bpy.path.basename(imu.calibration.source_path), icon="FILE")
        try:
            if props.role == binding.ROLE_CAMERA:
                self._draw_camera(layout, context, imu, obj)
            elif props.role == binding.ROLE_OUTPUT:
                matrix, untouched = binding.current_imu_to_output(imu, obj, scene)
                _draw_matrix(layout, "imuToOutput", matrix, untouched)
            elif props.role == binding.ROLE_IMU:
                members = binding.rig_members(scene, imu)
                cameras = [o for o in members if binding.role(o) == binding.ROLE_CAMERA]
                layout.label(text=f"{len(cameras)} camera(s)")
                if len(cameras) >= 2:
                    _draw_stereo_lock(layout, imu)
                if not any(binding.role(o) == binding.ROLE_OUTPUT for o in members):
                    layout.operator("calibration.add_output", icon="EMPTY_ARROWS")
                for cam in sorted(cameras, key=lambda o: o.calibration.index):
                    row = layout.row()
                    row.label(text=f"{cam.name}: {cam.calibration.model}", icon="OUTLINER_OB_CAMERA")
                    row.operator("calibration.look_through", text="", icon="HIDE_OFF").camera = cam.name
        except CalibrationError as err:
            layout.label(text=str(err), icon="ERROR")

    def _draw_camera(self, layout, context, imu, obj):
        props = obj.calibration
        row = layout.row()
        row.operator("calibration.look_through", icon="HIDE_OFF").camera = obj.name
        if context.scene.camera == obj:
            row.label(text="scene camera", icon="CHECKMARK")
        layout.operator("calibration.render_preview", icon="RENDER_STILL").camera = obj.name
        layout.operator("calibration.show_field_of_view", icon="CONE")
        layout.operator("calibration.occlusion_check", icon="MOD_MASK").camera = obj.name
        layout.operator("calibration.record", icon="RENDER_ANIMATION")
        if props.index in (0, 1) and imu.calibration.stereo_json:
            _draw_stereo_lock(layout, imu)
        column = layout.column(align=True)
        column.prop(props, "model")
        column.prop(props, "image_width", text="Width")
        column.prop(props, "image_height", text="Height")
        column.prop(props, "focal_length_x", text="fx")
        column.prop(props, "focal_length_y", text="fy")
        column.prop(props, "principal_point_x", text="cx")
        column.prop(props, "principal_point_y", text="cy")
        layout.prop(props, "distortion_coefficients", text="Coefficients")
        layout.prop(props, "imu_to_camera_shift_seconds", text="Time shift (s)")
        if props.edit_error:
            layout.label(text=props.edit_error, icon="ERROR")
        camera = binding.camera_entry(obj)
        if not binding.camera_in_sync(obj):
            box = layout.box()
            box.label(text="The Blender camera was changed by hand;", icon="ERROR")
            box.label(text="export uses the calibration's values")
            box.operator("calibration.reset_camera", icon="FILE_REFRESH").camera = obj.name
        if camera.model == "omnidir":
            layout.label(text="Blender shows the paraxial focal length fx/(1+xi)", icon="INFO")
            if float(camera.distortion_coefficients[2]) != 0.0:
                layout.label(text="Skew s is not 0: Blender cameras have no skew", icon="ERROR")
        elif camera.model == "doublesphere":
            layout.label(text="Blender shows the paraxial focal length fx/(1+xi)", icon="INFO")
        elif camera.distortion_coefficients and any(float(c) != 0.0 for c in camera.distortion_coefficients):
            layout.label(text="The Blender camera shows the pinhole part only", icon="INFO")
        matrix, untouched = binding.current_imu_to_camera(imu, obj, context.scene)
        _draw_matrix(layout, "imuToCamera", matrix, untouched)


classes = (CALIBRATION_PT_sidebar,)

register, unregister = bpy.utils.register_classes_factory(classes)
