"""Review a calibration against images: the rectified pair as a rig of its own, a photo
undistorted to the Blender camera's pinhole as its background, and the stereo check (vertical
disparity of features matched between rectified images)."""

from __future__ import annotations

import os

import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..blender import binding
from ..addon.errors import CalibrationError
from . import polls

_IMAGE_FILTER = "*.png;*.jpg;*.jpeg;*.tif;*.tiff"


def _rig(context, name: str = ""):
    return binding.find_rig(context.scene, context.active_object, name)


def _pair_reason(context) -> str:
    """Rectify / stereo check: a rig with at least two cameras."""
    reason = polls.rig(context)
    if reason:
        return reason
    if binding.imu_of(context.active_object, context.scene) is None and len(binding.rigs(context.scene)) > 1:
        return "the scene has several rigs: select an object of the one to use"
    try:
        imu = _rig(context)
        cameras = sum(binding.role(o) == binding.ROLE_CAMERA for o in binding.rig_members(context.scene, imu))
    except CalibrationError as err:
        return str(err)
    if cameras < 2:
        return f"rig {imu.name!r} has fewer than two cameras: no stereo pair"
    return ""


class CALIBRATION_OT_rectify_stereo(bpy.types.Operator):
    """Add the stereo-rectified pair of this rig as a rig of its own ("<name> rectified": one pinhole f_pin, \
imuToCamera' = g(R_i) . imuToCamera_i), drawn as a ghost over the original; export it for the rectified calibration.json"""

    bl_idname = "calibration.rectify_stereo"
    bl_label = "Rectify Stereo Pair"
    bl_options = {"REGISTER", "UNDO"}

    alpha: FloatProperty(
        name="Alpha",
        description="0: only pixels both cameras see (no black borders); 1: every source pixel; between: interpolated",
        default=0.0, min=0.0, max=1.0,
    )
    left: IntProperty(name="Left", description="The left camera of the pair (cameras[] index)", default=0, min=0)
    right: IntProperty(name="Right", description="The right camera of the pair (cameras[] index)", default=1, min=0)
    rig: StringProperty(name="Rig", description="An object of the rig to rectify (default: the active object's rig)",
                        default="", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, _pair_reason(context))

    def execute(self, context):
        from ..addon.review import rectification, stereo_check

        try:
            context.view_layer.update()
            imu = _rig(context, self.rig)
            imu = binding.rectified_from(context.scene, imu) or imu  # again from a rectified rig: its original
            calibration = binding.read_rig(imu, context.scene)
            result = rectification.stereo_rectify(calibration, self.left, self.right, self.alpha)
            figures = stereo_check.rectification_figures(result)
            rectified = binding.add_rectified_rig(context, imu, result.rectified, figures, max(2.0 * result.baseline, 0.05))
        except CalibrationError as err:
            self.report({"ERROR"}, f"no rectification: {err} (nothing changed)")
            return {"CANCELLED"}
        rotations = ", ".join(f"R_{k} {r['angle_deg']:.3f} deg" for k, r in enumerate(figures["rotations"]))
        kept = ", ".join(f"{100 * f:.1f} %" for f in figures["kept_fraction"])
        self.report({"INFO"}, f"{rectified.users_collection[0].name}: {rotations}, f_pin {result.focal:.2f} px, "
                              f"baseline {result.baseline * 1000:.2f} mm, source pixels kept {kept}"
                              + (", vertical pair (epipolar lines are columns)" if result.vertical else ""))
        return {"FINISHED"}


class CALIBRATION_OT_undistort_photo(bpy.types.Operator, ImportHelper):
    """Undistort a photo taken by this calibration camera to its Blender camera's pinhole (fx, fy, cx, cy) \
and show it as the camera's background: looking through the camera, the scene overlays the real view"""

    bl_idname = "calibration.undistort_photo"
    bl_label = "Undistort Photo"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".png"
    filter_glob: StringProperty(default=_IMAGE_FILTER, options={"HIDDEN"}, description="The files the file browser lists")
    camera: StringProperty(
        name="Camera", description="Calibration camera object that took the photo (default: the active object)",
        default="", options={"HIDDEN"},
    )
    output: StringProperty(
        name="Save As",
        description="Also write the undistorted photo here (PNG and TIFF keep 16 bits); empty: only in Blender",
        default="", subtype="FILE_PATH",
    )

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig_camera(context))

    def execute(self, context):
        from ..addon.review import stereo_check

        obj, why_not = polls.chosen_rig_camera(context, self.camera, "select the camera that took the photo")
        if obj is None:
            self.report({"ERROR"}, why_not)
            return {"CANCELLED"}
        path = bpy.path.abspath(self.filepath)
        name = os.path.basename(path)
        try:
            camera = binding.camera_entry(obj)
            photo = stereo_check.read_image(path, "filepath")
            undistorted = stereo_check.undistort_image(camera, photo, name, path=f"cameras[{obj.calibration.index}]")
            if self.output:
                stereo_check.write_image(bpy.path.abspath(self.output), undistorted)
        except CalibrationError as err:
            self.report({"ERROR"}, f"no undistorted photo: {err} (nothing changed)")
            return {"CANCELLED"}
        except OSError as err:
            self.report({"ERROR"}, f"{self.output}: cannot write: {err.strerror or err} (nothing changed)")
            return {"CANCELLED"}
        image = binding.store_image(f"{obj.name} undistorted", undistorted)
        binding.set_background_image(obj, image)
        saved = f", saved as {self.output}" if self.output else ""
        self.report({"INFO"}, f"{name} undistorted to {obj.name}'s pinhole ({image.size[0]}x{image.size[1]}), "
                              f"its background{saved}")
        return {"FINISHED"}


