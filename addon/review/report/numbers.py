"""The calibration review report: every number the project can compute about a calibration
(no bpy). ``report_html.py`` lays the numbers and figures out as one self-contained page.

Definitions, the same as the Spectacular AI SDK's calibration report so that numbers compare:

- ``T_0->1 = imuToCamera_1 . imuToCamera_0^-1`` (the manual's identity);
- the baseline is the length of ``T_0->1``'s translation, in mm;
- the vergence is the angle between the two cameras' principal axes (their Z axes) expressed in
  the IMU frame, in degrees: ``z_i = R_i^T (0, 0, 1)`` with ``R_i`` the rotation of ``imuToCamera_i``.

Changes against a base calibration use the manual's "Accuracy requirements" for each camera's
``imuToCamera`` (``extrinsics.tolerance_report``: under 1 degree, 3 indoors; under 5 % of the lever
arm or 3 mm, whichever is greater), tightened by the thresholds given as options. The manual
gives no number for the stereo extrinsic ``T_0->1``: its change is checked only against
thresholds given as options, and else reported.

Beside them, the checks of the Spectacular AI SDK's calibration report (``sai-cli calibrate``'s
``report.py``, 1.54.0), computed as that report computes them (``sdk_change_checks``), so that a
team sees the verdict its own tool would give: per camera, how far its centre moved in the IMU
frame against ``imu_max_rel_position_change`` (0.2) of the base camera's distance from the IMU,
and the angle of ``R . R_base^T`` against ``camera_max_angle_change_degrees`` (1); per pair
``i < j``, the change of ``cam1ToCam0 = imuToCamera_i . imuToCamera_j^-1``'s translation (camera
j's centre in camera i's frame) against ``camera_max_rel_position_change`` (0.05) of the base's
baseline, and its rotation's angle against the same 1 degree. Angles are
``arccos(clip((trace - 1) / 2, -1, 1))``, limits strict (<). The manual's verdict is the spec and
makes ``passed``; the SDK's is shown beside (``sdk_report``) and fails ``passed`` only when
``Thresholds.require_sdk_report``.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ...geometry import extrinsics, output_frame
from ...lenses import field_of_view, stereo_overlap
from ...synthetic import coverage as sdk_coverage
from ...lenses.camera_models import CameraModel, camera_model_from_json
from ...calibration.document import Calibration
from ...errors import CalibrationError
from ...geometry.transforms import angle_between, invert_rigid, rotation_angle

#: the distortion field is computed at every pixel up to this many pixels, else at every k-th
#: pixel across and down (k = 2 for 1280 x 800): the figure is 560 px wide, and a fold-back
#: region makes unprojection slow
FIELD_SAMPLES = 500_000
#: arrows of the distortion field across the image's longer side
ARROWS_ACROSS = 16
#: rays further than this from the optical axis have no pinhole image worth comparing with
PINHOLE_LIMIT_DEG = 85.0
#: what the SDK report's checks are called on the page and in the JSON
SDK_REPORT = "Spectacular AI SDK calibration report (sai-cli calibrate, 1.54.0)"


@dataclass(frozen=True)
class SdkThresholds:
    """The SDK calibration report's limits, named as its options (``--camera_max_rel_position_change``
    ...; here ``--sdk-camera-max-rel-position-change`` ...), with its defaults."""

    camera_max_rel_position_change: float = 0.05  # of the base pair's baseline
    imu_max_rel_position_change: float = 0.2  # of the base camera's distance from the IMU
    camera_max_angle_change_degrees: float = 1.0  # every camera and every pair
    coverage_threshold_monocular: float = sdk_coverage.THRESHOLD_CAMERA
    coverage_threshold_stereo: float = sdk_coverage.THRESHOLD_PAIR

    def __post_init__(self):
        for name in ("camera_max_rel_position_change", "imu_max_rel_position_change",
                     "camera_max_angle_change_degrees"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise CalibrationError(f"must be a positive number, not {value!r}", "--sdk-" + name.replace("_", "-"))
        for name in ("coverage_threshold_monocular", "coverage_threshold_stereo"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
                raise CalibrationError(f"must be a fraction from 0 to 1, not {value!r}", "--sdk-" + name.replace("_", "-"))

    def to_json(self) -> dict:
        return {name: float(getattr(self, name)) for name in self.__dataclass_fields__}


@dataclass(frozen=True)
class Thresholds:
    """Limits given as options, on top of the manual's (None: not given); the SDK report's
    limits (``sdk``); with ``require_sdk_report`` the SDK report's verdict fails ``passed`` too."""

    indoor: bool = False
    max_rotation_deg: float | None = None
    max_translation_mm: float | None = None
    max_pair_rotation_deg: float | None = None
    max_pair_translation_mm: float | None = None
    sdk: SdkThresholds = SdkThresholds()
    require_sdk_report: bool = False

    def __post_init__(self):
        for name in ("max_rotation_deg", "max_translation_mm", "max_pair_rotation_deg", "max_pair_translation_mm"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise CalibrationError(f"must be a positive number, not {value!r}", "--" + name.replace("_", "-"))


def extension_version() -> str:
    """The extension's version, from its manifest (one folder up from this core); installed with
    pip, where no manifest is beside it, the package's (the same number: pyproject.toml reads it
    from the manifest)."""
    import tomllib

    path = Path(__file__).resolve().parent.parent.parent.parent / "blender_manifest.toml"
    try:
        return str(tomllib.loads(path.read_text(encoding="utf-8"))["version"])
    except OSError:
        from importlib import metadata

        try:
            return metadata.version("camera_imu_calibration")
        except metadata.PackageNotFoundError:
            return "unknown"
    except (KeyError, ValueError):
        return "unknown"


# --------------------------------------------------------------------------------------------
# small pieces


def angle_axis(rotation) -> tuple[float, list[float]]:
    """``(angle in degrees, unit axis)`` of a rotation matrix; the axis is (0, 0, 0) for the identity."""
    rotation = np.asarray(rotation, dtype=np.float64)[:3, :3]
    angle = rotation_angle(rotation)
    axis = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0], rotation[1, 0] - rotation[0, 1]])
    norm = float(np.linalg.norm(axis))
    if angle > math.pi - 1e-6:  # near a half turn the skew part vanishes: the axis is a column of R + I
        plus = rotation + np.eye(3)
        axis = plus[:, int(np.argmax(np.linalg.norm(plus, axis=0)))]
        norm = float(np.linalg.norm(axis))
    if norm == 0.0:
        return math.degrees(angle), [0.0, 0.0, 0.0]
    return math.degrees(angle), (axis / norm).tolist()


