"""The scene binding: calibration document <-> Blender objects.

This module alone knows how a calibration lives in a scene:

- the OpenCV-to-Blender camera axis flip ``diag(1, -1, -1)`` (OpenCV looks down +Z with Y
  down, a Blender camera down -Z with Y up);
- the scene unit scale (the file is in metres, a CAD scene may be in millimetres);
- the float64 bookkeeping: Blender keeps transforms in float32, so each object carries the
  exact JSON of what it was imported from plus a snapshot of the pose it was given (as Blender
  holds it). An object whose pose still matches its snapshot exports its original numbers
  bit-for-bit; one that was moved or turned exports its original pose with that edit (read
  from the float32 matrices, ``sensor_edit``) applied in float64: a move keeps the rotation
  bit-for-bit, a turn about its own centre keeps the centre.

The rig: an IMU empty (the root), one camera object per ``cameras[]`` entry and an ``output``
empty when the file has ``imuToOutput``, all in one collection, parented to the IMU.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import uuid
from typing import Iterable

import bpy
import numpy as np
from mathutils import Matrix

from .addon import document, extrinsics, files, intrinsics
from .addon.extrinsics import camera_to_camera
from .addon.document import Calibration, Camera
from .addon.errors import CalibrationError
from .addon.transforms import edited_imu_to_sensor, invert_rigid, nearest_rotation, rigid, rigid_part, sensor_centre

#: the OpenCV camera frame expressed in a Blender camera's frame, and back (its own inverse)
OPENCV_TO_BLENDER_CAMERA = np.diag([1.0, -1.0, -1.0, 1.0])

ROLE_IMU = "IMU"
ROLE_CAMERA = "CAMERA"
ROLE_OUTPUT = "OUTPUT"
ROLE_AXES = "AXES"

#: the float32 round-off of a pose read from world matrices, relative to their largest entry:
#: each world matrix entry is a float32 sum of products (parent @ local, a Euler rotation made a
#: matrix), a few roundings of 2**-24 each (4 at most, measured over random rigs and edits), so
#: an untouched object's pose differs from its snapshot by less; a change above it is an edit
_FLOAT32_NOISE = 16.0 * 2.0**-24
#: float64 round-off allowed between two computations of the same product of rigid transforms
_FLOAT64_NOISE = 64.0 * 2.0**-53


# --------------------------------------------------------------------------------------------
# units and matrices


def metres_per_unit(scene: bpy.types.Scene) -> float:
    """How many metres one Blender unit is in ``scene`` (its unit scale), as it was typed: Blender
    stores it in float32 (0.001 as 0.0010000000475), read back here as the shortest decimal that
    float32 number stands for (0.001), so that an edit in millimetres is converted exactly."""
    scale = float(str(np.float32(scene.unit_settings.scale_length)))
    return scale if scale > 0 and math.isfinite(scale) else 1.0


def to_numpy(matrix: Matrix) -> np.ndarray:
    return np.array([list(row) for row in matrix], dtype=np.float64)


def to_blender(matrix: np.ndarray) -> Matrix:
    return Matrix([list(map(float, row)) for row in np.asarray(matrix)])


def _scaled_translation(matrix: np.ndarray, factor: float) -> np.ndarray:
    out = np.array(matrix, dtype=np.float64)
    out[:3, 3] *= factor
    return out


def sensor_in_imu_units(imu_to_sensor: np.ndarray, scene: bpy.types.Scene, flip: bool) -> np.ndarray:
    """The pose of a sensor in the IMU frame, in Blender units, as a Blender object matrix."""
    sensor_to_imu = invert_rigid(imu_to_sensor)
    sensor_to_imu = _scaled_translation(sensor_to_imu, 1.0 / metres_per_unit(scene))
    return sensor_to_imu @ OPENCV_TO_BLENDER_CAMERA if flip else sensor_to_imu


def relative_pose(imu: bpy.types.Object, obj: bpy.types.Object) -> np.ndarray:
    """``obj``'s world pose in the IMU's frame, rigid parts only, in Blender units."""
    return invert_rigid(rigid_part(to_numpy(imu.matrix_world))) @ rigid_part(to_numpy(obj.matrix_world))


def imu_to_sensor_from_scene(imu: bpy.types.Object, obj: bpy.types.Object, scene, flip: bool) -> np.ndarray:
    """``imuToCamera`` (or ``imuToOutput``) from the world matrices as they are now, in metres."""
    return _imu_to_sensor(relative_pose(imu, obj), scene, flip)


def _imu_to_sensor(sensor_to_imu: np.ndarray, scene, flip: bool) -> np.ndarray:
    """``imuToCamera`` (``flip``) or ``imuToOutput`` from a sensor's pose in the IMU frame (Blender units)."""
    if flip:
        sensor_to_imu = sensor_to_imu @ OPENCV_TO_BLENDER_CAMERA
    sensor_to_imu = _scaled_translation(sensor_to_imu, metres_per_unit(scene))
    imu_to_sensor = invert_rigid(rigid(nearest_rotation(sensor_to_imu[:3, :3]), sensor_to_imu[:3, 3]))
    imu_to_sensor[3] = (0.0, 0.0, 0.0, 1.0)
    return imu_to_sensor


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


@dataclasses.dataclass(frozen=True)
class SensorEdit:
    """What was done to a sensor since its snapshot, in the IMU frame: ``turn``, a rotation about
    its own centre (None: not turned), then ``shift``, a move of that centre in metres (None: not
    moved). Read from Blender's float32 matrices: the only float32-derived part of an edited pose."""

    turn: np.ndarray | None
    shift: np.ndarray | None

    @property
    def untouched(self) -> bool:
        return self.turn is None and self.shift is None

    def applied_to(self, imu_to_sensor: np.ndarray, pivot: np.ndarray | None = None) -> np.ndarray:
        """The float64 ``imu_to_sensor`` moved by this edit (``pivot``: turned about that point of the
        IMU frame instead, for the other camera of a locked pair); unedited parts keep their bits."""
        if self.untouched:
            return imu_to_sensor
        return edited_imu_to_sensor(imu_to_sensor, self.turn, self.shift, pivot)


