"""Render a distortion preview: what a calibrated camera sees, with its lens distortion."""

from __future__ import annotations

import bpy
from bpy.props import FloatProperty, FloatVectorProperty, IntProperty, StringProperty

from .. import binding, preferences
from ..addon.errors import CalibrationError
from . import polls


class CALIBRATION_OT_render_preview(bpy.types.Operator):
    """Render what this calibration camera sees with its distortion (Cycles), into the image "<camera> preview\""""

    bl_idname = "calibration.render_preview"
    bl_label = "Render Distortion Preview"
    bl_options = {"REGISTER", "UNDO"}  # it adds the preview image

    camera: StringProperty(
        name="Camera",
        description="Calibration camera object to preview (default: the active object)",
        default="",
        options={"HIDDEN"},
    )
    # the dialog shows these, in this order
    scale: FloatProperty(
        name="Scale",
        description="Preview size relative to the calibrated resolution (e.g. 0.5 for a quick look)",
        default=1.0,
        min=0.01,
        max=4.0,
    )
    samples: IntProperty(
        name="Samples",
        description="Cycles samples per pixel of the ideal render",
        default=32,
        min=1,
        soft_max=1024,
    )
    supersample: FloatProperty(
        name="Supersample",
        description="Ideal render pixels per preview pixel, at least, everywhere in the image (sharper, slower)",
        default=1.5,
        min=1.0,
        max=4.0,
    )
    fill: FloatVectorProperty(
        name="Outside Colour",
        description="Colour of the pixels that see no ray (beyond the lens' valid region)",
        subtype="COLOR",
        size=4,
        min=0.0,
        max=1.0,
        default=(0.0, 0.0, 0.0, 1.0),
    )
    filepath: StringProperty(
        name="File",
        description="Also save the preview here (PNG and TIFF in 16 bits); empty: only the image data-block",
        default="",
        subtype="FILE_PATH",
    )

    @classmethod
    def poll(cls, context):
        return polls.answer(cls, polls.rig_camera(context))

    def _user_defaults(self, context, names: tuple[str, ...]) -> None:
        """The add-on preferences' values of the options the caller did not choose."""
        prefs = preferences.get(context)
        if prefs is None:
            return
        for name in names:
            if not self.properties.is_property_set(name):
                setattr(self, name, getattr(prefs, f"preview_{name}"))

    def invoke(self, context, event):
        # from the sidebar: a dialog, with a quick preview's scale by default
        self._user_defaults(context, ("scale", "samples", "supersample"))
        return context.window_manager.invoke_props_dialog(self, confirm_text="Render")

    def execute(self, context):
        from .. import preview_render  # heavy (OpenCV): only when used

        self._user_defaults(context, ("samples", "supersample"))  # a script's scale is its own: 1 unless given

        scene = context.scene
        obj = bpy.data.objects.get(self.camera) if self.camera else context.active_object
        if self.camera and obj is None:
            self.report({"ERROR"}, f"no object named {self.camera!r}")
            return {"CANCELLED"}
        if obj is None or binding.role(obj) != binding.ROLE_CAMERA:
            what = repr(self.camera) if self.camera else "the active object"
            self.report({"ERROR"}, f"{what} is not a camera of a calibration rig: select one (cam0, cam1, ...)")
            return {"CANCELLED"}
        wm = context.window_manager
        progress = None
        if wm is not None and context.window is not None:
            wm.progress_begin(0, 100)

            def progress(fraction, text):
                wm.progress_update(int(round(100 * fraction)))

        try:
            result = preview_render.render_preview(
                scene, obj, self.filepath or None, samples=self.samples, scale=self.scale,
                supersample=self.supersample, fill=tuple(self.fill), progress=progress,
            )
        except CalibrationError as err:
            self.report({"ERROR"}, f"{obj.name}: no preview: {err}")
            return {"CANCELLED"}
        except OSError as err:
            self.report({"ERROR"}, f"{self.filepath}: cannot write: {err.strerror}")
            return {"CANCELLED"}
        finally:
            if progress is not None:
                wm.progress_end()
        saved = f", saved to {bpy.path.basename(self.filepath)}" if self.filepath else ""
        self.report({"INFO"}, f"Image {result.image.name!r}: {result.summary()}{saved}")
        return {"FINISHED"}


classes = (CALIBRATION_OT_render_preview,)

register, unregister = bpy.utils.register_classes_factory(classes)
