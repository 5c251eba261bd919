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
"""

from __future__ import annotations

import re

from ...errors import CalibrationError, join_path
from .common import (Fields, compose, document_cameras, first_nonzero, equidistant_coefficients, identity, load_mapping,
                     make_camera, relative_transform, rigid_inverse, yaml_floats, yaml_string, BROWN_CONRADY_NAMES)
from ..files import write_text_atomic

_CAMERA_KEY = re.compile(r"^cam(0|[1-9][0-9]*)$", re.ASCII)
#: what looks like a camera key but is not one (``cam01``, ``cam\u0661`` in Arabic-Indic digits)
_LIKE_A_CAMERA_KEY = re.compile(r"^cam\s*\d+\s*$")

#: Kalibr's closed-form camera models: their two parameters lead the intrinsics, no distortion
_UNIFIED = {"ds": "doublesphere", "eucm": "eucm"}
_RADTAN_ZEROS = [0.0, 0.0, 0.0, 0.0]


def read_kalibr(source, *, file: str | None = None) -> dict:
    """A calibration document from Kalibr camchain YAML (text or path)."""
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
        cameras.append(make_camera(width, height, fx, fy, cx, cy, model, coefficients, imu_to_camera))
    return {"cameras": cameras}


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


def write_kalibr(document, *, imu: bool = True) -> str:
    """Kalibr camchain YAML text for a calibration document.

    ``imu=True`` writes ``camchain-imucam.yaml`` (``T_cam_imu`` on every camera);
    ``imu=False`` writes ``camchain.yaml`` (cameras only, ``T_cn_cnm1`` chain). Every camera
    n > 0 gets ``T_cn_cnm1 = imuToCamera[n] @ inv(imuToCamera[n-1])``. ``cam_overlaps``
    pairs cam0 and cam1 (the stereo pair: nothing else is known to overlap) and ``rostopic``
    is ``/camN/image_raw``: placeholders to edit.
    ``imuToOutput`` has no Kalibr field and is not written. Raises CalibrationError for
    what Kalibr cannot express (see ``_kalibr_camera``).
    """
    cameras = document_cameras(document)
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
        # what is known to overlap: the stereo pair, the first two cameras (as the SDK assumes)
        overlaps = str(1 - n) if n < 2 and len(cameras) > 1 else ""
        lines.append(f"  cam_overlaps: [{overlaps}]")
        lines.append(f"  rostopic: {yaml_string(f'/cam{n}/image_raw')}")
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


def dump(document, path, *, imu: bool = True) -> None:
    """Write a Kalibr camchain file atomically (nothing is touched if conversion fails)."""
    text = write_kalibr(document, imu=imu)
    write_text_atomic(path, text)


__all__ = ["read_kalibr", "write_kalibr", "load", "dump"]
