"""Stereo rectification, as the manual's "Stereo rectification" section defines it.

For a stereo pair (cameras ``left`` and ``right`` of a calibration) this computes

* the rectification rotations ``R_0``, ``R_1`` (``r -> r'``: unrectified OpenCV camera frame to
  rectified frame), by Bouguet's method exactly as ``cv2.stereoRectify`` computes its R1, R2;
* one shared undistorted pinhole ``f_pin`` (``fx = fy = f``, shared ``cx, cy``, like
  ``CALIB_ZERO_DISPARITY``), fitted to the valid image region of both cameras;
* the rectified calibration: both cameras ``pinhole`` with ``f_pin`` and
  ``imuToCamera'_i = g(R_i) . imuToCamera_i``;
* the undistortion functions ``h_i: p' -> f_i(R_i^T f_pin^-1(p'))`` and their ``cv2.remap`` tables.

The inverse pinhole is ``f_pin^-1(p) = ((p_x - c_x) / f_x, (p_y - c_y) / f_y, 1)``; the manual
prints it with products instead of quotients, a typo.

No bpy and no OpenCV here (OpenCV only inside :func:`rectify_images`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..lenses import camera_models, maps
from ..calibration import files
from ..calibration.document import Calibration
from ..errors import CalibrationError, join_path
from ..geometry.extrinsics import camera_to_camera
from ..lenses.field_of_view import pull_into_valid_region
from ..geometry.transforms import rigid, rotate_rows

__all__ = [
    "StereoRectification",
    "stereo_rectify",
    "rectification_rotations",
    "rectify_file",
    "rectify_images",
    "rectify_images_fast",
    "epipolar_axis",
    "rotation_vector",
    "rotation_from_vector",
    "MAX_RAY_ANGLE_DEG",
    "MIN_BASELINE_M",
]

#: the rectified pinhole covers rays up to this angle from its optical axis (a pinhole cannot
#: show 90 degrees); fisheye border rays beyond it are pulled back onto this cone
MAX_RAY_ANGLE_DEG = 75.0
#: a pair closer than this (metres) has no stereo geometry to rectify
MIN_BASELINE_M = 1e-6
#: spacing of the border samples, in pixels: dense enough that the rectangle fitted between
#: samples cannot cross the border by more than a small fraction of a pixel
_BORDER_STEP_PX = 0.5
#: slack of the final containment checks, in pixels
_CHECK_SLACK_PX = 1e-6


# --------------------------------------------------------------------------------------------
# rotations


def rotation_vector(rotation) -> np.ndarray:
    """The axis-angle vector of a rotation matrix (as ``cv2.Rodrigues``, accurate at small angles).

    The angle comes from ``atan2(sin, cos)``, not ``acos``: OpenCV's ``acos`` loses digits for
    small angles and below 1e-5 rad it returns zero; here the vector stays exact.
    """
    r = np.asarray(rotation, dtype=np.float64)[:3, :3]
    v = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    s = float(np.linalg.norm(v))
    c = (float(np.trace(r)) - 1.0) / 2.0
    theta = math.atan2(s, c)
    if s > 1e-6 or c > 0.0:
        # near zero theta / s -> 1 (theta = asin(s) for c > 0)
        return v * (theta / s) if s > 0.0 else np.zeros(3)
    # near 180 degrees the antisymmetric part vanishes: the axis is the dominant column of R + I
    sym = r + np.eye(3)
    axis = sym[:, int(np.argmax(np.linalg.norm(sym, axis=0)))]
    axis = axis / np.linalg.norm(axis)
    if np.dot(axis, v) < 0:
        axis = -axis
    return axis * theta


def rotation_from_vector(vector) -> np.ndarray:
    """The rotation matrix of an axis-angle vector (Rodrigues' formula)."""
    w = np.asarray(vector, dtype=np.float64).reshape(3)
    theta = float(np.linalg.norm(w))
    if theta == 0.0:
        return np.eye(3)
    k = w / theta
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    # 1 - cos(theta) written as 2 sin^2(theta / 2): no cancellation at small angles
    return np.eye(3) + math.sin(theta) * cross + 2.0 * math.sin(theta / 2.0) ** 2 * (cross @ cross)


def rectification_rotations(camera0_to_camera1) -> tuple[np.ndarray, np.ndarray]:
    """``(R_0, R_1)`` for the stereo extrinsic ``T_0->1`` (Bouguet's method, as ``cv2.stereoRectify``).

    Each camera turns by half of the relative rotation in opposite directions, so that both
    look the same way; then both turn together about the axis ``t x e`` so that the baseline
    lies along ``e``: the x axis (epipolar lines are image rows), or for a mostly vertical pair
    (``|t_y| >= |t_x|`` after the half turn, OpenCV's rule) the y axis (epipolar lines are
    columns). As OpenCV, the target is ``+e`` or ``-e`` by the sign of ``t``'s component along
    it: for a right camera to the right of the left one ``t_x < 0`` and ``R_1 t = (-b, 0, 0)``.
    """
    transform = np.asarray(camera0_to_camera1, dtype=np.float64)
    half = rotation_from_vector(-0.5 * rotation_vector(transform[:3, :3]))
    t = half @ transform[:3, 3]
    axis_index = epipolar_axis(t)
    target = np.zeros(3)
    target[axis_index] = 1.0 if t[axis_index] > 0 else -1.0
    axis = np.cross(t, target)
    norm = float(np.linalg.norm(axis))
    if norm > 0.0:
        # the angle between t and the target axis; atan2 of (|t x e|, |t . e|) instead of OpenCV's acos
        axis *= math.atan2(norm, abs(t[axis_index])) / norm
    turn = rotation_from_vector(axis)
    return turn @ half.T, turn @ half


def epipolar_axis(translation) -> int:
    """0 when the baseline ``translation`` is mostly horizontal (``|t_x| > |t_y|``, epipolar lines
    are rows after rectification), 1 when mostly vertical (lines are columns): OpenCV's rule."""
    t = np.asarray(translation, dtype=np.float64).reshape(-1)
    return 0 if abs(t[0]) > abs(t[1]) else 1


# --------------------------------------------------------------------------------------------
# the result


@dataclass(frozen=True, eq=False)  # numpy fields: compare by identity
class StereoRectification:
    """What :func:`stereo_rectify` computes for one stereo pair.

    ``rotation_left``, ``rotation_right``: ``R_0``, ``R_1`` (``r -> r'``), as OpenCV's R1, R2.
    ``focal``, ``cx``, ``cy``, ``width``, ``height``: the shared pinhole ``f_pin``.
    ``baseline``: distance between the camera centres (the unit of ``imuToCamera``, metres).
    ``translation``: ``T'_0->1``'s translation, ``(-baseline, 0, 0)`` for a correctly ordered pair
    (``(0, -baseline, 0)`` for a vertical one, the right camera below the left).
    ``axis``: 0 for a horizontal pair (epipolar lines are rows), 1 for a vertical one (columns).
    ``rectified``: the calibration of the rectified images.
    ``maps[k]`` (k = 0 left, 1 right): the ``cv2.remap`` table of ``h_k``, computed when first used.
    """

    left: int
    right: int
    rotation_left: np.ndarray
    rotation_right: np.ndarray
    focal: float
    cx: float
    cy: float
    width: int
    height: int
    baseline: float
    translation: np.ndarray
    alpha: float
    rectified: Calibration
    source_models: tuple[Any, Any]
    target_model: Any
    axis: int = 0
    _tables: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    # ---- the pinhole and OpenCV's matrices

    @property
    def rotations(self) -> tuple[np.ndarray, np.ndarray]:
        return self.rotation_left, self.rotation_right

    @property
    def vertical(self) -> bool:
        """The epipolar lines are image columns (a mostly vertical baseline)."""
        return self.axis == 1

    @property
    def camera_matrix(self) -> np.ndarray:
        """K of ``f_pin``."""
        return np.array([[self.focal, 0.0, self.cx], [0.0, self.focal, self.cy], [0.0, 0.0, 1.0]])

    @property
    def projection_left(self) -> np.ndarray:
        """OpenCV's P1 = ``[K | 0]``."""
        return np.hstack([self.camera_matrix, np.zeros((3, 1))])

    @property
    def projection_right(self) -> np.ndarray:
        """OpenCV's P2 = ``K [I | t']``: ``P2[0, 3] = -f b`` for a correctly ordered pair
        (``P2[1, 3]`` for a vertical one)."""
        return np.hstack([self.camera_matrix, (self.camera_matrix @ self.translation).reshape(3, 1)])

    @property
    def disparity_to_depth(self) -> np.ndarray:
        """OpenCV's Q: ``(u, v, disparity, 1) -> (X, Y, Z, W)`` in the rectified left frame; the
        disparity is ``u_left - u_right`` (``v_left - v_right`` for a vertical pair)."""
        tx = float(self.translation[self.axis])
        return np.array([
            [1.0, 0.0, 0.0, -self.cx],
            [0.0, 1.0, 0.0, -self.cy],
            [0.0, 0.0, 0.0, self.focal],
            [0.0, 0.0, -1.0 / tx, 0.0],
        ])

    # ---- h_k and its inverse

    def rectified_to_source(self, k: int, pixels) -> np.ndarray:
        """The manual's ``h_k``: rectified pixels ``p'`` -> pixels ``p`` of the original image of
        camera k (0 left, 1 right); NaN where camera k has no pixel for that ray."""
        rays = self.target_model.unproject(np.asarray(pixels, dtype=np.float64).reshape(-1, 2))
        return self.source_models[k].project(rotate_rows(rays, self.rotations[k]))  # rows R_k^T r'

    def source_to_rectified(self, k: int, pixels) -> np.ndarray:
        """Original pixels of camera k -> rectified pixels ``f_pin(R_k f_k^-1(p))``; NaN behind."""
        rays = self.source_models[k].unproject(np.asarray(pixels, dtype=np.float64).reshape(-1, 2))
        return self.target_model.project(rotate_rows(rays, self.rotations[k].T))

    @property
    def maps(self) -> "_Maps":
        return _Maps(self)

    def table(self, k: int) -> np.ndarray:
        """``(height, width, 2)`` float32 ``cv2.remap`` table of ``h_k`` (cached); built by OpenCV
        where it computes the model exactly (``addon.maps``), else by the core."""
        if k not in (0, 1):
            raise IndexError(f"camera {k} of a stereo pair (0 left, 1 right)")
        if k not in self._tables:
            try:
                from ..lenses.maps import undistort_rectify_map as build
            except ImportError:  # no OpenCV: the core alone
                build = maps.remap_table
            self._tables[k] = build(self.source_models[k], self.target_model, self.rotations[k])
        return self._tables[k]

    def fixed_point_maps(self, k: int):
        """``table(k)`` in OpenCV's fixed-point form (``CV_16SC2`` + ``CV_16UC1``, 1/32 px), cached."""
        key = ("fixed", k)
        if key not in self._tables:
            from ..lenses.maps import fixed_point

            self._tables[key] = fixed_point(self.table(k))
        return self._tables[key]

    def summary(self) -> str:
        text = (
            f"cameras {self.left},{self.right}: f={self.focal:.3f} px, c=({self.cx:.3f}, {self.cy:.3f}), "
            f"{self.width}x{self.height}, baseline {self.baseline * 1000:.3f} mm, alpha {self.alpha:g}"
        )
        if self.vertical:
            text += ", vertical pair (epipolar lines are columns)"
        if self.translation[self.axis] > 0:
            where = "above" if self.vertical else "on the left"
            text += f"; the right camera is {where} (disparities are negative: swap --left/--right)"
        return text


class _Maps:
    """``maps[0]``, ``maps[1]``: the remap tables, each computed when first asked for."""

    def __init__(self, result: StereoRectification):
        self._result = result

    def __getitem__(self, k: int) -> np.ndarray:
        return self._result.table(k)

    def __len__(self) -> int:
        return 2

    def __iter__(self):
        return (self[k] for k in range(2))


# --------------------------------------------------------------------------------------------
# fitting f_pin


def _border_pixels(width: int, height: int, step: float = _BORDER_STEP_PX) -> np.ndarray:
    """Pixel centres along the four edges (0..width-1, 0..height-1), ``step`` apart."""
    nu = max(2, int(math.ceil((width - 1) / step)) + 1)
    nv = max(2, int(math.ceil((height - 1) / step)) + 1)
    u = np.linspace(0.0, width - 1.0, nu)
    v = np.linspace(0.0, height - 1.0, nv)
    return np.concatenate([
        np.column_stack([u, np.zeros(nu)]),
        np.column_stack([u, np.full(nu, height - 1.0)]),
        np.column_stack([np.zeros(nv), v]),
        np.column_stack([np.full(nv, width - 1.0), v]),
    ])


def _inside(pixels: np.ndarray, width: int, height: int, slack: float = _CHECK_SLACK_PX) -> np.ndarray:
    u, v = pixels[:, 0], pixels[:, 1]
    with np.errstate(invalid="ignore"):
        return (u >= -slack) & (u <= width - 1 + slack) & (v >= -slack) & (v <= height - 1 + slack)


def _valid_boundary(model, path: str) -> np.ndarray:
    """The boundary of the pixels of ``model`` that have a ray: the image border, except where a
    border pixel is outside the invertible region (a fisheye's image circle, the fold-back of a
    radial polynomial); there the last valid pixel on the way from the principal point."""
    return pull_into_valid_region(model, _border_pixels(model.width, model.height), path)


def _plane_points(rays: np.ndarray, max_angle: float) -> np.ndarray:
    """Rectified rays -> points ``(x/z, y/z)`` of the pinhole's normalised plane, rays further than
    ``max_angle`` from the optical axis pulled back onto that cone (same azimuth)."""
    side = np.hypot(rays[:, 0], rays[:, 1])
    theta = np.minimum(np.arctan2(side, rays[:, 2]), max_angle)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(side > 0.0, np.tan(theta) / side, 0.0)
    return rays[:, :2] * scale[:, None]


def _scale_at(points: np.ndarray, centres: np.ndarray, half: np.ndarray) -> np.ndarray:
    """For each centre, the largest s with no point strictly inside the box ``centre +- s * half``."""
    dx = np.abs(points[None, :, 0] - centres[:, 0, None])
    dx *= 1.0 / half[0]
    dy = np.abs(points[None, :, 1] - centres[:, 1, None])
    dy *= 1.0 / half[1]
    return np.maximum(dx, dy, out=dx).min(axis=1)


def _largest_inner_box(points: np.ndarray, half: np.ndarray, start: np.ndarray) -> tuple[float, np.ndarray]:
    """The biggest box of the image's aspect ratio, around a movable centre, that holds none of
    ``points`` (the boundary of the valid region): pattern search on the centre. Each step stays
    inside the current empty box, so the centre never leaves the region."""
    angles = np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False)
    directions = np.column_stack([np.cos(angles), np.sin(angles)]) * half
    centre = np.asarray(start, dtype=np.float64)
    scale = float(_scale_at(points, centre[None], half)[0])
    step = 0.5 * scale
    for _ in range(2000):
        if step <= 1e-10 * scale:
            break
        candidates = centre + step * directions
        values = _scale_at(points, candidates, half)
        best = int(np.argmax(values))
        if values[best] > scale:
            centre, scale = candidates[best], float(values[best])
            step = min(2.0 * step, 0.5 * scale)
        else:
            step *= 0.5
    # the best box is often not unique (a tie along x when the top and bottom edges limit it):
    # centre it in its free play, along x and then y, so the choice is symmetric and repeatable
    for _ in range(2):
        for axis in (0, 1):
            reach = [_slide(points, centre, half, scale, axis, sign) for sign in (-1.0, 1.0)]
            centre = centre.copy()
            centre[axis] += 0.5 * (reach[1] - reach[0]) * half[axis]
    return scale, centre


