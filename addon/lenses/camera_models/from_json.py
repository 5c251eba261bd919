"""A camera model from a calibration.json camera entry: the model names and their classes."""

from __future__ import annotations

import math

from ...calibration.document import check_coefficient_ranges
from ...errors import CalibrationError, join_path
from .brown_conrady import BrownConrady
from .base import CameraModel, MODEL_COEFFICIENT_COUNTS
from .kannala_brandt import KannalaBrandt18, KannalaBrandt4
from .omnidir import Omnidir
from .unified import DoubleSphere, ExtendedUnified


# --------------------------------------------------------------------------------------------
# construction from calibration.json


_CLASSES = {
    "pinhole": BrownConrady,
    "brown-conrady": BrownConrady,
    "kannala-brandt4": KannalaBrandt4,
    "kannala-brandt18": KannalaBrandt18,
    "omnidir": Omnidir,
    "doublesphere": DoubleSphere,
    "eucm": ExtendedUnified,
}


def _number(camera, key, path, positive=False):
    if key not in camera:
        raise CalibrationError(f"missing {key!r}", path)
    v = camera[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CalibrationError(f"must be a finite number, got {v!r}", join_path(path, key))
    if positive and not v > 0:
        raise CalibrationError(f"must be positive, got {v!r}", join_path(path, key))
    return float(v)


def camera_model_from_json(camera: dict, path: str = "") -> CameraModel:
    """The camera model of one ``cameras[]`` entry of calibration.json.

    ``path`` (e.g. ``"cameras[1]"``) prefixes the JSON path of errors. Raises CalibrationError for
    an unknown model, a wrong number of coefficients or invalid numbers.
    """
    if not isinstance(camera, dict):
        raise CalibrationError("a camera must be a JSON object", path)
    model = camera.get("model")
    if model not in _CLASSES:
        known = ", ".join(sorted(_CLASSES))
        raise CalibrationError(f"unknown camera model {model!r} (known: {known})", join_path(path, "model"))
    width = camera.get("imageWidth")
    height = camera.get("imageHeight")
    for key, val in (("imageWidth", width), ("imageHeight", height)):
        if (isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val)
                or not val > 0 or val != int(val)):
            raise CalibrationError(f"must be a positive integer, got {val!r}", join_path(path, key))
    fx = _number(camera, "focalLengthX", path, positive=True)
    fy = _number(camera, "focalLengthY", path, positive=True)
    cx = _number(camera, "principalPointX", path)
    cy = _number(camera, "principalPointY", path)
    cpath = join_path(path, "distortionCoefficients")
    coeffs = camera.get("distortionCoefficients", [])
    if coeffs is None:
        coeffs = []
    if not isinstance(coeffs, (list, tuple)):
        raise CalibrationError("must be a list of numbers", cpath)
    for n, v in enumerate(coeffs):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CalibrationError(f"must be a finite number, got {v!r}", join_path(cpath, n))
    counts = MODEL_COEFFICIENT_COUNTS[model]
    if len(coeffs) not in counts:
        allowed = " or ".join(str(c) for c in counts)
        raise CalibrationError(f"model {model!r} takes {allowed} coefficients, got {len(coeffs)}", cpath)
    check_coefficient_ranges(model, coeffs, cpath)
    cls = _CLASSES[model]
    if cls is BrownConrady:
        return BrownConrady(int(width), int(height), fx, fy, cx, cy, coeffs, model=model)
    return cls(int(width), int(height), fx, fy, cx, cy, coeffs)
