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
