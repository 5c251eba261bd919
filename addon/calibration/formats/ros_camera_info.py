"""ROS ``camera_info`` YAML (camera_calibration_parsers layout) <-> calibration.json.

One camera per file::

    image_width: 752
    image_height: 480
    camera_name: cam0
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [...]}
    projection_matrix: {rows: 3, cols: 4, data: [...]}

=========================================  ==========================================
ROS distortion_model                       calibration.json
=========================================  ==========================================
plumb_bob (4 or 5: k1 k2 p1 p2 [k3])       brown-conrady, the same and zeros: 8
rational_polynomial (8, 12 or 14)          brown-conrady, the same (12: and tauX = tauY = 0)
equidistant (4: k1..k4)                    kannala-brandt4
=========================================  ==========================================

calibration.json gets the manual's ``brown-conrady`` (8 or 14 coefficients, the counts the SDK
reads): the terms ROS leaves out are OpenCV's zeros, so the lens is the same. Writing, 8 whose
k4, k5, k6 are 0.0 go back to ``plumb_bob`` (k1 k2 p1 p2 k3), so ROS -> calibration.json -> ROS
keeps a ``plumb_bob`` file's model.

ROS has no IMU extrinsics: reading gives ``imuToCamera`` = identity, writing ignores it.
``rectification_matrix`` and ``projection_matrix`` describe stereo rectification, which a
calibration.json camera does not hold: reading checks their shape and ignores them,
writing gives the unrectified identity and ``[K | 0]``.

Nothing is dropped silently: given a ``warnings`` list, the reader appends a line for each value
calibration.json cannot hold (a rectification that is not the identity, a projection that is
not ``[K | 0]``, a camera name that is not ``cam0``, any other key), the writer one for each
value of the document the file cannot hold (``imuToCamera`` unless the identity,
``imuToCameraShiftSeconds``, ``imuToOutput``, unknown fields).
"""

from __future__ import annotations

import math

from ...errors import CalibrationError, join_path
from .common import (Fields, document_cameras, dropped, equidistant_coefficients, identity, is_identity, load_mapping,
                     make_camera, unheld_fields, yaml_floats, yaml_string, INTRINSIC_FIELDS)
from ..files import write_text_atomic

_DISTORTION_COUNTS = {
    "plumb_bob": (4, 5),
    "rational_polynomial": (8, 12, 14),
    "equidistant": (4,),
}


_READ_KEYS = ("image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
              "distortion_coefficients", "rectification_matrix", "projection_matrix")

_WHAT = "ROS camera_info"


def read_ros_camera_info(source, *, file: str | None = None, warnings: list[str] | None = None) -> dict:
    """A one-camera calibration document from ROS camera_info YAML (text or path). ``warnings``:
    a list to append what calibration.json cannot hold to."""
    data, fields = load_mapping(source, file)
    width = fields.image_size(fields.get(data, "image_width", ""), "image_width")
    height = fields.image_size(fields.get(data, "image_height", ""), "image_height")
    if "camera_name" in data and data["camera_name"] is not None:
        fields.string(data["camera_name"], "camera_name")
    k = _matrix(fields, data, "camera_matrix", 3, 3)
    if k[0][1] != 0.0:
        raise fields.error(f"camera matrix skew K[0][1] = {k[0][1]!r} is not supported "
                           "(calibration.json has no pinhole skew)", "camera_matrix.data[1]")
    for r, c in ((1, 0), (2, 0), (2, 1)):
        if k[r][c] != 0.0:
            raise fields.error(f"not a camera matrix: K[{r}][{c}] must be 0", f"camera_matrix.data[{3 * r + c}]")
    if k[2][2] != 1.0:
        raise fields.error("not a camera matrix: K[2][2] must be 1", "camera_matrix.data[8]")

    distortion_model = fields.string(fields.get(data, "distortion_model", ""), "distortion_model")
    if distortion_model not in _DISTORTION_COUNTS:
        raise fields.error(f"unsupported distortion model {distortion_model!r}; expected "
                           f"{', '.join(_DISTORTION_COUNTS)}", "distortion_model")
    node = fields.mapping(fields.get(data, "distortion_coefficients", ""), "distortion_coefficients")
    coefficients = _flat(fields, node, "distortion_coefficients")
    counts = _DISTORTION_COUNTS[distortion_model]
    if len(coefficients) not in counts:
        raise fields.error(f"{distortion_model} needs {' or '.join(map(str, counts))} coefficients, "
                           f"got {len(coefficients)}", "distortion_coefficients.data")
    written = {"rectification_matrix": _IDENTITY_3, "projection_matrix": _projection(k[0][0], k[1][1], k[0][2], k[1][2])}
    for key, rows, cols in (("rectification_matrix", 3, 3), ("projection_matrix", 3, 4)):
        if data.get(key) is not None:
            matrix = _matrix(fields, data, key, rows, cols)
            if warnings is not None and [x for row in matrix for x in row] != written[key]:
                warnings.append(dropped("calibration.json", key, "a rectified view"))
    if warnings is not None:
        warnings += [dropped("calibration.json", str(key)) for key in data if key not in _READ_KEYS]
        if data.get("camera_name") not in (None, "cam0"):
            warnings.append(dropped("calibration.json", "camera_name"))

    model = "kannala-brandt4" if distortion_model == "equidistant" else "brown-conrady"
    camera = make_camera(width, height, k[0][0], k[1][1], k[0][2], k[1][2], model, coefficients, identity())
    return {"cameras": [camera]}


