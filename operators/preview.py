"""Render a distortion preview: what a calibrated camera sees, with its lens distortion.

From the UI (the sidebar's button, F3) a dialog, then the ideal renders (one per view of the
layout: a panorama, or perspective tiles for a rasteriser) run as Blender's render jobs, one after the
other: the UI stays responsive, the status bar and the progress bar show which view renders,
Esc or right mouse cancels, and the preview opens in an Image Editor. A script's call, a redo and background mode render
blocking and return when the image is made.
"""

from __future__ import annotations

import time

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, StringProperty

from ..blender import preferences
from ..addon.errors import CalibrationError
from . import polls

#: events that give a running preview up
CANCEL_EVENTS = {"ESC", "RIGHTMOUSE"}
#: seconds between two looks at the render job
POLL_SECONDS = 0.25


def show_image(context: bpy.types.Context, image: bpy.types.Image) -> str:
    """Show ``image`` in an Image Editor and say where (for the report); "" when there is none
    and no window can be opened (background mode).

    An Image Editor that shows this image already, a Render Result or nothing comes first, then
    any other (never a pinned one); the operator's window before the others. Without one, a new
    window (Window > New Window) whose editor becomes an Image Editor."""
    wm = context.window_manager
    candidates = []
    for order, window in enumerate(sorted(wm.windows, key=lambda w: w != context.window) if wm else ()):
        for area in window.screen.areas if window.screen else ():
            space = area.spaces.active
            if area.type != "IMAGE_EDITOR" or space.use_image_pin:
                continue
            free = space.image is None or space.image == image or space.image.type == "RENDER_RESULT"
            candidates.append((not free, order, len(candidates), area))
    if candidates:
        min(candidates)[-1].spaces.active.image = image
        return "shown in the Image Editor"
    if bpy.app.background or context.window is None:
        return ""
    known = {w.as_pointer() for w in wm.windows}
    try:
        bpy.ops.wm.window_new()
    except RuntimeError:
        return ""
    new = [w for w in wm.windows if w.as_pointer() not in known]
    if not new:
        return ""
    area = max(new[0].screen.areas, key=lambda a: a.width * a.height)
    area.ui_type = "IMAGE_EDITOR"
    area.spaces.active.image = image
    return "shown in a new window"