def _largest_translation(imu: bpy.types.Object, obj: bpy.types.Object, *poses: np.ndarray) -> float:
    """The largest translation entry (Blender units) of the matrices a pose in the IMU frame is
    computed from: the world matrices of both objects and of their parents, and the poses."""
    largest = max(float(np.abs(pose[:3, 3]).max()) for pose in poses)
    for start in (imu, obj):
        node = start
        while node is not None:
            largest = max(largest, float(np.abs(to_numpy(node.matrix_world)[:3, 3]).max()))
            node = node.parent
    return largest


def sensor_edit(imu: bpy.types.Object, obj: bpy.types.Object, scene) -> SensorEdit | None:
    """How ``obj`` was moved or turned relative to its IMU since its snapshot; None when it has
    none (its pose can only be read from the scene). A difference within float32 round-off of
    the matrices it is read from is no edit: ``_FLOAT32_NOISE`` for the rotation (entries of at most
    1), ``_FLOAT32_NOISE`` times the largest translation involved for the position."""
    if not obj.calibration.rest_pose_json:
        return None
    rest = np.array(json.loads(obj.calibration.rest_pose_json), dtype=np.float64).reshape(4, 4)
    now = relative_pose(imu, obj)
    # in the IMU frame, so the same for a camera's Blender axes and its OpenCV axes
    turn = now[:3, :3] @ rest[:3, :3].T
    shift = now[:3, 3] - rest[:3, 3]
    turned = float(np.abs(turn - np.eye(3)).max()) > _FLOAT32_NOISE
    moved = float(np.abs(shift).max()) > _FLOAT32_NOISE * _largest_translation(imu, obj, rest, now)
    return SensorEdit(nearest_rotation(turn) if turned else None, shift * metres_per_unit(scene) if moved else None)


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


# --------------------------------------------------------------------------------------------
# building a rig


def _attach_output(output: bpy.types.Object, imu: bpy.types.Object, imu_to_output, size: float, scene) -> None:
    """Make ``output`` (an empty) the output frame of ``imu``'s rig, at ``imuToOutput``."""
    output.empty_display_type = "ARROWS"
    output.empty_display_size = size
    output.calibration.data_json = json.dumps([list(row) for row in imu_to_output])
    output.parent = imu
    output.matrix_parent_inverse = Matrix.Identity(4)
    output.matrix_basis = to_blender(sensor_in_imu_units(np.array(imu_to_output, dtype=np.float64), scene, flip=False))


def _display_size(calibration: Calibration) -> float:
    """A size in metres that fits the rig: a fraction of its extent, within 1 cm and 20 cm."""
    points = [invert_rigid(c.imu_to_camera_matrix)[:3, 3] for c in calibration.cameras]
    points.append(np.zeros(3))
    if calibration.imu_to_output is not None:
        points.append(invert_rigid(calibration.imu_to_output_matrix)[:3, 3])
    points = np.array(points)
    extent = float(np.max(np.linalg.norm(points[:, None] - points[None], axis=-1)))
    return min(max(0.4 * extent, 0.01), 0.2)


def _new_member(collection, name: str, data, obj_role: str, rig_id: str, created: list) -> bpy.types.Object:
    obj = bpy.data.objects.new(name, data)
    created.append(obj)
    collection.objects.link(obj)
    obj.calibration.role = obj_role
    rig_objects_changed()
    obj.calibration.rig_id = rig_id
    obj.show_name = obj_role != ROLE_AXES
    return obj


def _header_json(calibration: Calibration) -> str:
    header = calibration.to_json()
    header["cameras"] = len(calibration.cameras)  # the cameras live on their objects
    return json.dumps(header)


def _add_camera(collection, imu: bpy.types.Object, index: int, camera: Camera, size: float, scene,
                created_objects: list, created_data: list) -> bpy.types.Object:
    """A new camera object ``camN`` of ``imu``'s rig, with its ``camN_axes``."""
    rig_id = imu.calibration.rig_id
    unit = 1.0 / metres_per_unit(scene)
    data = bpy.data.cameras.new(f"cam{index}")
    created_data.append(data)
    obj = _new_member(collection, f"cam{index}", data, ROLE_CAMERA, rig_id, created_objects)
    obj.calibration.index = index
    obj.calibration.data_json = json.dumps(camera.to_json())
    data.display_size = size
    data.clip_start = 0.01 * unit
    data.clip_end = 1000.0 * unit
    data.passepartout_alpha = 0.9
    apply_intrinsics(obj, camera)
    obj.parent = imu
    obj.matrix_parent_inverse = Matrix.Identity(4)
    obj.matrix_basis = to_blender(sensor_in_imu_units(camera.imu_to_camera_matrix, scene, flip=True))
    axes = _new_member(collection, f"cam{index}_axes", None, ROLE_AXES, rig_id, created_objects)
    axes.empty_display_type = "ARROWS"
    axes.empty_display_size = size * 0.5
    axes.parent = obj
    axes.matrix_basis = to_blender(OPENCV_TO_BLENDER_CAMERA)  # OpenCV X right, Y down, Z forward
    axes.hide_select = True
    return obj


def build_rig(
    context: bpy.types.Context,
    calibration: Calibration,
    name: str,
    source_path: str = "",
    location=None,
    source_text: str | None = None,
) -> bpy.types.Object:
    """Create the rig of ``calibration`` in the scene; returns its IMU empty. ``source_text``,
    the calibration.json's text, is kept for exports that keep its spelling (``export_text_of``).

    All or nothing: what a Blender rig cannot hold is refused before anything is made
    (``CalibrationError``), and if anything fails half way, what was created is removed again.
    """
    intrinsics.check_blender_rig(calibration)
    scene = context.scene
    created_objects: list[bpy.types.Object] = []
    created_data = []
    collection = bpy.data.collections.new(name)
    try:
        scene.collection.children.link(collection)
        rig_id = uuid.uuid4().hex
        size = _display_size(calibration) / metres_per_unit(scene)

        imu = _new_member(collection, "imu", None, ROLE_IMU, rig_id, created_objects)
        imu.empty_display_type = "ARROWS"
        imu.empty_display_size = size * 0.75
        imu.calibration.data_json = _header_json(calibration)
        imu.calibration.source_path = source_path
        imu.calibration.source_text = source_text or ""
        imu.matrix_world = Matrix.Translation(location if location is not None else (0.0, 0.0, 0.0))

        cameras = [_add_camera(collection, imu, index, camera, size, scene, created_objects, created_data)
                   for index, camera in enumerate(calibration.cameras)]
        sensors = list(cameras)
        if calibration.imu_to_output is not None:
            output = _new_member(collection, "output", None, ROLE_OUTPUT, rig_id, created_objects)
            _attach_output(output, imu, calibration.imu_to_output, size, scene)
            sensors.append(output)

        context.view_layer.update()
        for obj in sensors:
            _snapshot(imu, obj)
        _lock_calibrated_pair(imu, calibration)
        if cameras:
            look_through(scene, cameras[0])
        return imu
    except BaseException:
        for obj in created_objects:
            bpy.data.objects.remove(obj)
        for data in created_data:
            bpy.data.cameras.remove(data)
        bpy.data.collections.remove(collection)
        raise