def describe_transform(matrix) -> dict:
    """A 4x4 rigid transform as the page shows it: the matrix, angle/axis, translation in mm."""
    matrix = np.asarray(matrix, dtype=np.float64)
    angle, axis = angle_axis(matrix)
    return {
        "matrix": matrix.tolist(),
        "rotation_degrees": angle,
        "rotation_axis": axis,
        "translation_mm": (matrix[:3, 3] * 1000.0).tolist(),
        # where the frame's origin lies in the frame it maps from (the camera centre in the IMU frame)
        "origin_in_source_mm": (invert_rigid(matrix)[:3, 3] * 1000.0).tolist(),
    }


def _edge_angle(model: CameraModel, pixel, path: str) -> tuple[float, bool]:
    """The angle (degrees) between the optical axis and the ray of an image-edge point, and
    whether the point had to be pulled into the lens's valid region."""
    pixel = np.asarray([pixel], dtype=np.float64)
    limited = not bool(model.is_valid_pixel(pixel)[0])
    if limited:
        pixel = field_of_view.pull_into_valid_region(model, pixel, path)
    ray = model.unproject(pixel)[0]
    return float(np.degrees(np.arctan2(math.hypot(ray[0], ray[1]), ray[2]))), limited


def _span(model: CameraModel, a, b, path: str) -> tuple[float, bool]:
    """The angle swept from edge point ``a`` to edge point ``b`` through the optical axis (so a
    190 degree fisheye reads 190, not the 170 between the two rays)."""
    angle_a, limited_a = _edge_angle(model, a, path)
    angle_b, limited_b = _edge_angle(model, b, path)
    centre = np.array([model.cx, model.cy])
    da, db = np.asarray(a, float) - centre, np.asarray(b, float) - centre
    # both points on the same side of the principal point (it lies outside the image): the difference
    same_side = float(np.dot(da, db)) > 0
    return (abs(angle_a - angle_b) if same_side else angle_a + angle_b), (limited_a or limited_b)


