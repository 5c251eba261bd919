"""OpenCV FileStorage stereo YAML <-> two-camera calibration.json documents.

The layout ``cv::stereoCalibrate`` results are usually saved in (``cv::FileStorage``)::

    %YAML:1.0
    ---
    K1: !!opencv-matrix            # or M1
       rows: 3
       cols: 3
       dt: d
       data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]
    D1: !!opencv-matrix            # 1 x N (or N x 1)
    K2, D2: the same for camera 1
    R: !!opencv-matrix             # 3 x 3, cam0 -> cam1
    T: !!opencv-matrix             # 3 x 1, cam0 -> cam1: x1 = R x0 + T
    width: 752                     # or image_width/image_height, or image_size: [w, h]
    height: 480

Other keys (E, F, R1, R2, P1, P2, Q, ...) are not read: each is a warning (see below). The ``!!opencv-matrix`` nodes are
read by our own YAML constructor and written by hand, no OpenCV needed.

The file has no IMU: reading gives cam0 ``imuToCamera`` = identity (cam0 stands in for the
IMU frame) and cam1 ``imuToCamera`` = [R T; 0 0 0 1]. Writing uses
``[R T; 0 1] = imuToCamera1 @ inv(imuToCamera0)`` (manual: T_0->1).

Distortion: ``D`` is OpenCV's (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tx, ty]]]]) ->
``brown-conrady`` in the manual's form, the counts the SDK reads: 4 or 5 as 8, 12 as 14, the
terms the file leaves out written as OpenCV's zeros (the same lens); written back, ``D`` holds
the document's coefficients as they are. ``cv::fisheye::stereoCalibrate`` files have 4
coefficients that mean k1..k4 of the fisheye model: pass ``model="kannala-brandt4"``. Files we
write carry a ``model`` key so they read back with the right model.

Nothing is dropped silently: given a ``warnings`` list, the reader appends a line for each key
it does not read (E, F, the rectification), the writer one for each value of the document the
file cannot hold (cam0's IMU extrinsics, a third camera, ``imuToCameraShiftSeconds``,
``imuToOutput``, unknown fields).
"""

from __future__ import annotations

from ...errors import CalibrationError, join_path
from .common import (Fields, OpenCVMatrix, check_rigid, describe, document_cameras, dropped, equidistant_coefficients,
                     identity, is_identity, load_mapping, make_camera, relative_transform, unheld_fields, yaml_floats,
                     yaml_string, INTRINSIC_FIELDS)
from ..files import write_text_atomic

_COUNTS = {
    "brown-conrady": (4, 5, 8, 12, 14),
    "kannala-brandt4": (4,),
    "pinhole": (5,),
}


#: the top-level keys the reader may take (the rest are warnings)
_READ_KEYS = ("model", "width", "height", "image_width", "image_height", "image_size", "imageSize",
              "K1", "M1", "D1", "K2", "M2", "D2", "R", "T")

_WHAT = "OpenCV stereo YAML"


def read_opencv_stereo(source, *, file: str | None = None, model: str | None = None,
                       image_size: tuple[int, int] | None = None, warnings: list[str] | None = None) -> dict:
    """A two-camera calibration document from OpenCV stereo YAML (text or path).

    ``model``: how to read D1/D2 (``brown-conrady``, ``kannala-brandt4`` or ``pinhole``);
    default: the file's ``model`` key, else ``brown-conrady``. ``image_size=(w, h)`` is used
    when the file has no image size. ``warnings``: a list to append each key not read to.
    """
    data, fields = load_mapping(source, file)
    if warnings is not None:
        warnings += [dropped("calibration.json", str(key)) for key in data if key not in _READ_KEYS]
    if model is None:
        model = fields.string(data["model"], "model") if data.get("model") is not None else "brown-conrady"
    if model not in _COUNTS:
        raise fields.error(f"cannot read OpenCV stereo distortion as {model!r}; expected "
                           f"{', '.join(_COUNTS)}", "model")
    width, height = _image_size(fields, data, image_size)

    cameras = []
    for n in (1, 2):
        k_key = _one_of(fields, data, (f"K{n}", f"M{n}"))
        k = _matrix(fields, data, k_key, [(3, 3)])
        _check_camera_matrix(fields, k, k_key)
        d_key = f"D{n}"
        d = _matrix(fields, data, d_key, None)
        if min(len(d), len(d[0])) != 1:
            raise fields.error(f"expected 1 x N or N x 1, got {len(d)} x {len(d[0])}", d_key)
        coefficients = [x for row in d for x in row]
        if len(coefficients) not in _COUNTS[model]:
            raise fields.error(f"{model} needs {' or '.join(map(str, _COUNTS[model]))} coefficients, "
                               f"got {len(coefficients)}", d_key)
        camera_model = model
        if model == "pinhole":
            k1, k2, p1, p2, k3 = coefficients
            if p1 != 0.0 or p2 != 0.0:
                raise fields.error("model pinhole has no tangential terms; p1, p2 must be 0", d_key)
            coefficients = [] if (k1, k2, k3) == (0.0, 0.0, 0.0) else [k1, k2, k3]
        cameras.append((k, camera_model, coefficients))

    rotation = _matrix(fields, data, "R", [(3, 3)])
    translation = [x for row in _matrix(fields, data, "T", [(3, 1), (1, 3)]) for x in row]
    cam0_to_cam1 = [rotation[r] + [translation[r]] for r in range(3)] + [[0.0, 0.0, 0.0, 1.0]]
    check_rigid(cam0_to_cam1, "R", fields.file)

    return {"cameras": [
        make_camera(width, height, k[0][0], k[1][1], k[0][2], k[1][2], camera_model, coefficients, imu_to_camera)
        for (k, camera_model, coefficients), imu_to_camera in zip(cameras, (identity(), cam0_to_cam1))]}


