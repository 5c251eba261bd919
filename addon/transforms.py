"""Rigid transforms as 4x4 float64 arrays, named by direction: ``a_to_b`` maps a's coordinates to b's."""

from __future__ import annotations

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


def rotate_rows(rows, matrix) -> np.ndarray:
    """``rows @ matrix`` for (N, 3) rows and a 3x3 matrix, by elementwise products in a fixed
    order: the same bits call after call. (A BLAS matrix product may pick its kernel by memory
    alignment and thread count, and so change the last digit between calls.)"""
    rows = np.asarray(rows, dtype=np.float64)
    matrix = np.asarray(matrix, dtype=np.float64)
    return rows[..., 0:1] * matrix[0] + rows[..., 1:2] * matrix[1] + rows[..., 2:3] * matrix[2]