def _flat(fields: Fields, node: dict, path: str) -> list[float]:
    rows = fields.integer(fields.get(node, "rows", path), join_path(path, "rows"), 0)
    cols = fields.integer(fields.get(node, "cols", path), join_path(path, "cols"), 0)
    values = fields.numbers(fields.get(node, "data", path), join_path(path, "data"))
    if len(values) != rows * cols:
        raise fields.error(f"has {len(values)} numbers but rows x cols = {rows} x {cols}", join_path(path, "data"))
    return values


def _matrix(fields: Fields, data: dict, key: str, rows: int, cols: int) -> list[list[float]]:
    node = fields.mapping(fields.get(data, key, ""), key)
    values = _flat(fields, node, key)
    if (node["rows"], node["cols"]) != (rows, cols):
        raise fields.error(f"expected {rows} x {cols}, got {node['rows']} x {node['cols']}", key)
    return [values[r * cols:(r + 1) * cols] for r in range(rows)]


# --------------------------------------------------------------------------- writing


_IDENTITY_3 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]


def _projection(fx, fy, cx, cy) -> list[float]:
    """``[K | 0]``, row by row: the unrectified camera's projection."""
    return [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]


def write_ros_camera_info(document, camera: int = 0, *, camera_name: str | None = None,
                          warnings: list[str] | None = None) -> str:
    """ROS camera_info YAML for camera ``camera`` of a document. What the file cannot hold (its
    ``imuToCamera`` unless the identity, its time offset, ``imuToOutput``, unknown fields; not the
    other cameras: each is a file of its own) is a line appended to ``warnings`` (when given)."""
    cameras = document_cameras(document)
    if not 0 <= camera < len(cameras):
        raise CalibrationError(f"no camera {camera}: the document has {len(cameras)}", "cameras")
    cam = cameras[camera]
    if warnings is not None:
        warnings += unheld_fields(document, _WHAT, INTRINSIC_FIELDS + ("imuToCamera",), cameras=[camera])
        if cam.imu_to_camera is not None and not is_identity(cam.imu_to_camera):
            warnings.append(dropped(_WHAT, f"{cam.path}.imuToCamera", "it has no IMU"))
    distortion_model, coefficients = _ros_distortion(cam)
    name = camera_name if camera_name is not None else f"cam{camera}"
    k = [cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0]
    p = _projection(cam.fx, cam.fy, cam.cx, cam.cy)
    r = _IDENTITY_3
    lines = [
        f"image_width: {cam.width}",
        f"image_height: {cam.height}",
        f"camera_name: {yaml_string(name)}",
        *_matrix_lines("camera_matrix", 3, 3, k, cam.path),
        f"distortion_model: {distortion_model}",
        *_matrix_lines("distortion_coefficients", 1, len(coefficients), coefficients, cam.path),
        *_matrix_lines("rectification_matrix", 3, 3, r, cam.path),
        *_matrix_lines("projection_matrix", 3, 4, p, cam.path),
    ]
    return "\n".join(lines) + "\n"


def _matrix_lines(key: str, rows: int, cols: int, values, path: str) -> list[str]:
    return [f"{key}:", f"  rows: {rows}", f"  cols: {cols}", f"  data: {yaml_floats(values, path)}"]


def _ros_distortion(cam):
    c = cam.coefficients
    if cam.model == "pinhole":
        k1, k2, k3 = c if c else (0.0, 0.0, 0.0)
        return "plumb_bob", [k1, k2, 0.0, 0.0, k3]
    if cam.model == "brown-conrady":
        if len(c) == 4:
            return "plumb_bob", c + [0.0]
        if len(c) == 5:
            return "plumb_bob", c
        if len(c) == 8 and all(_positive_zero(x) for x in c[5:]):  # -0.0 keeps its sign in rational_polynomial
            return "plumb_bob", c[:5]
        return "rational_polynomial", c
    if cam.model in ("kannala-brandt4", "kannala-brandt18"):
        return "equidistant", equidistant_coefficients(cam, "ROS equidistant")
    raise CalibrationError(f"model {cam.model!r} has no ROS camera_info distortion model "
                           "(plumb_bob, rational_polynomial, equidistant)", f"{cam.path}.model")


def _positive_zero(value: float) -> bool:
    return value == 0.0 and math.copysign(1.0, value) > 0.0


def load(path) -> dict:
    """Read a ROS camera_info YAML file."""
    return read_ros_camera_info(path)


def dump(document, path, camera: int = 0, *, camera_name: str | None = None,
         warnings: list[str] | None = None) -> None:
    """Write camera ``camera`` as a ROS camera_info YAML file, atomically."""
    text = write_ros_camera_info(document, camera, camera_name=camera_name, warnings=warnings)
    write_text_atomic(path, text)


__all__ = ["read_ros_camera_info", "write_ros_camera_info", "load", "dump"]
