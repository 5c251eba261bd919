"""Kalibr ``camchain.yaml`` / ``camchain-imucam.yaml`` <-> calibration.json documents.

Kalibr (github.com/ethz-asl/kalibr, wiki "YAML formats") writes one ``camN`` mapping per
camera. Mapping to calibration.json models:

==============================  =====================================================
Kalibr camera / distortion      calibration.json
==============================  =====================================================
pinhole / radtan [k1 k2 p1 p2]  brown-conrady [k1, k2, p1, p2, 0, 0, 0, 0]
pinhole / equidistant [k1..k4]  kannala-brandt4 [k1..k4] (= k0..k3)
pinhole / none                  pinhole []
omni [xi fu fv pu pv] / radtan  omnidir [k1, k2, s=0, xi, p1, p2]
omni / none                     omnidir [0, 0, 0, xi, 0, 0]
ds [xi alpha fu fv pu pv]/none  doublesphere [xi, alpha]
eucm [alpha beta fu ..] / none  eucm [alpha, beta]
fov, omni/equidistant           no equivalent: CalibrationError
==============================  =====================================================

Extrinsics: ``T_cam_imu`` (IMU -> camera) is ``imuToCamera``. A camera without one is
chained from the previous camera with ``T_cn_cnm1`` (cam n-1 -> cam n):
``imuToCamera[n] = T_cn_cnm1 @ imuToCamera[n-1]``. When cam0 has no ``T_cam_imu`` (a plain
``camchain.yaml`` from ``kalibr_calibrate_cameras``) there is no IMU in the file: cam0 gets
the identity, i.e. the cam0 frame stands in for the IMU frame. ``T_imu_cam`` (the inverse,
as in OpenVINS' copies of Kalibr files) is accepted when ``T_cam_imu`` is absent, and the
flat 16-number matrices of msckf_vio's copies are accepted too. ``T_cam_imu`` wins over
``T_cn_cnm1`` when a camera has both.

Time offset: Kalibr's ``timeshift_cam_imu`` (t_imu = t_cam + timeshift_cam_imu) is the SDK's
``imuToCameraShiftSeconds`` negated (t_imu = t_cam - imuToCameraShiftSeconds). A zero keeps its
sign both ways (0.0 stays 0.0, -0.0 stays -0.0), so every double converts back bit for bit.

Nothing is dropped silently: a reader or writer given a ``warnings`` list appends one line per
value the other side cannot hold (``common.dropped``), naming the field.
"""

from __future__ import annotations

import re

from ...errors import CalibrationError, join_path
from .common import (Fields, compose, is_identity, document_cameras, dropped, first_nonzero, equidistant_coefficients, identity,
                     load_mapping, make_camera, relative_transform, rigid_inverse, unheld_fields, yaml_float, yaml_floats,
                     yaml_string, BROWN_CONRADY_NAMES, INTRINSIC_FIELDS)
from ..files import write_text_atomic

_CAMERA_KEY = re.compile(r"^cam(0|[1-9][0-9]*)$", re.ASCII)
#: what looks like a camera key but is not one (``cam01``, ``cam\u0661`` in Arabic-Indic digits)
_LIKE_A_CAMERA_KEY = re.compile(r"^cam\s*\d+\s*$")

#: Kalibr's closed-form camera models: their two parameters lead the intrinsics, no distortion
_UNIFIED = {"ds": "doublesphere", "eucm": "eucm"}
_RADTAN_ZEROS = [0.0, 0.0, 0.0, 0.0]

#: what the reader takes from a camera's mapping (rostopic and cam_overlaps are looked at apart)
_READ_CAMERA_KEYS = ("camera_model", "intrinsics", "distortion_model", "distortion_coeffs", "resolution", "T_cam_imu",
                     "T_imu_cam", "T_cn_cnm1", "timeshift_cam_imu")

#: what the writer writes from a calibration.json camera
_WRITTEN_CAMERA_FIELDS = INTRINSIC_FIELDS + ("imuToCamera", "imuToCameraShiftSeconds")


def negated_shift(value: float) -> float:
    """``timeshift_cam_imu`` <-> ``imuToCameraShiftSeconds``: the value negated, a zero kept as
    it is (so 0.0 does not become -0.0). Its own inverse, bit for bit."""
    return -value if value != 0.0 else value


