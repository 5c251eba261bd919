"""The report's numbers (``addon/review/report/numbers.py``), checked against independent computations and
OpenCV, and its figures' hook for the stereo check; no Blender here (``test_report_page.py``
runs the command, the operator and the browser)."""

from __future__ import annotations

import base64
import json
import math
import re

import cv2
import numpy as np
import pytest

from addon.calibration import document
from addon.geometry import extrinsics
from addon.review.report import numbers as report, figures as report_figures, page as report_page
from addon.lenses import stereo_overlap
from addon.lenses.camera_models import camera_model_from_json
from addon.errors import CalibrationError
from samples import MODELS, example, model_document, rotation

WIDE = dict(model="kannala-brandt4", imageWidth=1280, imageHeight=800, focalLengthX=230.0, focalLengthY=230.0,
            principalPointX=639.5, principalPointY=399.5, distortionCoefficients=[0.0, 0.0, 0.0, 0.0])


def _calibration(doc: dict) -> document.Calibration:
    return document.parse_calibration(doc)


def rotated_rig(doc: dict, degrees: float, axis=(0.3, -0.5, 0.8), cameras=None) -> dict:
    """The same rig with its cameras turned by ``degrees`` about ``axis`` (in the IMU frame) about
    the IMU's origin: each ``imuToCamera`` becomes ``imuToCamera . R^-1``. With ``cameras``, only
    those are turned."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    turn, _ = cv2.Rodrigues(axis * math.radians(degrees))
    out = json.loads(json.dumps(doc))
    for index, camera in enumerate(out["cameras"]):
        if cameras is None or index in cameras:
            matrix = np.array(camera["imuToCamera"], float)
            moved = np.eye(4)
            moved[:3, :3] = turn
            camera["imuToCamera"] = (matrix @ np.linalg.inv(moved)).tolist()
    return out


def test_baseline_and_vergence_are_the_sdk_definitions():
    calibration = _calibration(example())
    first, second = (c.imu_to_camera_matrix for c in calibration.cameras)
    rig = report.rig_numbers(calibration)
    t01 = second @ np.linalg.inv(first)
    assert rig["baseline_mm"] == pytest.approx(np.linalg.norm(t01[:3, 3]) * 1000.0, abs=1e-9)
    assert 100 < rig["baseline_mm"] < 150  # the manual's example: about 13 cm
    z0 = np.linalg.inv(first)[:3, :3] @ [0, 0, 1]  # each camera's Z axis in the IMU frame
    z1 = np.linalg.inv(second)[:3, :3] @ [0, 0, 1]
    assert rig["vergence_degrees"] == pytest.approx(math.degrees(math.acos(np.dot(z0, z1))), abs=1e-6)
    assert np.array_equal(rig["T_0_to_1"]["matrix"], extrinsics.camera_to_camera(first, second))
    # turning cam1 by 2 degrees about its own Y axis (toe-in) changes the vergence by 2 degrees
    doc = example()
    toe = np.eye(4)
    toe[:3, :3] = rotation(0.0, math.radians(2.0), 0.0)
    doc["cameras"][1]["imuToCamera"] = (toe @ np.array(doc["cameras"][1]["imuToCamera"])).tolist()
    turned = report.rig_numbers(_calibration(doc))
    z1 = np.linalg.inv(np.array(doc["cameras"][1]["imuToCamera"]))[:3, :3] @ [0, 0, 1]
    assert turned["vergence_degrees"] == pytest.approx(math.degrees(math.acos(np.dot(z0, z1))), abs=1e-6)
    assert turned["baseline_mm"] == pytest.approx(rig["baseline_mm"], abs=1e-9)  # a turn about cam1's centre


def test_the_rig_carries_the_stereo_overlap_of_cam0_and_cam1():
    """The overlap figures are the core's for cam0 and cam1 within the default 1 m at 64 rays;
    turning cam1 by 5 degrees about its Y axis moves the start of the overlap nearer one way
    (toe-in) and further the other."""
    calibration = _calibration(example())
    first, second = (c.imu_to_camera_matrix for c in calibration.cameras)
    models = [camera_model_from_json(c.to_json()) for c in calibration.cameras]
    core = stereo_overlap.overlap(*models, extrinsics.camera_to_camera(first, second), 1.0, 64, mesh=False)
    overlap = report.rig_numbers(calibration)["overlap"]
    assert overlap == {"volume_m3": core.volume_m3, "near_m": core.near_m, "distance_m": 1.0, "rays": 64}
    near = []
    for degrees in (5.0, -5.0):
        doc = example()
        toe = np.eye(4)
        toe[:3, :3] = rotation(0.0, math.radians(degrees), 0.0)
        doc["cameras"][1]["imuToCamera"] = (toe @ np.array(doc["cameras"][1]["imuToCamera"])).tolist()
        near.append(report.rig_numbers(_calibration(doc))["overlap"]["near_m"])
    assert min(near) < overlap["near_m"] < max(near)
    # cam1 turned half about Y: nothing in common within 1 m (and exactly back to back with cam0:
    # no forward axis, no overlap figures), still a report
    doc = example()
    doc["cameras"][1]["imuToCamera"] = (np.diag([-1.0, 1.0, -1.0, 1.0]) @ np.array(doc["cameras"][1]["imuToCamera"])).tolist()
    assert report.rig_numbers(_calibration(doc))["overlap"] == {"volume_m3": 0.0, "near_m": None, "distance_m": 1.0, "rays": 64}
    back = np.diag([-1.0, 1.0, -1.0, 1.0]) @ np.array(doc["cameras"][0]["imuToCamera"])
    back[0, 3] -= 0.1
    doc["cameras"][1]["imuToCamera"] = back.tolist()
    numbers, page = report_page.make(_calibration(doc), source="back.json", command="calibration report back.json")
    assert numbers["rig"]["overlap"] is None and numbers["rig"]["baseline_mm"] > 50 and "overlap" not in page


def test_angle_axis_round_trips_through_opencv():
    rng = np.random.default_rng(3)
    for vector in list(rng.normal(size=(20, 3))) + [np.array([math.pi, 0, 0]), np.array([0, 0, 1e-9])]:
        matrix, _ = cv2.Rodrigues(vector)
        angle, axis = report.angle_axis(matrix)
        back, _ = cv2.Rodrigues(np.radians(angle) * np.asarray(axis))
        assert np.abs(back - matrix).max() < 1e-9
    assert report.angle_axis(np.eye(3)) == (0.0, [0.0, 0.0, 0.0])


def test_field_of_view_of_a_pinhole_and_of_opencvs_fisheye():
    doc = example()
    camera = dict(doc["cameras"][0], model="pinhole", distortionCoefficients=[])
    model = camera_model_from_json(camera)
    fov = report.field_of_view_numbers(model, "cameras[0]")
    fx, fy, cx, cy, w, h = (camera[k] for k in ("focalLengthX", "focalLengthY", "principalPointX", "principalPointY",
                                                 "imageWidth", "imageHeight"))
    assert fov["horizontal_degrees"] == pytest.approx(math.degrees(math.atan((cx + 0.5) / fx) + math.atan((w - 0.5 - cx) / fx)), abs=1e-9)
    assert fov["vertical_degrees"] == pytest.approx(math.degrees(math.atan((cy + 0.5) / fy) + math.atan((h - 0.5 - cy) / fy)), abs=1e-9)
    assert fov["valid_field_degrees"] == pytest.approx(180.0)
    # the manual's kannala-brandt4 camera: the edge rays from cv2.fisheye.undistortPoints
    camera = doc["cameras"][0]
    model = camera_model_from_json(camera)
    fov = report.field_of_view_numbers(model, "cameras[0]")
    k = model.camera_matrix
    d = np.array(camera["distortionCoefficients"], float)

    def angles(points):
        normalised = cv2.fisheye.undistortPoints(np.array([points], float), k, d).reshape(-1, 2)
        return np.degrees(np.arctan(np.hypot(normalised[:, 0], normalised[:, 1])))

    w, h, cx, cy = model.width, model.height, model.cx, model.cy
    assert fov["horizontal_degrees"] == pytest.approx(angles([(-0.5, cy), (w - 0.5, cy)]).sum(), abs=1e-6)
    assert fov["vertical_degrees"] == pytest.approx(angles([(cx, -0.5), (cx, h - 0.5)]).sum(), abs=1e-6)
    assert fov["diagonal_degrees"] == pytest.approx(angles([(-0.5, -0.5), (w - 0.5, h - 0.5)]).sum(), abs=1e-6)
    assert not any(fov["limited_by_valid_region"].values())


def test_field_of_view_past_180_degrees_and_limited_by_the_image_circle():
    camera = dict(example()["cameras"][0], **WIDE)
    model = camera_model_from_json(camera)
    fov = report.field_of_view_numbers(model, "cameras[0]")
    # an equidistant fisheye: theta = r / f, so the row through the centre spans 2 * 640 / 230 radians
    assert fov["horizontal_degrees"] == pytest.approx(math.degrees(2 * 640 / 230), abs=1e-6)
    assert fov["horizontal_degrees"] > 300
    assert fov["vertical_degrees"] == pytest.approx(math.degrees(2 * 400 / 230), abs=1e-6)
    # the corners lie outside the image circle (theta up to 180 degrees): the diagonal ends there
    assert fov["limited_by_valid_region"] == {"horizontal": False, "vertical": False, "diagonal": True}
    assert fov["diagonal_degrees"] == pytest.approx(2 * math.degrees(model.valid_region.max_ray_angle), abs=1e-3)
    assert fov["widest_field_degrees"] == pytest.approx(fov["diagonal_degrees"], abs=1e-3)


def test_distortion_field_is_the_displacement_from_the_pinhole_part():
    camera = example()["cameras"][0]
    model = camera_model_from_json(camera)
    field = report.distortion_field(model)
    assert field["field"].shape == (800, 1280) and field["step"] == 2 and field["samples"].shape == (400, 640)
    assert np.array_equal(field["field"][::2, ::2], field["samples"])  # each sample stands for its 2 x 2 block
    assert np.array_equal(field["field"][1::2, 1::2], field["samples"])
    assert field["field"][int(round(model.cy)), int(round(model.cx))] < 0.5  # no displacement at the centre
    # a corner pixel, by hand: its ray's pinhole image, against the pixel
    ray = model.unproject(np.array([[0.0, 0.0]]))[0]
    pinhole = np.array([model.fx * ray[0] / ray[2] + model.cx, model.fy * ray[1] / ray[2] + model.cy])
    assert field["field"][0, 0] == pytest.approx(np.linalg.norm(pinhole), rel=1e-9)
    numbers = report.camera_numbers(_calibration(example()), 0)
    assert numbers["distortion"]["max_px"] == pytest.approx(np.nanmax(field["field"]))
    assert numbers["distortion"]["sampled_every_px"] == 2
    # brown-conrady k1 < 0 (barrel): corner pixels sit nearer the centre than their pinhole image
    barrel = camera_model_from_json(dict(camera, model="brown-conrady", distortionCoefficients=[-0.2, 0, 0, 0]))
    arrows = report.distortion_field(barrel)
    outward = np.einsum("ij,ij->i", arrows["vectors"], arrows["points"] - [barrel.cx, barrel.cy])
    assert (outward[np.isfinite(outward)] <= 1e-9).all()


def test_radial_curve_follows_the_model():
    model = camera_model_from_json(example()["cameras"][0])
    curve = report.radial_curve(model)
    theta = np.radians(curve["theta_degrees"])
    k0, k1, k2, k3 = model.coefficients
    radius = theta * (1 + k0 * theta**2 + k1 * theta**4 + k2 * theta**6 + k3 * theta**8)  # the manual's r(theta)
    assert np.abs(curve["model_x_px"] - model.fx * radius).max() < 1e-9
    assert np.abs(curve["model_y_px"] - model.fy * radius).max() < 1e-9
    assert np.nanmax(np.abs(curve["pinhole_px"] - model.fx * np.tan(theta))) < 1e-9


@pytest.mark.parametrize("degrees, passed", [(0.5, True), (1.5, False)])
def test_a_rotation_change_of_1_5_degrees_fails_where_0_5_passes(degrees, passed):
    doc = example()
    checks = report.change_checks(_calibration(doc), _calibration(rotated_rig(doc, degrees)), base_name="base.json")
    assert checks["passed"] is passed
    for camera in checks["cameras"]:
        assert camera["rotation_degrees"]["value"] == pytest.approx(degrees, abs=1e-9)
        assert camera["rotation_degrees"]["limits"] == [{"source": "manual", "limit": 1.0, "passed": passed}]
        assert camera["passed"] is passed
    pair = checks["pairs"][0]  # the whole rig turned: the stereo extrinsic did not change
    assert pair["rotation_degrees"]["value"] < 1e-6 and pair["translation_mm"]["value"] < 1e-9
    assert pair["rotation_degrees"]["checked"] is False
    assert len(checks["failed"]) == (0 if passed else 2)
    # the same against the core's own tolerance check
    tolerance = extrinsics.tolerance_report([c.imu_to_camera_matrix for c in _calibration(doc).cameras],
                                            [c.imu_to_camera_matrix for c in _calibration(rotated_rig(doc, degrees)).cameras])
    assert [c["ok"] for c in tolerance] == [c["passed"] for c in checks["cameras"]]
    # indoors, 1.5 degrees passes (the limit is 3)
    assert report.change_checks(_calibration(doc), _calibration(rotated_rig(doc, degrees)),
                                report.Thresholds(indoor=True))["passed"]


def test_thresholds_given_as_options_tighten_the_manuals():
    doc = example()
    base = _calibration(rotated_rig(doc, 0.5, cameras=[1]))  # only cam1 turned: T_0->1 changes too
    checks = report.change_checks(_calibration(doc), base)
    assert checks["passed"] and checks["pairs"][0]["rotation_degrees"]["value"] == pytest.approx(0.5, abs=1e-9)
    strict = report.change_checks(_calibration(doc), base, report.Thresholds(max_rotation_deg=0.3))
    assert not strict["passed"] and [c["passed"] for c in strict["cameras"]] == [True, False]
    pair = report.change_checks(_calibration(doc), base, report.Thresholds(max_pair_rotation_deg=0.4))
    assert not pair["passed"] and pair["failed"] == ["T_0->1 stereo extrinsic rotation 0.5000 deg, not < 0.4 (--max-pair-rotation-deg)"]
    assert report.change_checks(_calibration(doc), base, report.Thresholds(max_pair_rotation_deg=0.6))["passed"]
    with pytest.raises(CalibrationError, match="--max-rotation-deg: must be a positive number"):
        report.Thresholds(max_rotation_deg=-1.0)
    one = dict(doc, cameras=doc["cameras"][:1])
    with pytest.raises(CalibrationError, match="base.json: cameras: has 2 cameras, the calibration 1"):
        report.change_checks(_calibration(doc), _calibration(one), base_name="base.json")


def _target_frame(size=(1280, 800), at=(300, 100), side=500) -> np.ndarray:
    """An AprilGrid (6 x 6 tags of 36h11, Kalibr's family) on a white frame."""
    board = cv2.aruco.GridBoard((6, 6), 0.04, 0.012, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11))
    frame = np.full((size[1], size[0]), 255, np.uint8)
    frame[at[1]:at[1] + side, at[0]:at[0] + side] = board.generateImage((side, side), marginSize=20)
    return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)