# --------------------------------------------------------------------------------------------
# updating a rig in place (a re-import)


def rig_to_update(scene: bpy.types.Scene, name: str) -> bpy.types.Object | None:
    """The rig an import of a file named ``name`` (its stem) updates: the one in the collection
    of that name, if the scene has it; ``None`` when there is none."""
    collection = bpy.data.collections.get(name)
    if collection is None:
        return None
    found = rigs_in_collection(scene, collection)
    if len(found) > 1:
        names = ", ".join(o.name for o in found)
        raise CalibrationError(
            f"collection {name!r} holds {len(found)} rigs ({names}): keep one, or turn off Update Existing Rig"
        )
    if not found:
        return None
    _sensors_to_update(scene, found[0])  # a rig that cannot be updated is refused before anything changes
    return found[0]


def _sensors_to_update(scene: bpy.types.Scene, imu: bpy.types.Object):
    """The rig's cameras by index and its output frame (or None); refused when ambiguous."""
    members = rig_members(scene, imu)
    cameras: dict[int, bpy.types.Object] = {}
    for obj in _sorted_cameras(members):
        index = obj.calibration.index
        if index in cameras:
            raise CalibrationError(
                f"rig {imu.name!r} has two cameras with index {index} ({cameras[index].name}, {obj.name}): "
                "delete one, or turn off Update Existing Rig"
            )
        cameras[index] = obj
    outputs = [o for o in members if role(o) == ROLE_OUTPUT]
    if len(outputs) > 1:
        raise CalibrationError(f"rig {imu.name!r} has {len(outputs)} output frames: keep one, or turn off Update Existing Rig")
    return cameras, outputs[0] if outputs else None


def _place(imu: bpy.types.Object, obj: bpy.types.Object, sensor_in_imu: np.ndarray) -> None:
    """Put a sensor at its pose in the IMU frame (Blender units). One parented to the IMU gets it
    as its local matrix; one re-parented to a CAD part keeps that parent and is moved in the world."""
    if obj.parent == imu:
        obj.matrix_parent_inverse = Matrix.Identity(4)
        obj.matrix_basis = to_blender(sensor_in_imu)
    else:
        obj.matrix_world = to_blender(rigid_part(to_numpy(imu.matrix_world)) @ sensor_in_imu)


def _remove_sensor(obj: bpy.types.Object) -> None:
    """Remove a camera (with its axes) or an output frame; other objects hanging under it (a CAD
    part) stay where they are in the world, under its parent."""
    for child in list(obj.children):
        if role(child) == ROLE_AXES:
            bpy.data.objects.remove(child)
        else:
            world = child.matrix_world.copy()
            child.parent = obj.parent
            child.matrix_world = world
    data = obj.data
    bpy.data.objects.remove(obj)
    if data is not None and data.users == 0:
        bpy.data.cameras.remove(data)


def update_rig(context: bpy.types.Context, imu: bpy.types.Object, calibration: Calibration,
               source_path: str = "", source_text: str | None = None) -> bpy.types.Object:
    """Give ``imu``'s rig the values and poses of ``calibration``, in place, as a re-import.

    The IMU is not moved and keeps its parent (a CAD part); each camera gets its entry's
    intrinsics, coefficients and ``imuToCamera`` (its Blender camera follows), the output frame
    its ``imuToOutput``; sensors re-parented to CAD parts keep their parents. Cameras are matched
    by index: missing ones are added, those beyond the file's cameras removed (with their axes),
    and so is the output frame when the file has none. Other objects are left alone. What a
    Blender rig cannot hold is refused (``CalibrationError``) before anything changes.
    """
    intrinsics.check_blender_rig(calibration)
    scene = context.scene
    cameras, output = _sensors_to_update(scene, imu)
    _forget_pair(imu)  # the cameras move by the file here: neither follows the other
    context.view_layer.update()  # current world matrices for the sensors under CAD parts
    # new cameras go where the rig's cameras are (the file's collection), else with the IMU
    collection = next((c for o in cameras.values() for c in o.users_collection), None)
    collection = collection or next(iter(imu.users_collection), scene.collection)
    size = next((o.data.display_size for o in cameras.values()), _display_size(calibration) / metres_per_unit(scene))
    imu.calibration.data_json = _header_json(calibration)
    if source_path:
        imu.calibration.source_path = source_path
    imu.calibration.source_text = source_text or ""
    sensors = []
    for index, camera in enumerate(calibration.cameras):
        obj = cameras.pop(index, None)
        if obj is None:
            obj = _add_camera(collection, imu, index, camera, size, scene, [], [])
        else:
            obj.calibration.data_json = json.dumps(camera.to_json())
            _place(imu, obj, sensor_in_imu_units(camera.imu_to_camera_matrix, scene, flip=True))
        apply_intrinsics(obj, camera, scene if scene.camera == obj else None)
        sensors.append(obj)
    for obj in cameras.values():
        _remove_sensor(obj)
    if calibration.imu_to_output is not None:
        if output is not None:
            output.calibration.data_json = json.dumps([list(row) for row in calibration.imu_to_output])
            _place(imu, output, sensor_in_imu_units(calibration.imu_to_output_matrix, scene, flip=False))
        else:
            output = _new_member(collection, "output", None, ROLE_OUTPUT, imu.calibration.rig_id, [])
            _attach_output(output, imu, calibration.imu_to_output, size, scene)
        sensors.append(output)
    elif output is not None:
        _remove_sensor(output)

    context.view_layer.update()
    for obj in sensors:
        _snapshot(imu, obj)
    if imu.calibration.stereo_locked or len(calibration.cameras) < 2:
        _lock_calibrated_pair(imu, calibration)  # the new file's T_0->1 (an unlocked pair stays unlocked)
    if scene.camera is None:
        look_through(scene, sensors[0])
    return imu


