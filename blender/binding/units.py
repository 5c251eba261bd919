"""Units and axes: the one owner of the OpenCV-to-Blender camera flip ``diag(1, -1, -1)``,
the scene unit scale and the float64 <-> Blender matrix conversions."""

from __future__ import annotations

import dataclasses
import json
import math

import bpy
import numpy as np
from mathutils import Matrix

from ...addon.geometry.transforms import edited_imu_to_sensor, invert_rigid, nearest_rotation, rigid, rigid_part


#: the OpenCV camera frame expressed in a Blender camera's frame, and back (its own inverse)
OPENCV_TO_BLENDER_CAMERA = np.diag([1.0, -1.0, -1.0, 1.0])


#: the float32 round-off of a pose read from world matrices, relative to their largest entry:
#: each world matrix entry is a float32 sum of products (parent @ local, a Euler rotation made a
#: matrix), a few roundings of 2**-24 each (4 at most, measured over random rigs and edits), so
#: an untouched object's pose differs from its snapshot by less; a change above it is an edit
_FLOAT32_NOISE = 16.0 * 2.0**-24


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


def world_point_in_imu(imu: bpy.types.Object, point, scene: bpy.types.Scene) -> np.ndarray:
    """A world point (Blender units) in the IMU frame, in metres (the IMU's rigid part: its scale
    is display, not geometry)."""
    world_to_imu = invert_rigid(rigid_part(to_numpy(imu.matrix_world)))
    return (world_to_imu[:3, :3] @ np.asarray(point, dtype=np.float64) + world_to_imu[:3, 3]) * metres_per_unit(scene)


def world_direction_in_imu(imu: bpy.types.Object, direction) -> np.ndarray:
    """A world direction in the IMU frame (no unit: a direction has none)."""
    return rigid_part(to_numpy(imu.matrix_world))[:3, :3].T @ np.asarray(direction, dtype=np.float64)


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


def _world(obj: bpy.types.Object) -> np.ndarray:
    return to_numpy(obj.matrix_world)


def _same_pose(a: np.ndarray, b: np.ndarray) -> bool:
    # float32 round-off of a re-evaluated matrix, not a move
    return float(np.abs(a - b).max()) <= _FLOAT32_NOISE * (1.0 + float(np.abs(a[:3, 3]).max()))