def field_of_view_numbers(model: CameraModel, path: str) -> dict:
    """Horizontal (through the principal point's row, from the left image edge to the right),
    vertical (its column, top to bottom) and diagonal (top-left to bottom-right corner) fields of
    view in degrees, at pixel edges; the lens's valid field from the camera model; and the widest
    ray the image holds (its outline)."""
    w, h, cx, cy = model.width, model.height, model.cx, model.cy
    horizontal, limited_h = _span(model, (-0.5, cy), (w - 0.5, cy), path)
    vertical, limited_v = _span(model, (cx, -0.5), (cx, h - 0.5), path)
    diagonal, limited_d = _span(model, (-0.5, -0.5), (w - 0.5, h - 0.5), path)
    _pixels, rays = field_of_view.outline(model, 256, path)
    region = model.valid_region
    return {
        "horizontal_degrees": horizontal,
        "vertical_degrees": vertical,
        "diagonal_degrees": diagonal,
        "limited_by_valid_region": {"horizontal": limited_h, "vertical": limited_v, "diagonal": limited_d},
        "valid_field_degrees": min(2.0 * math.degrees(region.max_ray_angle), 360.0),
        "valid_region_limit": region.limit,
        "valid_region": model.describe_valid_region(),
        "widest_field_degrees": 2.0 * field_of_view.widest_angle_deg(rays),
    }


_FIELDS: dict[tuple, dict] = {}  # the last few fields: the numbers and the figures use the same


def distortion_field(model: CameraModel, max_samples: int = FIELD_SAMPLES) -> dict:
    """The displacement of each pixel from where the pinhole part of the model (the same fx, fy,
    cx, cy) puts its ray: ``field`` (height, width) in px, NaN where there is no ray or the ray
    is more than ``PINHOLE_LIMIT_DEG`` off the axis (one value per pixel; a camera of more than
    ``max_samples`` pixels is sampled every k-th pixel and each sample stands for its k x k
    block); ``points`` and ``vectors`` (N, 2): arrows on a coarse grid, from the pinhole position
    to the real one; ``step`` the sampling."""
    key = (type(model).__name__, model.model, model.width, model.height, model.fx, model.fy, model.cx, model.cy,
           model.skew, model.coefficients, max_samples)
    if key not in _FIELDS:
        while len(_FIELDS) >= 4:
            _FIELDS.pop(next(iter(_FIELDS)))
        _FIELDS[key] = _distortion_field(model, max_samples)
    return _FIELDS[key]


def _distortion_field(model: CameraModel, max_samples: int) -> dict:
    import cv2

    step = max(1, int(math.ceil(math.sqrt(model.width * model.height / float(max_samples)))))

    def displacement(pixels):
        rays = model.unproject(pixels)
        with np.errstate(all="ignore"):
            angle = np.degrees(np.arctan2(np.hypot(rays[:, 0], rays[:, 1]), rays[:, 2]))
            x, y = rays[:, 0] / rays[:, 2], rays[:, 1] / rays[:, 2]
            pinhole = np.column_stack([model.fx * x + model.skew * y + model.cx, model.fy * y + model.cy])
        pinhole[~(angle < PINHOLE_LIMIT_DEG)] = np.nan
        return pixels - pinhole

    us = np.arange(0, model.width, step, dtype=np.float64)
    vs = np.arange(0, model.height, step, dtype=np.float64)
    grid = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2)
    vectors = displacement(grid)
    sampled = np.hypot(vectors[:, 0], vectors[:, 1]).reshape(len(vs), len(us))
    field = sampled if step == 1 else cv2.resize(
        sampled, (len(us) * step, len(vs) * step), interpolation=cv2.INTER_NEAREST)[:model.height, :model.width]
    spacing = max(model.width, model.height) / float(ARROWS_ACROSS)
    arrow_points = np.stack(np.meshgrid(np.arange(spacing / 2, model.width, spacing),
                                        np.arange(spacing / 2, model.height, spacing)), -1).reshape(-1, 2) - 0.5
    return {"step": step, "field": field, "samples": sampled, "points": arrow_points,
            "vectors": displacement(arrow_points)}


def radial_curve(model: CameraModel, points: int = 200) -> dict:
    """The distance from the principal point (px) of rays at angle theta from the optical axis,
    along +x and +y of the image, against the pinhole part (``f tan theta``), from 0 to the
    widest ray the image holds."""
    _pixels, rays = field_of_view.outline(model, 256, "camera")
    top = min(field_of_view.widest_angle_deg(rays), math.degrees(model.valid_region.max_ray_angle))
    theta = np.radians(np.linspace(0.0, top, points, endpoint=False))
    along_x = model.project(np.column_stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)]))
    along_y = model.project(np.column_stack([np.zeros_like(theta), np.sin(theta), np.cos(theta)]))
    with np.errstate(all="ignore"):
        pinhole = model.fx * np.tan(theta)
    pinhole[np.degrees(theta) >= PINHOLE_LIMIT_DEG] = np.nan
    return {
        "theta_degrees": np.degrees(theta),
        "model_x_px": along_x[:, 0] - model.cx,
        "model_y_px": along_y[:, 1] - model.cy,
        "pinhole_px": pinhole,
    }


