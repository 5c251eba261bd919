"""Sidebar > Calibration > Extrinsic Identities: the stereo extrinsic of the rig's first two
cameras (and a locked pair's stereo overlap), the operators of the manual's identities, and
the last tolerance check."""

from __future__ import annotations

import bpy

from ..blender import binding, stereo_overlap as overlap_mesh
from ..addon.geometry import extrinsics
from ..addon.errors import CalibrationError
from .rig_sub_panel import RigSubPanel


def _draw_pair(layout, a: int, b: int, a_to_b) -> None:
    pose = extrinsics.describe_camera_to_camera(a_to_b)
    box = layout.box()
    row = box.row()
    row.label(text=f"T_{a}->{b}")
    row.operator("calibration.copy_transform", text="Copy", icon="COPYDOWN").which = f"T_{a}_TO_{b}"
    box.label(text=f"baseline {pose.baseline_m * 1000.0:.3f} mm, rotation {pose.rotation_deg:.4f} deg")
    x, y, z = (float(v) for v in pose.direction_in_a)
    box.label(text=f"cam{b} from cam{a}: ({x:+.4f}, {y:+.4f}, {z:+.4f})")


def _draw_overlap(layout, imu) -> None:
    """The locked pair's stereo overlap: the toggle, its distance and the cached figures."""
    box = layout.box()
    row = box.row(align=True)
    row.prop(imu.calibration, "show_overlap", text="Show Stereo Overlap", icon="MOD_BOOLEAN")
    row.prop(imu.calibration, "overlap_distance", text="Distance")
    figures = overlap_mesh.figures_of(imu)
    if figures is None:
        box.label(text="Stereo overlap: not computed yet", icon="INFO")
    elif "error" in figures:
        box.label(text=f"Stereo overlap: {figures['error']}", icon="ERROR")
    elif figures["near_m"] is None:
        box.label(text=f"No stereo overlap within {figures['distance_m']:g} m")
    else:
        box.label(text=f"Overlap volume {figures['volume_m3']:.4f} m³ within {figures['distance_m']:g} m")
        box.label(text=f"Overlap starts at {figures['near_m'] * 1000.0:.1f} mm")


def _draw_tolerance(layout, result: dict) -> None:
    box = layout.box()
    box.label(text=f"Against {result['reference']}{' (indoor)' if result['indoor'] else ''}:")
    for camera in result["cameras"]:
        percent = camera["translationPercent"]
        percent_text = f", {percent:.1f} %" if percent is not None else ""
        box.label(
            text=f"cam{camera['camera']}: {camera['rotationDeg']:.3f} deg (< {camera['rotationLimitDeg']:g}), "
                 f"{camera['translationMm']:.2f} mm{percent_text} (< {camera['translationLimitMm']:.2f} mm)",
            icon="CHECKMARK" if camera["ok"] else "ERROR",
        )
        box.label(text=f"cam{camera['camera']}: {'pass' if camera['ok'] else 'FAIL'}")


class CALIBRATION_PT_identities(RigSubPanel, bpy.types.Panel):
    bl_idname = "CALIBRATION_PT_identities"
    bl_label = "Extrinsic Identities"

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        imu = binding.imu_of(context.active_object, scene)
        if imu is None:
            return
        try:
            imu_to_cameras = binding.current_imu_to_cameras(scene, imu)
        except CalibrationError as err:
            layout.label(text=str(err), icon="ERROR")
            return
        layout.operator("calibration.apply_device_calibration", icon="IMPORT")
        if len(imu_to_cameras) >= 2:
            _draw_pair(layout, 0, 1, extrinsics.camera_to_camera(imu_to_cameras[0], imu_to_cameras[1]))
            _draw_pair(layout, 1, 0, extrinsics.camera_to_camera(imu_to_cameras[1], imu_to_cameras[0]))
            row = layout.row(align=True)
            props = row.operator("calibration.camera_from_pair", text="cam1 from cam0")
            props.source, props.target = 0, 1
            props = row.operator("calibration.camera_from_pair", text="cam0 from cam1")
            props.source, props.target = 1, 0
            if imu.calibration.stereo_locked:
                _draw_overlap(layout, imu)
        row = layout.row(align=True)
        row.operator("calibration.check_tolerance", icon="CHECKMARK").indoor = False
        row.operator("calibration.check_tolerance", text="Indoor", icon="CHECKMARK").indoor = True
        result = binding.current_tolerance(scene, imu)
        if result is not None:
            _draw_tolerance(layout, result)


classes = (CALIBRATION_PT_identities,)

register, unregister = bpy.utils.register_classes_factory(classes)