def _sdk_buckets(pixels, width, height, full):
    """The SDK report's bucketCount, written out: 10 rows, round(w / h * 10) columns, int() and
    clamp, a bucket full at ``full``; (counts, fraction of full buckets)."""
    rows, columns = 10, round(width / height * 10)
    counts = np.zeros((rows, columns), int)
    for x, y in pixels:
        counts[min(max(int(y / height * rows), 0), rows - 1), min(max(int(x / width * columns), 0), columns - 1)] += 1
    return counts, float((np.minimum(counts, full) == full).sum()) / counts.size


def test_kalibr_aprilgrid_corners_are_found():
    """Kalibr's AprilGrid (2-bit tag border, corner squares: what the SDK's aprilgrid-6x6 and our
    recordings print) on a white frame: every tag's 4 corners, where the print puts them;
    OpenCV's default ArUco detector (1-bit border) finds none of its tags."""
    from addon.calibration.formats.kalibr_target import AprilGrid
    from addon.synthetic import targets

    grid = AprilGrid(6, 6, 0.06, 0.3)
    texture = targets.layout(grid).texture
    scale = 3  # texels to pixels: the grid 477 px across
    frame = np.full((800, 1280), 255, np.uint8)
    board = cv2.resize(texture, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    frame[100:100 + board.shape[0], 300:300 + board.shape[1]] = board
    pixels, ids = report.target_corners(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    assert sorted(ids.tolist()) == list(range(144))
    default = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11),
                                      cv2.aruco.DetectorParameters())
    found = default.detectMarkers(frame)[1]
    assert found is None or len(found) == 0  # None in OpenCV 4, an empty array in OpenCV 5
    # tag 0's corners (ArUco's order) where the texture has them: texel edges, in frame pixels
    layout = targets.layout(grid)
    x0, y0, x1, y1 = layout.extent
    texel = (x1 - x0) / texture.shape[1]
    expected = targets.aruco_object_points(grid, 0)[:, :2]
    expected = np.column_stack([(expected[:, 0] - x0) / texel, (y1 - expected[:, 1]) / texel]) * scale
    expected += np.array([300, 100]) - 0.5  # the texture's edge is the frame pixels' edge
    found = pixels[np.argsort(ids)][:4]
    assert np.abs(found - expected).max() < 2.0  # ArUco's outline leans onto the corner squares (targets.aruco_detector)