def _finite_stats(values) -> dict:
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if not values.size:
        return {"max_px": None, "mean_px": None}
    return {"max_px": float(values.max()), "mean_px": float(values.mean())}


# --------------------------------------------------------------------------------------------
# the numbers


def camera_numbers(calibration: Calibration, index: int) -> dict:
    camera = calibration.cameras[index]
    path = f"cameras[{index}]"
    model = camera_model_from_json(camera.to_json(), path)
    distortion = distortion_field(model)
    return {
        "index": index,
        "name": f"cam{index}",
        "model": camera.model,
        "coefficients": list(camera.distortion_coefficients),
        "image_width": camera.image_width,
        "image_height": camera.image_height,
        "fx": camera.focal_length_x,
        "fy": camera.focal_length_y,
        "cx": camera.principal_point_x,
        "cy": camera.principal_point_y,
        "field_of_view": field_of_view_numbers(model, path),
        "distortion": {"sampled_every_px": distortion["step"], "pinhole_limit_degrees": PINHOLE_LIMIT_DEG,
                       **_finite_stats(distortion["samples"])},
        "imu_to_camera": describe_transform(camera.imu_to_camera_matrix),
    }


def vergence_degrees(imu_to_cam_a, imu_to_cam_b) -> float:
    """The angle between two cameras' principal axes (their Z axes) in the IMU frame."""
    za = np.asarray(imu_to_cam_a, dtype=np.float64)[2, :3]  # R^T (0, 0, 1): the third row of R
    zb = np.asarray(imu_to_cam_b, dtype=np.float64)[2, :3]
    return angle_between(za, zb)


def pair_numbers(calibration: Calibration, a: int = 0, b: int = 1) -> dict:
    ma, mb = (calibration.cameras[i].imu_to_camera_matrix for i in (a, b))
    a_to_b = extrinsics.camera_to_camera(ma, mb)
    return {
        "cameras": [a, b],
        "name": f"T_{a}->{b}",
        "transform": describe_transform(a_to_b),
        "baseline_mm": float(np.linalg.norm(a_to_b[:3, 3])) * 1000.0,
        "vergence_degrees": vergence_degrees(ma, mb),
        "overlap": overlap_numbers(calibration, a, b, a_to_b),
    }


def overlap_numbers(calibration: Calibration, a: int, b: int, a_to_b) -> dict | None:
    """What both cameras see within the default distance (``stereo_overlap``: exact for the
    64-ray cones); None for a pair with no forward axis (back to back) or a lens without an
    outline, which is no fault of the calibration."""
    try:
        return stereo_overlap.pair_overlap(calibration.cameras[a].to_json(), calibration.cameras[b].to_json(), a_to_b,
                                           path=f"cameras[{a}], cameras[{b}]", mesh=False).figures()
    except CalibrationError:
        return None


def rig_numbers(calibration: Calibration) -> dict:
    out: dict[str, Any] = {"cameras": len(calibration.cameras)}
    out["imu_to_output"] = (describe_transform(calibration.imu_to_output_matrix)
                            if calibration.imu_to_output is not None else None)
    # its forward (X) and down (Z) against the primary camera's Z and Y: 0 for the tape-measure
    # FRD preset, the camera's tilt for an FRD from gravity
    out["output_axes"] = (output_frame.frd_to_camera_axes(calibration.imu_to_output_matrix,
                                                          calibration.cameras[0].imu_to_camera_matrix)
                          if calibration.imu_to_output is not None else None)
    if len(calibration.cameras) >= 2:
        pair = pair_numbers(calibration)
        out["T_0_to_1"] = pair["transform"]
        out["baseline_mm"] = pair["baseline_mm"]
        out["vergence_degrees"] = pair["vergence_degrees"]
        out["overlap"] = pair["overlap"]
    else:
        out["T_0_to_1"] = out["baseline_mm"] = out["vergence_degrees"] = out["overlap"] = None
    return out


def _limit_check(value: float, limits: list[tuple[str, float]]) -> dict:
    """``value`` against every named limit (strictly below each, as the manual's "less than");
    ``checked`` is False when there is no limit (then it passes)."""
    checks = [{"source": source, "limit": limit, "passed": bool(value < limit)} for source, limit in limits]
    return {"value": value, "limits": checks, "checked": bool(checks), "passed": all(c["passed"] for c in checks)}


