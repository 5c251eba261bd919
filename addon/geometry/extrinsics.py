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


# --------------------------------------------------------------------------------------------
# combining a per-device calibration with as-designed extrinsics, and the rig's identities


def imu_to_cameras_from_device(imu_to_reference, device_imu_to_cameras, reference: int = 0) -> list[np.ndarray]:
    """Every camera's ``imuToCamera`` from the reference camera's as-designed one and the
    per-device ``T_ref->k`` (the manual's ``T_IMU->Cam,k = T_ref->k . T_IMU->Cam,ref``).

    The reference camera keeps ``imu_to_reference`` exactly; ``device_imu_to_cameras`` are the
    device file's matrices, of which only the camera-to-camera part is used.
    """
    device = [np.asarray(m, dtype=np.float64) for m in device_imu_to_cameras]
    if not 0 <= reference < len(device):
        raise ValueError(f"no camera {reference} to use as the reference")
    imu_to_reference = np.asarray(imu_to_reference, dtype=np.float64)
    return [imu_to_reference.copy() if index == reference
            else imu_to_camera_via(camera_to_camera(device[reference], matrix), imu_to_reference)
            for index, matrix in enumerate(device)]


@dataclass(frozen=True)
class CameraToCamera:
    """``T_a->b`` as a person reads it: the baseline, the rotation angle, and where camera b's
    centre lies as seen from camera a (a unit vector in a's OpenCV frame)."""

    a_to_b: np.ndarray
    baseline_m: float
    rotation_deg: float
    direction_in_a: np.ndarray


def describe_camera_to_camera(a_to_b) -> CameraToCamera:
    a_to_b = np.asarray(a_to_b, dtype=np.float64)
    centre_of_b_in_a = invert_rigid(a_to_b)[:3, 3]
    baseline = float(np.linalg.norm(centre_of_b_in_a))
    direction = centre_of_b_in_a / baseline if baseline > 0 else np.zeros(3)
    return CameraToCamera(a_to_b, baseline, math.degrees(rotation_angle(a_to_b[:3, :3])), direction)


def tolerance_report(imu_to_cameras, reference_imu_to_cameras, indoor: bool = False) -> list[dict]:
    """Per camera, the error of ``imu_to_cameras`` against a reference calibration's, with the
    manual's limits: rotation in degrees, translation in mm and in % of the reference lever arm."""
    if len(imu_to_cameras) != len(reference_imu_to_cameras):
        raise ValueError(f"{len(imu_to_cameras)} cameras against {len(reference_imu_to_cameras)} in the reference")
    out = []
    for index, (matrix, reference) in enumerate(zip(imu_to_cameras, reference_imu_to_cameras)):
        err = extrinsic_error(matrix, reference, indoor)
        lever_arm = float(np.linalg.norm(invert_rigid(reference)[:3, 3]))
        out.append({
            "camera": index,
            "rotationDeg": err.rotation_deg,
            "rotationLimitDeg": err.rotation_limit_deg,
            "translationMm": err.translation_m * 1000.0,
            "translationPercent": 100.0 * err.translation_m / lever_arm if lever_arm > 0 else None,
            "translationLimitMm": err.translation_limit_m * 1000.0,
            "ok": err.ok,
        })
    return out


def pose_fingerprint(imu_to_cameras) -> str:
    """A short text that changes when any of the matrices does (beyond float32 noise), to tell
    whether a result computed for these poses still holds."""
    import hashlib

    values = np.round(np.asarray([np.asarray(m, dtype=np.float64) for m in imu_to_cameras]), 9) + 0.0  # no -0
    return hashlib.sha1(repr((values.shape, values.ravel().tolist())).encode()).hexdigest()[:16]
