"""Field-of-view meshes: a camera's valid region drawn as a frustum in the scene."""

from __future__ import annotations

import math

import bpy
import numpy as np
from mathutils import Matrix

from ...addon.errors import CalibrationError
from .units import OPENCV_TO_BLENDER_CAMERA, metres_per_unit
from .cameras import ROLE_CAMERA, camera_entry, role


# --------------------------------------------------------------------------------------------
# what each lens really sees


def show_field_of_view(scene: bpy.types.Scene, camera_obj: bpy.types.Object, distance_m: float,
                       display: str = "WIRE", count: int = 256) -> bpy.types.Object:
    """The mesh ``<camera>_fov`` under ``camera_obj``: the cone of the rays that reach the image
    border (or the edge of the lens's valid region), from the calibration's own camera model,
    ``distance_m`` metres long; made, or remade in place. Not a rig object: export ignores it."""
    from ...addon.lenses import camera_models, field_of_view

    if role(camera_obj) != ROLE_CAMERA:
        raise CalibrationError(f"{camera_obj.name!r} is not a camera of a calibration rig")
    if not (math.isfinite(distance_m) and distance_m > 0):
        raise CalibrationError(f"the distance must be a positive number of metres, not {distance_m!r}")
    model = camera_models.camera_model_from_json(camera_entry(camera_obj).to_json(), camera_obj.name)
    _pixels, rays = field_of_view.outline(model, count, camera_obj.name)
    vertices, faces = field_of_view.cone_mesh(rays, distance_m / metres_per_unit(scene))
    obj = guide_mesh(f"{camera_obj.name}_fov", camera_obj, vertices, faces, display, (0.2, 0.6, 1.0, 0.25))
    obj["calibration_fov"] = {"distance_m": float(distance_m), "widest_deg": field_of_view.widest_angle_deg(rays)}
    return obj


def guide_mesh(name: str, camera_obj: bpy.types.Object, vertices: np.ndarray, faces, display: str,
               colour: tuple) -> bpy.types.Object:
    """The mesh object ``name`` under ``camera_obj`` from ``vertices`` in the camera's OpenCV
    frame (scene units): a viewport guide, not rendered, not selectable; made, or remade in place."""
    vertices = vertices @ OPENCV_TO_BLENDER_CAMERA[:3, :3].T  # Blender's camera looks down -Z, Y up
    obj = bpy.data.objects.get(name)
    if obj is not None and (obj.type != "MESH" or obj.parent != camera_obj):
        obj = None  # a name taken by something else: make our own beside it
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, v)) for v in vertices], [], faces)
    mesh.update()
    if obj is None:
        obj = bpy.data.objects.new(name, mesh)
        for collection in camera_obj.users_collection:
            collection.objects.link(obj)
        obj.parent = camera_obj
        obj.hide_select = True
    else:
        old, obj.data = obj.data, mesh
        if old.users == 0:
            bpy.data.meshes.remove(old)
    obj.matrix_parent_inverse = Matrix.Identity(4)
    obj.matrix_basis = Matrix.Identity(4)
    obj.display_type = display
    obj.hide_render = True  # a guide in the viewport, not part of what the cameras see
    obj.show_transparent = True
    obj.color = colour
    return obj