def _failures(entry: dict) -> list[str]:
    out = []
    for what, unit, digits in (("rotation_degrees", "deg", 4), ("translation_mm", "mm", 3)):
        check = entry[what]
        for limit in check["limits"]:
            if not limit["passed"]:
                out.append(f"{entry['name']} {entry['what']} {what.split('_')[0]} {check['value']:.{digits}f} {unit}, "
                           f"not < {limit['limit']:.{digits}g} ({limit['source']})")
    return out


def change_checks(calibration: Calibration, base: Calibration, thresholds: Thresholds = Thresholds(),
                  base_name: str = "base") -> dict:
    """Per camera and per pair, the rotation and translation change against ``base`` with
    pass/fail; ``passed`` is the verdict."""
    if len(calibration.cameras) != len(base.cameras):
        raise CalibrationError(f"has {len(calibration.cameras)} cameras, the calibration {len(base.cameras)}",
                               "cameras", base_name)
    rotation_source = "manual, indoor" if thresholds.indoor else "manual"
    cameras = []
    tolerance = extrinsics.tolerance_report([c.imu_to_camera_matrix for c in calibration.cameras],
                                            [c.imu_to_camera_matrix for c in base.cameras], thresholds.indoor)
    for entry in tolerance:
        rotation_limits = [(rotation_source, entry["rotationLimitDeg"])]
        if thresholds.max_rotation_deg is not None:
            rotation_limits.append(("--max-rotation-deg", thresholds.max_rotation_deg))
        translation_limits = [("manual: 5 % of the lever arm or 3 mm", entry["translationLimitMm"])]
        if thresholds.max_translation_mm is not None:
            translation_limits.append(("--max-translation-mm", thresholds.max_translation_mm))
        rotation = _limit_check(entry["rotationDeg"], rotation_limits)
        translation = _limit_check(entry["translationMm"], translation_limits)
        cameras.append({
            "camera": entry["camera"],
            "name": f"cam{entry['camera']}",
            "what": "imuToCamera",
            "rotation_degrees": rotation,
            "translation_mm": translation,
            "translation_percent": entry["translationPercent"],
            "passed": rotation["passed"] and translation["passed"],
        })
    pairs = []
    if len(calibration.cameras) >= 2:
        now, before = (extrinsics.camera_to_camera(c.cameras[0].imu_to_camera_matrix, c.cameras[1].imu_to_camera_matrix)
                       for c in (calibration, base))
        rotation_limits = ([("--max-pair-rotation-deg", thresholds.max_pair_rotation_deg)]
                           if thresholds.max_pair_rotation_deg is not None else [])
        translation_limits = ([("--max-pair-translation-mm", thresholds.max_pair_translation_mm)]
                              if thresholds.max_pair_translation_mm is not None else [])
        rotation = _limit_check(math.degrees(rotation_angle(now[:3, :3] @ before[:3, :3].T)), rotation_limits)
        translation = _limit_check(float(np.linalg.norm(now[:3, 3] - before[:3, 3])) * 1000.0, translation_limits)
        base_pair, pair = pair_numbers(base), pair_numbers(calibration)
        pairs.append({
            "cameras": [0, 1],
            "name": "T_0->1",
            "what": "stereo extrinsic",
            "rotation_degrees": rotation,
            "translation_mm": translation,
            "baseline_change_mm": pair["baseline_mm"] - base_pair["baseline_mm"],
            "vergence_change_degrees": pair["vergence_degrees"] - base_pair["vergence_degrees"],
            "passed": rotation["passed"] and translation["passed"],
        })
    checks = cameras + pairs
    return {"base": base_name, "indoor": thresholds.indoor, "cameras": cameras, "pairs": pairs,
            "passed": all(c["passed"] for c in checks),
            "failed": [text for c in checks for text in _failures(c)]}


def sdk_angle_degrees(rotation) -> float:
    """The SDK report's angle of a rotation: ``arccos((trace - 1) / 2)``, clamped to [-1, 1]."""
    rotation = np.asarray(rotation, dtype=np.float64)[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0))))


