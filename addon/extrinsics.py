"""The manual's extrinsic identities ("Relationships between the extrinsic matrices") and the
accuracy requirements of IMU-to-camera extrinsics ("Accuracy requirements")."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .transforms import invert_rigid, nearest_rotation, rotation_angle


def camera_to_camera(imu_to_cam_a, imu_to_cam_b) -> np.ndarray:
    """``T_a->b = T_IMU->b . T_IMU->a^-1`` (for a = 0, b = 1: the stereo extrinsic ``T_0->1``)."""
    return np.asarray(imu_to_cam_b, dtype=np.float64) @ invert_rigid(imu_to_cam_a)


def imu_to_camera_via(cam_a_to_cam_b, imu_to_cam_a) -> np.ndarray:
    """``T_IMU->b = T_a->b . T_IMU->a``: an accurate camera-to-camera extrinsic on top of an
    as-designed (or otherwise approximate) IMU-to-camera of the reference camera."""
    return _rigid(np.asarray(cam_a_to_cam_b, dtype=np.float64) @ np.asarray(imu_to_cam_a, dtype=np.float64))


def _rigid(matrix: np.ndarray) -> np.ndarray:
    """Products of rigid transforms drift from orthonormal by round-off; snap them back."""
    out = np.array(matrix, dtype=np.float64)
    out[:3, :3] = nearest_rotation(out[:3, :3])
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


#: the manual's limits for the error of an IMU-to-camera matrix
ROTATION_LIMIT_DEG = 1.0
ROTATION_LIMIT_INDOOR_DEG = 3.0
TRANSLATION_LIMIT_RELATIVE = 0.05
TRANSLATION_LIMIT_ABSOLUTE_M = 0.003


@dataclass(frozen=True)
class ExtrinsicError:
    """How far one ``imuToCamera`` is from a reference, against the manual's limits."""

    rotation_deg: float
    translation_m: float
    #: the allowed translation error: 5 % of the reference distance, or 3 mm, whichever is greater
    translation_limit_m: float
    rotation_limit_deg: float

    @property
    def rotation_ok(self) -> bool:
        return self.rotation_deg < self.rotation_limit_deg

    @property
    def translation_ok(self) -> bool:
        return self.translation_m < self.translation_limit_m

    @property
    def ok(self) -> bool:
        return self.rotation_ok and self.translation_ok


def extrinsic_error(imu_to_camera, reference_imu_to_camera, indoor: bool = False) -> ExtrinsicError:
    """Compare an IMU-to-camera matrix with a reference (e.g. as-designed vs calibrated).

    The translation compared is the camera's position in the IMU frame (the lever arm), the
    quantity the 5 % limit is relative to.
    """
    a = np.asarray(imu_to_camera, dtype=np.float64)
    b = np.asarray(reference_imu_to_camera, dtype=np.float64)
    angle = math.degrees(rotation_angle(a[:3, :3] @ b[:3, :3].T))
    position_a = invert_rigid(a)[:3, 3]
    position_b = invert_rigid(b)[:3, 3]
    distance = float(np.linalg.norm(position_a - position_b))
    limit = max(TRANSLATION_LIMIT_RELATIVE * float(np.linalg.norm(position_b)), TRANSLATION_LIMIT_ABSOLUTE_M)
    return ExtrinsicError(angle, distance, limit, ROTATION_LIMIT_INDOOR_DEG if indoor else ROTATION_LIMIT_DEG)
