"""Rigid transforms as 4x4 float64 arrays, named by direction: ``a_to_b`` maps a's coordinates to b's."""

from __future__ import annotations

import math

import numpy as np


def rigid(rotation, translation) -> np.ndarray:
    """``[[R, t], [0, 0, 0, 1]]``."""
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def invert_rigid(a_to_b) -> np.ndarray:
    """``b_to_a`` from ``a_to_b``, exactly ``[[R^T, -R^T t], [0, 1]]`` (no general inverse)."""
    a_to_b = np.asarray(a_to_b, dtype=np.float64)
    rotation = a_to_b[:3, :3]
    out = np.eye(4)
    out[:3, :3] = rotation.T
    out[:3, 3] = -(rotation.T @ a_to_b[:3, 3])
    return out


def nearest_rotation(matrix) -> np.ndarray:
    """The rotation closest to ``matrix`` in the Frobenius norm (polar decomposition).

    A scaled or sheared 3x3 matrix (a Blender object with scale, float32 round-off) becomes
    orthonormal to about 1e-15.
    """
    u, _, vt = np.linalg.svd(np.asarray(matrix, dtype=np.float64))
    if np.linalg.det(u @ vt) < 0:
        u[:, -1] = -u[:, -1]
    return u @ vt


def rigid_part(matrix) -> np.ndarray:
    """Drop scale and shear from an affine 4x4 (a Blender world matrix), keep its translation."""
    matrix = np.asarray(matrix, dtype=np.float64)
    return rigid(nearest_rotation(matrix[:3, :3]), matrix[:3, 3])


def rotation_angle(rotation) -> float:
    """The angle of a rotation matrix, in radians."""
    rotation = np.asarray(rotation, dtype=np.float64)[:3, :3]
    cos = (np.trace(rotation) - 1.0) / 2.0
    sin = np.linalg.norm([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
                          rotation[1, 0] - rotation[0, 1]]) / 2.0
    return float(np.arctan2(sin, cos))


def angle_between(a, b) -> float:
    """The angle between two vectors in degrees (atan2 of the cross and dot products: exact near
    0 and 180 degrees too)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return math.degrees(math.atan2(float(np.linalg.norm(np.cross(a, b))), float(np.dot(a, b))))


def rotate_rows(rows, matrix) -> np.ndarray:
    """``rows @ matrix`` for (N, 3) rows and a 3x3 matrix, by elementwise products in a fixed
    order: the same bits call after call. (A BLAS matrix product may pick its kernel by memory
    alignment and thread count, and so change the last digit between calls.)"""
    rows = np.asarray(rows, dtype=np.float64)
    matrix = np.asarray(matrix, dtype=np.float64)
    return rows[..., 0:1] * matrix[0] + rows[..., 1:2] * matrix[1] + rows[..., 2:3] * matrix[2]


def sensor_centre(imu_to_sensor) -> np.ndarray:
    """The sensor's position in the IMU frame: the point ``x`` that ``imu_to_sensor`` maps to the
    sensor's origin (``R x + t = 0``). Solved, not ``-R^T t``: a file's rotation is orthonormal
    only to its digits (1e-12 for 12), and the centre should not depend on that."""
    imu_to_sensor = np.asarray(imu_to_sensor, dtype=np.float64)
    return -np.linalg.solve(imu_to_sensor[:3, :3], imu_to_sensor[:3, 3])


def edited_imu_to_sensor(imu_to_sensor, turn=None, shift=None, pivot=None) -> np.ndarray:
    """``imu_to_sensor`` after an edit in the IMU frame: a turn ``turn`` (a rotation) about
    ``pivot`` (default: the sensor's own centre), then a move of the sensor by ``shift`` (metres,
    IMU frame). ``None`` for a part that was not edited keeps what it would change bit-for-bit:
    without a turn the rotation rows are the input's own numbers; a turn about the sensor's
    own centre keeps that centre (``sensor_centre``). The rest is computed in float64 from the input's
    numbers, so the only error an edit brings is that of ``turn`` and ``shift`` themselves."""
    imu_to_sensor = np.asarray(imu_to_sensor, dtype=np.float64)
    rotation, translation = imu_to_sensor[:3, :3], imu_to_sensor[:3, 3]
    if turn is not None:
        centre = sensor_centre(imu_to_sensor)
        if pivot is not None:
            centre = pivot + turn @ (centre - pivot)
        rotation = rotation @ np.asarray(turn, dtype=np.float64).T  # R_sensor_to_imu' = turn @ R_sensor_to_imu
        translation = -(rotation @ centre)
    if shift is not None:
        translation = translation - rotation @ np.asarray(shift, dtype=np.float64)  # centre' = centre + shift
    return rigid(rotation, translation)
