"""The public Python API for scripts: calibration files, camera models, the manual's identities
and stereo rectification, without Blender.

Installed with pip this module is ``camera_imu_calibration.api`` and every name here is also
one of the package (``import camera_imu_calibration as cic; cic.load(...)``). The names listed
in ``__all__`` are the contract (docs/reference/python-api.md): they keep their meaning and
their parameters within a major version; anything else of the package may change.

Conventions, as the Spectacular AI calibration manual and OpenCV:

* Camera frames are OpenCV's: X right, Y down, Z forward. Pixels put the centre of pixel
  (0, 0) at (0, 0), rows top to bottom.
* A 4x4 matrix named ``a_to_b`` maps coordinates of frame a to frame b
  (``imu_to_camera`` is the file's ``imuToCamera``); translations are in metres, angles in
  degrees where a name ends in ``_deg`` and in radians elsewhere.
* Points and pixels are numpy arrays of rows: rays ``(N, 3)``, pixels ``(N, 2)``, float64.
  Where a model has no answer (behind the camera, past a fisheye's valid angle) the row is NaN.
* Numbers of a file are kept as read: a calibration loaded and written again has every value
  bit for bit (and with ``keep_text``, the very text).

Errors: everything wrong with an input is a :class:`CalibrationError` (a ``ValueError``). Its
``file`` is the file's base name (when there is a file), its ``path`` the field (the JSON path
``cameras[1].imuToCamera`` in calibration.json, the YAML key in another format, or the name of
the parameter that is wrong) and ``message`` what is wrong; ``str(err)`` joins the three.

Only this module's names are stable; it wraps the core (``addon.calibration``, ``addon.lenses``,
``addon.geometry``, ``addon.review``) without computing anything itself.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from . import batch
from .calibration import document, files
from .calibration.document import Calibration, Camera
from .errors import CalibrationError
from .geometry import extrinsics, output_frame, transforms
from .geometry.extrinsics import CameraToCamera, ExtrinsicError
from .lenses import camera_models, field_of_view as _field_of_view, maps
from .lenses.camera_models import CameraModel, ValidRegion
from .review import rectification, stereo_check
from .review.rectification import StereoRectification
from . import __all__ as _PACKAGE_NAMES

#: the contract's names: the package's ``__all__`` (``addon/__init__.py`` keeps the one list, so
#: that importing the package, which re-exports them lazily, needs nothing of this module)
__all__ = list(_PACKAGE_NAMES)

#: The formats ``load``, ``dump`` and ``convert`` know: ``json`` (the SDK's calibration.json),
#: ``kalibr`` (Kalibr camchain / camchain-imucam YAML), ``ros`` (ROS camera_info YAML, one
#: camera), ``opencv`` (OpenCV FileStorage stereo YAML, one pair).
FORMATS: tuple[str, ...] = tuple(batch.FORMATS)

#: The camera models of calibration.json's ``model`` field: ``pinhole``, ``brown-conrady``,
#: ``kannala-brandt4``, ``kannala-brandt18``, ``omnidir``, ``doublesphere``, ``eucm``.
MODELS: tuple[str, ...] = tuple(document.MODEL_COEFFICIENT_COUNTS)


# --------------------------------------------------------------------------------------------
# files and formats


def load(path: str | os.PathLike, format: str | None = None, *, warnings: list[str] | None = None) -> Calibration:
    """Read and validate a calibration file.

    ``path``: a calibration.json, Kalibr camchain, ROS camera_info or OpenCV stereo YAML file.
    ``format``: one of :data:`FORMATS`; default: told from the content (:func:`detect_format`).
    ``warnings``: a list to append one line to for each value of another format's file that
    calibration.json cannot hold (nothing is dropped silently), and for each camera of a
    calibration.json the Spectacular AI SDK does not read: ``brown-conrady`` with OpenCV's 4, 5
    or 12 coefficients (read as they are; another format's file gives the manual's 8 or 14).

    Returns the :class:`Calibration`, every number exactly as the file spells it (for
    calibration.json the Python ``int`` or ``float`` ``json`` reads). Raises
    :class:`CalibrationError` naming the file (its base name) and the field: a missing or
    unreadable file, a file over 16 MiB, invalid JSON or YAML, a missing field, a wrong
    coefficient count, a matrix that is not rigid, ...
    """
    calibration, _format = batch.load_any(path, format, warnings)
    return calibration


def loads(text: str | bytes, format: str | None = None, *, file: str | None = None,
          warnings: list[str] | None = None) -> Calibration:
    """:func:`load` of a file's text (``str``, or UTF-8 ``bytes``).

    ``file``: the name errors give (and, ending in ``.json``, the format when ``format`` is
    None); ``format``, ``warnings``: as :func:`load`. Raises :class:`CalibrationError`.
    """
    if isinstance(text, str):
        try:
            text = text.encode("utf-8")
        except UnicodeEncodeError as err:
            raise CalibrationError(f"a lone surrogate \\u{ord(text[err.start]):04x} is not a character "
                                   "(not UTF-8 text)", file=file) from None
    elif not isinstance(text, (bytes, bytearray)):
        raise CalibrationError(f"text must be str or bytes, not {type(text).__name__}", "text", file)
    calibration, _format, _text = batch.parse_any(bytes(text), file, format, warnings)
    return calibration


def validate(data: dict | Calibration, *, file: str | None = None) -> Calibration:
    """Validate a calibration.json document given as Python data (what ``json.load`` gives, or
    a :class:`Calibration` to check again) and return it as a :class:`Calibration`.

    Raises :class:`CalibrationError` naming the field (and ``file``, when given) of the first
    problem: ``cameras[0].focalLengthX: must be positive, not -1``.
    """
    if isinstance(data, Calibration):
        data = data.to_json()
    try:
        return document.parse_calibration(data)
    except CalibrationError as err:
        raise (err.with_file(file) if file else err) from None


def dumps(calibration: Calibration, format: str = "json", *, keep_text: str | None = None, camera: int = 0,
          cameras: tuple[int, int] = (0, 1), warnings: list[str] | None = None) -> str:
    """The text of ``calibration`` in ``format`` (one of :data:`FORMATS`).

    ``json``: two-space indent, matrix rows on one line, every float the shortest text of its
    double; with ``keep_text`` (the text the calibration was read from) every unchanged value
    keeps its spelling and spacing there, so ``dumps(loads(text), keep_text=text) == text``.
    ``kalibr``: camchain-imucam YAML. ``ros``: camera_info YAML of camera ``camera`` (one
    camera a file: the others are not written, :func:`convert` writes a file each).
    ``opencv``: stereo YAML of the pair ``cameras``. ``warnings``: a list to append one line to
    for each value the format cannot hold (``imuToOutput`` in Kalibr, ...).

    Raises :class:`CalibrationError` naming the field a format cannot express (a model Kalibr
    has no equivalent for, two models in one OpenCV file, ...) and for an unknown ``format``.
    """
    return batch.dumps_any(calibration, format, camera, warnings, cameras=cameras, keep_text=keep_text)


def dump(calibration: Calibration, path: str | os.PathLike, format: str | None = None, *,
         keep_text: str | None = None, camera: int = 0, cameras: tuple[int, int] = (0, 1),
         warnings: list[str] | None = None) -> None:
    """Write :func:`dumps`'s text to ``path``, atomically: an existing file is only replaced by
    a complete new one (with its permissions), never left half written.

    ``format``: default from the name: ``*.json`` calibration.json, ``*camchain*.yaml``
    Kalibr, ``*camera_info*.yaml`` ROS, ``*-stereo.yaml`` OpenCV. Raises
    :class:`CalibrationError` naming the file for an output that cannot be written (no such
    folder, a folder, no permission), a name that tells no format, or what :func:`dumps` raises.
    """
    path = os.fspath(path)
    fmt = batch.output_format(path, format)
    files.check_output(path)
    text = dumps(calibration, fmt, keep_text=keep_text, camera=camera, cameras=cameras, warnings=warnings)
    try:
        files.write_text_atomic(path, text)
    except OSError as err:
        raise files.cannot_write(path, err.strerror or str(err)) from None


def convert(source: str | os.PathLike, target: str | os.PathLike, format: str | None = None, *,
            source_format: str | None = None, warnings: list[str] | None = None) -> list[str]:
    """Convert the file ``source`` into ``target``, as the command line's ``convert`` does.

    ``format``: the target's (default: from its name, as :func:`dump`); ``source_format``: the
    source's (default: from its content). A ROS target holds one camera: a calibration with
    several is written one file per camera (``left.yaml`` -> ``left_cam0.yaml``,
    ``left_cam1.yaml``). ``warnings``: a list to append what the target format cannot hold to. A
    calibration.json target gets every ``brown-conrady`` camera in the manual's form, the 8 or 14
    coefficients the SDK reads (4 or 5 with zeros added, 12 with tauX = tauY = 0: the same lens), a
    warning line each.

    Returns the paths written. Raises :class:`CalibrationError` naming the file and field.
    """
    results = batch.convert([os.fspath(source)], os.fspath(target), to=format, fmt=source_format)
    result = results[0]
    if not result.ok:
        raise result.error
    if warnings is not None:
        warnings += result.warnings
    return list(result.outputs)


def detect_format(path: str | os.PathLike, text: str | None = None) -> str:
    """The format of a file, from its name (``*.json``) and content: one of :data:`FORMATS`, or
    ``kalibr-target`` (a calibration target YAML) or ``kalibr-imu`` (Kalibr's imu.yaml), which
    are no camera calibration. ``text``: the content, when already read.

    Raises :class:`CalibrationError` naming the file when no format fits.
    """
    return batch.detect_format(path, text)


# --------------------------------------------------------------------------------------------
# camera models


@dataclass(frozen=True, eq=False)
class FieldOfView:
    """What a camera really sees (:func:`field_of_view`).

    ``pixels``: ``(N, 2)`` a loop of pixels around the image border, clockwise from the top-left
    corner; where a border pixel has no ray (outside a fisheye's image circle) the last pixel
    with one on the way from the principal point. ``rays``: ``(N, 3)`` their unit rays in the
    camera frame. ``max_angle_deg``: the largest angle of a ray from the optical axis (half
    the widest field of view; above 90 for a lens that sees behind itself).
    """

    pixels: np.ndarray
    rays: np.ndarray
    max_angle_deg: float


def camera_model(camera: Camera | dict, *, path: str = "camera") -> CameraModel:
    """The camera model of one camera: a :class:`Camera` of a :class:`Calibration` or one entry
    of calibration.json's ``cameras`` as a dict.

    The model maps rays to pixels and back (its methods: ``project``, ``unproject``,
    ``is_valid_pixel``, ``pixel_grid``; its ``valid_region``, ``max_ray_angle`` (radians),
    ``camera_matrix`` K, ``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy``,
    ``coefficients``). ``path`` (``"cameras[1]"``) prefixes the field of errors. Raises
    :class:`CalibrationError` for an unknown model, a wrong coefficient count or bad numbers.
    """
    entry = camera.to_json() if isinstance(camera, Camera) else camera
    return camera_models.camera_model_from_json(entry, path)


def pinhole(width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> CameraModel:
    """An undistorted pinhole model (pixels; the target of an undistortion or rectification):
    ``u = fx X / Z + cx``, ``v = fy Y / Z + cy``."""
    return camera_models.pinhole(width, height, fx, fy, cx, cy)


def field_of_view(model: CameraModel, count: int = 256) -> FieldOfView:
    """The outline of what ``model`` sees, about ``count`` rays around its image border, from
    its own ``unproject`` (right past 180 degrees, where a pinhole frustum means nothing).

    Raises :class:`CalibrationError` when the principal point itself has no ray.
    """
    pixels, rays = _field_of_view.outline(model, count)
    return FieldOfView(pixels, rays, _field_of_view.widest_angle_deg(rays))


def remap_table(source: CameraModel, target: CameraModel, rotation=None, *, fill: float = -1.0e5) -> np.ndarray:
    """A ``(target.height, target.width, 2)`` float32 table for ``cv2.remap(source_image, table,
    None, interpolation)``: the image of camera ``source`` as camera ``target`` would see it.

    ``table[v, u] = source.project(R^T target.unproject((u, v)))``, where ``rotation`` R
    (3x3, default identity) turns source rays into target rays (the R of
    ``cv2.initUndistortRectifyMap``). Pixels with no source pixel get ``fill`` (far outside any
    image: ``cv2.remap``'s border). Undistortion: ``source`` the lens, ``target`` a
    :func:`pinhole`; a distortion preview: ``source`` a pinhole render, ``target`` the lens.
    Built by OpenCV where it computes the model exactly (checked against the core), else by
    the core.
    """
    return maps.undistort_rectify_map(source, target, rotation, fill)


def undistort_table(camera: Camera, *, path: str = "camera") -> np.ndarray:
    """The :func:`remap_table` from ``camera``'s image to the undistorted pinhole its Blender
    camera shows (its fx, fy, cx, cy; for omnidir and doublesphere the paraxial focal length),
    at its calibrated size: ``(imageHeight, imageWidth, 2)`` float32. Raises
    :class:`CalibrationError` naming ``path``."""
    return stereo_check.undistort_map(camera, path)


def undistort_image(camera: Camera, image: np.ndarray, *, table: np.ndarray | None = None) -> np.ndarray:
    """``image`` (taken by ``camera``, at its calibrated size: ``(H, W)`` or ``(H, W, C)``,
    any dtype OpenCV remaps) undistorted to :func:`undistort_table`'s pinhole (``table``: that
    table, when already made); black where the lens saw nothing. Needs OpenCV. Raises
    :class:`CalibrationError` for an image of another size."""
    return stereo_check.undistort_image(camera, image, table=table)


# --------------------------------------------------------------------------------------------
# the manual's identities ("Relationships between the extrinsic matrices")


def _matrix(value, name: str) -> np.ndarray:
    matrix = np.asarray(value, dtype=np.float64)
    if matrix.shape != (4, 4):
        raise CalibrationError(f"must be a 4x4 matrix, not an array of shape {matrix.shape}", name)
    if not np.isfinite(matrix).all():
        raise CalibrationError("must hold finite numbers", name)
    return matrix


def invert_rigid(a_to_b) -> np.ndarray:
    """``T_b->a`` from ``T_a->b`` (4x4), exactly ``[[R^T, -R^T t], [0, 0, 0, 1]]``: the
    manual's ``T_1->0 = T_0->1^-1``. Raises :class:`CalibrationError` for a non-4x4."""
    return transforms.invert_rigid(_matrix(a_to_b, "a_to_b"))


def camera_to_camera(imu_to_a, imu_to_b) -> np.ndarray:
    """``T_a->b = T_IMU->b . T_IMU->a^-1`` (4x4, metres) from two ``imuToCamera`` matrices:
    for cameras 0 and 1 the stereo extrinsic ``T_0->1``. Raises :class:`CalibrationError`
    for a non-4x4."""
    return extrinsics.camera_to_camera(_matrix(imu_to_a, "imu_to_a"), _matrix(imu_to_b, "imu_to_b"))


def imu_to_camera_via(a_to_b, imu_to_a) -> np.ndarray:
    """``T_IMU->b = T_a->b . T_IMU->a`` (4x4): an accurate camera-to-camera extrinsic on an
    as-designed (or otherwise approximate) ``imuToCamera`` of camera a; the product's rotation
    is made orthonormal again. ``T_IMU->a = T_a->b^-1 . T_IMU->b`` is
    ``imu_to_camera_via(invert_rigid(a_to_b), imu_to_b)``."""
    return extrinsics.imu_to_camera_via(_matrix(a_to_b, "a_to_b"), _matrix(imu_to_a, "imu_to_a"))


def describe_camera_to_camera(a_to_b) -> CameraToCamera:
    """``T_a->b`` as a person reads it: a :class:`CameraToCamera` with ``baseline_m`` (the
    distance between the camera centres, metres), ``rotation_deg`` (the angle between the two
    cameras' orientations), ``direction_in_a`` (unit vector to b's centre in a's frame) and
    ``a_to_b`` itself."""
    return extrinsics.describe_camera_to_camera(_matrix(a_to_b, "a_to_b"))


def compose(device: Calibration, designed: Calibration, reference: int = 0) -> Calibration:
    """The manual's way of combining an accurate per-device calibration with approximate
    (as-designed, CAD) IMU extrinsics: every camera's intrinsics from ``device``, the
    reference camera's ``imuToCamera`` from ``designed`` (as it is), every other camera's
    ``T_IMU->Cam,k = T_ref->k . T_IMU->Cam,ref`` with ``device``'s ``T_ref->k``, and
    ``designed``'s ``imuToOutput`` when it has one (else ``device``'s). What the command
    line's ``compose`` writes. Raises :class:`CalibrationError` when either has no camera
    ``reference``."""
    return batch.composed(device, designed, reference)


def extrinsic_error(imu_to_camera, reference_imu_to_camera, *, indoor: bool = False) -> ExtrinsicError:
    """How far an ``imuToCamera`` (4x4) is from a reference (an as-designed one, last month's),
    against the manual's accuracy requirements: an :class:`ExtrinsicError` with
    ``rotation_deg``, ``translation_m`` (between the camera positions in the IMU frame),
    ``rotation_limit_deg`` (1, or 3 ``indoor``), ``translation_limit_m`` (5 % of the reference
    lever arm or 3 mm, whichever is greater) and ``ok``."""
    return extrinsics.extrinsic_error(_matrix(imu_to_camera, "imu_to_camera"),
                                      _matrix(reference_imu_to_camera, "reference_imu_to_camera"), indoor)


def imu_to_output(preset: str, imu_to_camera=None, *, forward: float = 0.0, lateral: float = 0.0,
                  height: float = 0.0) -> np.ndarray:
    """An ``imuToOutput`` (4x4, metres) for a preset, as the manual's coordinate conversion
    example computes it:

    - ``"FRD"``: ``T_IMU->Out = T_Cam->Out . T_IMU->Cam`` with the manual's ``T_Cam->Out`` of a
      front-facing camera (out X forward = cam Z + ``forward``, Y right = cam X + ``lateral``,
      Z down = cam Y + ``height``: the camera's centre at ``(forward, lateral, height)``
      metres in the output frame, the manual's d and h);
    - ``"FLU"``: that frame turned 180 degrees about its X axis;
    - ``"CAMERA"``: ``imu_to_camera`` itself (what ``outputCameraPose: true`` gives);
    - ``"IMU"``: the identity.

    Raises :class:`CalibrationError` for an unknown preset or a missing ``imu_to_camera``.
    """
    if imu_to_camera is not None:
        imu_to_camera = _matrix(imu_to_camera, "imu_to_camera")
    return output_frame.imu_to_output_preset(preset, imu_to_camera, forward, lateral, height)


def enu_to_ned(output_to_enu, *, orientation_only: bool = False) -> np.ndarray:
    """A pose of the SDK's output (``T_Out->ENU``, 4x4) in NED: ``T_ENU->NED . T_Out->ENU``; with
    ``orientation_only`` only the rotation is converted (``R_ENU->NED . R_Out->ENU``), the
    position kept."""
    return output_frame.enu_to_ned(_matrix(output_to_enu, "output_to_enu"), orientation_only)


# --------------------------------------------------------------------------------------------
# stereo rectification


def stereo_rectify(calibration: Calibration, left: int = 0, right: int = 1, alpha: float = 0.0, *,
                   size: tuple[int, int] | None = None, focal: float | None = None,
                   max_ray_angle_deg: float = rectification.MAX_RAY_ANGLE_DEG) -> StereoRectification:
    """Rectify the stereo pair ``left``, ``right`` (indices of ``calibration.cameras``), as the
    manual's "Stereo rectification" defines it: the rotations ``R_0``, ``R_1`` (Bouguet's, as
    ``cv2.stereoRectify``'s R1, R2), one shared pinhole ``f_pin`` and the rectified calibration
    (both cameras ``pinhole`` with ``f_pin``, ``imuToCamera'_i = g(R_i) . imuToCamera_i``).

    ``alpha``: 0 keeps only pixels both cameras see (no black border), 1 every source pixel (up
    to ``max_ray_angle_deg`` from the rectified axis). ``size``: ``(width, height)`` of the
    rectified images (default: the left camera's); ``focal``: a fixed focal length in pixels
    instead of the fitted one. Returns a :class:`StereoRectification`. Raises
    :class:`CalibrationError` naming the field that prevents rectification (no such camera, no
    baseline, an argument out of range).
    """
    return rectification.stereo_rectify(calibration, left, right, alpha, size, focal,
                                        max_ray_angle_deg=max_ray_angle_deg)


def rectify_images(result: StereoRectification, image_left: np.ndarray, image_right: np.ndarray,
                   interpolation: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The rectified images ``I'_k(p') = I_k(h_k(p'))`` of a pair of source images (``cv2.remap``
    with ``result.maps``; ``interpolation`` a ``cv2.INTER_*`` flag, default linear; black where a
    camera saw nothing), each ``(result.height, result.width[, C])``. Needs OpenCV."""
    return rectification.rectify_images(result, image_left, image_right, interpolation)
