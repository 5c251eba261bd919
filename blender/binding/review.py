"""What the review leaves on a rig: rectified rigs, stereo check results and their images."""

from __future__ import annotations

import json

import bpy
import numpy as np

from ...addon.calibration.document import Calibration
from .cameras import ROLE_CAMERA, ROLE_IMU, ROLE_OUTPUT, _snapshot, role
from .rig_index import _sorted_cameras, object_in_scene, rig_members
from .rig import build_rig, rig_to_update, update_rig
from .field_of_view import show_field_of_view


# --------------------------------------------------------------------------------------------
# review: the rectified pair as a rig of its own, undistorted photos as camera backgrounds

RECTIFICATION_KEY = "calibration_rectification"


RECTIFIED_FROM_KEY = "calibration_rectified_from"


STEREO_CHECK_KEY = "calibration_stereo_check"


#: the rectified rig is drawn in this colour (RGBA), in front of the original
GHOST_COLOUR = (1.0, 0.45, 0.05, 0.3)


def rectified_rig_name(imu: bpy.types.Object) -> str:
    """``"<collection> rectified"``: the collection the rectified rig of ``imu``'s rig goes in."""
    base = imu.users_collection[0].name if imu.users_collection else imu.name
    return f"{base} rectified"


def add_rectified_rig(context: bpy.types.Context, imu: bpy.types.Object, rectified: Calibration,
                      figures: dict, frustum_m: float) -> bpy.types.Object:
    """The rectified calibration as a rig of its own (collection ``"<name> rectified"``, made or
    updated in place), its IMU at ``imu``'s pose, drawn as a ghost (in front, in another colour,
    with pinhole frustums ``frustum_m`` long), ``figures`` kept on its IMU for the sidebar. The
    scene camera and render resolution stay as they were."""
    scene, render = context.scene, context.scene.render
    kept = (scene.camera, render.resolution_x, render.resolution_y, render.pixel_aspect_x, render.pixel_aspect_y)
    name = rectified_rig_name(imu)
    existing = rig_to_update(scene, name)
    target = update_rig(context, existing, rectified) if existing is not None else build_rig(context, rectified, name)
    target.parent = None
    target.matrix_world = imu.matrix_world.copy()
    context.view_layer.update()
    members = rig_members(scene, target)
    for obj in members:
        if role(obj) in (ROLE_CAMERA, ROLE_OUTPUT):
            _snapshot(target, obj)  # where they are now is where the rectified file puts them
        obj.show_in_front = True
        obj.color = GHOST_COLOUR
    for obj in _sorted_cameras(members):
        fov = show_field_of_view(scene, obj, frustum_m, "SOLID", count=64)
        fov.color = GHOST_COLOUR
        fov.show_in_front = True
        material = bpy.data.materials.get("calibration rectified ghost") or bpy.data.materials.new("calibration rectified ghost")
        material.diffuse_color = GHOST_COLOUR  # Solid shading shows the material's viewport colour
        fov.data.materials.clear()
        fov.data.materials.append(material)
    target[RECTIFICATION_KEY] = json.dumps(figures)
    target[RECTIFIED_FROM_KEY] = imu.name
    scene.camera = kept[0]
    render.resolution_x, render.resolution_y, render.pixel_aspect_x, render.pixel_aspect_y = kept[1:]
    return target


def rectified_from(scene: bpy.types.Scene, imu: bpy.types.Object) -> bpy.types.Object | None:
    """The IMU of the rig a rectified rig was made from (None for a rig that is not one, or
    whose original is gone)."""
    name = imu.get(RECTIFIED_FROM_KEY)
    source = object_in_scene(scene, name) if isinstance(name, str) and name else None
    return source if source is not None and role(source) == ROLE_IMU and source != imu else None


def rectification_figures_of(imu: bpy.types.Object | None) -> dict | None:
    """What ``add_rectified_rig`` kept on a rectified rig's IMU (None for another rig)."""
    text = imu.get(RECTIFICATION_KEY) if imu is not None else None
    return json.loads(text) if isinstance(text, str) and text else None


def store_stereo_check(imu: bpy.types.Object, report: dict) -> None:
    """The last stereo check's figures, on the rig it checked."""
    keys = ("passed", "threshold_px", "matches", "vertical_disparity_rms_px", "vertical_disparity_median_px",
            "vertical_disparity_p95_px", "method", "epipolar_lines", "seconds")
    imu[STEREO_CHECK_KEY] = json.dumps({k: report.get(k) for k in keys})


def stereo_check_of(imu: bpy.types.Object | None) -> dict | None:
    text = imu.get(STEREO_CHECK_KEY) if imu is not None else None
    return json.loads(text) if isinstance(text, str) and text else None


def store_image(name: str, image: np.ndarray) -> bpy.types.Image:
    """An OpenCV image (grey, BGR or BGRA; 8 or 16 bits) in the image data-block ``name``
    (replaced when it has another size), packed so that it is saved with the .blend."""
    rgba = np.ones(image.shape[:2] + (4,), np.float32)
    scale = 65535.0 if image.dtype == np.uint16 else 255.0
    if image.ndim == 2:
        rgba[:, :, :3] = (image / scale)[:, :, None]
    else:
        rgba[:, :, :3] = image[:, :, 2::-1] / scale
        if image.shape[2] == 4:
            rgba[:, :, 3] = image[:, :, 3] / scale
    height, width = image.shape[:2]
    sixteen = image.dtype == np.uint16
    found = bpy.data.images.get(name)
    if found is not None and (found.source != "GENERATED" or tuple(found.size) != (width, height)
                              or found.is_float != sixteen):
        bpy.data.images.remove(found)
        found = None
    if found is None:
        found = bpy.data.images.new(name, width, height, alpha=True, float_buffer=sixteen)
        if sixteen:
            found.colorspace_settings.name = "sRGB"  # a photo's values, not linear light
    found.pixels.foreach_set(np.ascontiguousarray(rgba[::-1]).ravel())  # Blender's rows go bottom up
    found.update()
    found.pack()
    return found


def set_background_image(camera_obj: bpy.types.Object, image: bpy.types.Image) -> None:
    """``image`` as the camera's background, stretched over its frame (the calibrated image),
    replacing a background with that image; looking through the camera shows it."""
    data = camera_obj.data
    background = next((b for b in data.background_images if b.image == image), None)
    # an earlier undistorted photo of another size or depth was replaced: its entry is empty now
    background = background or next((b for b in data.background_images if b.source == "IMAGE" and b.image is None), None)
    if background is None:
        background = data.background_images.new()
    background.image = image
    background.source = "IMAGE"
    background.frame_method = "STRETCH"
    background.alpha = 1.0
    background.display_depth = "BACK"
    data.show_background_images = True