def _slide(points, centre, half, scale, axis, sign) -> float:
    """How far (in box half-sizes) the box of ``scale`` slides from ``centre`` along ``axis``
    before it would hold a point: march in small steps, then bisect the first failing step."""
    steps = np.linspace(0.0, 2.0 * scale, 65)[1:]

    def fits(amounts):
        candidates = np.repeat(centre[None], len(amounts), axis=0)
        candidates[:, axis] += sign * amounts * half[axis]
        return _scale_at(points, candidates, half) >= scale * (1.0 - 1e-12)

    ok = fits(steps)
    if ok.all():
        return float(steps[-1])
    first = int(np.argmin(ok))
    lo, hi = (float(steps[first - 1]) if first else 0.0), float(steps[first])
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(np.array([mid]))[0] else (lo, mid)
    return lo


@dataclass(frozen=True)
class _Fit:
    focal: float
    centre: np.ndarray  # the image centre's point on the normalised plane

    def pinhole(self, width: int, height: int):
        cx = (width - 1) / 2.0 - self.focal * self.centre[0]
        cy = (height - 1) / 2.0 - self.focal * self.centre[1]
        return camera_models.pinhole(width, height, self.focal, self.focal, cx, cy)


def _fit_pinhole(models, rotations, width, height, alpha, focal, max_angle, paths):
    half = np.array([(width - 1) / 2.0, (height - 1) / 2.0])
    boundaries = [_valid_boundary(m, p) for m, p in zip(models, paths)]
    planes = [_plane_points(rotate_rows(m.unproject(b), r.T), max_angle) for m, b, r in zip(models, boundaries, rotations)]
    points = np.concatenate(planes)
    if not np.isfinite(points).all():
        raise CalibrationError("a valid border pixel has no ray (camera model inconsistent)", paths[0])

    # the rectified optical axis must be seen by both cameras, or the images do not overlap
    for m, r, p in zip(models, rotations, paths):
        axis = m.project((r.T @ np.array([0.0, 0.0, 1.0]))[None])
        if not (np.isfinite(axis).all() and _inside(axis, m.width, m.height).all()):
            raise CalibrationError(
                "the rectified optical axis is outside this camera's image: the pair does not look the same way",
                join_path(p, "imuToCamera"),
            )

    # search on every 4th border sample (2 px apart), then size the box against all of them
    _, inner_centre = _largest_inner_box(points[::4], half, np.zeros(2))
    inner_scale = float(_scale_at(points, inner_centre[None], half)[0]) * (1.0 - 1e-9)
    low, high = points.min(axis=0), points.max(axis=0)
    outer_scale = float(np.max((high - low) / (2.0 * half)))
    outer_centre = 0.5 * (low + high)
    if not inner_scale > 0.0:
        raise CalibrationError("the two cameras share no image region to rectify", paths[1])

    # numpy's SIMD sin, atan2 ... differ in the last bit with the memory alignment of their
    # arrays, so the fit may too: a grid far finer than any use (1e-9 of the normalised plane,
    # 1e-6 px of focal length) gives the same bits call after call
    centre = np.round((1.0 - alpha) * inner_centre + alpha * outer_centre, 9)
    if focal is not None:
        return _Fit(float(focal), centre)
    # alpha 0 rounds up (a narrower view keeps no black border), alpha 1 down (a wider one keeps every pixel)
    rounding = math.ceil if alpha == 0.0 else math.floor if alpha == 1.0 else round
    fit = _Fit(rounding(((1.0 - alpha) / inner_scale + alpha / outer_scale) * 1e6) / 1e6, centre)
    # the border is sampled: make the promises of alpha = 0 and 1 exact by a tiny adjustment
    if alpha == 0.0:
        edge = _border_pixels(width, height)
        for _ in range(200):
            target = fit.pinhole(width, height)
            rays = target.unproject(edge)
            if all(_all_inside(m.project(rotate_rows(rays, r)), m.width, m.height) for m, r in zip(models, rotations)):
                break
            fit = _Fit(fit.focal * 1.0001, centre)
        else:
            raise CalibrationError("found no rectified image without black borders (alpha 0)", paths[1])
    elif alpha == 1.0:
        for _ in range(200):
            target = fit.pinhole(width, height)
            ok = True
            for m, b, r in zip(models, boundaries, rotations):
                rays = rotate_rows(m.unproject(b), r.T)
                keep = np.arctan2(np.hypot(rays[:, 0], rays[:, 1]), rays[:, 2]) <= max_angle
                ok &= _all_inside(target.project(rays[keep]), width, height)
            if ok:
                break
            fit = _Fit(fit.focal / 1.0001, centre)
        else:
            raise CalibrationError("found no rectified image that keeps every source pixel (alpha 1)", paths[1])
    return fit


