"""Show what each lens really sees: a cone mesh from the camera model's own rays."""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty

from ..blender import binding
from ..addon.errors import CalibrationError
from . import polls


class CALIBRATION_OT_show_field_of_view(bpy.types.Operator):
    """Show the true field of view of the selected calibration cameras (or every camera of the active object's rig): a cone of the rays that reach the image border or the edge of the lens's valid region, right past 180 degrees"""

    bl_idname = "calibration.show_field_of_view"
    bl_label = "Show Field of View"
    bl_options = {"REGISTER", "UNDO"}

    distance: FloatProperty(name="Distance", description="Length of the cone, in metres", default=0.5, min=1e-4,
                            soft_max=10.0)
    display: EnumProperty(
        name="Display",
        description="How the cone is drawn",
        items=(("WIRE", "Wire", "Edges only"), ("SOLID", "Translucent", "Faces, drawn translucent in the viewport")),
        default="WIRE",
    )
    count: IntProperty(name="Outline Points", description="Rays around the outline", default=256, min=8, max=4096)

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig_camera(context))

    def execute(self, context):
        scene = context.scene
        cameras = [o for o in context.selected_objects if binding.role(o) == binding.ROLE_CAMERA]
        if not cameras:
            imu = binding.imu_of(context.active_object, scene)
            if imu is None:
                self.report({"ERROR"}, "select calibration cameras, or an object of a rig")
                return {"CANCELLED"}
            cameras = [o for o in binding.rig_members(scene, imu) if binding.role(o) == binding.ROLE_CAMERA]
        try:
            shown = [binding.show_field_of_view(scene, cam, self.distance, self.display, self.count) for cam in cameras]
        except CalibrationError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        widest = ", ".join(f"{o.name} {o['calibration_fov']['widest_deg']:.1f} deg" for o in shown)
        self.report({"INFO"}, f"Field of view (half angle, widest ray): {widest}")
        return {"FINISHED"}


classes = (CALIBRATION_OT_show_field_of_view,)

register, unregister = bpy.utils.register_classes_factory(classes)
