"""Remap tables for ``cv2.remap``, built by OpenCV where it computes the model exactly.

``undistort_rectify_map(source, target, rotation)`` means what ``camera_models.remap_table``
means (for each target pixel ``p'``: ``source.project(R^T target.unproject(p'))``, ``fill`` where
the source has no pixel) and returns the same float32 ``(H, W, 2)`` table, but:

* ``pinhole`` / ``brown-conrady`` sources (every coefficient count, tilt included) are built by
  ``cv2.initUndistortRectifyMap``, and ``kannala-brandt4`` by ``cv2.fisheye.initUndistortRectifyMap``:
  OpenCV evaluates the very equations of the manual there, in float64, in SIMD C++ on every core;
* ``kannala-brandt18`` with extra terms and ``omnidir`` (``cv2.omnidir`` is in the contrib build, which is not
  bundled) use the core's own ``remap_table``.

OpenCV's functions know nothing of where a model is undefined (behind the camera, past the
fold-back of a radial polynomial, past a fisheye's valid angle): they return a number there.
Those target pixels get ``fill``: when the four corners of the target image are inside the
model's valid region, so is every pixel (the target is an undistorted pinhole: its pixels map to
the source's normalised plane by a homography, and the valid region there is a disc), else
the few arithmetic operations of the test run on every pixel.

Every table OpenCV builds is checked against the core on a grid of pixels: more than 1e-4 px
apart (an OpenCV that computes another model), the core's table is used instead. The check's
outcome is kept for the inputs it was made for (the cameras, the rotation), so building a
camera's table again costs OpenCV's time alone.
"""

from __future__ import annotations

import math

import numpy as np

from . import camera_models
from .camera_models import BrownConrady, CameraModel, KannalaBrandt4, KannalaBrandt18
from ..geometry.transforms import rotate_rows
from .camera_models.base import _CHUNK

__all__ = ["undistort_rectify_map", "fixed_point", "opencv_builds", "CHECK_TOLERANCE_PX"]

#: the largest difference from the core's projection allowed for a table OpenCV built
CHECK_TOLERANCE_PX = 1e-4
_CHECK_GRID = 17


def opencv_builds(source: CameraModel, target: CameraModel) -> bool:
    """Whether :func:`undistort_rectify_map` has OpenCV build this table."""
    if not _pinhole_target(target):
        return False
    if isinstance(source, KannalaBrandt18):
        return not (source.has_dr or source.has_dt)  # without its extra terms it is kannala-brandt4
    return isinstance(source, (BrownConrady, KannalaBrandt4))


def _pinhole_target(target: CameraModel) -> bool:
    return isinstance(target, BrownConrady) and target.dist.identity and target.tilt is None


def undistort_rectify_map(source: CameraModel, target: CameraModel, rotation=None,
                          fill: float = -1.0e5) -> np.ndarray:
    """A ``(target.height, target.width, 2)`` float32 table for ``cv2.remap(source_image, table,
    None, ...)``: ``table[p'] = source.project(R^T target.unproject(p'))`` (``R`` turns source rays
    into target rays, as the R of ``cv2.initUndistortRectifyMap``); ``fill`` where no source pixel."""
    rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    if opencv_builds(source, target) and _opencv_sees_every_ray(source, target, rot):
        key = _table_key(source, target, rot)
        table = _opencv_table(source, target, rot)
        if table is not None:
            known = _CHECKED.get(key)
            if known is None or not known[0]:  # known[0]: every pixel valid
                _mark_invalid(table, source, target, rot, fill)
            if known is None:
                known = (not _invalid(source, *_corners(target, rot)).any(), _agrees_with_core(table, source, target, rot))
                if len(_CHECKED) >= _CHECKED_SIZE:
                    _CHECKED.pop(next(iter(_CHECKED)))
                _CHECKED[key] = known
            if known[1]:
                return table
    return remap_table(source, target, None if rotation is None else rot, fill)


