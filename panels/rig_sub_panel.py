"""What every sub-panel of Sidebar > Calibration shares: where it is, and that it shows for an
object of a rig."""

from __future__ import annotations

from ..blender import binding


class RigSubPanel:
    """Mix into a ``bpy.types.Panel`` for a closed-by-default sub-panel of the rig's sidebar."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Calibration"
    bl_parent_id = "CALIBRATION_PT_sidebar"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return binding.imu_of(context.active_object, context.scene) is not None
