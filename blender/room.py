"""The room of a synthetic recording in the scene (its geometry from ``addon/synthetic/room.py``).

Every surface is emissive (no lights, no bounces): what a pixel shows does not depend on Cycles'
light sampling, so the features are the same from frame to frame and only the anti-aliasing
of edges varies with the samples. The texture is procedural and non-repetitive: two scales of
Voronoi cells, each cell a random grey, multiplied (cells of about 25 cm and 6 cm, corners at
every junction), offset by the seed. Made and taken away as the target plane is: ``remove()``
leaves no object, mesh or material behind.
"""

from __future__ import annotations

import bpy
import numpy as np

from . import binding, compat
from ..addon.synthetic import room as core

ROOM_NAME = "calibration room (recording)"
COARSE_CELLS = 4.0  # Voronoi cells per metre
FINE_CELLS = 16.0
DARK, LIGHT = 0.04, 0.85  # emission of the darkest and lightest grey (the target's white is 1)

# a box's faces as quads of its corner indices (corner k has bit 0 x, bit 1 y, bit 2 z high),
# wound outward; the room's are turned inward
_FACES = ((0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5))


def _box_mesh(name: str, box: core.Box, inward: bool) -> bpy.types.Mesh:
    corners = [tuple(np.where([k & 1, k & 2, k & 4], box.high, box.low)) for k in range(8)]
    faces = [tuple(reversed(f)) if inward else f for f in _FACES]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(corners, [], faces)
    return mesh


def _material(seed: int) -> bpy.types.Material:
    material = bpy.data.materials.new(ROOM_NAME)
    tree = compat.shader_node_tree(material)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    coords = nodes.new("ShaderNodeTexCoord")
    mapping = nodes.new("ShaderNodeMapping")
    rng = np.random.default_rng([seed, 0x54455854])  # "TEXT"
    mapping.inputs["Location"].default_value = tuple(rng.uniform(-100.0, 100.0, 3))
    links.new(coords.outputs["Object"], mapping.inputs["Vector"])
    greys = []
    for cells in (COARSE_CELLS, FINE_CELLS):
        voronoi = nodes.new("ShaderNodeTexVoronoi")
        voronoi.inputs["Scale"].default_value = cells
        links.new(mapping.outputs["Vector"], voronoi.inputs["Vector"])
        grey = nodes.new("ShaderNodeRGBToBW")
        links.new(voronoi.outputs["Color"], grey.inputs["Color"])
        greys.append(grey)
    product = nodes.new("ShaderNodeMath")
    product.operation = "MULTIPLY"
    links.new(greys[0].outputs["Val"], product.inputs[0])
    links.new(greys[1].outputs["Val"], product.inputs[1])
    # the product of two uniform greys crowds near 0: spread it back over DARK..LIGHT
    spread = nodes.new("ShaderNodeMapRange")
    spread.inputs["From Min"].default_value = 0.0
    spread.inputs["From Max"].default_value = 0.45
    spread.inputs["To Min"].default_value = DARK
    spread.inputs["To Max"].default_value = LIGHT
    spread.clamp = True
    links.new(product.outputs["Value"], spread.inputs["Value"])
    emission = nodes.new("ShaderNodeEmission")
    links.new(spread.outputs["Result"], emission.inputs["Color"])
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(emission.outputs["Emission"], out.inputs["Surface"])
    return material


class RoomInScene:
    """The room's objects, meshes and material in ``scene``; ``remove()`` takes them away."""

    def __init__(self, scene: bpy.types.Scene, room: core.Room, world_to_scene: np.ndarray, unit: float):
        self.objects, self.meshes, self.materials = [], [], []
        try:
            self._make(scene, room, world_to_scene, unit)
        except BaseException:
            self.remove()
            raise

    def _make(self, scene, room, world_to_scene, unit):
        material = _material(room.seed)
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

    def remove(self):
        for collection, items in ((bpy.data.objects, self.objects), (bpy.data.meshes, self.meshes),
                                  (bpy.data.materials, self.materials)):
            for item in items:
                try:
                    collection.remove(item)
                except (ReferenceError, RuntimeError):
                    pass
            items.clear()