def fixed_point(table: np.ndarray):
    """``(map1, map2)`` in OpenCV's fixed-point form (``CV_16SC2`` + ``CV_16UC1``, 1/32 px):
    about as fast for ``cv2.remap`` and a third of the memory; exact tables stay float32."""
    import cv2

    return cv2.convertMaps(table, None, cv2.CV_16SC2)


def _opencv_table(source, target, rot) -> np.ndarray | None:
    import cv2

    size = (target.width, target.height)
    new_k = target.camera_matrix
    if isinstance(source, KannalaBrandt4):
        k = np.array(source.k, dtype=np.float64).reshape(4, 1)
        # OpenCV's fisheye writes two single-channel maps only
        map_x, map_y = cv2.fisheye.initUndistortRectifyMap(source.camera_matrix, k, rot, new_k, size, cv2.CV_32FC1)
        table = cv2.merge((map_x, map_y))
    else:
        coefficients = np.array(_opencv_coefficients(source), dtype=np.float64)
        table, _ = cv2.initUndistortRectifyMap(source.camera_matrix, coefficients, rot, new_k, size, cv2.CV_32FC2)
    if table is None or table.shape != (target.height, target.width, 2):
        return None
    return table


def _opencv_coefficients(source: BrownConrady) -> tuple[float, ...]:
    """The shortest OpenCV distortion vector (4, 5, 8, 12, 14) that holds the model's terms."""
    k = source.opencv_coefficients
    for n in (4, 5, 8, 12, 14):
        if not any(k[n:]):
            return k[:n]
    return k


def _source_plane(target, rot, u, v):
    """Target pixels -> rays in the source frame, ``R^T (x, y, 1)``, as (X, Y, Z) arrays."""
    x = (u - target.cx) / target.fx
    y = (v - target.cy) / target.fy
    X = rot[0, 0] * x + rot[1, 0] * y + rot[2, 0]
    Y = rot[0, 1] * x + rot[1, 1] * y + rot[2, 1]
    Z = rot[0, 2] * x + rot[1, 2] * y + rot[2, 2]
    return X, Y, Z


def _corners(target, rot):
    h, w = target.height, target.width
    return _source_plane(target, rot, np.array([0.0, w - 1.0, 0.0, w - 1.0]), np.array([0.0, 0.0, h - 1.0, h - 1.0]))


def _opencv_sees_every_ray(source, target, rot) -> bool:
    """OpenCV's fisheye map has no pixel for rays behind the camera, which a lens wider than 180
    degrees sees: those tables are the core's. (Z is affine in the target pixel: the corners tell.)"""
    if isinstance(source, KannalaBrandt4):
        return bool((_corners(target, rot)[2] > 0.0).all())
    return True


def _invalid(source, X, Y, Z) -> np.ndarray:
    """Where the core's ``project`` gives NaN, for rays of a pinhole target (same tests, same
    order of operations where it matters: the bound is strict as there)."""
    with np.errstate(all="ignore"):
        if isinstance(source, KannalaBrandt4):
            rho = np.sqrt(X * X + Y * Y)
            return np.arctan2(rho, Z) >= source.theta_max
        bad = Z <= 0.0
        if math.isfinite(source.dist.r2_max):
            x, y = X / Z, Y / Z
            bad |= (x * x + y * y) >= source.dist.r2_max
        return bad


def _mark_invalid(table, source, target, rot, fill) -> None:
    h, w = target.height, target.width
    if not _invalid(source, *_corners(target, rot)).any():
        return  # convex region, convex image of the target: every pixel is valid
    u = np.arange(w, dtype=np.float64)[None, :]
    v = np.arange(h, dtype=np.float64)[:, None]
    bad = _invalid(source, *_source_plane(target, rot, u, v))
    table[bad] = fill


#: what the checks found, by the inputs that determine the table (a camera's tables are built
#: again and again: a stream of frames, every preview): (every pixel valid, agrees with the
#: core); bounded, oldest dropped first
_CHECKED: dict[tuple, tuple[bool, bool]] = {}
_CHECKED_SIZE = 64