def rig_cameras(scene: bpy.types.Scene, imu: bpy.types.Object) -> list[bpy.types.Object]:
    """The rig's camera objects in ``cameras[]`` order; refused unless their indices are 0..n-1."""
    cameras = _sorted_cameras(rig_members(scene, imu))
    if [o.calibration.index for o in cameras] != list(range(len(cameras))):
        names = ", ".join(f"{o.name} ({o.calibration.index})" for o in cameras)
        raise CalibrationError(f"rig {imu.name!r}: camera indices are not 0, 1, ...: {names}")
    return cameras


def set_camera_entries(context: bpy.types.Context, imu: bpy.types.Object,
                       entries: dict[bpy.types.Object, Camera], unmoved: Iterable[bpy.types.Object] = ()) -> None:
    """Give cameras of ``imu``'s rig new entries (intrinsics and ``imuToCamera``), move them to
    match (except those ``unmoved``, whose entry is where they are already), and take their
    snapshots: each exports its entry bit-for-bit until it is moved again."""
    scene = context.scene
    unmoved = set(unmoved)
    context.view_layer.update()
    _forget_pair(imu)  # the cameras move by their entries here: neither follows the other
    for obj, camera in entries.items():
        obj.calibration.data_json = json.dumps(camera.to_json())
        if obj not in unmoved:
            _place(imu, obj, sensor_in_imu_units(camera.imu_to_camera_matrix, scene, flip=True))
        apply_intrinsics(obj, camera, scene if scene.camera == obj else None)
    context.view_layer.update()
    for obj in entries:
        _snapshot(imu, obj)
    if imu.calibration.stereo_locked:  # the pair is locked with its new T_0->1
        set_stereo_lock(scene, imu, True)


#: the IMU's custom property holding the last tolerance check (JSON, with the poses' fingerprint)
TOLERANCE_KEY = "calibration_tolerance"


def current_imu_to_cameras(scene: bpy.types.Scene, imu: bpy.types.Object) -> list[np.ndarray]:
    """``imuToCamera`` of each camera of the rig as export would write it now, in order."""
    return [current_imu_to_camera(imu, obj, scene)[0] for obj in rig_cameras(scene, imu)]


def store_tolerance(scene: bpy.types.Scene, imu: bpy.types.Object, result: dict) -> None:
    """Keep a tolerance check on the rig, with the fingerprint of the poses it was made for."""
    result = dict(result, fingerprint=extrinsics.pose_fingerprint(current_imu_to_cameras(scene, imu)))
    imu[TOLERANCE_KEY] = json.dumps(result)


def current_tolerance(scene: bpy.types.Scene, imu: bpy.types.Object) -> dict | None:
    """The rig's last tolerance check, while its cameras are where they were for it (else None)."""
    text = imu.get(TOLERANCE_KEY)
    if not isinstance(text, str) or not text:
        return None
    result = json.loads(text)
    try:
        poses = current_imu_to_cameras(scene, imu)
    except CalibrationError:
        return None
    return result if result.get("fingerprint") == extrinsics.pose_fingerprint(poses) else None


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


def make_rig(context: bpy.types.Context, imu: bpy.types.Object, cameras: list[bpy.types.Object],
             output: bpy.types.Object | None = None) -> bpy.types.Object:
    """Turn objects placed by hand (a CAD model's camera mounts) into a rig: ``imu`` (an empty)
    becomes the IMU, ``cameras`` (Blender cameras) cam0, cam1, ... with the pinhole their lens,
    shift and the scene resolution give, and their as-designed extrinsics from where they are.
    Nothing is re-parented. All or nothing: a camera that cannot be one changes nothing."""
    scene = context.scene
    if imu.type != "EMPTY" or role(imu) != "NONE":
        raise CalibrationError(f"{imu.name!r} cannot be the IMU: it must be an empty that is not in a rig")
    if not cameras:
        raise CalibrationError("select the cameras of the rig")
    context.view_layer.update()
    entries = []
    for index, obj in enumerate(cameras):
        path = f"cameras[{index}]"
        if obj.type != "CAMERA" or role(obj) != "NONE":
            raise CalibrationError(f"{obj.name!r} is not a camera outside a rig", path)
        if obj.data.type != "PERSP":
            raise CalibrationError(f"{obj.name!r} is a {obj.data.type.lower()} camera; only perspective cameras have a pinhole", path)
        pinhole = intrinsics.blender_to_pinhole(blender_camera_settings(obj, scene))
        entry = {
            "imageWidth": pinhole.width,
            "imageHeight": pinhole.height,
            "focalLengthX": pinhole.fx,
            "focalLengthY": pinhole.fy,
            "principalPointX": pinhole.cx,
            "principalPointY": pinhole.cy,
            "model": "pinhole",
            "distortionCoefficients": [],
            "imuToCamera": imu_to_sensor_from_scene(imu, obj, scene, flip=True).tolist(),
        }
        entries.append(document.parse_camera(entry, path))
    imu_to_output = None
    if output is not None:
        if output.type != "EMPTY" or role(output) != "NONE":
            raise CalibrationError(f"{output.name!r} cannot be the output frame: it must be an empty that is not in a rig")
        imu_to_output = document.parse_rigid_matrix(imu_to_sensor_from_scene(imu, output, scene, flip=False).tolist(), "imuToOutput")
    rig_id = uuid.uuid4().hex
    imu.calibration.role = ROLE_IMU
    imu.calibration.rig_id = rig_id
    imu.calibration.data_json = json.dumps({"cameras": len(entries)})
    for index, (obj, camera) in enumerate(zip(cameras, entries)):
        obj.calibration.role = ROLE_CAMERA
        obj.calibration.rig_id = rig_id
        obj.calibration.index = index
        set_camera_entry(obj, camera)
        _snapshot(imu, obj)
    if output is not None:
        output.calibration.role = ROLE_OUTPUT
        output.calibration.rig_id = rig_id
        output.calibration.data_json = json.dumps([list(r) for r in imu_to_output])
        _snapshot(imu, output)
    rig_objects_changed()
    return imu