def read_kalibr(source, *, file: str | None = None, warnings: list[str] | None = None) -> dict:
    """A calibration document from Kalibr camchain YAML (text or path). ``warnings``: a list to
    append what calibration.json cannot hold to (a field of the file that is not read)."""
    data, fields = load_mapping(source, file)
    for key in data:
        if isinstance(key, str) and _LIKE_A_CAMERA_KEY.match(key) and not _CAMERA_KEY.match(key):
            raise fields.error("not a camera key: cameras are cam0, cam1, ... (ASCII digits, no leading zero)", key)
    indices = sorted(int(m.group(1)) for key in data if isinstance(key, str)
                     for m in [_CAMERA_KEY.match(key)] if m)
    if not indices:
        raise fields.error("no cameras: expected cam0, cam1, ...", None)
    for expected, index in enumerate(indices):
        if index != expected:
            raise fields.error("missing camera (cameras must be numbered cam0, cam1, ... without gaps)",
                               f"cam{expected}")

    cameras = []
    imu_in_file = None  # decided by cam0: does the chain reference an IMU?
    for n in indices:
        path = f"cam{n}"
        node = fields.mapping(data[path], path)
        camera_model = fields.string(fields.get(node, "camera_model", path), join_path(path, "camera_model"))
        distortion_model = fields.string(fields.get(node, "distortion_model", path),
                                         join_path(path, "distortion_model"))
        fx, fy, cx, cy, xi = _intrinsics(fields, node, path, camera_model)
        model, coefficients = _distortion(fields, node, path, camera_model, distortion_model, xi)
        width, height = _resolution(fields, node, path)

        imu_to_camera = _imu_to_camera(fields, node, path)
        if n == 0:
            imu_in_file = imu_to_camera is not None
            if imu_to_camera is None:
                imu_to_camera = identity()
        elif imu_to_camera is not None and not imu_in_file:
            raise fields.error("cam0 has no T_cam_imu, so cam0 is the reference frame; an IMU "
                               "transform on a later camera would mix frames", join_path(path, "T_cam_imu"))
        if imu_to_camera is None:
            if "T_cn_cnm1" not in node:
                raise fields.error("needs T_cam_imu or T_cn_cnm1 (transform from the previous camera)",
                                   join_path(path, "T_cn_cnm1"))
            previous_to_this = fields.rigid(node["T_cn_cnm1"], join_path(path, "T_cn_cnm1"), allow_flat=True)
            imu_to_camera = compose(previous_to_this, cameras[-1]["imuToCamera"])
        camera = make_camera(width, height, fx, fy, cx, cy, model, coefficients, imu_to_camera)
        if node.get("timeshift_cam_imu") is not None:
            shift = fields.number(node["timeshift_cam_imu"], join_path(path, "timeshift_cam_imu"))
            camera["imuToCameraShiftSeconds"] = negated_shift(shift)
        cameras.append(camera)
    if warnings is not None:
        warnings += _unread(data, indices)
    return {"cameras": cameras}


def _unread(data: dict, indices: list[int]) -> list[str]:
    """A warning for each field of a Kalibr file that calibration.json cannot hold: anything but
    the cameras at the top, and per camera what is not read; ``rostopic`` and ``cam_overlaps``
    only when they are not what ``write_kalibr`` writes back (its placeholders)."""
    what = "calibration.json"
    names = {f"cam{n}" for n in indices}
    warnings = [dropped(what, str(key)) for key in data if key not in names]
    for n in indices:
        path = f"cam{n}"
        node = data[path]
        for key in node:
            if key in _READ_CAMERA_KEYS:
                continue
            if key == "rostopic" and node[key] == _topic(n):
                continue
            if key == "cam_overlaps" and node[key] == _overlaps(n, len(indices)):
                continue
            warnings.append(dropped(what, join_path(path, str(key))))
    return warnings


def _topic(n: int) -> str:
    return f"/cam{n}/image_raw"


def _overlaps(n: int, count: int) -> list[int]:
    """What is known to overlap: the stereo pair, the first two cameras (as the SDK assumes)."""
    return [1 - n] if n < 2 and count > 1 else []


def _intrinsics(fields: Fields, node: dict, path: str, camera_model: str):
    key_path = join_path(path, "intrinsics")
    if camera_model == "pinhole":
        fx, fy, cx, cy = fields.numbers(fields.get(node, "intrinsics", path), key_path, (4,))
        return fx, fy, cx, cy, None
    if camera_model == "omni":
        xi, fx, fy, cx, cy = fields.numbers(fields.get(node, "intrinsics", path), key_path, (5,))
        return fx, fy, cx, cy, xi
    if camera_model in _UNIFIED:
        first, second, fx, fy, cx, cy = fields.numbers(fields.get(node, "intrinsics", path), key_path, (6,))
        return fx, fy, cx, cy, [first, second]
    model_path = join_path(path, "camera_model")
    raise fields.error(f"unknown Kalibr camera model {camera_model!r}; expected pinhole, omni, ds or eucm", model_path)