def sdk_change_checks(calibration: Calibration, base: Calibration, limits: SdkThresholds = SdkThresholds(),
                      base_name: str = "base") -> dict:
    """The SDK calibration report's extrinsics checks against ``base``, in its order and with
    its keys (``extrinsics.pairs``: per camera a distance then an angle entry, then per pair
    ``i < j`` the same), each entry also with a ``name`` and ``what`` for the page."""
    if len(calibration.cameras) != len(base.cameras):
        raise CalibrationError(f"has {len(calibration.cameras)} cameras, the calibration {len(base.cameras)}",
                               "cameras", base_name)
    now = [c.imu_to_camera_matrix for c in calibration.cameras]
    before = [c.imu_to_camera_matrix for c in base.cameras]
    angle_limit = float(limits.camera_max_angle_change_degrees)
    entries = []

    def add(cameras, name, what, distance_m, threshold_m, rotation):
        entries.append({"cameraInds": cameras, "name": name, "what": what, "distance_mm": 1000.0 * distance_m,
                        "threshold_mm": 1000.0 * threshold_m, "passed": bool(distance_m < threshold_m)})
        angle = sdk_angle_degrees(rotation)
        entries.append({"cameraInds": cameras, "name": name, "what": what, "angle_degrees": angle,
                        "threshold_degrees": angle_limit, "passed": bool(angle < angle_limit)})

    for index, (matrix, reference) in enumerate(zip(now, before)):
        centre, base_centre = invert_rigid(matrix)[:3, 3], invert_rigid(reference)[:3, 3]
        add([index], f"cam{index}", "camera in IMU coordinates", float(np.linalg.norm(centre - base_centre)),
            limits.imu_max_rel_position_change * float(np.linalg.norm(base_centre)),
            matrix[:3, :3] @ reference[:3, :3].T)
    for j in range(len(now)):
        for i in range(j):
            pair, base_pair = (m[i] @ invert_rigid(m[j]) for m in (now, before))  # cam1ToCam0: j's centre in i's frame
            add([i, j], f"cam{j}ToCam{i}", f"camera {j} in camera {i} coordinates",
                float(np.linalg.norm(pair[:3, 3] - base_pair[:3, 3])),
                limits.camera_max_rel_position_change * float(np.linalg.norm(base_pair[:3, 3])),
                pair[:3, :3] @ base_pair[:3, :3].T)
    failed = []
    for e in entries:
        if not e["passed"]:
            failed.append(f"{e['name']} ({e['what']}) " + (
                f"moved {e['distance_mm']:.3f} mm, not < {e['threshold_mm']:.3f} mm" if "distance_mm" in e else
                f"turned {e['angle_degrees']:.4f} deg, not < {e['threshold_degrees']:.4g} deg"))
    out: dict[str, Any] = {"base": base_name, "passed": all(e["passed"] for e in entries), "pairs": entries,
                           "failed": failed}
    if len(now) == 2:  # the report gives these for a stereo pair only
        pair, base_pair = pair_numbers(calibration), pair_numbers(base)
        out.update(baseline_mm=pair["baseline_mm"], vergence_degrees=pair["vergence_degrees"],
                   base_calibration_baseline_mm=base_pair["baseline_mm"],
                   base_calibration_vergence_degrees=base_pair["vergence_degrees"])
    return out


def sdk_report(extrinsics_checks: dict | None, coverage_entries: list | None, limits: SdkThresholds) -> dict:
    """What the SDK report would say of what this report can compute: its extrinsics checks
    (with a base), its coverage (with images); ``passed`` None when neither was given. Its
    reprojection checks need the calibration's own residuals, which a calibration.json does not
    hold."""
    verdicts = ([extrinsics_checks["passed"]] if extrinsics_checks is not None else []) + \
               [entry["passed"] for entry in coverage_entries or ()]
    return {"source": SDK_REPORT, "thresholds": limits.to_json(), "extrinsics": extrinsics_checks,
            "coverage": coverage_entries, "passed": all(verdicts) if verdicts else None,
            "not_computed": ["reprojection (needs the calibration's residuals)"]}


# --------------------------------------------------------------------------------------------
# images


@dataclass
class CameraImage:
    """One image given with ``--images``: which camera it belongs to, the frame it shows (the
    images of one instant share it), and the picture (BGR)."""

    camera: int
    path: str
    image: np.ndarray = field(repr=False)
    frame: str = ""


_CAMERA_IN_NAME = re.compile(r"cam(\d+)", re.IGNORECASE)