def _all_inside(pixels: np.ndarray, width: int, height: int) -> bool:
    return bool(np.isfinite(pixels).all() and _inside(pixels, width, height).all())


# --------------------------------------------------------------------------------------------
# the entry points


def stereo_rectify(calibration: Calibration, left: int = 0, right: int = 1, alpha: float = 0.0,
                   size: tuple[int, int] | None = None, focal: float | None = None, *,
                   max_ray_angle_deg: float = MAX_RAY_ANGLE_DEG) -> StereoRectification:
    """Rectify the stereo pair ``left``, ``right`` of ``calibration``.

    ``alpha`` 0 keeps only pixels both cameras see (no black borders), 1 keeps every source
    pixel (up to ``max_ray_angle_deg`` from the rectified optical axis), values between
    interpolate the focal length and principal point. ``size=(w, h)`` is the rectified image
    size (default: the left camera's), ``focal`` a fixed focal length in pixels instead of the
    fitted one. Raises :class:`CalibrationError` naming the field that prevents rectification.
    """
    cameras = calibration.cameras
    if len(cameras) < 2:
        raise CalibrationError(f"stereo rectification needs two cameras, the calibration has {len(cameras)}", "cameras")
    for name, index in (("left", left), ("right", right)):
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < len(cameras):
            raise CalibrationError(f"no camera {index!r} for the {name} camera (there are {len(cameras)})", "cameras")
    left, right = int(left), int(right)
    if left == right:
        raise CalibrationError(f"the left and right camera are the same camera ({left})", "cameras")
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0.0 <= alpha <= 1.0:
        raise CalibrationError(f"alpha must be a number from 0 to 1, not {alpha!r}")
    alpha = float(alpha)
    if size is None:
        width, height = cameras[left].image_width, cameras[left].image_height
    else:
        try:
            width, height = (int(s) for s in size)
        except (TypeError, ValueError):
            raise CalibrationError(f"size must be (width, height), not {size!r}") from None
        if width < 2 or height < 2 or (width, height) != tuple(size):
            raise CalibrationError(f"size must be two integers of at least 2, not {size!r}")
    if focal is not None and not (isinstance(focal, (int, float)) and math.isfinite(focal) and focal > 0):
        raise CalibrationError(f"focal must be a positive number of pixels, not {focal!r}")
    if not 0.0 < max_ray_angle_deg < 90.0:
        raise CalibrationError(f"max_ray_angle_deg must be between 0 and 90, not {max_ray_angle_deg!r}")

    paths = (join_path("cameras", left), join_path("cameras", right))
    models = tuple(
        camera_models.camera_model_from_json(cameras[i].to_json(), p) for i, p in zip((left, right), paths)
    )
    imu_to_left = cameras[left].imu_to_camera_matrix
    imu_to_right = cameras[right].imu_to_camera_matrix
    left_to_right = camera_to_camera(imu_to_left, imu_to_right)
    baseline = float(np.linalg.norm(left_to_right[:3, 3]))
    if not baseline >= MIN_BASELINE_M:
        raise CalibrationError(
            f"the cameras are {baseline:.3g} apart (less than {MIN_BASELINE_M:g}): no baseline to rectify",
            join_path(paths[1], "imuToCamera"),
        )
    rotations = rectification_rotations(left_to_right)
    fit = _fit_pinhole(models, rotations, width, height, alpha, focal, math.radians(max_ray_angle_deg), paths)
    target = fit.pinhole(width, height)

    changed = list(cameras)
    for index, rotation in zip((left, right), rotations):
        camera = cameras[index]
        changed[index] = camera.with_changes(
            image_width=width, image_height=height, focal_length_x=target.fx, focal_length_y=target.fy,
            principal_point_x=target.cx, principal_point_y=target.cy, model="pinhole",
            distortion_coefficients=(), imu_to_camera=rigid(rotation, np.zeros(3)) @ camera.imu_to_camera_matrix,
        )
    rectified = calibration.with_changes(cameras=changed)
    translation = rotations[1] @ left_to_right[:3, 3]
    return StereoRectification(
        left, right, rotations[0], rotations[1], target.fx, target.cx, target.cy, width, height,
        baseline, translation, alpha, rectified, models, target, epipolar_axis(translation),
    )


