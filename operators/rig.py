"""Operators that work on an imported rig."""

from __future__ import annotations

import bpy
from bpy.props import StringProperty

from .. import binding


class CALIBRATION_OT_look_through(bpy.types.Operator):
    """Look through this camera: make it the scene camera with its calibrated resolution and pixel aspect"""

    bl_idname = "calibration.look_through"
    bl_label = "Look Through"
    bl_options = {"REGISTER", "UNDO"}

    camera: StringProperty(name="Camera", description="Camera object (default: the active object)", default="")

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        obj = context.scene.objects.get(self.camera) if self.camera else context.active_object
        if obj is None or obj.type != "CAMERA":
            self.report({"ERROR"}, f"{self.camera or 'the active object'} is not a camera")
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

    def execute(self, context):
        obj = context.scene.objects.get(self.camera) if self.camera else context.active_object
        if obj is None or binding.role(obj) != binding.ROLE_CAMERA:
            self.report({"ERROR"}, f"{self.camera or 'the active object'} is not a calibrated camera")
            return {"CANCELLED"}
        binding.apply_intrinsics(obj, scene=context.scene if context.scene.camera == obj else None)
        self.report({"INFO"}, f"{obj.name}: Blender camera set from its calibration")
        return {"FINISHED"}


classes = (CALIBRATION_OT_look_through, CALIBRATION_OT_reset_camera)

register, unregister = bpy.utils.register_classes_factory(classes)