def _one_of(fields: Fields, data: dict, keys) -> str:
    present = [key for key in keys if data.get(key) is not None]
    if not present:
        raise fields.error(f"missing field (or {' / '.join(keys[1:])})", keys[0])
    if len(present) > 1:
        raise fields.error(f"both {' and '.join(present)} are given; keep one", present[1])
    return present[0]


def _matrix(fields: Fields, data: dict, key: str, shapes) -> list[list[float]]:
    """An ``!!opencv-matrix`` field as nested lists; ``shapes``: allowed (rows, cols) or None."""
    node = fields.get(data, key, "")
    if not isinstance(node, OpenCVMatrix):
        raise fields.error(f"expected an !!opencv-matrix, got {describe(node)}", key)
    raw = node.fields
    n_rows = fields.integer(fields.get(raw, "rows", key), join_path(key, "rows"), 1)
    n_cols = fields.integer(fields.get(raw, "cols", key), join_path(key, "cols"), 1)
    dt = fields.string(fields.get(raw, "dt", key), join_path(key, "dt"))
    if dt not in ("d", "f"):
        raise fields.error(f"expected a floating-point matrix (dt d or f), got dt {dt!r}", join_path(key, "dt"))
    values = fields.numbers(fields.get(raw, "data", key), join_path(key, "data"))
    if len(values) != n_rows * n_cols:
        raise fields.error(f"has {len(values)} numbers but rows x cols = {n_rows} x {n_cols}",
                           join_path(key, "data"))
    if shapes is not None and (n_rows, n_cols) not in shapes:
        wanted = " or ".join(f"{r} x {c}" for r, c in shapes)
        raise fields.error(f"expected {wanted}, got {n_rows} x {n_cols}", key)
    return [values[r * n_cols:(r + 1) * n_cols] for r in range(n_rows)]


def _check_camera_matrix(fields: Fields, k, key: str) -> None:
    if k[0][1] != 0.0:
        raise fields.error(f"camera matrix skew {k[0][1]!r} is not supported (calibration.json "
                           "pinhole models have no skew)", join_path(key, "data[1]"))
    for r, c in ((1, 0), (2, 0), (2, 1)):
        if k[r][c] != 0.0:
            raise fields.error(f"not a camera matrix: element ({r}, {c}) must be 0",
                               join_path(key, f"data[{3 * r + c}]"))
    if k[2][2] != 1.0:
        raise fields.error("not a camera matrix: element (2, 2) must be 1", join_path(key, "data[8]"))


def _image_size(fields: Fields, data: dict, image_size):
    for w_key, h_key in (("width", "height"), ("image_width", "image_height")):
        if data.get(w_key) is not None or data.get(h_key) is not None:
            return (fields.image_size(fields.get(data, w_key, ""), w_key),
                    fields.image_size(fields.get(data, h_key, ""), h_key))
    for key in ("image_size", "imageSize"):
        value = data.get(key)
        if value is None:
            continue
        if isinstance(value, OpenCVMatrix):
            value = fields.get(value.fields, "data", key)
            path = join_path(key, "data")
        else:
            path = key
        if not isinstance(value, list) or len(value) != 2:
            raise fields.error("expected [width, height]", path)
        # cv::FileStorage may store a size matrix as doubles: accept whole-valued numbers.
        size = []
        for i, item in enumerate(value):
            if isinstance(item, float) and item.is_integer():
                item = int(item)
            size.append(fields.image_size(item, join_path(path, i)))
        return size[0], size[1]
    if image_size is not None:
        width, height = image_size
        return (fields.image_size(width, "image_size[0]"), fields.image_size(height, "image_size[1]"))
    raise fields.error("missing image size: give width/height in the file, or image_size=(w, h)", "width")


