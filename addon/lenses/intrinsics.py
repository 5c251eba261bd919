"""Pinhole intrinsics <-> Blender camera settings, both ways, in one place.

Blender's camera (sensor fit ``HORIZONTAL``) maps a point ``(X, Y, Z)`` of the OpenCV camera
frame to pixel-edge coordinates ``u = fx X / Z + W / 2 - shift_x W`` and
``v = fy Y / Z + H / 2 + shift_y W fy / fx`` with ``fx = lens W / sensor_width`` and
``fy = fx * pixel_aspect_x / pixel_aspect_y``. OpenCV puts the centre of pixel (0, 0) at (0, 0),
half a pixel from Blender's edge, hence the ``- 0.5`` terms below.

No bpy here: the scene binding copies a :class:`BlenderCameraSettings` onto a camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..calibration.document import Calibration, Camera
from ..errors import CalibrationError

#: the sensor width used for new cameras, a 35 mm full frame
DEFAULT_SENSOR_WIDTH_MM = 36.0
#: Blender's lower bounds for lens and sensor width
_MIN_MM = 1.0
#: what a Blender camera and render can hold: pixel aspect 1 to 200 (so fx / fy within
#: 1/200 .. 200), lens shift within +-10 image widths
BLENDER_MAX_PIXEL_ASPECT = 200.0
BLENDER_MAX_SHIFT = 10.0
#: translations beyond this (metres) are no rig: Blender's float32 transforms lose them
MAX_TRANSLATION_M = 1.0e6


@dataclass(frozen=True)
class Pinhole:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    #: OpenCV skew (``u = fx x + skew y + cx``), which Blender cannot show
    skew: float = 0.0


@dataclass(frozen=True)
class BlenderCameraSettings:
    lens: float
    sensor_width: float
    sensor_fit: str
    shift_x: float
    shift_y: float
    resolution_x: int
    resolution_y: int
    pixel_aspect_x: float
    pixel_aspect_y: float


def pinhole_part(camera: Camera) -> Pinhole:
    """The pinhole that a Blender camera shows for a calibrated camera.

    For every model but omnidir and doublesphere that is (fx, fy, cx, cy): their distortion
    leaves the image near the principal point at that focal length (EUCM too: near the axis its
    denominator is z). The Mei (omnidir) lens images the axis region with the paraxial focal
    length ``fx / (1 + xi)`` instead, and has a skew ``s``; the Double Sphere lens has the same
    paraxial focal length ``fx / (1 + xi)``.
    """
    fx, fy = float(camera.focal_length_x), float(camera.focal_length_y)
    skew = 0.0
    if camera.model == "omnidir":
        _, _, skew, xi, _, _ = (float(c) for c in camera.distortion_coefficients)
        fx, fy, skew = fx / (1.0 + xi), fy / (1.0 + xi), skew / (1.0 + xi)
    elif camera.model == "doublesphere":  # the same near the axis: d1 = z, d2 = (1 + xi) z
        xi = float(camera.distortion_coefficients[0])
        fx, fy = fx / (1.0 + xi), fy / (1.0 + xi)
    return Pinhole(
        camera.image_width,
        camera.image_height,
        fx,
        fy,
        float(camera.principal_point_x),
        float(camera.principal_point_y),
        skew,
    )


def check_blender_camera(camera: Camera, path: str) -> BlenderCameraSettings:
    """The Blender settings of ``camera``, or a ``CalibrationError`` naming the field (under
    ``path``, e.g. ``cameras[1]``) that a Blender camera cannot show: a pixel aspect beyond
    200, a principal point more than 10 image widths off, a focal length whose lens or sensor
    is not finite, an omnidir ``xi`` of -1 or less, a translation beyond float32 precision."""
    if camera.model == "omnidir" and not float(camera.distortion_coefficients[3]) > -1.0:
        raise CalibrationError("omnidir xi must be above -1 for a Blender camera (fx / (1 + xi))",
                               f"{path}.distortionCoefficients[3]")
    if camera.model == "doublesphere" and not float(camera.distortion_coefficients[0]) > -1.0:
        raise CalibrationError("doublesphere xi must be above -1 for a Blender camera (fx / (1 + xi))",
                               f"{path}.distortionCoefficients[0]")
    translation = max(abs(float(row[3])) for row in camera.imu_to_camera[:3])
    if translation > MAX_TRANSLATION_M:
        raise CalibrationError(f"a translation of {translation:.3g} m is beyond what a Blender scene holds "
                               f"(at most {MAX_TRANSLATION_M:g} m)", f"{path}.imuToCamera")
    pinhole = pinhole_part(camera)
    ratio = pinhole.fx / pinhole.fy
    if not 1.0 / BLENDER_MAX_PIXEL_ASPECT <= ratio <= BLENDER_MAX_PIXEL_ASPECT:
        raise CalibrationError(f"fx / fy = {ratio:.3g}: Blender's pixel aspect holds 1/{BLENDER_MAX_PIXEL_ASPECT:g} "
                               f"to {BLENDER_MAX_PIXEL_ASPECT:g}", f"{path}.focalLengthY")
    settings = pinhole_to_blender(pinhole)
    if not (math.isfinite(settings.lens) and math.isfinite(settings.sensor_width) and settings.sensor_width >= _MIN_MM):
        raise CalibrationError(f"focal length {pinhole.fx:.6g} px for {pinhole.width} px is beyond a Blender "
                               "camera's lens and sensor", f"{path}.focalLengthX")
    for axis, shift in (("X", settings.shift_x), ("Y", settings.shift_y)):
        if not abs(shift) <= BLENDER_MAX_SHIFT:
            raise CalibrationError(f"the principal point is {abs(shift):.3g} image widths off centre; Blender's lens "
                                   f"shift holds at most {BLENDER_MAX_SHIFT:g}", f"{path}.principalPoint{axis}")
    return settings


def check_blender_rig(calibration: Calibration) -> None:
    """Raise ``CalibrationError`` for the first thing of ``calibration`` a Blender rig cannot
    hold (see ``check_blender_camera``); before anything is built."""
    for index, camera in enumerate(calibration.cameras):
        check_blender_camera(camera, f"cameras[{index}]")
    if calibration.imu_to_output is not None:
        translation = max(abs(float(row[3])) for row in calibration.imu_to_output[:3])
        if translation > MAX_TRANSLATION_M:
            raise CalibrationError(f"a translation of {translation:.3g} m is beyond what a Blender scene holds "
                                   f"(at most {MAX_TRANSLATION_M:g} m)", "imuToOutput")


def pinhole_to_blender(pinhole: Pinhole, sensor_width: float = DEFAULT_SENSOR_WIDTH_MM) -> BlenderCameraSettings:
    width, height = pinhole.width, pinhole.height
    lens = pinhole.fx * sensor_width / width
    if lens < _MIN_MM:  # a very wide lens: shrink the sensor instead
        lens = _MIN_MM
        sensor_width = lens * width / pinhole.fx
    # Blender clamps pixel aspect to >= 1, so the larger one carries the ratio
    ratio = pinhole.fx / pinhole.fy  # = pixel_aspect_y / pixel_aspect_x
    if ratio >= 1.0:
        aspect_x, aspect_y = 1.0, ratio
    else:
        aspect_x, aspect_y = 1.0 / ratio, 1.0
    shift_x = ((width - 1) / 2.0 - pinhole.cx) / width
    shift_y = (pinhole.cy - (height - 1) / 2.0) * pinhole.fx / (pinhole.fy * width)
    return BlenderCameraSettings(
        lens=lens,
        sensor_width=sensor_width,
        sensor_fit="HORIZONTAL",
        shift_x=shift_x,
        shift_y=shift_y,
        resolution_x=width,
        resolution_y=height,
        pixel_aspect_x=aspect_x,
        pixel_aspect_y=aspect_y,
    )


def blender_to_pinhole(settings: BlenderCameraSettings) -> Pinhole:
    """The inverse of :func:`pinhole_to_blender` (for cameras made in Blender, e.g. from CAD)."""
    width, height = settings.resolution_x, settings.resolution_y
    aspect = settings.pixel_aspect_y / settings.pixel_aspect_x
    if settings.sensor_fit == "VERTICAL" or (settings.sensor_fit == "AUTO" and width * settings.pixel_aspect_x < height * settings.pixel_aspect_y):
        # the sensor spans the image height
        fy = settings.lens * height / settings.sensor_width
        fx = fy * aspect
        view = height * aspect  # Blender's viewfac, in horizontal pixel units
    else:
        fx = settings.lens * width / settings.sensor_width
        fy = fx / aspect
        view = width
    cx = (width - 1) / 2.0 - settings.shift_x * view
    cy = (height - 1) / 2.0 + settings.shift_y * view / aspect
    return Pinhole(width, height, fx, fy, cx, cy)