def rectify_file(in_path, out_path, left: int = 0, right: int = 1, alpha: float = 0.0, to: str | None = None):
    """``calibration rectify IN OUT``: read any supported format, write the rectified calibration
    (format from the output name or ``to``). Returns an ``addon.batch.FileResult``; a bad input
    gives ``ok=False`` and a :class:`CalibrationError` naming the file and field."""
    from .. import batch

    name = os.path.basename(os.fspath(in_path))
    try:
        files.check_output(out_path)
        calibration, found = batch.load_any(in_path)
        fmt = batch.output_format(out_path, to)
        result = stereo_rectify(calibration, left, right, alpha)
        batch.save_any(result.rectified, out_path, fmt)
    except CalibrationError as err:
        return batch.FileResult(os.fspath(in_path), False, error=err.with_file(name))
    except OSError as err:
        error = CalibrationError(f"cannot write {os.fspath(out_path)}: {err.strerror}", file=name)
        return batch.FileResult(os.fspath(in_path), False, error=error)
    details = {
        "summary": result.summary(),
        "left": left,
        "right": right,
        "alpha": alpha,
        "focalLength": result.focal,
        "principalPoint": [result.cx, result.cy],
        "imageSize": [result.width, result.height],
        "baseline": result.baseline,
        "epipolarLines": "columns" if result.vertical else "rows",
        "rotationLeft": result.rotation_left.tolist(),
        "rotationRight": result.rotation_right.tolist(),
    }
    return batch.FileResult(os.fspath(in_path), True, found, outputs=[os.fspath(out_path)], details=details)


def rectify_images(result: StereoRectification, image_left, image_right, interpolation: int | None = None):
    """The rectified images ``I'_k(p') = I_k(h_k(p'))`` (``cv2.remap``; black where no source)."""
    import cv2  # only here: the rest of the core runs without OpenCV

    flag = cv2.INTER_LINEAR if interpolation is None else interpolation
    return tuple(
        cv2.remap(image, result.maps[k], None, flag, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        for k, image in enumerate((image_left, image_right))
    )


def rectify_images_fast(result: StereoRectification, image_left, image_right):
    """:func:`rectify_images` with OpenCV's fixed-point maps (1/32 px steps, cached): for a
    stream of frames. The exact float32 tables (``rectify_images``) are for measurements."""
    import cv2

    return tuple(
        cv2.remap(image, *result.fixed_point_maps(k), cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        for k, image in enumerate((image_left, image_right))
    )
