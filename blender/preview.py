"""Distortion previews in the scene: render what a calibrated camera sees, with its distortion.

The maths (which ideal camera, and the remap) is in ``addon/synthetic/preview.py``; here a temporary
camera object at the calibrated camera's pose renders the ideal view with Cycles, the render is
remapped into the calibrated W x H image, and the result goes into an image data-block named
``"<camera> preview"`` (and optionally a file). The scene is left as it was: the temporary
camera and files are removed, and the scene camera, resolution, render settings, engine and
output path are restored.

A preview is four steps (``prepare``, the render, ``finish``, ``cleanup``) so that a script's
blocking call and the UI's render job (``PreviewJob.start_render``, which Esc cancels) share them.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from typing import Callable

import bpy
import numpy as np

from . import binding, compat
from ..addon import batch
from ..addon.calibration import files
from ..addon.synthetic import preview as core
from ..addon.errors import CalibrationError

#: Cycles samples per pixel of the ideal render
DEFAULT_SAMPLES = 32
#: ideal pixels per preview pixel, at least, everywhere; 1 with a bicubic remap is as sharp as a
#: direct render (``addon/synthetic/preview.py``)
DEFAULT_SUPERSAMPLE = 1.0

Progress = Callable[[float, str], None]


@dataclass
class PreviewResult:
    """A rendered preview: RGBA pixels (float32, rows top to bottom) and where they went."""

    pixels: np.ndarray
    image: "bpy.types.Image"
    ideal: core.IdealCamera
    model: object
    filepath: str = ""
    seconds: float = 0.0
    details: dict = field(default_factory=dict)
    layout: core.IdealLayout | None = None
    valid: np.ndarray | None = None  # (H, W) bool: the pixels with a ray (the others have the fill colour)
    warnings: list[str] = field(default_factory=list)  # what a person should know although it rendered

    def summary(self) -> str:
        ideal = self.layout.describe() if self.layout is not None else self.ideal.describe()
        engine = self.details.get("engine", CYCLES).capitalize()
        return f"{self.model.width}x{self.model.height} from an ideal {ideal} ({engine}) in {self.seconds:.1f} s"


def preview_image_name(camera_obj: bpy.types.Object) -> str:
    return f"{camera_obj.name} preview"


# --------------------------------------------------------------------------------------------
# engines

#: the engines a preview renders with (our names; ``_blender_engine`` gives Blender's ids)
CYCLES, WORKBENCH, EEVEE = "CYCLES", "WORKBENCH", "EEVEE"
ENGINES = (CYCLES, WORKBENCH, EEVEE)
#: Cycles' device: the preferences' GPU when they have one (AUTO), or one of them
DEVICES = ("AUTO", "CPU", "GPU")
#: the quick preset: half size, few samples, denoised (``quick=True``)
QUICK = {"scale": 0.5, "samples": 4, "supersample": 1.0, "denoise": True}


def _blender_engine(engine: str) -> str:
    return {CYCLES: "CYCLES", WORKBENCH: "BLENDER_WORKBENCH", EEVEE: compat.eevee_engine()}[engine]


def layout_kinds(engine: str, kinds=None) -> tuple[str, ...]:
    """The ideal views an engine can render: Cycles any (its panoramas too), a rasteriser
    (Workbench, EEVEE) only perspective ones."""
    if engine not in ENGINES:
        raise CalibrationError(f"unknown render engine {engine!r} (one of {', '.join(ENGINES)})", "engine")
    allowed = core.ALL_KINDS if engine == CYCLES else (core.PERSPECTIVE, core.TILES)
    chosen = tuple(k for k in (kinds or allowed) if k in allowed)
    if not chosen:
        raise CalibrationError(f"{engine} renders none of the ideal cameras {', '.join(kinds)} (a rasteriser renders "
                               "perspective views only)", "engine")
    return chosen


def check_engine(engine: str) -> None:
    """Refuse, before anything changes, an engine this Blender cannot render a preview with:
    EEVEE without a GPU (a software OpenGL such as llvmpipe takes minutes per view, and
    some drivers crash)."""
    if engine != EEVEE:
        layout_kinds(engine)
        return
    device = compat.gpu_device()
    if device is None:
        raise CalibrationError("EEVEE needs a GPU, and this Blender cannot tell whether it has one (in background "
                               "mode Blender 4.x offers no GPU information): render with CYCLES or WORKBENCH", "engine")
    kind, renderer = device
    if kind in ("SOFTWARE", "UNKNOWN", "NONE"):
        raise CalibrationError(f"EEVEE needs a GPU, and this machine has none (OpenGL renders on {renderer}, in "
                               "software): render with CYCLES or WORKBENCH", "engine")


def _workbench_aa(samples: int) -> str:
    choices = (5, 8, 11, 16, 32)
    return str(next((c for c in choices if c >= samples), choices[-1]))


def _cycles_device(device: str) -> str:
    if device not in DEVICES:
        raise CalibrationError(f"unknown Cycles device {device!r} (one of {', '.join(DEVICES)})", "device")
    if device == "CPU":
        return "CPU"
    addon = bpy.context.preferences.addons.get("cycles")
    prefs = addon.preferences if addon is not None else None
    has_gpu = bool(prefs is not None and prefs.compute_device_type != "NONE" and prefs.has_active_device())
    if device == "GPU" and not has_gpu:
        raise CalibrationError("no GPU is enabled for Cycles in the preferences (Preferences > System > Cycles "
                               "Render Devices)", "device")
    return "GPU" if has_gpu else "CPU"


# --------------------------------------------------------------------------------------------
# scene state


def _render_state(scene: bpy.types.Scene) -> list[tuple[str, str, object]]:
    """(owner's path from the scene, attribute, value) of everything a preview render changes, in
    restore order. The owners are looked up again when the values go back, from the scene."""
    image = scene.render.image_settings
    pairs = [("", "camera")]
    pairs += [("render", a) for a in ("engine", "resolution_x", "resolution_y", "resolution_percentage", "pixel_aspect_x",
                                      "pixel_aspect_y", "use_border", "use_crop_to_border", "border_min_x", "border_max_x",
                                      "border_min_y", "border_max_y", "filepath", "use_multiview",
                                      "use_file_extension")]
    pairs += [("render.image_settings", a)
              for a in compat.image_format_attributes(image) + ("color_mode", "color_depth", "compression")]
    pairs += [("eevee", "taa_render_samples"), ("display", "render_aa")]
    return [(path, name, getattr(_owner(scene, path), name)) for path, name in pairs]


def _cycles_state(scene: bpy.types.Scene) -> list[tuple[str, str, object]]:
    return [("cycles", a, getattr(scene.cycles, a))
            for a in ("samples", "use_denoising", "denoiser", "denoising_prefilter", "device")]


def _owner(scene: bpy.types.Scene, path: str):
    return scene.path_resolve(path) if path else scene


def _restore(scene: bpy.types.Scene, state) -> None:
    for path, name, value in state:
        try:
            setattr(_owner(scene, path), name, value)
        except (TypeError, AttributeError, ValueError, ReferenceError):  # e.g. an enum item no longer offered
            pass


def _alive(data_block):
    """The data-block, or None once Blender has freed it (a file was loaded, an undo re-read it)."""
    try:
        data_block.name
    except (ReferenceError, AttributeError):
        return None
    return data_block


def _apply_camera_data(data: bpy.types.Camera, settings: dict) -> None:
    """Camera data-block attributes from ``IdealCamera.blender_settings()``. (Like
    ``binding.apply_intrinsics``, but for a pinhole or panorama that is not a calibration.)"""
    for name in ("type", "panorama_type"):  # the type first: it decides what the rest means
        if name in settings:
            setattr(data, name, settings[name])
    for name, value in settings.items():
        if name not in ("type", "panorama_type"):
            setattr(data, name, value)


# --------------------------------------------------------------------------------------------
# rendering

RENDER_RESULT = "Render Result"


@dataclass(frozen=True)
class RenderOptions:
    """How the ideal views are rendered."""

    engine: str = CYCLES
    samples: int = 32
    denoise: bool = False
    device: str = "AUTO"


class _IdealRender:
    """The scene set up to render a layout's ideal views: a temporary camera object at the
    calibrated camera's pose (turned for each view), the engine, the view's resolution (and
    border), a 16-bit PNG per view into a temporary folder.

    ``restore()`` puts every setting back and removes what was added (the camera, the files and
    a Render Result the render created). It runs once, also after a set-up that failed half way;
    after a file load (the scene is gone) it only removes the folder."""

    def __init__(self, scene: bpy.types.Scene, camera_obj: bpy.types.Object, layout, options: RenderOptions):
        if not hasattr(layout, "views"):  # one IdealCamera
            layout = core.IdealLayout((layout,))
        self.scene, self.layout, self.camera_name = scene, layout, camera_obj.name
        self.ideal = layout.views[0]
        self.options = options
        self.state = _render_state(scene)
        self.cycles_state = []
        self.had_render_result = RENDER_RESULT in bpy.data.images
        self.folder = tempfile.mkdtemp(prefix="calibration-preview-")
        self.camera_data = self.camera_object = None
        self.object_name = self.data_name = ""  # to find the camera again if an undo re-read it
        self.camera_world = camera_obj.matrix_world.copy()
        self.view = -1
        self._restored = False
        try:
            self._set_up(camera_obj)
            self.configure(0)
        except BaseException:
            self.restore()
            raise

    @property
    def path(self) -> str:
        return self.view_path(max(0, self.view))

    def view_path(self, index: int) -> str:
        return os.path.join(self.folder, f"view{index}.png")

    def _set_up(self, camera_obj: bpy.types.Object) -> None:
        scene, options = self.scene, self.options
        data = self.camera_data = bpy.data.cameras.new(f"{camera_obj.name} ideal (temporary)")
        self.data_name = data.name
        if camera_obj.type == "CAMERA":
            data.clip_start = camera_obj.data.clip_start
            data.clip_end = camera_obj.data.clip_end
        obj = self.camera_object = bpy.data.objects.new(data.name, data)
        self.object_name = obj.name
        scene.collection.objects.link(obj)
        render = scene.render
        render.engine = _blender_engine(options.engine)
        self.cycles_state = _cycles_state(scene)
        if options.engine == CYCLES:
            scene.cycles.samples = max(1, int(options.samples))
            scene.cycles.device = _cycles_device(options.device)
            # a denoiser smears the small details a preview is for: only the quick preset's
            scene.cycles.use_denoising = bool(options.denoise)
            if options.denoise:
                scene.cycles.denoiser = "OPENIMAGEDENOISE"
                scene.cycles.denoising_prefilter = "FAST"  # a quick look: the faster of OIDN's prefilters
        elif options.engine == EEVEE:
            scene.eevee.taa_render_samples = max(1, int(options.samples))
        else:  # Workbench's anti-aliasing samples: the fewest of its choices that are at least ``samples``
            scene.display.render_aa = _workbench_aa(options.samples)
        scene.camera = obj
        render.resolution_percentage = 100
        render.pixel_aspect_x = render.pixel_aspect_y = 1.0
        render.use_multiview = False
        image = render.image_settings
        compat.set_still_image_format(image, "PNG")
        image.color_mode = "RGBA"
        image.color_depth = "16"
        image.compression = 0  # faster; the file is gone in a moment
        render.use_file_extension = False

    def configure(self, index: int) -> None:
        """Set the scene up for view ``index`` of the layout."""
        from mathutils import Matrix

        view = self.layout.views[index]
        _apply_camera_data(self.camera_data, view.blender_settings()["data"])
        self.camera_object.matrix_world = self.camera_world @ Matrix(view.blender_rotation().tolist()).to_4x4()
        render = self.scene.render
        render.resolution_x, render.resolution_y = view.width, view.height
        border = view.blender_border()
        render.use_border = render.use_crop_to_border = border is not None
        for name, value in (border or {}).items():
            setattr(render, name, value)
        render.filepath = self.view_path(index)
        self.view = index

    def render(self) -> None:
        """Render the configured view, blocking (no render job, no render view)."""
        compat.render_still(self.scene)

    def pixels(self, index: int | None = None) -> np.ndarray:
        """A view's render: RGBA float32 in [0, 1], rows top to bottom, display-referred."""
        import cv2

        index = self.view if index is None else index
        view = self.layout.views[index]
        width, height = view.rendered_size
        pixels = cv2.imread(self.view_path(index), cv2.IMREAD_UNCHANGED)
        if pixels is None or pixels.shape[:2] != (height, width):
            got = "no image" if pixels is None else f"{pixels.shape[1]}x{pixels.shape[0]}"
            raise CalibrationError(f"the ideal render of {self.camera_name!r} failed ({got}, not {width}x{height})")
        pixels = cv2.cvtColor(pixels, cv2.COLOR_BGRA2RGBA if pixels.shape[2] == 4 else cv2.COLOR_BGR2RGBA)
        return pixels.astype(np.float32) / np.float32(65535.0 if pixels.dtype == np.uint16 else 255.0)

    def restore(self) -> None:
        if self._restored:
            return
        self._restored = True
        scene = _alive(self.scene)
        if scene is not None:  # else a file was loaded: nothing of this scene is left to restore
            _restore(scene, self.cycles_state)
            _restore(scene, self.state)
            obj = _alive(self.camera_object) or (bpy.data.objects.get(self.object_name) if self.object_name else None)
            if obj is not None:
                bpy.data.objects.remove(obj)
            data = _alive(self.camera_data) or (bpy.data.cameras.get(self.data_name) if self.data_name else None)
            if data is not None:
                bpy.data.cameras.remove(data)
            if not self.had_render_result and RENDER_RESULT in bpy.data.images:
                bpy.data.images.remove(bpy.data.images[RENDER_RESULT])
        shutil.rmtree(self.folder, ignore_errors=True)


def render_ideal(scene: bpy.types.Scene, camera_obj: bpy.types.Object, ideal: core.IdealCamera,
                 samples: int = DEFAULT_SAMPLES, engine: str = CYCLES) -> np.ndarray:
    """Render ``ideal`` at ``camera_obj``'s pose: RGBA float32 in [0, 1], rows top to bottom,
    display-referred (the scene's view transform applies, as in any render); only its crop
    when it has one."""
    check_engine(engine)
    setup = _IdealRender(scene, camera_obj, ideal, RenderOptions(engine, samples))
    try:
        setup.render()
        return setup.pixels()
    finally:
        setup.restore()


def _store_image(name: str, pixels: np.ndarray) -> bpy.types.Image:
    """The preview in an image data-block (replacing an older preview of the same name)."""
    height, width = pixels.shape[:2]
    image = bpy.data.images.get(name)
    if image is not None and (image.source != "GENERATED" or tuple(image.size) != (width, height)):
        bpy.data.images.remove(image)
        image = None
    if image is None:
        image = bpy.data.images.new(name, width, height, alpha=True)
    image.pixels.foreach_set(np.ascontiguousarray(pixels[::-1]).ravel())  # Blender's rows go bottom up
    image.update()
    image.pack()  # generated pixels are lost on save otherwise
    return image


def _write_file(path: str, pixels: np.ndarray) -> None:
    import cv2

    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    sixteen = path.lower().endswith((".png", ".tif", ".tiff"))
    scale = 65535.0 if sixteen else 255.0
    out = np.clip(np.rint(pixels * scale), 0, scale).astype(np.uint16 if sixteen else np.uint8)
    if path.lower().endswith((".jpg", ".jpeg")):
        out = cv2.cvtColor(out, cv2.COLOR_RGBA2BGR)
    else:
        out = cv2.cvtColor(out, cv2.COLOR_RGBA2BGRA)
    files.write_image(path, out, "an image")  # an existing file is only replaced by a complete new one


#: how a render started by ``PreviewJob.start_render`` stands
RENDERING, RENDERED, STOPPED = "RENDERING", "RENDERED", "STOPPED"

#: Blender's handlers that a render job's end shows in, and what each one means. Blender stops
#: its render job before an undo or redo (the job would read freed data): a render then is no
#: preview, even if it says "complete".
_RENDER_EVENTS = (("render_complete", "complete"), ("render_cancel", "cancel"), ("undo_pre", "undo"),
                  ("redo_pre", "undo"))


class PreviewJob:
    """A preview between ``prepare()`` and ``cleanup()``: the ideal layout and the remap chosen,
    the scene set up for the ideal render of its first view. Then the ideal renders, view after
    view, either ``render()`` (blocking) or ``start_render()`` (Blender's render job, as F12;
    ``render_status()`` says how it stands and starts the next view when one is done,
    ``request_cancel()`` gives it up), ``finish()`` makes the preview image (and file), and
    ``cleanup()`` leaves the scene as it was, whatever happened."""

    def __init__(self, setup: _IdealRender, model, layout_table: core.LayoutTable, image_name: str, filepath: str,
                 fill, report: Progress, started: float):
        self.setup, self.model, self.layout_table = setup, model, layout_table
        self.layout = setup.layout
        self.ideal = setup.ideal  # the first view (the only one, but for tiles)
        self.table = layout_table.tables[0]
        self.image_name, self.filepath, self.fill = image_name, filepath, tuple(fill)
        self.report, self.started = report, started
        self.images: list[np.ndarray] = []  # the views rendered so far
        self.events: set[str] = set()  # what Blender's handlers said of the current view's render (_RENDER_EVENTS)
        self._handlers: list[tuple[str, Callable]] = []
        self._seen_running = False
        self.cancel_requested = False

    @property
    def views(self) -> int:
        return len(self.layout.views)

    def progress_text(self) -> str:
        what = self.layout.views[min(len(self.images), self.views - 1)].short()
        return f"view {len(self.images) + 1} of {self.views}: {what}" if self.views > 1 else what

    def _report_view(self) -> None:
        self.report(0.1 + 0.8 * len(self.images) / self.views, f"rendering {self.progress_text()}")

    def _collect(self) -> None:
        """The current view's render is done: keep its pixels, set the next view up."""
        self.images.append(self.setup.pixels(len(self.images)))
        if len(self.images) < self.views:
            self.setup.configure(len(self.images))

    def render(self) -> None:
        """Every view not rendered yet, blocking."""
        while len(self.images) < self.views:
            self._report_view()
            self.setup.render()
            self._collect()

    # the non-blocking render ----------------------------------------------------------------

    def start_render(self) -> None:
        """Start the current view's render as Blender's render job (as F12 does) and return at
        once. Blender's render view does not open for it: the ideal render is not the preview,
        which opens when it is made. (In background mode Blender renders at once: then every
        view is rendered on return, and the render is RENDERED.) Raises CalibrationError when
        Blender does not start it."""
        if not self._handlers:
            self.watch()
        while True:
            self._start_view()
            if bpy.app.is_job_running("RENDER") or self.events != {"complete"} or self.cancel_requested:
                return
            self._collect()  # rendered at once (background mode)
            if len(self.images) == self.views:
                return

    def _start_view(self) -> None:
        self.events.clear()
        self._seen_running = False
        self._report_view()
        view = bpy.context.preferences.view
        display = view.render_display_type
        view.render_display_type = "NONE"  # read once, when the render starts: the user's again at once
        try:
            started = bpy.ops.render.render("INVOKE_DEFAULT", write_still=True, scene=self.setup.scene.name)
        except RuntimeError as err:
            raise CalibrationError(f"Blender did not start the render: {err}") from None
        finally:
            view.render_display_type = display
        if not started & {"RUNNING_MODAL", "FINISHED"}:
            raise CalibrationError("Blender did not start the render (another render is running?)")
        self._seen_running = bpy.app.is_job_running("RENDER")

    def watch(self) -> None:
        """Listen to Blender's handlers for the render job's end (``start_render`` does). They
        run in the render thread, so they only take note; ``render_status`` reads the notes."""
        for name, event in _RENDER_EVENTS:
            def take_note(*_args, event=event):
                self.events.add(event)

            getattr(bpy.app.handlers, name).append(take_note)
            self._handlers.append((name, take_note))

    def _unwatch(self) -> None:
        for name, function in self._handlers:
            handlers = getattr(bpy.app.handlers, name)
            if function in handlers:
                handlers.remove(function)
        self._handlers.clear()

    def request_cancel(self) -> None:
        """Give the render up (Esc, right mouse): whatever it makes is not used. Blender's
        render job ends on its own: at once on Esc, which Blender's render stops on too; at its
        end otherwise (Python cannot stop it). Only then may ``cleanup`` run."""
        self.cancel_requested = True

    def _view_status(self) -> str:
        running = bpy.app.is_job_running("RENDER")
        self._seen_running = self._seen_running or running
        if running or not (self._seen_running or self.events or self.cancel_requested):
            return RENDERING
        if self.events == {"complete"} and not self.cancel_requested:
            return RENDERED
        return STOPPED

    def render_status(self) -> str:
        """RENDERING while Blender's render job runs (or has not started yet) or views are left
        (when one has rendered, this starts the next: call it from the main thread); once the
        last has ended, RENDERED when every view completed and nobody cancelled, else STOPPED.
        Call ``finish`` or ``cleanup`` only once it is not RENDERING: the render reads the scene
        until its end."""
        if len(self.images) == self.views:
            return STOPPED if self.cancel_requested else RENDERED
        status = self._view_status()
        if status != RENDERED:
            return status
        self._collect()
        if len(self.images) == self.views:
            return RENDERED
        self.start_render()
        return RENDERING if len(self.images) < self.views else RENDERED

    def cleanup_when_render_ended(self) -> None:
        """``cleanup`` now, or as soon as Blender's render job has ended (when Blender ends the
        operator while it still renders: a window closed); never while it reads the scene."""
        if not bpy.app.is_job_running("RENDER"):
            self.cleanup()
            return

        def when_ended():
            if bpy.app.is_job_running("RENDER"):
                return 0.25
            self.cleanup()
            return None

        bpy.app.timers.register(when_ended, first_interval=0.25)

    # ----------------------------------------------------------------------------------------

    def finish(self) -> PreviewResult:
        """The ideal renders remapped into the calibrated image: the image data-block, and the file."""
        if len(self.images) < self.views:  # the blocking path's last view, or a job that just ended
            self._collect()
        if len(self.images) != self.views:
            raise CalibrationError(f"{len(self.images)} of {self.views} ideal views rendered")
        self.report(0.9, "distorting")
        pixels = core.distort_layout(self.images, self.layout_table, self.fill)
        image = _store_image(self.image_name, pixels)
        if self.filepath:
            _write_file(bpy.path.abspath(self.filepath), pixels)
        self.report(1.0, "done")
        layout, options = self.layout, self.setup.options
        warnings = []
        if core.nothing_in_view(pixels, self.layout_table.valid):
            warnings.append(f"nothing in view of {self.setup.camera_name}: the image is empty (one colour: no part "
                            "in front of the camera, or none lit)")
        return PreviewResult(pixels, image, self.ideal, self.model, self.filepath, time.perf_counter() - self.started,
                             {"ideal": layout.kind, "idealSize": [self.ideal.width, self.ideal.height],
                              "views": [{"name": v.name or v.kind, "size": [v.width, v.height],
                                         "rendered": list(v.rendered_size)} for v in layout.views],
                              "renderedPixels": layout.rendered_pixels, "density": layout.density,
                              "engine": options.engine, "samples": options.samples, "denoised": options.denoise},
                             layout, self.layout_table.valid, warnings)

    def cleanup(self) -> None:
        """Every scene setting back, the temporary camera, files and Render Result gone, the
        handlers removed (once)."""
        self._unwatch()
        self.setup.restore()


def prepare(scene: bpy.types.Scene, camera_obj: bpy.types.Object, filepath: str | None = None,
            samples: int | None = None, scale: float | None = None, supersample: float | None = None,
            fill=(0.0, 0.0, 0.0, 1.0), max_pixels: int = core.DEFAULT_MAX_PIXELS, kinds=None,
            progress: Progress | None = None, engine: str = CYCLES, quick: bool = False,
            denoise: bool | None = None, device: str = "AUTO") -> PreviewJob:
    """The first step of a preview (see ``render_preview``): check the camera and the engine,
    choose the ideal layout and the remap (reused for the same camera at the same settings),
    set the scene up for the first ideal view. Raises CalibrationError, with nothing changed,
    for an object that is not a calibration camera or an engine that cannot render here;
    otherwise the caller owns the job and calls its ``cleanup()`` in every case."""
    started = time.perf_counter()
    report = progress or (lambda fraction, text: None)
    if binding.role(camera_obj) != binding.ROLE_CAMERA or camera_obj.type != "CAMERA":
        name = camera_obj.name if camera_obj is not None else "nothing"
        raise CalibrationError(f"{name!r} is not a camera of a calibration rig")
    preset = QUICK if quick else {}
    samples = samples if samples is not None else preset.get("samples", DEFAULT_SAMPLES)
    scale = scale if scale is not None else preset.get("scale", 1.0)
    supersample = supersample if supersample is not None else preset.get("supersample", DEFAULT_SUPERSAMPLE)
    denoise = denoise if denoise is not None else preset.get("denoise", False)
    kinds = layout_kinds(engine, kinds)
    check_engine(engine)
    if engine == CYCLES:
        _cycles_device(device)
    camera = binding.camera_entry(camera_obj)
    report(0.0, "choosing the ideal camera")
    model, layout, table = core.cached_layout(camera.to_json(), scale, supersample, max_pixels, kinds,
                                              f"cameras[{camera_obj.calibration.index}]",
                                              core.RENDER_COST["CYCLES" if engine == CYCLES else "RASTER"])
    setup = _IdealRender(scene, camera_obj, layout, RenderOptions(engine, samples, denoise, device))
    return PreviewJob(setup, model, table, preview_image_name(camera_obj), filepath or "", fill, report, started)


def render_preview(scene: bpy.types.Scene, camera_obj: bpy.types.Object, filepath: str | None = None,
                   samples: int | None = None, scale: float | None = None, supersample: float | None = None,
                   fill=(0.0, 0.0, 0.0, 1.0), max_pixels: int = core.DEFAULT_MAX_PIXELS, kinds=None,
                   progress: Progress | None = None, engine: str = CYCLES, quick: bool = False,
                   denoise: bool | None = None, device: str = "AUTO") -> PreviewResult:
    """Render what calibration camera ``camera_obj`` sees, with its distortion (blocking).

    The preview is ``scale`` times the calibrated resolution (default 1); it is stored in the
    image data-block ``"<camera> preview"`` and, when ``filepath`` is given, written there (PNG
    and TIFF in 16 bits). ``engine`` is CYCLES (default; on the preferences' GPU when they have
    one, unless ``device="CPU"``), WORKBENCH or EEVEE (refused without a GPU). ``quick`` is the
    quick preset (``QUICK``: half size, 4 samples, denoised); explicit options win over it.
    Repeated previews of the same camera at the same settings reuse its layout and remap.
    Raises CalibrationError for an object that is not a calibration camera. The steps are
    ``prepare``, ``PreviewJob.render``, ``finish`` and ``cleanup``.
    """
    job = prepare(scene, camera_obj, filepath, samples, scale, supersample, fill, max_pixels, kinds, progress,
                  engine, quick, denoise, device)
    try:
        job.render()
        return job.finish()
    finally:
        job.cleanup()

# --------------------------------------------------------------------------------------------
# the command line


def _camera_of_rig(scene, imu, index: int, file: str) -> bpy.types.Object:
    cameras = [o for o in binding.rig_members(scene, imu)
               if binding.role(o) == binding.ROLE_CAMERA and o.calibration.index == index]
    if not cameras:
        raise CalibrationError(f"rig {imu.name!r} has no camera {index}", f"cameras[{index}]", file)
    return cameras[0]


def preview_file(calibration_path: str, camera_index: int = 0, scene_blend: str | None = None,
                 output_png: str = "preview.png", samples: int | None = None, scale: float | None = None,
                 supersample: float | None = None, fill=(0.0, 0.0, 0.0, 1.0),
                 progress: Progress | None = None, engine: str = CYCLES, quick: bool = False,
                 device: str = "AUTO") -> batch.FileResult:
    """``preview IN --camera N --scene X.blend -o OUT.png``: open X.blend (without it, an empty
    scene: no start-up cube around the camera), use the rig imported from IN or else import IN
    into it (never another rig of the scene), render camera N's distorted view and write OUT.png.
    Nothing is saved into X.blend.

    Bad input gives a failed FileResult whose CalibrationError names the file and field; it is
    found before any scene is opened, and so is an engine that cannot render here.
    """
    name = os.path.basename(calibration_path)
    try:
        files.check_image_output(output_png, "the preview")
        calibration, _found = batch.load_any(calibration_path)
        if not 0 <= camera_index < len(calibration.cameras):
            raise CalibrationError(f"has no camera {camera_index} ({len(calibration.cameras)} camera(s))",
                                   "cameras", name)
        core.preview_model(calibration.cameras[camera_index].to_json(),
                           scale if scale is not None else QUICK["scale"] if quick else 1.0, f"cameras[{camera_index}]")
        check_engine(engine)
        if scene_blend:
            scene = binding.open_blend(scene_blend)
        else:
            bpy.ops.wm.read_homefile(use_empty=True)
            scene = bpy.context.scene
        imu = binding.rig_imported_from(scene, calibration_path, name,
                                        "render one with the operator calibration.render_preview")
        imported = imu is None
        if imported:
            stem = os.path.splitext(name)[0]
            imu = binding.build_rig(bpy.context, calibration, stem, os.path.abspath(calibration_path))
        bpy.context.view_layer.update()
        camera_obj = _camera_of_rig(scene, imu, camera_index, name)
        result = render_preview(scene, camera_obj, output_png, samples=samples, scale=scale, supersample=supersample,
                                fill=fill, progress=progress, engine=engine, quick=quick, device=device)
        details = dict(result.details)
        details.update({"summary": f"{camera_obj.name}: {result.summary()}", "camera": camera_index,
                        "rig": imu.name, "imported": imported, "seconds": result.seconds})
        return batch.FileResult(calibration_path, True, "json", outputs=[output_png], details=details,
                                warnings=list(result.warnings))
    except CalibrationError as err:
        return batch.FileResult(calibration_path, False, error=err if err.file else err.with_file(name))
    except OSError as err:
        return batch.FileResult(calibration_path, False,
                                error=CalibrationError(f"cannot write: {err.strerror}", file=os.path.basename(output_png)))