def add_output_frame(context: bpy.types.Context, imu: bpy.types.Object) -> bpy.types.Object:
    """An ``output`` empty at the IMU (``imuToOutput`` = identity), to be moved where wanted."""
    scene = context.scene
    if any(role(o) == ROLE_OUTPUT for o in rig_members(scene, imu)):
        raise CalibrationError(f"rig {imu.name!r} has an output frame already")
    output = bpy.data.objects.new("output", None)
    for collection in imu.users_collection:
        collection.objects.link(output)
    output.show_name = True
    output.calibration.role = ROLE_OUTPUT
    rig_objects_changed()
    output.calibration.rig_id = imu.calibration.rig_id
    _attach_output(output, imu, document.IDENTITY4, imu.empty_display_size / 0.75, scene)
    context.view_layer.update()
    _snapshot(imu, output)
    return output


def set_output_frame(context: bpy.types.Context, imu: bpy.types.Object, imu_to_output) -> bpy.types.Object:
    """Place the rig's ``output`` empty (added first if the rig has none) at ``imu_to_output``
    (metres), keeping its exact float64 values for export."""
    scene = context.scene
    outputs = [o for o in rig_members(scene, imu) if role(o) == ROLE_OUTPUT]
    if len(outputs) > 1:
        raise CalibrationError(f"rig {imu.name!r} has {len(outputs)} output frames; keep one")
    imu_to_output = np.array(document.parse_rigid_matrix(np.asarray(imu_to_output, dtype=np.float64).tolist(),
                                                         "imuToOutput"), dtype=np.float64)
    output = outputs[0] if outputs else add_output_frame(context, imu)
    output.calibration.data_json = json.dumps(imu_to_output.tolist())
    _place(imu, output, sensor_in_imu_units(imu_to_output, scene, flip=False))  # keeps a CAD parent
    context.view_layer.update()
    _snapshot(imu, output)
    return output


def open_blend(path: str) -> bpy.types.Scene:
    """Open a .blend (headless: no UI); an unreadable one is a CalibrationError naming it."""
    name = os.path.basename(path)
    if not os.path.isfile(path):
        raise CalibrationError("no such file", file=name)
    try:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False)
    except RuntimeError as err:  # Blender could not read it
        raise CalibrationError(str(err).strip(), file=name) from None
    bpy.context.view_layer.update()
    return bpy.context.scene


def save_blend_copy(path: str) -> None:
    """Save the open file as ``path`` through ``files.writing`` (a temp name in the same folder,
    renamed when Blender is done: never half a .blend there, the mode as for every output); the
    open file keeps its own name. Blender's failure is a CalibrationError naming ``path``."""
    with files.writing(path, keep_extension=True) as temp:
        os.unlink(temp)  # else Blender keeps the empty temp file as a backup (NAME.blend1)
        try:
            done = bpy.ops.wm.save_as_mainfile(filepath=temp, check_existing=False, copy=True)
        except RuntimeError as err:  # "Error: Cannot open file ... for writing: ...\n"
            lines = str(err).strip().splitlines() or ["Blender failed"]
            reason = lines[0].removeprefix("Error: ").replace(temp + "@", path).replace(temp, path)
            raise files.cannot_write(path, reason) from None
        if done != {"FINISHED"} or not os.path.isfile(temp):
            raise files.cannot_write(path, "Blender did not save it")


# --------------------------------------------------------------------------------------------
# finding and reading a rig


def _imu_above(obj: bpy.types.Object) -> bpy.types.Object | None:
    parent = obj.parent
    while parent is not None:
        if role(parent) == ROLE_IMU:
            return parent
        parent = parent.parent
    return None


# --------------------------------------------------------------------------------------------
# finding rigs: an index of the scene's rig objects, so that nothing scans a CAD scene's
# tens of thousands of objects on a draw, an export or an operator call


class _RigIndex:
    """The rig objects of one scene, by rig id: found by one pass over ``scene.objects``, and
    found again only when that may have changed: this module made or removed rig objects
    (``rig_objects_changed``), a depsgraph update showed a rig object the index does not hold
    (a duplicate, a link) or a change of collections, an undo or a new file, or an entry no
    longer resolves to the object it was (a rename, a deletion, a new rig id). Nothing here is
    proportional to the scene but the pass itself (even ``len(bpy.data.objects)`` counts them)."""

    def __init__(self):
        self.by_rig: dict[str, list[tuple[str, str | None]]] = {}
        self.stale = True

    def rebuild(self, scene: bpy.types.Scene) -> None:
        self.by_rig = {}
        for obj in scene.objects:
            if role(obj) != "NONE":
                self.by_rig.setdefault(obj.calibration.rig_id, []).append(_key(obj))
        self.stale = False

    def objects(self, scene: bpy.types.Scene, rig_id: str | None = None) -> list[bpy.types.Object]:
        """The rig objects (of ``rig_id``, or of every rig), each still what it was indexed as."""
        for attempt in (0, 1):
            if self.stale:
                self.rebuild(scene)
            keys = self.by_rig.get(rig_id, []) if rig_id is not None else [k for ks in self.by_rig.values() for k in ks]
            found = [_resolve(key) for key in keys]
            if all(obj is not None and role(obj) != "NONE" and (rig_id is None or obj.calibration.rig_id == rig_id)
                   for obj in found):
                return found
            self.stale = True  # renamed, removed or re-identified since: index again, once
        return [obj for obj in found if obj is not None and role(obj) != "NONE"]


_indexes: dict[int, _RigIndex] = {}


def _key(obj: bpy.types.Object) -> tuple[str, str | None]:
    return obj.name, obj.library.filepath if obj.library is not None else None


