"""The room of a synthetic recording in the scene (its geometry from ``addon/synthetic/room.py``).

Every surface is emissive (no lights, no bounces): what a pixel shows does not depend on Cycles'
light sampling, so the features are the same from frame to frame and only the anti-aliasing
of edges varies with the samples. The texture is a seeded image (``core.texture``: three scales
of random grey cells, 4 m a tile, box-projected on the axis-aligned faces): an image lookup
costs Cycles far less than procedural cells would at every sample. Made and taken away as the
target plane is: ``remove()`` leaves no object, mesh, material or image behind.
"""

from __future__ import annotations

import bpy
import numpy as np

from . import binding, compat
from ..addon.synthetic import room as core

ROOM_NAME = "calibration room (recording)"

# a box's faces as quads of its corner indices (corner k has bit 0 x, bit 1 y, bit 2 z high),
# wound outward; the room's are turned inward
_FACES = ((0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5))


def _box_mesh(name: str, box: core.Box, inward: bool) -> bpy.types.Mesh:
    corners = [tuple(np.where([k & 1, k & 2, k & 4], box.high, box.low)) for k in range(8)]
    faces = [tuple(reversed(f)) if inward else f for f in _FACES]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(corners, [], faces)
    return mesh


def _material(seed: int, images: list) -> bpy.types.Material:
    texels = core.texture(seed)
    size = texels.shape[0]
    image = bpy.data.images.new(ROOM_NAME, size, size, alpha=False)
    images.append(image)
    image.colorspace_settings.name = "Non-Color"  # the greys are linear emission values (set first: it resets the pixels)
    pixels = np.empty((size, size, 4), dtype=np.float32)
    pixels[..., :3] = texels[..., None]
    pixels[..., 3] = 1.0
    image.pixels.foreach_set(pixels.ravel())
    image.pack()
    material = bpy.data.materials.new(ROOM_NAME)
    tree = compat.shader_node_tree(material)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    coords = nodes.new("ShaderNodeTexCoord")
    mapping = nodes.new("ShaderNodeMapping")
    mapping.inputs["Scale"].default_value = (1.0 / core.TEXTURE_METRES,) * 3
    links.new(coords.outputs["Object"], mapping.inputs["Vector"])
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.projection = "BOX"  # the faces are axis-aligned: each takes the texture across its plane
    tex.interpolation = "Linear"
    tex.extension = "REPEAT"
    links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
    emission = nodes.new("ShaderNodeEmission")
    links.new(tex.outputs["Color"], emission.inputs["Color"])
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(emission.outputs["Emission"], out.inputs["Surface"])
    return material


class TemporaryBlocks:
    """Data-blocks a recording adds to the scene for its frames: ``_make(*args)`` builds them,
    recording each in ``objects``, ``meshes``, ``materials`` or ``images``; ``remove()`` takes
    every one away again (also when ``_make`` fails half-way)."""

    def __init__(self, *args):
        self.objects, self.meshes, self.materials, self.images = [], [], [], []
        try:
            self._make(*args)
        except BaseException:
            self.remove()
            raise

    def _make(self, *args):
        raise NotImplementedError

    def remove(self):
        for collection, items in ((bpy.data.objects, self.objects), (bpy.data.meshes, self.meshes),
                                  (bpy.data.materials, self.materials), (bpy.data.images, self.images)):
            for item in items:
                try:
                    collection.remove(item)
                except (ReferenceError, RuntimeError):
                    pass
            items.clear()


class RoomInScene(TemporaryBlocks):
    """The room's objects, meshes and material in ``scene``: ``RoomInScene(scene, room,
    world_to_scene, unit)``; ``remove()`` takes them away."""

    def _make(self, scene: bpy.types.Scene, room: core.Room, world_to_scene: np.ndarray, unit: float):
        material = _material(room.seed, self.images)
        self.materials.append(material)
        matrix = world_to_scene.copy()
        matrix[:3, :] = matrix[:3, :] / unit  # the meshes are in metres, the scene in its units
        for box, inward in [(room.inside, True)] + [(b, False) for b in room.furniture]:
            name = f"{ROOM_NAME}: {box.name}"
            mesh = _box_mesh(name, box, inward)
            self.meshes.append(mesh)
            mesh.materials.append(material)
            obj = bpy.data.objects.new(name, mesh)
            self.objects.append(obj)
            scene.collection.objects.link(obj)
            obj.matrix_world = binding.to_blender(matrix)
