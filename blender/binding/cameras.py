"""Camera entries: the calibration a camera object carries (its JSON entry and pose snapshot),
the object roles, and applying intrinsics and resolutions to Blender cameras."""

from __future__ import annotations

import functools
import json

import bpy
import numpy as np

from ...addon.calibration import document
from ...addon.lenses import intrinsics
from ...addon.calibration.document import Camera
from .units import imu_to_sensor_from_scene, relative_pose, sensor_edit


ROLE_IMU = "IMU"


ROLE_CAMERA = "CAMERA"


ROLE_OUTPUT = "OUTPUT"


ROLE_AXES = "AXES"


# --------------------------------------------------------------------------------------------
# what an object carries


def role(obj: bpy.types.Object | None) -> str:
    return obj.calibration.role if obj is not None and hasattr(obj, "calibration") else "NONE"


def camera_entry(obj: bpy.types.Object) -> Camera:
    """The exact calibration of a camera object (its intrinsics and imported extrinsics)."""
    return _parsed_entry(obj.calibration.data_json, obj.name)


@functools.lru_cache(maxsize=512)
def _parsed_entry(text: str, name: str) -> Camera:
    # a panel draw reads each entry several times: parse each text once (a Camera is immutable)
    return document.parse_camera(json.loads(text), name)


def set_camera_entry(obj: bpy.types.Object, camera: Camera, scene: bpy.types.Scene | None = None) -> None:
    obj.calibration.data_json = json.dumps(camera.to_json())
    apply_intrinsics(obj, camera, scene)


def _snapshot(imu: bpy.types.Object, obj: bpy.types.Object) -> None:
    obj.calibration.rest_pose_json = json.dumps(relative_pose(imu, obj).ravel().tolist())


def _current_imu_to_sensor(imu, obj, scene, stored: np.ndarray | None, flip: bool) -> tuple[np.ndarray, bool]:
    """``stored`` (the float64 pose the object was given) moved by the object's edit since, and
    whether it is unedited; read from the scene when there is nothing stored."""
    edit = sensor_edit(imu, obj, scene) if stored is not None else None
    if edit is None:
        return imu_to_sensor_from_scene(imu, obj, scene, flip), False
    return edit.applied_to(stored), edit.untouched


def _stored_imu_to_output(obj: bpy.types.Object) -> np.ndarray | None:
    text = obj.calibration.data_json
    return np.array(json.loads(text), dtype=np.float64) if text else None


def current_imu_to_camera(imu: bpy.types.Object, obj: bpy.types.Object, scene) -> tuple[np.ndarray, bool]:
    """``imuToCamera`` of a camera object now, and whether it is the imported one unchanged."""
    return _current_imu_to_sensor(imu, obj, scene, camera_entry(obj).imu_to_camera_matrix, flip=True)


def current_imu_to_output(imu: bpy.types.Object, obj: bpy.types.Object, scene) -> tuple[np.ndarray, bool]:
    return _current_imu_to_sensor(imu, obj, scene, _stored_imu_to_output(obj), flip=False)


# --------------------------------------------------------------------------------------------
# intrinsics on Blender cameras


def blender_settings_for(camera: Camera) -> intrinsics.BlenderCameraSettings:
    """The Blender camera and render settings that show ``camera``'s pinhole part."""
    return intrinsics.pinhole_to_blender(intrinsics.pinhole_part(camera))


def apply_intrinsics(obj: bpy.types.Object, camera: Camera | None = None, scene=None) -> None:
    """Set the Blender camera of ``obj`` to the calibration's pinhole part.

    The render resolution and pixel aspect are per scene: they are set too when ``scene`` is
    given (the scene whose camera this is).
    """
    settings = blender_settings_for(camera or camera_entry(obj))
    data = obj.data
    data.type = "PERSP"
    data.lens_unit = "MILLIMETERS"
    data.sensor_fit = settings.sensor_fit
    data.sensor_width = settings.sensor_width
    data.lens = settings.lens
    data.shift_x = settings.shift_x
    data.shift_y = settings.shift_y
    if scene is not None:
        apply_resolution(scene, settings)


def camera_in_sync(obj: bpy.types.Object) -> bool:
    """Whether the Blender camera still shows the calibration (nobody changed lens or shift)."""
    settings = blender_settings_for(camera_entry(obj))
    data = obj.data
    close = lambda a, b: abs(a - b) <= 1e-6 * max(1.0, abs(b))  # float32 storage
    return (
        data.type == "PERSP"
        and data.sensor_fit == settings.sensor_fit
        and close(data.lens, settings.lens)
        and close(data.sensor_width, settings.sensor_width)
        and close(data.shift_x, settings.shift_x)
        and close(data.shift_y, settings.shift_y)
    )


def apply_resolution(scene: bpy.types.Scene, settings: intrinsics.BlenderCameraSettings) -> None:
    render = scene.render
    render.resolution_x = settings.resolution_x
    render.resolution_y = settings.resolution_y
    render.resolution_percentage = 100
    render.pixel_aspect_x = settings.pixel_aspect_x
    render.pixel_aspect_y = settings.pixel_aspect_y


def apply_scene_resolution(scene: bpy.types.Scene, obj: bpy.types.Object) -> None:
    """The resolution and pixel aspect of a calibrated camera, on its scene (only if they differ)."""
    settings = blender_settings_for(camera_entry(obj))
    render = scene.render
    now = (render.resolution_x, render.resolution_y, render.pixel_aspect_x, render.pixel_aspect_y)
    wanted = (settings.resolution_x, settings.resolution_y, settings.pixel_aspect_x, settings.pixel_aspect_y)
    if any(abs(a - b) > 1e-6 for a, b in zip(now, wanted)) or render.resolution_percentage != 100:
        apply_resolution(scene, settings)


def look_through(scene: bpy.types.Scene, obj: bpy.types.Object) -> None:
    """Make ``obj`` the scene camera, with the resolution and pixel aspect it needs."""
    scene.camera = obj
    if role(obj) == ROLE_CAMERA:
        apply_intrinsics(obj, scene=scene)


def blender_camera_settings(obj: bpy.types.Object, scene: bpy.types.Scene) -> intrinsics.BlenderCameraSettings:
    """What a Blender camera and its scene's render settings say, for :func:`intrinsics.blender_to_pinhole`."""
    data, render = obj.data, scene.render
    return intrinsics.BlenderCameraSettings(
        lens=float(data.lens),
        sensor_width=float(data.sensor_height if data.sensor_fit == "VERTICAL" else data.sensor_width),
        sensor_fit=data.sensor_fit,
        shift_x=float(data.shift_x),
        shift_y=float(data.shift_y),
        resolution_x=int(render.resolution_x * render.resolution_percentage / 100),
        resolution_y=int(render.resolution_y * render.resolution_percentage / 100),
        pixel_aspect_x=float(render.pixel_aspect_x),
        pixel_aspect_y=float(render.pixel_aspect_y),
    )