class CALIBRATION_OT_stereo_check(bpy.types.Operator):
    """Rectify a stereo image pair (or the rig's two distortion previews) with the exact maps, match features \
and measure their vertical disparity: RMS, median, 95th percentile, pass or fail against a threshold"""

    bl_idname = "calibration.stereo_check"
    bl_label = "Stereo Check"
    bl_options = {"REGISTER", "UNDO"}

    left: StringProperty(name="Left Image", description="Image of the left camera; empty (with Right empty): "
                         "render both distortion previews of the scene", default="", subtype="FILE_PATH")
    right: StringProperty(name="Right Image", description="Image of the right camera, taken at the same time",
                          default="", subtype="FILE_PATH")
    directory: StringProperty(
        name="Output Folder", description="Also write the rectified images, pair.png, matches.png, the rectified "
        "calibration.json and report.json here (and the rendered previews, left.png and right.png); "
        "empty: only in Blender", default="", subtype="DIR_PATH",
    )
    left_camera: IntProperty(name="Left Camera", description="The left camera of the pair (cameras[] index)", default=0, min=0)
    right_camera: IntProperty(name="Right Camera", description="The right camera of the pair", default=1, min=0)
    alpha: FloatProperty(name="Alpha", description="Rectification: 0 only pixels both cameras see, 1 every source pixel",
                         default=0.0, min=0.0, max=1.0)
    method: EnumProperty(
        name="Features", description="Feature detector for the matches",
        items=(("SIFT", "SIFT", "Scale-invariant features (precise, slower)"),
               ("ORB", "ORB", "Binary features (fast, less precise)")),
        default="SIFT",
    )
    threshold: FloatProperty(name="Threshold", description="Pass when the RMS vertical disparity is at most this (px)",
                             default=0.5, min=1e-6, soft_max=5.0, subtype="PIXEL")
    samples: IntProperty(name="Samples", description="Cycles samples of the distortion previews (without images)",
                         default=16, min=1, soft_max=1024)
    rig: StringProperty(name="Rig", description="An object of the rig to check (default: the active object's rig)",
                        default="", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, _pair_reason(context) or polls.not_rendering(context))

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        from ..addon.review import stereo_check

        scene = context.scene
        if bool(self.left) != bool(self.right):
            self.report({"ERROR"}, "give both Left Image and Right Image, or neither (to render the previews)")
            return {"CANCELLED"}
        try:
            context.view_layer.update()
            imu = _rig(context, self.rig)
            calibration = binding.read_rig(imu, scene)
            if self.left:
                lefts, rights, names = [bpy.path.abspath(self.left)], [bpy.path.abspath(self.right)], None
                # read and check before anything else
                for path, side in ((lefts[0], "left"), (rights[0], "right")):
                    stereo_check.read_image(path, side)
            else:
                lefts, rights, names = self._previews(context, imu)
            out = bpy.path.abspath(self.directory) if self.directory else None
            checked = stereo_check.stereo_check(calibration, lefts, rights, out, left=self.left_camera,
                                                right=self.right_camera, alpha=self.alpha, method=self.method,
                                                threshold_px=self.threshold, names=names)
            if out is not None and not self.left:  # the previews, to check again (another calibration, the CLI)
                stereo_check.write_image(os.path.join(out, "left.png"), lefts[0])
                stereo_check.write_image(os.path.join(out, "right.png"), rights[0])
        except CalibrationError as err:
            self.report({"ERROR"}, f"no stereo check: {err}")
            return {"CANCELLED"}
        except OSError as err:
            self.report({"ERROR"}, f"{self.directory}: cannot write: {err.strerror or err}")
            return {"CANCELLED"}
        report = checked["report"]
        pair = checked["pairs"][0]["figures"]
        binding.store_image(f"{imu.name} stereo pair", pair["pair"])
        binding.store_image(f"{imu.name} stereo matches", pair["matches"])
        binding.store_stereo_check(imu, report)
        verdict = "passed" if report["passed"] else "FAILED"
        text = (f"stereo check {verdict}: vertical disparity RMS {report['vertical_disparity_rms_px']:.3f} px "
                f"(threshold {self.threshold:g}), median {report['vertical_disparity_median_px']:+.3f}, "
                f"p95 {report['vertical_disparity_p95_px']:.3f} px, {report['matches']} matches; "
                f"image '{imu.name} stereo pair'")
        self.report({"INFO"} if report["passed"] else {"WARNING"}, text)
        return {"FINISHED"}

    def _previews(self, context, imu):
        """The two distortion previews of the scene, as 8-bit BGR images."""
        from ..blender import preview as preview_render

        cameras = {o.calibration.index: o for o in binding.rig_members(context.scene, imu)
                   if binding.role(o) == binding.ROLE_CAMERA}
        images, names = [], []
        for index in (self.left_camera, self.right_camera):
            if index not in cameras:
                raise CalibrationError(f"rig {imu.name!r} has no camera {index}", f"cameras[{index}]")
            result = preview_render.render_preview(context.scene, cameras[index], samples=self.samples, scale=1.0)
            rgb = np.clip(np.rint(result.pixels[:, :, :3] * 255.0), 0, 255).astype(np.uint8)
            images.append(np.ascontiguousarray(rgb[:, :, ::-1]))
            names.append(f"{cameras[index].name} preview")
        return [images[0]], [images[1]], [tuple(names)]


classes = (CALIBRATION_OT_rectify_stereo, CALIBRATION_OT_undistort_photo, CALIBRATION_OT_stereo_check)

register, unregister = bpy.utils.register_classes_factory(classes)