# --------------------------------------------------------------------------- writing


def write_opencv_stereo(document, *, cameras: tuple[int, int] = (0, 1), warnings: list[str] | None = None) -> str:
    """OpenCV FileStorage stereo YAML for two cameras of a document.

    Both cameras must share model and image size (one ``model``/``width``/``height`` per
    file). ``imuToOutput``, other cameras, cam0's own IMU extrinsics and the time offsets are
    not written: each is a line appended to ``warnings`` (a list, when given).
    """
    all_cameras = document_cameras(document)
    first, second = cameras
    if len(all_cameras) < 2:
        raise CalibrationError(f"OpenCV stereo needs 2 cameras, the file has {len(all_cameras)}", "cameras")
    for index in cameras:
        if not 0 <= index < len(all_cameras):
            raise CalibrationError(f"no camera {index}: the document has {len(all_cameras)}", "cameras")
    if first == second:
        raise CalibrationError("a stereo pair needs two different cameras", "cameras")
    cam0, cam1 = all_cameras[first], all_cameras[second]
    if (cam0.width, cam0.height) != (cam1.width, cam1.height):
        raise CalibrationError(f"OpenCV stereo YAML holds one image size; cameras have "
                               f"{cam0.width}x{cam0.height} and {cam1.width}x{cam1.height}",
                               f"{cam1.path}.imageWidth")
    model0, d0 = _opencv_distortion(cam0)
    model1, d1 = _opencv_distortion(cam1)
    if model0 != model1:
        raise CalibrationError(f"OpenCV stereo YAML holds one model; cameras are {cam0.model!r} and "
                               f"{cam1.model!r}", f"{cam1.path}.model")
    cam0_to_cam1 = relative_transform(cam1.require_imu_to_camera(), cam0.require_imu_to_camera())
    if warnings is not None:
        warnings += unheld_fields(document, _WHAT, INTRINSIC_FIELDS + ("imuToCamera",), cameras=cameras)
        if not is_identity(cam0.require_imu_to_camera()):
            warnings.append(dropped(_WHAT, f"{cam0.path}.imuToCamera", "it holds cam0 -> cam1 alone, R and T"))
        warnings += [dropped(_WHAT, camera.path, "it holds two cameras") for camera in all_cameras
                     if camera.index not in cameras]

    lines = ["%YAML:1.0", "---",
             f"model: {yaml_string(model0)}",
             f"width: {cam0.width}",
             f"height: {cam0.height}"]
    for n, cam, d in ((1, cam0, d0), (2, cam1, d1)):
        k = [cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0]
        lines += _matrix_lines(f"K{n}", 3, 3, k, cam.path)
        lines += _matrix_lines(f"D{n}", 1, len(d), d, cam.path)
    lines += _matrix_lines("R", 3, 3, [x for row in cam0_to_cam1[:3] for x in row[:3]], f"{cam1.path}.imuToCamera")
    lines += _matrix_lines("T", 3, 1, [row[3] for row in cam0_to_cam1[:3]], f"{cam1.path}.imuToCamera")
    return "\n".join(lines) + "\n"


def _matrix_lines(key: str, rows: int, cols: int, values, path: str) -> list[str]:
    return [f"{key}: !!opencv-matrix", f"   rows: {rows}", f"   cols: {cols}", "   dt: d",
            f"   data: {yaml_floats(values, path)}"]


def _opencv_distortion(cam):
    c = cam.coefficients
    if cam.model == "pinhole":
        k1, k2, k3 = c if c else (0.0, 0.0, 0.0)
        return "pinhole", [k1, k2, 0.0, 0.0, k3]
    if cam.model == "brown-conrady":
        return "brown-conrady", list(c)
    if cam.model in ("kannala-brandt4", "kannala-brandt18"):
        return "kannala-brandt4", equidistant_coefficients(cam, "OpenCV fisheye")
    raise CalibrationError(f"model {cam.model!r} cannot be written as OpenCV stereo YAML "
                           "(brown-conrady, kannala-brandt4 or pinhole)", f"{cam.path}.model")


def load(path, *, model: str | None = None, image_size=None) -> dict:
    """Read an OpenCV stereo YAML file."""
    return read_opencv_stereo(path, model=model, image_size=image_size)


def dump(document, path, *, cameras: tuple[int, int] = (0, 1), warnings: list[str] | None = None) -> None:
    """Write two cameras of a document as OpenCV stereo YAML, atomically."""
    text = write_opencv_stereo(document, cameras=cameras, warnings=warnings)
    write_text_atomic(path, text)


__all__ = ["read_opencv_stereo", "write_opencv_stereo", "load", "dump"]
