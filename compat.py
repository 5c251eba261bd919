"""What differs between the Blender releases this extension supports (4.2 LTS to 5.3), in one
place: one function per difference, named for what it does, so that the rest of the code reads
as if there were one Blender. Nothing else checks a version or probes for an attribute."""

from __future__ import annotations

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


def gpu_device() -> tuple[str, str] | None:
    """(device type, renderer) of the GPU module's OpenGL/Vulkan/Metal device, e.g.
    ``("SOFTWARE", "llvmpipe ...")`` or ``("NVIDIA", "NVIDIA GeForce ...")``; None when this
    Blender cannot tell. In background mode 5.x initialises the GPU module on request
    (``gpu.init``); 4.x offers no GPU information there."""
    import gpu

    if bpy.app.background and hasattr(gpu, "init"):
        try:
            gpu.init()
        except (SystemError, RuntimeError):
            return None
    try:
        return gpu.platform.device_type_get(), gpu.platform.renderer_get()
    except (SystemError, RuntimeError, AttributeError):
        return None