def _distortion(fields: Fields, node: dict, path: str, camera_model: str, distortion_model: str, xi):
    model_path = join_path(path, "distortion_model")
    coeff_path = join_path(path, "distortion_coeffs")
    if camera_model in _UNIFIED and distortion_model != "none":
        raise fields.error(f"Kalibr {camera_model} takes distortion_model none, not {distortion_model!r}", model_path)
    if camera_model in _UNIFIED:
        fields.numbers(node.get("distortion_coeffs") or [], coeff_path, (0,))
        return _UNIFIED[camera_model], xi
    if distortion_model == "none":
        fields.numbers(node.get("distortion_coeffs") or [], coeff_path, (0,))
        if camera_model == "omni":
            return "omnidir", [0.0, 0.0, 0.0, xi, 0.0, 0.0]
        return "pinhole", []
    if distortion_model == "radtan":
        k1, k2, p1, p2 = fields.numbers(fields.get(node, "distortion_coeffs", path), coeff_path, (4,))
        if camera_model == "omni":
            return "omnidir", [k1, k2, 0.0, xi, p1, p2]
        return "brown-conrady", [k1, k2, p1, p2] + _RADTAN_ZEROS
    if distortion_model == "equidistant":
        coefficients = fields.numbers(fields.get(node, "distortion_coeffs", path), coeff_path, (4,))
        if camera_model == "omni":
            raise fields.error("omni with equidistant distortion has no equivalent in calibration.json",
                               model_path)
        return "kannala-brandt4", coefficients
    if distortion_model == "fov":
        raise fields.error("Kalibr distortion model 'fov' has no equivalent in calibration.json", model_path)
    raise fields.error(f"unknown Kalibr distortion model {distortion_model!r}; expected radtan, "
                       "equidistant or none", model_path)


def _resolution(fields: Fields, node: dict, path: str):
    key_path = join_path(path, "resolution")
    resolution = fields.get(node, "resolution", path)
    if not isinstance(resolution, list) or len(resolution) != 2:
        raise fields.error("expected [width, height]", key_path)
    return (fields.image_size(resolution[0], join_path(key_path, 0)),
            fields.image_size(resolution[1], join_path(key_path, 1)))


def _imu_to_camera(fields: Fields, node: dict, path: str):
    if node.get("T_cam_imu") is not None:
        return fields.rigid(node["T_cam_imu"], join_path(path, "T_cam_imu"), allow_flat=True)
    if node.get("T_imu_cam") is not None:
        return rigid_inverse(fields.rigid(node["T_imu_cam"], join_path(path, "T_imu_cam"), allow_flat=True))
    return None


# --------------------------------------------------------------------------- writing


