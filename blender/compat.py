"""What differs between the Blender releases this extension supports (4.2 LTS to 5.3), in one
place: one function per difference, named for what it does, so that the rest of the code reads
as if there were one Blender. Nothing else checks a version or probes for an attribute.
The noise headless Blender makes on a machine without a GPU is filtered here too."""

from __future__ import annotations

import contextlib
import os
import sys
import threading

import bpy


def _has_media_type(image_settings: bpy.types.ImageFormatSettings) -> bool:
    # Blender 5.0 put a media type (image, multilayer, video) above the file format, and offers
    # only the formats of the chosen type
    return hasattr(image_settings, "media_type")


def image_format_attributes(image_settings: bpy.types.ImageFormatSettings) -> tuple[str, ...]:
    """The attributes that choose a still image's file format, in the order to set them back."""
    return (("media_type",) if _has_media_type(image_settings) else ()) + ("file_format",)


def set_still_image_format(image_settings: bpy.types.ImageFormatSettings, file_format: str) -> None:
    """Make the render output one still image of ``file_format`` (e.g. ``"PNG"``)."""
    if _has_media_type(image_settings):
        image_settings.media_type = "IMAGE"
    image_settings.file_format = file_format


def shader_node_tree(data_block):
    """The shader node tree of a material or world (Blender 5.0 gives every new one a node tree
    and deprecates ``use_nodes``; earlier releases make the tree when ``use_nodes`` is set)."""
    if data_block.node_tree is None:
        data_block.use_nodes = True
    return data_block.node_tree


def _engine_ids() -> set[str]:
    render = bpy.types.RenderSettings.bl_rna.properties["engine"]
    return {item.identifier for item in render.enum_items}


def eevee_engine() -> str:
    """EEVEE's engine id: ``BLENDER_EEVEE_NEXT`` on 4.2 to 4.5, ``BLENDER_EEVEE`` from 5.0."""
    return "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in _engine_ids() else "BLENDER_EEVEE"


#: what headless Blender prints on stderr (fd 2, from C) while it looks for an OpenGL context its
#: EGL accepts, once per process, on a machine without a GPU (a software OpenGL): harmless
EGL_NOISE = b"EGL Error (0x3009): EGL_BAD_MATCH"


def _relay(read_end: int, stderr: int) -> None:
    """Copy lines from ``read_end`` to ``stderr`` as they come, but for the EGL noise."""
    pending = b""
    while chunk := os.read(read_end, 65536):
        lines = (pending + chunk).split(b"\n")
        pending = lines.pop()
        kept = b"".join(line + b"\n" for line in lines if not line.startswith(EGL_NOISE))
        while kept:
            kept = kept[os.write(stderr, kept):]
    if pending and not pending.startswith(EGL_NOISE):
        os.write(stderr, pending)
    os.close(read_end)


@contextlib.contextmanager
def gpu_work_quietly():
    """Around work that may start Blender's GPU context (a Workbench or EEVEE render,
    ``gpu.init``) in background mode: stderr, at the descriptor, goes through a filter that drops
    the ``EGL_NOISE`` lines and passes everything else on at once (a real error is still seen
    as it happens). In the UI, or without usable descriptors, nothing changes."""
    if not bpy.app.background or os.name != "posix":
        yield
        return
    sys.stderr.flush()
    try:
        stderr = os.dup(2)
        read_end, write_end = os.pipe()
        os.dup2(write_end, 2)
        os.close(write_end)
    except OSError:
        yield
        return
    relay = threading.Thread(target=_relay, args=(read_end, stderr), name="stderr without EGL noise", daemon=True)
    relay.start()  # Blender's render releases the GIL: the relay keeps the pipe drained
    try:
        yield
    finally:
        sys.stderr.flush()
        os.dup2(stderr, 2)  # the pipe's last write end closes: the relay reads its end and stops
        relay.join()
        os.close(stderr)


def render_still(scene: bpy.types.Scene) -> None:
    """Render ``scene``'s camera into its output path, blocking (``bpy.ops.render.render`` EXEC:
    no render job, no render view), without the EGL noise."""
    with gpu_work_quietly():
        bpy.ops.render.render(write_still=True, scene=scene.name)


def gpu_device() -> tuple[str, str] | None:
    """(device type, renderer) of the GPU module's OpenGL/Vulkan/Metal device, e.g.
    ``("SOFTWARE", "llvmpipe ...")`` or ``("NVIDIA", "NVIDIA GeForce ...")``; None when this
    Blender cannot tell. In background mode 5.x initialises the GPU module on request
    (``gpu.init``); 4.x offers no GPU information there."""
    import gpu

    if bpy.app.background and hasattr(gpu, "init"):
        try:
            with gpu_work_quietly():
                gpu.init()
        except (SystemError, RuntimeError):
            return None
    try:
        return gpu.platform.device_type_get(), gpu.platform.renderer_get()
    except (SystemError, RuntimeError, AttributeError):
        return None