def _table_key(source, target, rot) -> tuple:
    def camera(model):
        return (type(model).__name__, model.width, model.height, model.fx, model.fy, model.cx, model.cy,
                model.coefficients)

    return camera(source), camera(target), np.ascontiguousarray(rot, dtype=np.float64).tobytes()


def _agrees_with_core(table, source, target, rot) -> bool:
    """The table against the core's projection on a grid of target pixels (corners included)."""
    u = np.linspace(0.0, target.width - 1.0, _CHECK_GRID)
    v = np.linspace(0.0, target.height - 1.0, _CHECK_GRID)
    uu, vv = (a.ravel() for a in np.meshgrid(u, v))
    # grid pixels at integer positions, where the table holds exactly their values
    uu, vv = np.rint(uu), np.rint(vv)
    rays = np.column_stack(_source_plane(target, rot, uu, vv))
    exact = source.project(rays)
    got = table[vv.astype(int), uu.astype(int)].astype(np.float64)
    valid = np.isfinite(exact).all(axis=1)
    if not valid.any():
        return True
    # float32 keeps 24 bits: the table rounds to 2^-24 of the coordinate's size
    slack = CHECK_TOLERANCE_PX + np.abs(exact[valid]) * 2.0 ** -23
    return bool((np.abs(got[valid] - exact[valid]) <= slack).all())


# --------------------------------------------------------------------------------------------
# remap tables


def remap_table(source: CameraModel, target: CameraModel, rotation=None, fill: float = -1.0e5) -> np.ndarray:
    """A (target.height, target.width, 2) float32 map for ``cv2.remap(source_image, map, None, ...)``.

    For each target pixel p': ``map[p'] = source.project(rotation.T @ target.unproject(p'))``,
    i.e. ``rotation`` turns source-camera rays into target-camera rays (the R of
    cv2.initUndistortRectifyMap and of the manual's rectification). Pixels with no source pixel get
    ``fill`` (far outside any image, so cv2.remap uses the border).
    """
    h, w = target.height, target.width
    out = np.empty((h, w, 2), np.float32)
    flat = out.reshape(-1, 2)
    rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    direct = isinstance(target, BrownConrady) and target.dist.identity and target.tilt is None
    rows = max(1, _CHUNK // max(w, 1))
    us = np.arange(w, dtype=np.float64)
    xs = (us - target.cx) / target.fx
    buf = np.empty((rows * w, 2))
    with np.errstate(all="ignore"):
        for r0 in range(0, h, rows):
            r1 = min(h, r0 + rows)
            n = (r1 - r0) * w
            if direct:
                # undistorted pinhole target: rays (x, y, 1), no need to normalise them
                y = (np.arange(r0, r1, dtype=np.float64) - target.cy) / target.fy
                if rotation is None:
                    X = np.tile(xs, r1 - r0)
                    Y = np.repeat(y, w)
                    Z = np.ones(n)
                else:  # source ray = R^T (x, y, 1)
                    X = (rot[0, 0] * xs[None, :] + rot[1, 0] * y[:, None] + rot[2, 0]).ravel()
                    Y = (rot[0, 1] * xs[None, :] + rot[1, 1] * y[:, None] + rot[2, 1]).ravel()
                    Z = (rot[0, 2] * xs[None, :] + rot[1, 2] * y[:, None] + rot[2, 2]).ravel()
            else:
                pix = np.empty((n, 2))
                pix.reshape(r1 - r0, w, 2)[:, :, 0] = us[None, :]
                pix.reshape(r1 - r0, w, 2)[:, :, 1] = np.arange(r0, r1, dtype=np.float64)[:, None]
                rays = target.unproject(pix)
                if rotation is not None:
                    rays = rotate_rows(rays, rot)
                X, Y, Z = rays[:, 0], rays[:, 1], rays[:, 2]
            blk = buf[:n]
            source._project_block(X, Y, Z, blk)
            np.nan_to_num(blk, copy=False, nan=fill, posinf=fill, neginf=fill)
            flat[r0 * w : r1 * w] = blk
    return out
