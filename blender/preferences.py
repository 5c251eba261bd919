"""Add-on preferences (Edit > Preferences > Add-ons > Camera-IMU Calibration), keyed by the
extension's package name as Blender requires for extensions."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty

#: the render engines of distortion previews (preview_render.ENGINES), for the operator too
PREVIEW_ENGINES = (
    ("CYCLES", "Cycles", "Path traced: every lens, panoramas included (on the GPU when Cycles has one in the preferences)"),
    ("WORKBENCH", "Workbench", "Geometry only, in about a second: a field of view against CAD parts (perspective views)"),
    ("EEVEE", "EEVEE", "Rasterised on the GPU, from perspective views (refused without a GPU)"),
)


class CalibrationPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__.rsplit(".", 1)[0]

    import_at_cursor: BoolProperty(
        name="Import at 3D Cursor",
        description="Place an imported rig's IMU at the 3D cursor (otherwise at the world origin)",
        default=True,
    )
    preview_scale: FloatProperty(
        name="Preview Scale",
        description="Size of distortion previews started from the sidebar, relative to the calibrated resolution",
        default=0.5,
        min=0.01,
        max=4.0,
    )
    preview_samples: IntProperty(
        name="Preview Samples",
        description="Cycles samples per pixel for distortion previews started from the sidebar",
        default=32,
        min=1,
        soft_max=1024,
    )
    preview_supersample: FloatProperty(
        name="Preview Supersample",
        description="Ideal render pixels per preview pixel, at least (sharper, slower)",
        default=1.0,
        min=1.0,
        max=4.0,
    )
    preview_engine: EnumProperty(
        name="Preview Engine",
        description="Render engine of distortion previews",
        items=PREVIEW_ENGINES,
        default="CYCLES",
    )

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "import_at_cursor")
        row = layout.row()
        row.prop(self, "preview_scale")
        row.prop(self, "preview_samples")
        row.prop(self, "preview_supersample")
        layout.prop(self, "preview_engine")


def get(context=None) -> CalibrationPreferences | None:
    context = context or bpy.context
    addon = context.preferences.addons.get(__package__.rsplit(".", 1)[0])
    return addon.preferences if addon is not None else None


classes = (CalibrationPreferences,)

register, unregister = bpy.utils.register_classes_factory(classes)