def assign_images(calibration: Calibration, paths: Sequence[str]) -> list[CameraImage]:
    """Read the images; each belongs to the camera its name says (``cam1_frame.png``), else to
    the cameras in turn. Its frame is the name without the camera (``cam0_0042.png`` and
    ``cam1_0042.png`` are one frame), else its turn. An image whose aspect ratio is not its
    camera's is refused."""
    import cv2

    from ...calibration.files import read_input

    out = []
    for number, path in enumerate(paths):
        name = os.path.basename(path)
        match = _CAMERA_IN_NAME.search(name)
        camera = int(match.group(1)) if match else number % len(calibration.cameras)
        frame = (name[:match.start()] + "cam*" + name[match.end():]) if match else \
            f"#{number // len(calibration.cameras)}"
        if camera >= len(calibration.cameras):
            raise CalibrationError(f"names camera {camera}, the calibration has {len(calibration.cameras)}",
                                   "--images", name)
        try:
            data = np.frombuffer(read_input(path, limit=256 * 1024 * 1024), np.uint8)
        except CalibrationError as err:
            raise CalibrationError(err.message, "--images", name) from None
        image = cv2.imdecode(data, cv2.IMREAD_COLOR)
        if image is None:
            raise CalibrationError("not an image OpenCV can read", "--images", name)
        cam = calibration.cameras[camera]
        h, w = image.shape[:2]
        if abs(w * cam.image_height - h * cam.image_width) > max(cam.image_width, cam.image_height):
            raise CalibrationError(f"is {w}x{h}, camera {camera} is {cam.image_width}x{cam.image_height} "
                                   "(not the same aspect ratio)", "--images", name)
        out.append(CameraImage(camera, path, image, frame))
    return out


def find_target_corners(image: np.ndarray, target=None) -> np.ndarray:
    """Calibration-target corners in ``image`` as (N, 2) pixels (``target_corners`` without ids)."""
    return target_corners(image, target)[0]


def target_corners(image: np.ndarray, target=None) -> tuple[np.ndarray, np.ndarray]:
    """Calibration-target corners in ``image``: (N, 2) pixels and (N,) ids. A Kalibr
    checkerboard target: the chessboard's inner corners, in OpenCV's order (the id is the
    index); else the corners of every AprilTag (36h11, Kalibr's AprilGrid family) found, the id
    ``4 * tag + corner``. Empty when there is no target in the picture.

    The tags are looked for as Kalibr prints them (a 2-bit black border, the corner squares:
    ``synthetic.targets.detect_tags`` with ``REPORT_DETECTION``), the AprilGrid the SDK's
    ``--pattern_type aprilgrid-NxM`` and its recordings use; a frame without one, as OpenCV's
    own boards print them (1-bit border). OpenCV's default detector (1 bit) finds none of
    Kalibr's tags. A tag found twice counts once (the first)."""
    import cv2

    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    from ...calibration.formats.kalibr_target import Checkerboard
    from ...synthetic import targets

    none = (np.zeros((0, 2)), np.zeros(0, np.int64))
    if isinstance(target, Checkerboard):
        found, corners = cv2.findChessboardCorners(gray, (target.target_cols, target.target_rows))
        if not found:
            return none
        corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        corners = corners.reshape(-1, 2).astype(np.float64)
        return corners, np.arange(len(corners), dtype=np.int64)
    corners, ids = targets.detect_tags(gray, **targets.REPORT_DETECTION)
    if ids is None or len(ids) < 4:  # OpenCV 5's Kalibr-border pass can read a stray tag in a 1-bit board
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        detector = cv2.aruco.ArucoDetector(dictionary, cv2.aruco.DetectorParameters())
        one_bit, one_bit_ids, _rejected = detector.detectMarkers(gray)
        if one_bit_ids is not None and len(one_bit_ids) > (0 if ids is None else len(ids)):
            corners, ids = one_bit, one_bit_ids
    if ids is None or not len(corners):
        return none
    first = {}
    for quad, tag in zip(corners, np.asarray(ids, np.int64).reshape(-1).tolist()):
        first.setdefault(tag, np.asarray(quad, np.float64).reshape(4, 2))
    pixels = np.concatenate(list(first.values()))
    return pixels, (4 * np.array(list(first), np.int64).reshape(-1, 1) + np.arange(4)).reshape(-1)


def coverage_name(cameras: Sequence[int]) -> str:
    """``cam0`` for camera 0 alone, ``cam0-cam1`` for the pair's corners where camera 1 saw them."""
    return "-".join(f"cam{i}" for i in cameras)