def test_target_corner_coverage_is_the_sdk_reports(tmp_path):
    """Two frames of cam0 (one at half size) and of cam1 (the grid moved, half its tags hidden):
    each camera's corners, and the pair's (the corners both saw in one frame, in each camera's
    image), bucketed as the SDK report buckets them."""
    calibration = _calibration(example())
    frames = {"cam0_0001.png": _target_frame(), "cam0_0002.png": cv2.resize(_target_frame(at=(700, 250)), (640, 400),
                                                                           interpolation=cv2.INTER_AREA),
              # a small grid twice on 3 x 3 buckets of 80 px: 16 corners a bucket a frame, some full at 30
              "cam0_0003.png": _target_frame(at=(400, 320), side=240), "cam0_0004.png": _target_frame(at=(400, 320), side=240)}
    for name, at in (("cam1_0001.png", (200, 120)), ("cam1_0002.png", (650, 280))):
        frame = _target_frame(at=at)
        frame[:, at[0] + 250:] = 255  # the right half of the grid hidden
        frames[name] = frame
    for name, frame in frames.items():
        cv2.imwrite(str(tmp_path / name), frame)
    images = report.assign_images(calibration, [str(tmp_path / n) for n in frames])
    assert [(i.camera, i.frame) for i in images] == [(0, "cam*_0001.png"), (0, "cam*_0002.png"), (0, "cam*_0003.png"),
                                                    (0, "cam*_0004.png"), (1, "cam*_0001.png"), (1, "cam*_0002.png")]
    numbers = report.image_numbers(calibration, images)
    assert [i["corners"] for i in numbers["images"]][:4] == [144] * 4
    assert list(numbers["coverage"]) == ["cam0", "cam1", "cam0-cam1", "cam1-cam0"]
    # the corners by hand: OpenCV's detector, ids 4 * tag + corner, calibrated pixels
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11),
                                       cv2.aruco.DetectorParameters())
    seen = {}
    for number, (name, frame) in enumerate(frames.items()):
        corners, ids, _ = detector.detectMarkers(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))
        scale = 1280 / frame.shape[1]
        for tag, quad in zip(ids.ravel(), corners):
            for k, (x, y) in enumerate(quad.reshape(4, 2)):
                seen[(int(name[3]), int(name[5:9]), 4 * int(tag) + k)] = ((x + 0.5) * scale - 0.5, (y + 0.5) * scale - 0.5)
    assert 0 < sum(1 for key in seen if key[0] == 1) < 288
    for name, cameras, full in (("cam0", [0], 30), ("cam1", [1], 30), ("cam0-cam1", [0, 1], 20),
                                ("cam1-cam0", [1, 0], 20)):
        if len(cameras) == 1:
            pixels = [xy for (cam, _f, _c), xy in seen.items() if cam == cameras[0]]
        else:  # both saw the corner in one frame: where the second camera of the name saw it
            pixels = [xy for (cam, f, c), xy in seen.items() if cam == cameras[1] and (cameras[0], f, c) in seen]
        counts, fraction = _sdk_buckets(pixels, 1280, 800, full)
        cover = numbers["coverage"][name]
        assert cover["cameraInds"] == cameras and cover["in_image_of"] == cameras[-1]
        assert np.array_equal(cover["counts"], counts) and cover["corners"] == len(pixels) > 0
        assert cover["bucketsCoverage"] == fraction and cover["buckets"] == 160 and cover["bucketFullCount"] == full
        assert cover["threshold"] == (0.8 if len(cameras) == 1 else 0.7) and cover["passed"] is (fraction >= cover["threshold"])
    assert numbers["coverage"]["cam0-cam1"]["corners"] == numbers["coverage"]["cam1-cam0"]["corners"]
    assert numbers["coverage"]["cam0"]["frames_with_target"] == 4
    # a threshold right at a figure passes (>=), a hair above fails
    fraction = numbers["coverage"]["cam0"]["bucketsCoverage"]
    assert fraction > 0
    for threshold, passed in ((fraction, True), (fraction + 1e-9, False)):
        limits = report.SdkThresholds(coverage_threshold_monocular=threshold)
        assert report.image_numbers(calibration, images, limits=limits)["coverage"]["cam0"]["passed"] is passed
    # the report's verdicts: the SDK report's coverage fails (two frames fill few buckets), the manual has no base
    whole = report.compute(calibration, images=images)
    assert whole["sdk_report"]["passed"] is False and whole["passed"] is True
    assert [c["name"] for c in whole["sdk_report"]["coverage"]] == list(numbers["coverage"])
    assert report.compute(calibration, images=images, thresholds=report.Thresholds(require_sdk_report=True))["passed"] is False
    figures = report_figures.image_figures(calibration, images, numbers)
    assert [f.key for f in figures] == [f"image-{i}" for i in range(6)] + [
        "coverage-cam0", "coverage-cam1", "coverage-cam0-cam1", "coverage-cam1-cam0"]
    assert all(cv2.imdecode(np.frombuffer(f.png, np.uint8), cv2.IMREAD_COLOR) is not None for f in figures)


