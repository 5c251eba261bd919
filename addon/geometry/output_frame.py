"""The output frame (``imuToOutput``), ``vio_config.yaml``'s ``outputCameraPose`` and ENU to NED
pose conversion: the manual's "Coordinate conversion example" (no bpy).

Directions as the manual writes them: ``imu_to_camera`` maps IMU coordinates to camera
coordinates; a pose ``output_to_enu`` maps output-frame coordinates to ENU world coordinates.
"""

from __future__ import annotations

import json
import math
import os
import re
from typing import Any

import numpy as np

from ..calibration import document
from ..errors import CalibrationError
from ..calibration.files import check_output, read_input, write_text_atomic
from .transforms import angle_between

PRESETS = ("FRD", "FLU", "CAMERA", "IMU")

#: FLU (X forward, Y left, Z up) from FRD (X forward, Y right, Z down): 180 degrees about X
FRD_TO_FLU = np.diag([1.0, -1.0, -1.0, 1.0])

#: the manual's ENU-to-NED world conversion (same origin): N = ENU y, E = ENU x, D = -ENU z
ENU_TO_NED = np.array([[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------------------------
# presets


def typed_value(value: float) -> float:
    """The float64 of what was typed into a float32 field (Blender's operator properties):
    the shortest decimal that reads back as the same float32, so 0.15 gives 0.15, not
    0.15000000596046448."""
    single = np.float32(value)
    if not np.isfinite(single):
        return float(value)
    return float(np.format_float_positional(single, unique=True, trim="-"))


def camera_to_frd(forward: float, lateral: float, height: float) -> np.ndarray:
    """The manual's ``T_Cam->Out`` for a front-facing camera (OpenCV: X right, Y down, Z forward):
    out X (forward) = cam Z + d, out Y (right) = cam X + l, out Z (down) = cam Y + h; metres."""
    return np.array([[0.0, 0.0, 1.0, forward], [1.0, 0.0, 0.0, lateral], [0.0, 1.0, 0.0, height],
                     [0.0, 0.0, 0.0, 1.0]], dtype=np.float64)


def imu_to_output_preset(preset: str, imu_to_camera=None, forward: float = 0.0, lateral: float = 0.0,
                         height: float = 0.0) -> np.ndarray:
    """``imuToOutput`` (float64, metres) for a preset:

    - ``FRD``: ``T_Cam->Out . T_IMU->Cam`` with the manual's PX4 ``T_Cam->Out`` (d, l, h offsets);
    - ``FLU``: the same frame turned 180 degrees about its X axis, ``diag(1,-1,-1,1) . FRD``;
    - ``CAMERA``: the camera's own OpenCV frame, ``imuToCamera`` (what ``outputCameraPose: true`` gives);
    - ``IMU``: identity (what Replay outputs with no ``imuToOutput`` and no ``outputCameraPose: true``).

    The offsets only apply to FRD and FLU."""
    if preset == "IMU":
        return np.eye(4)
    if imu_to_camera is None:
        raise CalibrationError(f"the {preset} preset needs the camera's imuToCamera")
    imu_to_camera = np.array(imu_to_camera, dtype=np.float64)
    if preset == "CAMERA":
        return imu_to_camera.copy()
    for name, value in (("forward", forward), ("lateral", lateral), ("height", height)):
        if not math.isfinite(value):
            raise CalibrationError(f"must be finite, not {value!r}", path=name)
    frd = camera_to_frd(forward, lateral, height) @ imu_to_camera
    if preset == "FRD":
        return frd
    if preset == "FLU":
        return FRD_TO_FLU @ frd
    raise CalibrationError(f"unknown preset {preset!r} (one of {', '.join(PRESETS)})", path="preset")


def frd_from_down_forward(down, forward, origin=(0.0, 0.0, 0.0), path: str = "forward") -> np.ndarray:
    """``imuToOutput`` of the FRD frame whose Z is ``down`` and whose X is ``forward`` made
    level (orthogonalised against down), Y = Z x X (right), at ``origin``; every vector in IMU
    coordinates, the origin in metres. What ``sai-cli calibrate-frd`` computes (its origin is
    the IMU's), here for any origin: ``p_out = R (p_imu - origin)``. ``forward`` within 1 degree
    of down (or of up) gives no heading and is refused, naming ``path``."""
    down = np.asarray(down, dtype=np.float64).reshape(3)
    forward = np.asarray(forward, dtype=np.float64).reshape(3)
    origin = np.asarray(origin, dtype=np.float64).reshape(3)
    for name, vector in (("down", down), (path, forward), ("origin", origin)):
        if not np.isfinite(vector).all():
            raise CalibrationError(f"must be finite, not {vector.tolist()}", path=name)
    for name, vector in (("down", down), (path, forward)):
        if not np.linalg.norm(vector) > 0.0:
            raise CalibrationError("is the zero vector: it has no direction", path=name)
    down = down / np.linalg.norm(down)
    forward = forward / np.linalg.norm(forward)
    if angle_between(down, forward) < 1.0 or angle_between(-down, forward) < 1.0:
        raise CalibrationError(f"is {angle_between(down, forward):.3g} degrees from down: a vertical direction "
                               "gives no heading", path=path)
    right = np.cross(down, forward)
    right /= np.linalg.norm(right)
    level = np.cross(right, down)
    out = np.eye(4)
    out[:3, :3] = np.stack([level / np.linalg.norm(level), right, down])
    out[:3, 3] = -out[:3, :3] @ origin
    return out


def frd_to_camera_axes(imu_to_output, imu_to_camera) -> dict:
    """How far an output frame's forward (X) and down (Z) are from a camera's optical axis (Z)
    and image down (Y), in degrees: both 0 for the tape-measure FRD preset, the camera's tilt
    for an FRD from gravity."""
    output_rows = np.asarray(imu_to_output, dtype=np.float64)[:3, :3]
    camera_rows = np.asarray(imu_to_camera, dtype=np.float64)[:3, :3]
    return {"forward_to_camera_z_deg": angle_between(output_rows[0], camera_rows[2]),
            "down_to_camera_y_deg": angle_between(output_rows[2], camera_rows[1])}


# --------------------------------------------------------------------------------------------
# vio_config.yaml


VIO_CONFIG_NAME = "vio_config.yaml"
_KEY = "outputCameraPose"


def output_camera_pose_for(calibration: document.Calibration) -> bool:
    """What this project writes as ``outputCameraPose``: ``true`` (the primary camera's frame)
    when there is no ``imuToOutput`` or it is camera 0's ``imuToCamera``; ``false`` for any other
    ``imuToOutput``, as the manual's FRD example asks.

    Checked with SDK 1.54.0's ``spectacularAI.Replay`` (``benchmarks/vio_config_check.py``, run
    in the SDK's venv): ``true`` in the folder's ``vio_config.yaml`` gives camera 0's pose and
    overrides ``imuToOutput``; ``false``, or no key, or no file, gives the ``imuToOutput`` frame
    (the IMU's without one); ``ignoreFolderConfiguration=True`` ignores the file. So with no
    ``imuToOutput`` the ``true`` written here turns Replay's output from the IMU's pose to the
    camera's. The device wrappers' default (the manual says ``true``) was not checked."""
    if calibration.imu_to_output is None:
        return True
    return np.array_equal(calibration.imu_to_output_matrix, calibration.cameras[0].imu_to_camera_matrix)


def vio_config_text(existing: str | None, output_camera_pose: bool, file: str | None = None) -> str:
    """The text of ``vio_config.yaml`` with ``outputCameraPose`` set: every other key, value and
    comment of ``existing`` (the current file's text, or ``None``) kept. A file that is not a
    YAML mapping is refused (``CalibrationError``)."""
    from ..calibration.formats import parse_yaml

    value = "true" if output_camera_pose else "false"
    if existing is None or not existing.strip():
        return f"{_KEY}: {value}\n"
    data = parse_yaml(existing, file)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise CalibrationError("expected a mapping of settings at the top", file=file)
    expected = dict(data)
    expected[_KEY] = output_camera_pose
    # edit the line in place (keeps comments and layout); check the result reads as expected
    pattern = re.compile(rf"^{_KEY}[ \t]*:[ \t]*([^#\r\n]*?)([ \t]*#[^\r\n]*)?$", re.MULTILINE)
    matches = list(pattern.finditer(existing))
    if len(matches) == 1:
        m = matches[0]
        text = existing[: m.start(1)] + value + existing[m.end(1):]
    else:
        text = existing + ("" if existing.endswith("\n") else "\n") + f"{_KEY}: {value}\n"
    try:
        if parse_yaml(text, file) == expected:
            return text
    except CalibrationError:
        pass
    # a layout the line edit cannot handle (flow style, a quoted key ...): write the values only
    import yaml

    try:
        return yaml.safe_dump(expected, sort_keys=False, default_flow_style=False)
    except yaml.YAMLError as err:
        raise CalibrationError(f"cannot rewrite its values: {err}", file=file) from None


def prepare_vio_config(path, output_camera_pose: bool) -> str:
    """The new text for the ``vio_config.yaml`` at ``path`` (read if it exists)."""
    path = os.fspath(path)
    existing = None
    if os.path.lexists(path):
        data = read_input(path)
        try:
            existing = data.decode("utf-8-sig")
        except UnicodeDecodeError as err:
            raise CalibrationError(f"not UTF-8 text (byte {err.start})", file=os.path.basename(path)) from None
    return vio_config_text(existing, output_camera_pose, os.path.basename(path))


def write_vio_config(path, output_camera_pose: bool) -> None:
    write_text_atomic(path, prepare_vio_config(path, output_camera_pose))


# --------------------------------------------------------------------------------------------
# poses: ENU to NED


def quaternion_to_rotation(w: float, x: float, y: float, z: float) -> np.ndarray:
    """The rotation matrix of a unit quaternion (Hamilton, ``w`` the scalar part)."""
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ], dtype=np.float64)


def rotation_to_quaternion(rotation) -> tuple[float, float, float, float]:
    """``(w, x, y, z)`` of a rotation matrix, unit length, ``w >= 0`` (Shepperd's method)."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    q = np.array(q)
    q /= np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return tuple(float(v) for v in q)


def enu_to_ned(output_to_enu, orientation_only: bool = False) -> np.ndarray:
    """``T_Out->NED = T_ENU->NED . T_Out->ENU``; or with ``orientation_only``,
    ``R_Out->NED = R_ENU->NED . R_Out->ENU`` with the position kept."""
    output_to_enu = np.asarray(output_to_enu, dtype=np.float64)
    if not orientation_only:
        return ENU_TO_NED @ output_to_enu
    out = output_to_enu.copy()
    out[:3, :3] = ENU_TO_NED[:3, :3] @ output_to_enu[:3, :3]
    return out


def _number(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CalibrationError(f"must be a number, not {type(value).__name__ if value is not None else 'null'}", path)
    if not math.isfinite(value):
        raise CalibrationError(f"must be finite, not {value!r}", path)
    return float(value)


def _pose_of(record: dict, where: str) -> tuple[np.ndarray, str]:
    """The 4x4 ``T_Out->ENU`` of one record and its form (``pose`` or ``quaternion``)."""
    if "pose" in record:
        try:
            rows = document.parse_rigid_matrix(record["pose"], "pose")
        except CalibrationError as err:
            raise CalibrationError(err.message, f"{where}: {err.path}") from None
        return np.array(rows, dtype=np.float64), "pose"
    if "position" not in record or "orientation" not in record:
        raise CalibrationError('needs "pose" (a 4x4 matrix), or "position" and "orientation"', where)
    position = record["position"]
    if not isinstance(position, list) or len(position) != 3:
        raise CalibrationError("must be a list of 3 numbers [x, y, z]", f"{where}: position")
    position = [_number(v, f"{where}: position[{i}]") for i, v in enumerate(position)]
    orientation = record["orientation"]
    if not isinstance(orientation, dict):
        raise CalibrationError('must be an object {"w", "x", "y", "z"}', f"{where}: orientation")
    q = []
    for key in "wxyz":
        if key not in orientation:
            raise CalibrationError("missing field", f"{where}: orientation.{key}")
        q.append(_number(orientation[key], f"{where}: orientation.{key}"))
    norm = math.sqrt(sum(v * v for v in q))
    if not abs(norm - 1.0) <= document.ROTATION_TOLERANCE:
        raise CalibrationError(f"must be a unit quaternion (its length is {norm:.6g})", f"{where}: orientation")
    pose = np.eye(4)
    pose[:3, :3] = quaternion_to_rotation(*(v / norm for v in q))
    pose[:3, 3] = position
    return pose, "quaternion"


def _record_of(pose: np.ndarray, form: str, source: dict) -> dict:
    """``source`` with its pose replaced by ``pose``, in the same form; other fields kept."""
    out = dict(source)
    if form == "pose":
        out["pose"] = [[float(v) for v in row] for row in pose[:3]] + [[0.0, 0.0, 0.0, 1.0]]
    else:
        out["position"] = [float(v) for v in pose[:3, 3]]
        w, x, y, z = rotation_to_quaternion(pose[:3, :3])
        out["orientation"] = {"w": w, "x": x, "y": y, "z": z}
    return out


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def convert_pose_lines(text: str, orientation_only: bool = False, file: str | None = None) -> tuple[str, int]:
    """Convert JSON-lines poses from ENU to NED; returns the new text and the number of poses.
    A bad line is refused with the file, its line number and the field."""
    lines_out = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"line {number}"
        try:
            record = json.loads(line, parse_constant=_refuse_constant)
        except (ValueError, RecursionError) as err:
            reason = err.msg if isinstance(err, json.JSONDecodeError) else str(err)
            raise CalibrationError(f"not valid JSON: {reason}", where, file) from None
        if not isinstance(record, dict):
            raise CalibrationError("must be a JSON object", where, file)
        try:
            pose, form = _pose_of(record, where)
        except CalibrationError as err:
            raise CalibrationError(err.message, err.path, file) from None
        lines_out.append(json.dumps(_record_of(enu_to_ned(pose, orientation_only), form, record)))
    if not lines_out:
        raise CalibrationError("no poses in the file", file=file)
    return "\n".join(lines_out) + "\n", len(lines_out)


def convert_pose_file(source, target, orientation_only: bool = False) -> int:
    """``convert_pose_lines`` from file to file (written atomically, only when every line is good)."""
    name = os.path.basename(os.fspath(source))
    check_output(target)
    data = read_input(source)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise CalibrationError(f"not UTF-8 text (byte {err.start})", file=name) from None
    converted, count = convert_pose_lines(text, orientation_only, name)
    write_text_atomic(target, converted)
    return count