def _resolve(key: tuple[str, str | None]) -> bpy.types.Object | None:
    name, library = key
    return bpy.data.objects.get(name if library is None else (name, library))  # a hash lookup, not a scan


def _index(scene: bpy.types.Scene) -> _RigIndex:
    return _indexes.setdefault(scene.as_pointer(), _RigIndex())


def notice_new_objects(depsgraph: bpy.types.Depsgraph) -> None:
    """After a depsgraph update: a change of collections (objects linked to or unlinked from the
    scene), or a rig object the index does not hold (a duplicate, an undo, a link), makes its
    scene's index stale. Costs what the update holds, not the scene (a move changes nothing)."""
    index = _indexes.get(depsgraph.scene.as_pointer())
    if index is None or index.stale:
        return
    if depsgraph.id_type_updated("COLLECTION"):  # objects linked to or unlinked from the scene
        index.stale = True
        return
    if not depsgraph.id_type_updated("OBJECT"):
        return
    known = None
    for update in depsgraph.updates:
        obj = update.id
        if isinstance(obj, bpy.types.Object) and role(obj) != "NONE":
            if known is None:
                known = {k for keys in index.by_rig.values() for k in keys}
            if _key(obj) not in known:
                index.stale = True
                return


def forget_rig_indexes() -> None:
    """A new file (load_post), an undo or a redo: every scene is new."""
    _indexes.clear()


def rig_objects_changed() -> None:
    """Rig objects were made, given a role or removed here: index every scene again when asked."""
    for index in _indexes.values():
        index.stale = True


def rig_objects(scene: bpy.types.Scene, rig_id: str | None = None) -> list[bpy.types.Object]:
    """The scene's objects that belong to a rig (with ``rig_id``: to that rig id), from the index."""
    return _index(scene).objects(scene, rig_id)


def object_in_scene(scene: bpy.types.Scene, name: str) -> bpy.types.Object | None:
    """The rig object named ``name`` in ``scene`` (None if there is none), without a scan."""
    obj = bpy.data.objects.get(name)
    if obj is None or role(obj) == "NONE":
        return None
    return obj if any(o == obj for o in rig_objects(scene, obj.calibration.rig_id)) else None


def rig_members(scene: bpy.types.Scene, imu: bpy.types.Object) -> list[bpy.types.Object]:
    """The objects of ``imu``'s rig: its sensors below it, and those re-parented elsewhere.

    A duplicated rig (Shift+D) shares the original's id: its objects belong to the IMU they
    hang under; an object re-parented away from a duplicated rig cannot be told apart.
    """
    same_id = rig_objects(scene, imu.calibration.rig_id)
    imus = [obj for obj in same_id if role(obj) == ROLE_IMU]
    members = []
    for obj in same_id:
        owner = obj if role(obj) == ROLE_IMU else _imu_above(obj)
        if owner is None and len(imus) > 1:
            names = ", ".join(sorted(i.name for i in imus))
            raise CalibrationError(
                f"{obj.name!r} belongs to a rig that was duplicated ({names}): parent it under one of them"
            )
        if owner is None or owner == imu:
            members.append(obj)
    return members