def test_bad_images_are_refused_naming_the_file(tmp_path):
    calibration = _calibration(example())
    (tmp_path / "cam0_text.png").write_text("not a picture")
    cv2.imwrite(str(tmp_path / "cam0_square.png"), np.zeros((100, 100, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "cam5.png"), np.zeros((800, 1280, 3), np.uint8))
    for name, message in (("cam0_text.png", "cam0_text.png: --images: not an image OpenCV can read"),
                          ("cam0_square.png", "cam0_square.png: --images: is 100x100, camera 0 is 1280x800"),
                          ("cam5.png", "cam5.png: --images: names camera 5, the calibration has 2"),
                          ("cam0_missing.png", "cam0_missing.png: --images: cannot read: No such file")):
        with pytest.raises(CalibrationError, match=message):
            report.assign_images(calibration, [str(tmp_path / name)])


def test_stereo_check_hook_takes_figures_paths_and_numbers(tmp_path):
    """The shape issue 9's ``stereo_check(...)`` returns: numbers at the top, figures as arrays
    or image paths (nested), and ``passed``."""
    pair = np.full((120, 320, 3), 200, np.uint8)
    cv2.imwrite(str(tmp_path / "matches.png"), pair)
    result = {"vertical_disparity_rms_px": 0.07, "vertical_disparity_median_px": 0.05, "matches": 812,
              "passed": False, "figures": {"pair": pair, "histogram": str(tmp_path / "matches.png")},
              "images": {"left_rectified": tmp_path / "matches.png"}, "per_match_dy": [0.1, -0.2]}
    section, figures = report_figures.stereo_section(result)
    assert section["numbers"] == {"vertical_disparity_rms_px": 0.07, "vertical_disparity_median_px": 0.05,
                                  "matches": 812, "passed": False}
    assert section["figures"] == ["pair", "histogram", "left rectified"] and section["passed"] is False
    assert all(cv2.imdecode(np.frombuffer(f.png, np.uint8), cv2.IMREAD_COLOR).shape == (120, 320, 3) for f in figures)
    calibration = _calibration(example())
    numbers, page = report_page.make(calibration, source="calibration.json", command="calibration report test",
                                     stereo_check=result)
    assert numbers["passed"] is False and numbers["stereo_check"]["numbers"]["matches"] == 812
    assert page.count('id="fig-stereo-') == 3 and 'data-key="stereo_check.numbers.matches" data-value="812"' in page
    with pytest.raises(CalibrationError, match="stereo_check.figures.broken: cannot read the image"):
        report_figures.stereo_section({"figures": {"broken": str(tmp_path / "missing.png")}})


@pytest.mark.parametrize("model, count", MODELS, ids=[f"{m}-{n}" for m, n in MODELS])
def test_every_model_makes_a_whole_page(model, count):
    """One camera of each model and coefficient count: the numbers, three figures that decode,
    and a page without a stereo pair (no baseline, no vergence)."""
    doc = model_document(model, count)
    doc["cameras"] = doc["cameras"][:1]
    numbers, page = report_page.make(_calibration(doc), source="one.json", command="calibration report one.json")
    camera = numbers["cameras"][0]
    assert camera["model"] == model and len(camera["coefficients"]) == count
    fov = camera["field_of_view"]
    spans = [fov[f"{k}_degrees"] for k in ("horizontal", "vertical", "diagonal")]
    assert 0 < fov["vertical_degrees"] < fov["horizontal_degrees"] and max(spans) <= fov["widest_field_degrees"] + 1e-6
    assert fov["widest_field_degrees"] <= fov["valid_field_degrees"] + 1e-6
    # a corner past the fold-back of the radial polynomial (brown-conrady 5 here) has no ray: the
    # diagonal then ends at the valid region's edge, else it is the widest span
    if fov["limited_by_valid_region"]["diagonal"]:
        assert fov["widest_field_degrees"] == pytest.approx(fov["valid_field_degrees"], abs=1e-3)
    else:
        assert fov["diagonal_degrees"] > fov["horizontal_degrees"]
    assert numbers["rig"]["baseline_mm"] is None and numbers["rig"]["vergence_degrees"] is None
    assert numbers["rig"]["overlap"] is None and "overlap" not in page
    assert numbers["passed"] is True and numbers["changes"] is None
    figures = re.findall(r'<figure id="fig-([^"]+)"><img alt="[^"]*" src="data:image/png;base64,([^"]+)"', page)
    assert [key for key, _ in figures] == ["cam0-distortion", "cam0-radial", "cam0-valid-region"]
    for _key, data in figures:
        assert cv2.imdecode(np.frombuffer(base64.b64decode(data), np.uint8), cv2.IMREAD_COLOR).shape[1] >= 640
    assert "No base calibration: nothing to check" in page and "baseline" not in page


def test_checkerboard_corners_from_a_kalibr_target(tmp_path):
    from addon.calibration.formats import kalibr_target

    target_path = tmp_path / "checkerboard.yaml"
    kalibr_target.dump(kalibr_target.Checkerboard(7, 5, 0.03, 0.03), target_path)  # 7 x 5 inner corners
    frame = np.full((800, 1280), 255, np.uint8)
    for row in range(6):
        for col in range(8):
            if (row + col) % 2 == 0:
                frame[200 + row * 60:260 + row * 60, 400 + col * 60:460 + col * 60] = 0
    cv2.imwrite(str(tmp_path / "cam1_board.png"), frame)
    calibration = _calibration(example())
    images = report.assign_images(calibration, [str(tmp_path / "cam1_board.png")])
    numbers = report.image_numbers(calibration, images, kalibr_target.load(target_path))
    corners = np.asarray(numbers["images"][0]["corner_pixels"])
    assert len(corners) == 35 and list(numbers["coverage"]) == ["cam1"]
    # inner corners where the squares meet, at pixel edges (x = 460 + 60 i - 0.5), to a tenth of a pixel
    xs, ys = np.unique(np.round(corners[:, 0], 0)), np.unique(np.round(corners[:, 1], 0))
    assert np.abs(np.sort(corners[:, 0]).reshape(7, 5) - (459.5 + 60 * np.arange(7))[:, None]).max() < 0.1
    assert np.abs(np.sort(corners[:, 1]).reshape(5, 7) - (259.5 + 60 * np.arange(5))[:, None]).max() < 0.1
    assert len(xs) == 7 and len(ys) == 5
    # without the target file, a checkerboard holds no AprilTag
    assert report.image_numbers(calibration, images)["images"][0]["corners"] == 0


def test_the_output_frame_says_how_far_its_forward_and_down_are_from_cam0():
    doc = example()
    frd_on_cam0 = np.array([[0, 0, 1, 0.1], [1, 0, 0, 0], [0, 1, 0, 0.02], [0, 0, 0, 1]]) @ np.array(
        doc["cameras"][0]["imuToCamera"])
    tilt = np.eye(4)
    tilt[:3, :3] = rotation(0.0, math.radians(4.6), 0.0)  # about the output's Y (right): forward and down tilt
    for imu_to_output, expected in ((frd_on_cam0, 0.0), (tilt @ frd_on_cam0, 4.6)):
        doc["imuToOutput"] = imu_to_output.tolist()
        numbers, page = report_page.make(_calibration(doc), source="frd.json", command="calibration report frd.json")
        axes = numbers["rig"]["output_axes"]
        assert axes["forward_to_camera_z_deg"] == pytest.approx(expected, abs=1e-6)
        assert axes["down_to_camera_y_deg"] == pytest.approx(expected, abs=1e-6)
        assert 'data-key="rig.output_axes.forward_to_camera_z_deg"' in page
    del doc["imuToOutput"]
    numbers, _page = report_page.make(_calibration(doc), source="none.json", command="calibration report none.json")
    assert numbers["rig"]["output_axes"] is None
