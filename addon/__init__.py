"""Camera-IMU calibration core: no bpy here, only numpy (and OpenCV where a job needs it).

The public API for scripts is :mod:`.api` (docs/reference/python-api.md). Its names are also
the package's, imported on first use: ``import camera_imu_calibration as cic`` imports nothing
but this file, and ``cic.load`` imports the API then (the command line's quick start is kept).
``__all__`` here is the API's one list of names (``api.__all__`` is it; tests/test_api.py checks
both against docs/reference/python-api.md).
"""

__all__ = [
    # errors and types
    "CalibrationError",
    "Calibration",
    "Camera",
    "CameraModel",
    "ValidRegion",
    "FieldOfView",
    "CameraToCamera",
    "ExtrinsicError",
    "StereoRectification",
    "FORMATS",
    "MODELS",
    # files and formats
    "load",
    "loads",
    "validate",
    "dump",
    "dumps",
    "convert",
    "detect_format",
    # camera models
    "camera_model",
    "pinhole",
    "field_of_view",
    "remap_table",
    "undistort_table",
    "undistort_image",
    # the manual's identities
    "invert_rigid",
    "camera_to_camera",
    "imu_to_camera_via",
    "describe_camera_to_camera",
    "compose",
    "extrinsic_error",
    "imu_to_output",
    "enu_to_ned",
    # stereo rectification
    "stereo_rectify",
    "rectify_images",
]


def __getattr__(name):
    """``package.load`` and every other name of ``api.__all__``, from ``api`` on first use."""
    if name in __all__:
        from . import api

        value = getattr(api, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