def write_kalibr(document, *, imu: bool = True, warnings: list[str] | None = None) -> str:
    """Kalibr camchain YAML text for a calibration document.

    ``imu=True`` writes ``camchain-imucam.yaml`` (``T_cam_imu`` on every camera);
    ``imu=False`` writes ``camchain.yaml`` (cameras only, ``T_cn_cnm1`` chain). Every camera
    n > 0 gets ``T_cn_cnm1 = imuToCamera[n] @ inv(imuToCamera[n-1])``. ``cam_overlaps``
    pairs cam0 and cam1 (the stereo pair: nothing else is known to overlap) and ``rostopic``
    is ``/camN/image_raw``: placeholders to edit.
    ``imuToCameraShiftSeconds`` is written as ``timeshift_cam_imu`` (negated). ``imuToOutput``
    has no Kalibr field and is not written, nor are unknown fields: each is a line appended to
    ``warnings`` (a list, when given). Raises CalibrationError for what Kalibr cannot express
    (see ``_kalibr_camera``).
    """
    cameras = document_cameras(document)
    if warnings is not None:
        warnings += unheld_fields(document, "Kalibr camchain", _WRITTEN_CAMERA_FIELDS if imu else INTRINSIC_FIELDS
                                  + ("imuToCamera",))
        if not imu:
            if not is_identity(cameras[0].require_imu_to_camera()):
                warnings.append(dropped("Kalibr camchain.yaml", "cameras[0].imuToCamera", "it chains camera to camera"))
            warnings += [dropped("Kalibr camchain.yaml", f"{c.path}.imuToCameraShiftSeconds", "it has no IMU")
                         for c in cameras if c.imu_to_camera_shift is not None]
    lines = ["# Kalibr camera chain written from calibration.json by Camera-IMU Calibration.",
             "# cam_overlaps and rostopic are placeholders."]
    for camera in cameras:
        camera_model, intrinsics, distortion_model, coefficients = _kalibr_camera(camera)
        n = camera.index
        lines.append(f"cam{n}:")
        lines.append(f"  camera_model: {camera_model}")
        lines.append(f"  intrinsics: {yaml_floats(intrinsics, camera.path)}")
        lines.append(f"  distortion_model: {distortion_model}")
        lines.append(f"  distortion_coeffs: {yaml_floats(coefficients, camera.path)}")
        lines.append(f"  resolution: [{camera.width}, {camera.height}]")
        imu_to_camera = camera.require_imu_to_camera()
        if imu:
            lines.append("  T_cam_imu:")
            lines.extend(_matrix_lines(imu_to_camera, f"{camera.path}.imuToCamera"))
        if n > 0:
            previous = cameras[n - 1].require_imu_to_camera()
            lines.append("  T_cn_cnm1:")
            lines.extend(_matrix_lines(relative_transform(imu_to_camera, previous), f"{camera.path}.imuToCamera"))
        lines.append(f"  cam_overlaps: [{', '.join(map(str, _overlaps(n, len(cameras))))}]")
        lines.append(f"  rostopic: {yaml_string(_topic(n))}")
        if imu and camera.imu_to_camera_shift is not None:
            shift = negated_shift(camera.imu_to_camera_shift)
            lines.append(f"  timeshift_cam_imu: {yaml_float(shift, f'{camera.path}.imuToCameraShiftSeconds')}")
    return "\n".join(lines) + "\n"


def _matrix_lines(matrix, path: str) -> list[str]:
    return [f"  - {yaml_floats(row, path)}" for row in matrix]


def _kalibr_camera(camera):
    """(camera_model, intrinsics, distortion_model, coefficients) of a document camera."""
    c = camera.coefficients
    pinhole = [camera.fx, camera.fy, camera.cx, camera.cy]
    if camera.model == "pinhole":
        if not c or all(x == 0.0 for x in c):
            return "pinhole", pinhole, "none", []
        if c[2] != 0.0:
            raise CalibrationError("Kalibr radtan has no k3; pinhole k3 = "
                                   f"{c[2]!r} cannot be written to Kalibr", camera.coefficient_path(2))
        return "pinhole", pinhole, "radtan", [c[0], c[1], 0.0, 0.0]
    if camera.model == "brown-conrady":
        extra = first_nonzero(c, 4)
        if extra is not None:
            raise CalibrationError(
                f"Kalibr radtan has only k1, k2, p1, p2; {BROWN_CONRADY_NAMES[extra]} = {c[extra]!r} "
                "cannot be written to Kalibr (refit with 4 coefficients, or export to ROS/OpenCV)",
                camera.coefficient_path(extra))
        return "pinhole", pinhole, "radtan", c[:4]
    if camera.model in ("kannala-brandt4", "kannala-brandt18"):
        return "pinhole", pinhole, "equidistant", equidistant_coefficients(camera, "Kalibr equidistant")
    if camera.model == "omnidir":
        k1, k2, skew, xi, p1, p2 = c
        if skew != 0.0:
            raise CalibrationError(f"Kalibr omni has no skew; s = {skew!r} cannot be written to Kalibr",
                                   camera.coefficient_path(2))
        return "omni", [xi] + pinhole, "radtan", [k1, k2, p1, p2]
    if camera.model in ("doublesphere", "eucm"):
        return {"doublesphere": "ds", "eucm": "eucm"}[camera.model], list(c) + pinhole, "none", []
    raise CalibrationError(f"model {camera.model!r} cannot be written to Kalibr", f"{camera.path}.model")


def load(path) -> dict:
    """Read a Kalibr camchain file."""
    return read_kalibr(path)


def dump(document, path, *, imu: bool = True, warnings: list[str] | None = None) -> None:
    """Write a Kalibr camchain file atomically (nothing is touched if conversion fails)."""
    text = write_kalibr(document, imu=imu, warnings=warnings)
    write_text_atomic(path, text)


__all__ = ["read_kalibr", "write_kalibr", "negated_shift", "load", "dump"]
