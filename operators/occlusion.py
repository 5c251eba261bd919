"""Occlusion check: how much of a calibration camera's view the device's own parts cover."""

from __future__ import annotations

import time

import bpy
from bpy.props import FloatProperty, IntProperty, StringProperty

from ..addon.errors import CalibrationError
from . import polls


class CALIBRATION_OT_occlusion_check(bpy.types.Operator):
    """Cast the ray of every k-th pixel of this calibration camera (its exact lens model) and report the fraction that hits geometry within a distance"""

    bl_idname = "calibration.occlusion_check"
    bl_label = "Occlusion Check"
    bl_options = {"REGISTER", "UNDO"}  # one undo step, though it changes nothing in the scene

    camera: StringProperty(
        name="Camera",
        description="Calibration camera object to check (default: the active object)",
        default="",
        options={"HIDDEN"},
    )
    step: IntProperty(
        name="Step",
        description="Cast the ray of every k-th pixel, across and down (the mask is the image divided by this)",
        default=4,
        min=1,
        soft_max=64,
    )
    max_distance: FloatProperty(
        name="Max Distance",
        description="Geometry nearer than this (metres, along the ray) counts as the device's own parts",
        default=0.5,
        min=1e-6,
        soft_max=10.0,
    )
    filepath: StringProperty(
        name="Mask File",
        description="Also write the mask here (8-bit PNG: white occluded, grey no ray, black free); empty: none",
        default="",
        subtype="FILE_PATH",
    )

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig_camera(context))

    def execute(self, context):
        from ..blender import occlusion as occlusion_render

        scene = context.scene
        obj, why_not = polls.chosen_rig_camera(context, self.camera)
        if obj is None:
            self.report({"ERROR"}, why_not)
            return {"CANCELLED"}
        started = time.perf_counter()
        try:
            result = occlusion_render.check_occlusion(scene, obj, self.step, self.max_distance,
                                                      context.evaluated_depsgraph_get())
            if self.filepath:
                occlusion_render.write_mask(bpy.path.abspath(self.filepath), result.mask())
        except CalibrationError as err:
            self.report({"ERROR"}, f"no occlusion check: {err}")
            return {"CANCELLED"}
        except OSError as err:
            self.report({"ERROR"}, f"{self.filepath}: cannot write: {err.strerror or err}")
            return {"CANCELLED"}
        self.report({"INFO"}, occlusion_render.summary(obj.name, result, time.perf_counter() - started))
        return {"FINISHED"}


classes = (CALIBRATION_OT_occlusion_check,)

register, unregister = bpy.utils.register_classes_factory(classes)