def coverage(calibration: Calibration, observations: dict[int, "sdk_coverage.Observations"],
             limits: SdkThresholds = SdkThresholds(), frames: dict[int, tuple[int, int]] | None = None) -> dict:
    """The SDK calibration report's coverage (``addon/synthetic/coverage.py``) of the cameras
    given (``observations`` by camera) and of their pairs (the corners both saw in one frame),
    by name, in the report's order. Every camera is bucketed on camera 0's image size, as the
    report does. ``frames``: per camera, (frames with the target, frames)."""
    width, height = calibration.cameras[0].image_width, calibration.cameras[0].image_height
    given = sorted(observations)
    entries = sdk_coverage.report_coverage(
        [observations[i] for i in given], width, height, threshold_camera=limits.coverage_threshold_monocular,
        threshold_pair=limits.coverage_threshold_stereo)
    out = {}
    for entry in entries:
        cameras = [given[i] for i in entry.cameras]
        item = entry.to_json()
        item["cameraInds"] = cameras
        seen = frames.get(cameras[-1], (0, 0)) if frames else (0, 0)
        out[coverage_name(cameras)] = {
            **item, "in_image_of": cameras[-1] if len(cameras) == 1 else cameras[1],
            "counts": entry.coverage.counts.tolist(), "corners": item["observations"],
            "grid": [entry.coverage.counts.shape[1], entry.coverage.counts.shape[0]], "grid_image": [width, height],
            "frames_with_target": seen[0], "frames": seen[1]}
    return out


def image_numbers(calibration: Calibration, images: Sequence[CameraImage], target=None,
                  limits: SdkThresholds = SdkThresholds()) -> dict:
    """Per image its camera and found corners (in calibrated pixels), and the SDK report's
    coverage of each camera given images and of each pair of them."""
    per_image = []
    frame_numbers = {key: n for n, key in enumerate(sorted({item.frame for item in images}))}
    found: dict[int, list] = {}
    for item in images:
        cam = calibration.cameras[item.camera]
        scale = cam.image_width / item.image.shape[1]
        pixels, ids = target_corners(item.image, target)
        corners = (pixels + 0.5) * scale - 0.5  # pixel centres, OpenCV's
        per_image.append({"file": os.path.basename(item.path), "camera": item.camera, "frame": item.frame,
                          "width": int(item.image.shape[1]), "height": int(item.image.shape[0]),
                          "corners": int(len(corners)), "corner_pixels": corners})
        found.setdefault(item.camera, []).append((frame_numbers[item.frame], ids, corners))
    observations, frames = {}, {}
    for camera, seen in found.items():
        keep: dict[tuple[int, int], np.ndarray] = {}  # a corner once per frame (two images of one frame: the first)
        for frame, ids, corners in seen:
            for corner, pixel in zip(ids.tolist(), corners):
                keep.setdefault((frame, corner), pixel)
        keys = list(keep)
        observations[camera] = sdk_coverage.Observations.of(
            [k[0] for k in keys], [k[1] for k in keys], np.array([keep[k] for k in keys]).reshape(-1, 2),
            f"--images: cam{camera}")
        frames[camera] = (sum(1 for _f, ids, _c in seen if len(ids)), len(seen))
    return {"images": per_image, "coverage": coverage(calibration, observations, limits, frames)}


# --------------------------------------------------------------------------------------------
# the whole report


def compute(calibration: Calibration, *, base: Calibration | None = None, thresholds: Thresholds = Thresholds(),
            images: Sequence[CameraImage] = (), target=None, source: str = "", base_name: str = "") -> dict:
    """Every number of the report (what ``--json`` prints, what the page shows)."""
    report: dict[str, Any] = {
        "calibration": source,
        "version": extension_version(),
        "cameras": [camera_numbers(calibration, i) for i in range(len(calibration.cameras))],
        "rig": rig_numbers(calibration),
    }
    report["changes"] = change_checks(calibration, base, thresholds, base_name or "base") if base is not None else None
    report["images"] = image_numbers(calibration, images, target, thresholds.sdk) if images else None
    sdk_extrinsics = (sdk_change_checks(calibration, base, thresholds.sdk, base_name or "base")
                      if base is not None else None)
    sdk_cover = ([{"name": name, **{k: c[k] for k in ("cameraInds", "bucketsCoverage", "threshold", "passed")}}
                  for name, c in report["images"]["coverage"].items()] if report["images"] is not None else None)
    report["sdk_report"] = sdk_report(sdk_extrinsics, sdk_cover, thresholds.sdk)
    manual = report["changes"]["passed"] if report["changes"] is not None else True
    sdk = report["sdk_report"]["passed"] is not False
    report["verdicts"] = {"manual": manual, "sdk_report": report["sdk_report"]["passed"],
                          "passed_requires": "manual and sdk_report" if thresholds.require_sdk_report else "manual"}
    report["passed"] = manual and (sdk or not thresholds.require_sdk_report)
    return report


def json_ready(value):
    """The report with numpy values as plain JSON (corner arrays as lists, NaN as null)."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
