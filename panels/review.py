"""Sidebar > Calibration > Review: rectify the stereo pair, undistort a photo, check a pair of
images; what the rectification of a rectified rig did and the rig's last stereo check."""

from __future__ import annotations

import bpy

from ..blender import binding
from .rig_sub_panel import RigSubPanel


def _draw_rectification(layout, figures: dict) -> None:
    box = layout.box()
    box.label(text=f"Rectified pair: cameras {figures['left']}, {figures['right']} (alpha {figures['alpha']:g})",
              icon="CON_ROTLIKE")
    for k, rotation in enumerate(figures["rotations"]):
        x, y, z = rotation["axis"]
        box.label(text=f"R_{k}: {rotation['angle_deg']:.4f} deg about ({x:+.4f}, {y:+.4f}, {z:+.4f})")
    box.label(text=f"baseline {figures['baseline_m'] * 1000.0:.3f} mm, epipolar lines are {figures['epipolar_lines']}")
    cx, cy = figures["principal_point_px"]
    width, height = figures["image_size"]
    box.label(text=f"f_pin {figures['focal_px']:.3f} px, c ({cx:.2f}, {cy:.2f}), {width}x{height}")
    kept = ", ".join(f"cam{c}: {100.0 * f:.1f} %" for c, f in zip((figures["left"], figures["right"]),
                                                                    figures["kept_fraction"]))
    box.label(text=f"source pixels kept: {kept}")


def _draw_check(layout, check: dict) -> None:
    box = layout.box()
    passed = bool(check.get("passed"))
    box.label(text=f"Stereo check {'passed' if passed else 'FAILED'} ({check.get('method')})",
              icon="CHECKMARK" if passed else "ERROR")
    rms, median, p95 = (check.get(k) for k in ("vertical_disparity_rms_px", "vertical_disparity_median_px",
                                                "vertical_disparity_p95_px"))
    if rms is not None:
        box.label(text=f"RMS {rms:.3f} px (threshold {check.get('threshold_px'):g}), median {median:+.3f}, p95 {p95:.3f}")
    box.label(text=f"{check.get('matches')} matches")


class CALIBRATION_PT_review(RigSubPanel, bpy.types.Panel):
    bl_idname = "CALIBRATION_PT_review"
    bl_label = "Review"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        imu = binding.imu_of(obj, context.scene)
        if imu is None:
            return
        row = layout.row(align=True)
        row.operator("calibration.rectify_stereo", icon="CON_ROTLIKE")
        row.operator("calibration.stereo_check", icon="VIEW_CAMERA")
        if binding.role(obj) == binding.ROLE_CAMERA:
            layout.operator("calibration.undistort_photo", icon="IMAGE_BACKGROUND").camera = obj.name
        figures = binding.rectification_figures_of(imu)
        if figures is not None:
            _draw_rectification(layout, figures)
        check = binding.stereo_check_of(imu)
        if check is not None:
            _draw_check(layout, check)


classes = (CALIBRATION_PT_review,)

register, unregister = bpy.utils.register_classes_factory(classes)