def rigs(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    """The IMU empty of every rig in the scene."""
    return [obj for obj in rig_objects(scene) if role(obj) == ROLE_IMU]


def imu_of(obj: bpy.types.Object | None, scene: bpy.types.Scene) -> bpy.types.Object | None:
    if obj is None or role(obj) == "NONE":
        return None
    if role(obj) == ROLE_IMU:
        return obj
    above = _imu_above(obj)
    if above is not None and above.calibration.rig_id == obj.calibration.rig_id:
        return above
    for candidate in rig_objects(scene, obj.calibration.rig_id):
        if role(candidate) == ROLE_IMU:
            return candidate
    return None


def find_rig(scene: bpy.types.Scene, active: bpy.types.Object | None = None, name: str = "",
             collection: str = "") -> bpy.types.Object:
    """The rig to work on: the one named, else the one in ``collection``, else the active
    object's, else the only one."""
    if name:
        obj = object_in_scene(scene, name)
        imu = imu_of(obj, scene)
        if imu is None:
            raise CalibrationError(f"no calibration rig named {name!r} in scene {scene.name!r}")
        return imu
    if collection:
        return _rig_in_collection(scene, collection, active)
    imu = imu_of(active, scene)
    if imu is not None:
        return imu
    found = rigs(scene)
    if not found:
        raise CalibrationError(f"scene {scene.name!r} has no calibration rig (import a calibration.json first)")
    if len(found) > 1:
        names = ", ".join(sorted(o.name for o in found))
        raise CalibrationError(f"scene {scene.name!r} has {len(found)} rigs ({names}): select an object of the one to export")
    return found[0]


def rigs_in_collection(scene: bpy.types.Scene, collection: bpy.types.Collection) -> list[bpy.types.Object]:
    """The IMUs of the rigs that have objects in ``collection`` (or its children) in ``scene``."""
    in_scene = set(rig_objects(scene))
    imus = {imu_of(obj, scene) for obj in collection.all_objects if role(obj) != "NONE" and obj in in_scene}
    return sorted((imu for imu in imus if imu is not None), key=lambda imu: imu.name)


def _rig_in_collection(scene: bpy.types.Scene, name: str, active: bpy.types.Object | None) -> bpy.types.Object:
    collection = bpy.data.collections.get(name)
    if collection is None:
        raise CalibrationError(f"no collection named {name!r}")
    found = rigs_in_collection(scene, collection)
    if not found:
        raise CalibrationError(f"collection {name!r} holds no calibration rig in scene {scene.name!r}")
    if len(found) > 1:
        imu = imu_of(active, scene)
        if imu in found:
            return imu
        names = ", ".join(o.name for o in found)
        raise CalibrationError(f"collection {name!r} holds {len(found)} rigs ({names}): select an object of the one to export")
    return found[0]


def _sorted_cameras(objects: Iterable[bpy.types.Object]) -> list[bpy.types.Object]:
    return sorted((o for o in objects if role(o) == ROLE_CAMERA), key=lambda o: (o.calibration.index, o.name))


# --------------------------------------------------------------------------------------------
# what each lens really sees


def show_field_of_view(scene: bpy.types.Scene, camera_obj: bpy.types.Object, distance_m: float,
                       display: str = "WIRE", count: int = 256) -> bpy.types.Object:
    """The mesh ``<camera>_fov`` under ``camera_obj``: the cone of the rays that reach the image
    border (or the edge of the lens's valid region), from the calibration's own camera model,
    ``distance_m`` metres long; made, or remade in place. Not a rig object: export ignores it."""
    from .addon import camera_models, field_of_view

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


# --------------------------------------------------------------------------------------------
# the locked stereo pair: cam0 and cam1 move as one, keeping the calibrated T_0->1


def _lock_calibrated_pair(imu: bpy.types.Object, calibration: Calibration) -> None:
    """After an import: lock cam0 and cam1 with the file's own ``T_0->1`` (exact)."""
    if len(calibration.cameras) < 2:
        imu.calibration.stereo_locked = False
        return
    first, second = (c.imu_to_camera_matrix for c in calibration.cameras[:2])
    imu.calibration.stereo_json = json.dumps(camera_to_camera(first, second).tolist())
    imu.calibration.stereo_locked = True
    imu.calibration.stereo_leader = 0
    _forget_pair(imu)


def stereo_pair(scene: bpy.types.Scene, imu: bpy.types.Object) -> tuple[bpy.types.Object, bpy.types.Object] | None:
    """cam0 and cam1 of the rig, if it has both."""
    by_index = {obj.calibration.index: obj for obj in _sorted_cameras(rig_members(scene, imu))}
    return (by_index[0], by_index[1]) if 0 in by_index and 1 in by_index else None


def cam0_to_cam1(imu: bpy.types.Object) -> np.ndarray | None:
    """The locked pair's ``T_0->1`` (metres), None when the pair is not locked."""
    if not imu.calibration.stereo_locked or not imu.calibration.stereo_json:
        return None
    return np.array(json.loads(imu.calibration.stereo_json), dtype=np.float64)


def set_stereo_lock(scene: bpy.types.Scene, imu: bpy.types.Object, lock: bool) -> None:
    """Lock (keeping ``T_0->1`` as the pair is now) or unlock the rig's first two cameras."""
    pair = stereo_pair(scene, imu)
    if lock and pair is None:
        raise CalibrationError(f"rig {imu.name!r} has no cam0 and cam1 to lock")
    if lock:
        first, second = (current_imu_to_camera(imu, obj, scene)[0] for obj in pair)
        imu.calibration.stereo_json = json.dumps(camera_to_camera(first, second).tolist())
        imu.calibration.stereo_leader = 0
    imu.calibration.stereo_locked = lock
    _forget_pair(imu)


def _locked_pair_poses(imu, cameras, poses, scene) -> None:
    """Export of a locked pair that was moved: the camera moved last exports its pose, the other
    ``T_0->1`` from it, in float64 (not from its float32 object). Untouched, both as imported.
    When the lock is the one of the two stored poses (``T_0->1`` computed from them, as an import
    does), the other camera gets the leader's edit about the leader's centre instead: the same
    pose, with what the edit did not change kept bit-for-bit (a moved pair keeps both rotations)."""
    cam0_to_1 = cam0_to_cam1(imu)
    if cam0_to_1 is None or len(cameras) < 2 or [c.calibration.index for c in cameras[:2]] != [0, 1]:
        return
    if poses[0][1] and poses[1][1]:
        return
    leader = imu.calibration.stereo_leader
    stored = [camera_entry(obj).imu_to_camera_matrix for obj in cameras[:2]]
    edit = sensor_edit(imu, cameras[leader], scene)
    if edit is not None and _same_in_float64(camera_to_camera(*stored), cam0_to_1):
        lead_centre = sensor_centre(stored[leader])
        poses[1 - leader] = (edit.applied_to(stored[1 - leader], pivot=lead_centre), False)
    else:
        poses[1 - leader] = (_follower_pose(cam0_to_1, leader, poses[leader][0]), False)


#: rig -> the world matrices of its locked pair as last seen (to tell which camera moved)
_pair_poses: dict[tuple, tuple] = {}


def _pair_key(imu: bpy.types.Object) -> tuple:
    return (imu.as_pointer(), imu.calibration.rig_id)


def _forget_pair(imu: bpy.types.Object) -> None:
    """The pair's cameras are moved here, on purpose: neither follows the other this time."""
    _pair_poses.pop(_pair_key(imu), None)
    _pair_bases.pop(_pair_key(imu), None)


def _same_in_float64(a: np.ndarray, b: np.ndarray) -> bool:
    # float64 round-off of the same product computed again (an edited pose differs by far more)
    return float(np.abs(a - b).max()) <= _FLOAT64_NOISE * (1.0 + float(np.abs(a[:3, 3]).max()))


def _world(obj: bpy.types.Object) -> np.ndarray:
    return to_numpy(obj.matrix_world)


def _same_pose(a: np.ndarray, b: np.ndarray) -> bool:
    # float32 round-off of a re-evaluated matrix, not a move
    return float(np.abs(a - b).max()) <= _FLOAT32_NOISE * (1.0 + float(np.abs(a[:3, 3]).max()))


def _follower_pose(cam0_to_1: np.ndarray, leader: int, lead_pose: np.ndarray) -> np.ndarray:
    """``imuToCamera`` of the pair's other camera when camera ``leader`` has ``lead_pose``."""
    return cam0_to_1 @ lead_pose if leader == 0 else invert_rigid(cam0_to_1) @ lead_pose


def _locked_pairs(scene: bpy.types.Scene):
    """``(imu, T_0->1, (cam0, cam1))`` of every locked rig of the scene with both cameras."""
    for imu in rigs(scene):
        cam0_to_1 = cam0_to_cam1(imu)
        if cam0_to_1 is None:
            continue
        try:
            pair = stereo_pair(scene, imu)
        except CalibrationError:  # an ambiguous duplicate: export says so
            continue
        if pair is not None:
            yield imu, cam0_to_1, pair


#: rig -> the local matrices (and parents' world matrices) of its locked pair before the last update
_pair_bases: dict[tuple, tuple] = {}


def _local_state(obj: bpy.types.Object) -> tuple[np.ndarray, np.ndarray]:
    parent = to_numpy(obj.parent.matrix_world) if obj.parent is not None else np.eye(4)
    return to_numpy(obj.matrix_basis), parent @ to_numpy(obj.matrix_parent_inverse)


def keep_stereo_pairs_before_update(scene: bpy.types.Scene) -> None:
    """Before a depsgraph update: where one camera of a locked pair was moved by its own
    transform (grab, rotate, a script setting ``matrix_world``) and its parent was not, the other
    is moved in the same update, so that a locked pair costs Blender one evaluation, not two.
    What this cannot see before the update (a moved CAD parent) ``keep_stereo_pairs`` does after."""
    for imu, cam0_to_1, pair in _locked_pairs(scene):
        key = _pair_key(imu)
        now = [_local_state(obj) for obj in pair]
        before = _pair_bases.get(key)
        _pair_bases[key] = now
        if before is None:
            continue
        moved = [not _same_pose(now[i][0], before[i][0]) for i in (0, 1)]
        parents_moved = [not _same_pose(now[i][1], before[i][1]) for i in (0, 1)]
        if moved[0] == moved[1] or any(parents_moved):
            continue
        leader = 0 if moved[0] else 1
        imu.calibration.stereo_leader = leader
        leader_world = now[leader][1] @ now[leader][0]
        follower = pair[1 - leader]
        imu_world = rigid_part(to_numpy(imu.matrix_world))
        lead_pose = _imu_to_sensor(invert_rigid(imu_world) @ rigid_part(leader_world), scene, flip=True)
        follower_pose = _follower_pose(cam0_to_1, leader, lead_pose)
        follower_world = imu_world @ sensor_in_imu_units(follower_pose, scene, flip=True)
        follower_local = np.linalg.inv(now[1 - leader][1]) @ follower_world
        follower.matrix_basis = to_blender(follower_local)
        state = list(now)
        state[1 - leader] = (follower_local, now[1 - leader][1])
        _pair_bases[key] = state
        # what the update after this one will show: both moved, which ``keep_stereo_pairs`` leaves be
        _pair_poses[key] = None


def keep_stereo_pairs(depsgraph: bpy.types.Depsgraph) -> None:
    """After a depsgraph update: where one camera of a locked pair moved (grab, snap, a moved
    CAD parent, a script) and the other did not, the other follows. Costs what the scene's
    locked rigs cost, and nothing when no object moved."""
    if not depsgraph.id_type_updated("OBJECT"):
        return
    scene = depsgraph.scene
    for imu, cam0_to_1, pair in _locked_pairs(scene):
        key = _pair_key(imu)
        now = (_world(pair[0]), _world(pair[1]))
        before = _pair_poses.get(key)
        _pair_poses[key] = now
        if before is None:  # first seen, or moved together before this update
            continue
        moved = [not _same_pose(now[i], before[i]) for i in (0, 1)]
        if not any(moved) or all(moved):  # nothing, or the whole rig (the IMU, a common parent) moved
            continue
        leader = 0 if moved[0] else 1
        imu.calibration.stereo_leader = leader
        lead_pose = imu_to_sensor_from_scene(imu, pair[leader], scene, flip=True)
        follower_pose = _follower_pose(cam0_to_1, leader, lead_pose)
        follower = pair[1 - leader]
        # in the world (not as a local matrix), so that its world matrix is right at once
        follower.matrix_world = to_blender(rigid_part(to_numpy(imu.matrix_world))
                                           @ sensor_in_imu_units(follower_pose, scene, flip=True))
        _pair_poses[key] = (_world(pair[0]), _world(pair[1]))


def export_text_of(imu: bpy.types.Object) -> str | None:
    """The text of the calibration.json the rig was imported from, if any (for ``document.dump``'s
    ``keep_text``)."""
    return imu.calibration.source_text or None


def read_rig(imu: bpy.types.Object, scene: bpy.types.Scene) -> Calibration:
    """The calibration that the rig describes now (what export writes)."""
    members = rig_members(scene, imu)
    header = json.loads(imu.calibration.data_json) if imu.calibration.data_json else {}
    cameras_data = []
    cameras = _sorted_cameras(members)
    poses = [current_imu_to_camera(imu, obj, scene) for obj in cameras]
    _locked_pair_poses(imu, cameras, poses, scene)
    for obj, (matrix, untouched) in zip(cameras, poses):
        camera = camera_entry(obj)
        if not untouched:
            camera = camera.with_changes(imu_to_camera=matrix)
        cameras_data.append(camera.to_json())
    if not cameras_data:
        raise CalibrationError(f"rig {imu.name!r} has no cameras left")
    header["cameras"] = cameras_data
    outputs = [o for o in members if role(o) == ROLE_OUTPUT]
    if len(outputs) > 1:
        raise CalibrationError(f"rig {imu.name!r} has {len(outputs)} output frames; keep one")
    if outputs:
        matrix, untouched = current_imu_to_output(imu, outputs[0], scene)
        header["imuToOutput"] = json.loads(outputs[0].calibration.data_json) if untouched else matrix.tolist()
    else:
        header.pop("imuToOutput", None)
    try:
        return document.parse_calibration(header)
    except CalibrationError as err:
        raise CalibrationError(err.message, err.path, f"rig {imu.name!r}") from None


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


def rig_imported_from(scene: bpy.types.Scene, calibration_path: str, file: str, instead: str):
    """The scene's rig imported from the file ``calibration_path``; None when it has none (the
    caller then imports the file: a rig of another file never stands in for it). Several such
    rigs are refused, the error ending with ``instead`` (what to do: the operator to use)."""
    wanted = os.path.abspath(calibration_path)
    same = [i for i in rigs(scene) if i.calibration.source_path
            and os.path.abspath(bpy.path.abspath(i.calibration.source_path)) == wanted]
    if len(same) > 1:
        names = ", ".join(sorted(i.name for i in same))
        raise CalibrationError(f"the scene has {len(same)} rigs imported from {file} ({names}): {instead}", file=file)
    return same[0] if same else None