class CALIBRATION_OT_render_preview(bpy.types.Operator):
    """Render what this calibration camera sees with its distortion (Cycles, Workbench or EEVEE), into the image "<camera> preview\""""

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
    engine: EnumProperty(
        name="Engine",
        description="Render engine of the preview (the add-on preferences' Preview Engine by default)",
        items=preferences.PREVIEW_ENGINES,
        default="CYCLES",
    )
    quick: BoolProperty(
        name="Quick",
        description="A quick look: half size, 4 samples, denoised (OpenImageDenoise); overrides Scale, Samples "
                    "and Supersample",
        default=False,
    )
    scale: FloatProperty(
        name="Scale",
        description="Preview size relative to the calibrated resolution (e.g. 0.5 for a quick look)",
        default=1.0,
        min=0.01,
        max=4.0,
    )
    samples: IntProperty(
        name="Samples",
        description="Samples per pixel of the ideal render (Cycles, EEVEE)",
        default=32,
        min=1,
        soft_max=1024,
    )
    supersample: FloatProperty(
        name="Supersample",
        description="Ideal render pixels per preview pixel, at least, everywhere in the image (sharper, slower)",
        default=1.0,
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
        return polls.answer(cls, polls.rig_camera(context) or polls.not_rendering())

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
        self._user_defaults(context, ("scale", "samples", "supersample", "engine"))
        return context.window_manager.invoke_props_dialog(self, confirm_text="Render")

    def execute(self, context):
        from ..blender import preview as preview_render  # heavy (OpenCV): only when used

        self._user_defaults(context, ("samples", "supersample", "engine"))  # a script's scale is its own: 1 unless given

        scene = context.scene
        obj, why_not = polls.chosen_rig_camera(context, self.camera, "select one (cam0, cam1, ...)")
        if obj is None:
            self.report({"ERROR"}, why_not)
            return {"CANCELLED"}
        if self._from_the_ui(context):
            return self._start(context, obj)
        wm = context.window_manager
        progress = None
        if wm is not None and context.window is not None:
            wm.progress_begin(0, 100)
            progress = _progress_bar(wm)
        try:
            result = preview_render.render_preview(scene, obj, self.filepath or None, progress=progress, **self._options())
        except (CalibrationError, OSError) as err:
            self._report_failure(obj.name, err)
            return {"CANCELLED"}
        finally:
            if progress is not None:
                wm.progress_end()
        self._report_made(result)
        return {"FINISHED"}

    def _from_the_ui(self, context) -> bool:
        """The dialog's Render: the render runs as Blender's render job. A script's call (EXEC),
        a redo (Adjust Last Operation) and background mode render blocking."""
        options = self.options
        return (options.is_invoke and not (options.is_repeat or options.is_repeat_last)
                and context.window is not None and not bpy.app.background)

    def _options(self) -> dict:
        if self.quick:  # the preset's scale, samples and supersample (preview_render.QUICK)
            return dict(engine=self.engine, quick=True, fill=tuple(self.fill))
        return dict(samples=self.samples, scale=self.scale, supersample=self.supersample, fill=tuple(self.fill),
                    engine=self.engine)

    def _report_failure(self, name: str, err: Exception) -> None:
        if isinstance(err, OSError):
            self.report({"ERROR"}, f"{self.filepath}: cannot write: {err.strerror}")
        else:
            self.report({"ERROR"}, f"{name}: no preview: {err}")

    def _report_made(self, result, where: str = "") -> None:
        """The summary, and each warning (nothing in view) as a WARNING: the status bar shows it."""
        self.report({"INFO"}, self._summary(result, where))
        for warning in result.warnings:
            self.report({"WARNING"}, warning)

    def _summary(self, result, where: str = "") -> str:
        saved = f", saved to {bpy.path.basename(self.filepath)}" if self.filepath else ""
        return f"Image {result.image.name!r}: {result.summary()}{saved}" + (f"; {where}" if where else "")

    # the render job, from the UI ----------------------------------------------------------

    def _start(self, context, obj):
        from ..blender import preview as preview_render

        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            job = preview_render.prepare(context.scene, obj, self.filepath or None, progress=_progress_bar(wm),
                                         **self._options())
        except CalibrationError as err:  # nothing changed
            wm.progress_end()
            self._report_failure(obj.name, err)
            return {"CANCELLED"}
        try:
            job.start_render()
        except CalibrationError as err:
            job.cleanup()
            wm.progress_end()
            self._report_failure(obj.name, err)
            return {"CANCELLED"}
        self._job, self._camera_name, self._workspace = job, obj.name, context.workspace
        self._timer = wm.event_timer_add(POLL_SECONDS, window=context.window)
        wm.modal_handler_add(self)
        self._show_status()
        self.report({"INFO"}, f"{obj.name}: rendering the distortion preview (Esc cancels)")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        try:
            return self._step(context, event)
        except BaseException:  # never leave the scene set up for the ideal render
            if self._job is not None:
                self._end(context, wait_for_the_render=True)
            raise

    def _step(self, context, event):
        from ..blender import preview as preview_render

        job = self._job
        if event.type in CANCEL_EVENTS and event.value == "PRESS":
            if not job.cancel_requested:
                job.request_cancel()  # Esc also stops Blender's render; right mouse waits for its end
                self._show_status()
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            status = job.render_status()  # starts the next view when one has rendered
        except CalibrationError as err:
            self._end(context, wait_for_the_render=True)
            self._report_failure(self._camera_name, err)
            return {"CANCELLED"}
        if status == preview_render.RENDERING:
            self._show_status()
            return {"PASS_THROUGH"}
        if status == preview_render.STOPPED:
            self._end(context)
            self.report({"INFO"}, f"{self._camera_name}: preview cancelled; the scene is as it was")
            return {"CANCELLED"}
        try:
            result = job.finish()
        except (CalibrationError, OSError) as err:
            self._end(context)
            self._report_failure(self._camera_name, err)
            return {"CANCELLED"}
        where = show_image(context, result.image)  # before the cleanup: it may show the Render Result
        self._end(context)
        self._report_made(result, where)
        return {"FINISHED"}

    def cancel(self, context):
        """Blender ends the operator without an event (a file is loaded, its window closes)."""
        if getattr(self, "_job", None) is not None:
            self._end(context, wait_for_the_render=True)

    def _show_status(self) -> None:
        job = self._job
        if job.cancel_requested:
            text = (f"Distortion preview of {self._camera_name}: cancelled, waiting for Blender's render to end"
                    " (Esc stops it)")
        else:
            seconds = time.perf_counter() - job.started
            text = (f"Distortion preview of {self._camera_name}: rendering {job.progress_text()}, {seconds:.0f} s"
                    "  (Esc or right mouse: cancel)")
        try:
            self._workspace.status_text_set(text)
        except ReferenceError:
            pass

    def _end(self, context, wait_for_the_render: bool = False) -> None:
        """Stop listening and showing progress, and leave the scene as it was."""
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        try:
            self._workspace.status_text_set(None)
        except ReferenceError:
            pass
        job, self._job = self._job, None
        if wait_for_the_render:
            job.cleanup_when_render_ended()
        else:
            job.cleanup()


def _progress_bar(wm):
    def progress(fraction, text):
        wm.progress_update(int(round(100 * fraction)))

    return progress


classes = (CALIBRATION_OT_render_preview,)

register, unregister = bpy.utils.register_classes_factory(classes)
