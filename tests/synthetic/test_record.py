"""Synthetic calibration recordings (``calibration record`` and the operator), checked the way a
calibration team would check them: the files parse, OpenCV finds the target, OpenCV's own
calibration recovers the truth, and the IMU integrates back to the ground-truth trajectory.

Two short recordings are rendered once per module (with real Blender and Cycles) and shared:
a Kannala-Brandt-4 camera in front of an AprilGrid (rendered as two shards and a resume), and a
Brown-Conrady stereo pair in front of a checkerboard, with a camera-IMU time offset.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from blender_helpers import emissive_material
from samples import EXAMPLE, same_bits

from addon.synthetic import recording, targets, trajectory
from addon.synthetic.preview import scaled_camera
from addon.calibration import document
from addon.lenses.camera_models import camera_model_from_json
from addon.errors import CalibrationError
from addon.geometry.transforms import rotation_angle
from addon.calibration.formats import kalibr, kalibr_target

SAMPLES = 8  # Cycles samples: the fisheye's corners need the antialiasing
STEREO_SAMPLES = 6
LENGTH, FPS = 10.0, 2.0  # 20 frames, well spread over every motion channel
IMU_RATE = 500.0
TIME_OFFSET = 0.004


def _handler_json(handler, args) -> tuple[int, dict]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = handler([*map(str, args), "--json"])
    return code, json.loads(out.getvalue())  # one JSON document, nothing else on stdout


def _kb4_calibration() -> dict:
    """The manual's cam0 at 480 x 300 (0.375 of its resolution, pixel centres kept)."""
    doc = json.loads(EXAMPLE.read_text())
    return {"cameras": [scaled_camera(doc["cameras"][0], 0.375)]}


def _rotation(axis, degrees):
    return cv2.Rodrigues(np.asarray(axis, dtype=np.float64) * math.radians(degrees))[0]


CAM0_TO_CAM1 = np.eye(4)
CAM0_TO_CAM1[:3, :3] = _rotation([0.3, 1.0, 0.2], 1.5)
CAM0_TO_CAM1[:3, 3] = [-0.08, 0.0015, 0.002]


def _stereo_calibration() -> dict:
    imu_to_cam0 = np.eye(4)
    imu_to_cam0[:3, :3] = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]) @ _rotation([1, 0, 0], 2.0)
    imu_to_cam0[:3, 3] = [0.01, -0.005, 0.02]
    imu_to_cam1 = CAM0_TO_CAM1 @ imu_to_cam0

    def camera(model, fx, fy, cx, cy, coefficients, imu_to_camera, scale=1.6):  # 640 x 480
        return {"imageWidth": round(400 * scale), "imageHeight": round(300 * scale), "focalLengthX": fx * scale,
                "focalLengthY": fy * scale, "principalPointX": cx * scale, "principalPointY": cy * scale,
                "model": model, "distortionCoefficients": coefficients, "imuToCamera": imu_to_camera.tolist()}

    # radial distortion only (the 3-coefficient pinhole, and Brown-Conrady without tangential terms)
    # wide lenses (86 degrees across) pin the principal points, on which T_0->1's rotation hangs
    return {"cameras": [camera("pinhole", 215.0, 214.4, 201.3, 148.6, [-0.16, 0.04, 0.0], imu_to_cam0),
                        camera("brown-conrady", 216.3, 216.0, 198.2, 151.4, [-0.13, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                               imu_to_cam1)]}


APRILGRID = "target_type: 'aprilgrid'\ntagCols: 4\ntagRows: 3\ntagSize: 0.05\ntagSpacing: 0.3\n"
CHECKERBOARD = ("target_type: 'checkerboard'\ntargetCols: 9\ntargetRows: 6\ncolSpacingMeters: 0.03\n"
                "rowSpacingMeters: 0.03\n")


@pytest.fixture(scope="module")
def kb4(extension, tmp_path_factory):
    """Rendered as two shards (frames 0:8 and 8:20), then run again: nothing left to render."""
    folder = tmp_path_factory.mktemp("kb4")
    (folder / "calibration.json").write_text(json.dumps(_kb4_calibration()))
    (folder / "aprilgrid.yaml").write_text(APRILGRID)
    out = folder / "recording"
    args = ["record", folder / "calibration.json", "--target", folder / "aprilgrid.yaml", "-o", out, "--length", LENGTH,
            "--fps", FPS, "--seed", 3, "--samples", SAMPLES, "--quick", "--no-room"]  # the target alone, sharp
    reports = []
    for frames in (["--frames", "0:8"], ["--frames", "8:"], []):
        code, report = _handler_json(extension.blender.cli.cli_handler, args + frames)
        assert code == 0, report
        reports.append(report["files"][0])
    return out, reports


@pytest.fixture(scope="module")
def stereo(extension, tmp_path_factory):
    folder = tmp_path_factory.mktemp("stereo")
    (folder / "calibration.json").write_text(json.dumps(_stereo_calibration()))
    (folder / "checkerboard.yaml").write_text(CHECKERBOARD)
    out = folder / "recording"
    code, report = _handler_json(extension.blender.cli.cli_handler, [
        "record", folder / "calibration.json", "--target", folder / "checkerboard.yaml", "-o", out, "--length", LENGTH,
        "--fps", FPS, "--seed", 1, "--samples", STEREO_SAMPLES, "--time-offset", TIME_OFFSET, "--quick", "--no-room"])
    assert code == 0, report
    return out, report["files"][0]


# --------------------------------------------------------------------------------------------
# reading a recording back


def _lines(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "data.jsonl").read_text().splitlines()]


def _frames(out: Path, camera: int) -> list[tuple[int, np.ndarray]]:
    rows = (out / "mav0" / f"cam{camera}" / "data.csv").read_text().splitlines()[1:]
    frames = []
    for row in rows:
        ns, name = row.split(",")
        frames.append((int(ns), cv2.imread(str(out / "mav0" / f"cam{camera}" / "data" / name), cv2.IMREAD_GRAYSCALE)))
    return frames


@functools.lru_cache(maxsize=4)  # read once per recording (5001 rows); the arrays are only read
def _ground_truth(out: Path) -> tuple[np.ndarray, np.ndarray]:
    """IMU times (s) and IMU-to-world poses (N, 4, 4) from trajectory.csv."""
    rows = np.loadtxt(out / "trajectory.csv", delimiter=",", comments="#")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    for i, row in enumerate(rows):
        poses[i, :3, :3] = trajectory.rotation_from_quaternion(row[4:8])
        poses[i, :3, 3] = row[1:4]
    return rows[:, 0] / 1e9, poses


def _true_pixels(out: Path, camera: int, frame: int, points_target: np.ndarray) -> np.ndarray:
    info = json.loads((out / "recording.json").read_text())
    calibration = json.loads((out / "calibration.json").read_text())["cameras"][camera]
    times, poses = _ground_truth(out)
    t_true = (frame + 0.5) / info["fps"]
    i = int(np.argmin(np.abs(times - t_true)))
    assert abs(times[i] - t_true) < 1e-9  # a frame falls on an IMU sample here
    world_to_camera = np.array(calibration["imuToCamera"]) @ np.linalg.inv(poses[i])
    target_to_camera = world_to_camera @ np.array(info["targetToWorld"])
    points = points_target @ target_to_camera[:3, :3].T + target_to_camera[:3, 3]
    return camera_model_from_json(calibration).project(points)


def _detect_aprilgrid(gray, grid):
    """(object points, refined pixels, tag ids) of the tags found, or None."""
    corners, ids = targets.detect_tags(gray)
    if ids is None:
        return None
    # ArUco's corners lean outwards onto Kalibr's corner squares; every tag corner is a saddle
    # point between them, which cornerSubPix finds (as Kalibr refines its corners), in a window
    # that stays within the corner square (small on a tag seen at a slant). A corner that left
    # its window found another saddle: the tag is dropped (as Kalibr drops a tag whose
    # refinement moved too far)
    object_points, refined, kept = [], [], []
    for quad, tag_id in zip(corners, ids.ravel()):
        quad = quad.reshape(4, 2)
        edge = np.linalg.norm(quad - np.roll(quad, 1, axis=0), axis=1).min()
        half = int(np.clip(0.5 * edge * grid.tag_spacing, 2, 5))
        better = cv2.cornerSubPix(gray, quad.reshape(-1, 1, 2).copy(), (half, half), (-1, -1),
                                  (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)).reshape(4, 2)
        if np.abs(better - quad).max() > half:
            continue
        object_points.append(targets.aruco_object_points(grid, tag_id))
        refined.append(better)
        kept.append(int(tag_id))
    if not kept:
        return None
    return np.concatenate(object_points), np.concatenate(refined), kept


def _detect_checkerboard(gray, board, truth_pixels):
    found, corners = cv2.findChessboardCorners(gray, (board.target_cols, board.target_rows),
                                               flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        return None
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)).reshape(-1, 2)
    # OpenCV may start at any end of the board: take the order the true projection says
    grid = corners.reshape(board.target_rows, board.target_cols, 2)
    orders = [grid, grid[::-1], grid[:, ::-1], grid[::-1, ::-1]]
    errors = [np.abs(o.reshape(-1, 2) - truth_pixels).max() for o in orders]
    if min(errors) > 2.0:  # a corner taken for another: not a detection
        return None
    return orders[int(np.argmin(errors))].reshape(-1, 2)


# --------------------------------------------------------------------------------------------
# the SDK format


def test_sdk_recording_is_well_formed(kb4):
    out, reports = kb4
    lines = _lines(out)  # every line parses
    times = [line["time"] for line in lines]
    assert times == sorted(times)
    frames = [line for line in lines if "frames" in line]
    count = int(LENGTH * FPS)
    assert [f["number"] for f in frames] == list(range(count))  # one frames line per frame
    assert all(f["frames"] == [{"cameraInd": 0, "time": f["time"]}] for f in frames)
    assert np.allclose([f["time"] for f in frames], (np.arange(count) + 0.5) / FPS, atol=1e-12, rtol=0)
    for kind in ("accelerometer", "gyroscope"):
        stamps = np.array([line["time"] for line in lines if line.get("sensor", {}).get("type") == kind])
        assert len(stamps) == int(LENGTH * IMU_RATE) + 1
        assert np.allclose(np.diff(stamps), 1.0 / IMU_RATE, atol=1e-12, rtol=0)  # the rate asked for
    truth = [line for line in lines if "groundTruth" in line]
    assert len(truth) == int(LENGTH * IMU_RATE) + 1
    assert set(truth[0]["groundTruth"]) == {"position", "orientation"}
    # the video: as many frames as frames lines, each the PNG of the EuRoC folder, losslessly
    video = cv2.VideoCapture(str(out / "data.mkv"))
    decoded = []
    while True:
        ok, image = video.read()
        if not ok:
            break
        decoded.append(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
    assert len(decoded) == len(frames)
    for (_ns, png), frame in zip(_frames(out, 0), decoded):
        assert np.array_equal(png, frame)
    calibration = json.loads((out / "calibration.json").read_text())
    assert calibration == _kb4_calibration()  # no time offset: the input's calibration, no shift added
    chain = yaml.safe_load((out / "camchain.yaml").read_text())
    assert same_bits(chain["cam0"]["timeshift_cam_imu"], 0.0)  # Kalibr writes its zero
    assert yaml.safe_load((out / "vio_config.yaml").read_text()) == {"outputCameraPose": True}
    # two shards rendered everything once; the re-run found every frame on disk
    assert [r["rendered"] for r in reports] == [8, count - 8, 0] and reports[2]["skipped"] == count
    assert [r["missing"] for r in reports] == [count - 8, 0, 0] and reports[1]["videos"] == ["data.mkv"]


def test_euroc_layout_and_kalibr_files(stereo):
    out, report = stereo
    calibration = json.loads((out / "calibration.json").read_text())
    truth = _stereo_calibration()
    for camera in truth["cameras"]:
        camera["imuToCameraShiftSeconds"] = TIME_OFFSET  # the SDK's field: frames stamped late by the offset
    assert same_bits(calibration, truth) and report["videos"] == ["data.mkv", "data2.mkv"]
    count = int(LENGTH * FPS)
    stamps = [round(((k + 0.5) / FPS + TIME_OFFSET) * 1e9) for k in range(count)]
    for camera in (0, 1):
        frames = _frames(out, camera)
        assert [ns for ns, _ in frames] == stamps  # stamped at the exposure midpoint + the offset
        assert all(image.shape == (480, 640) for _, image in frames)
        sensor = yaml.safe_load((out / "mav0" / f"cam{camera}" / "sensor.yaml").read_text())
        camera_to_imu = np.array(sensor["T_BS"]["data"]).reshape(4, 4)
        assert np.allclose(camera_to_imu @ np.array(calibration["cameras"][camera]["imuToCamera"]), np.eye(4), atol=1e-12)
        assert sensor["distortion_model"] == "radial-tangential" and sensor["rate_hz"] == FPS
    frames_lines = [line for line in _lines(out) if "frames" in line]
    assert [line["time"] for line in frames_lines] == pytest.approx([s / 1e9 for s in stamps], abs=1e-12)
    assert all([f["cameraInd"] for f in line["frames"]] == [0, 1] for line in frames_lines)  # synchronized
    imu = np.loadtxt(out / "mav0" / "imu0" / "data.csv", delimiter=",", comments="#")
    assert imu.shape == (int(LENGTH * IMU_RATE) + 1, 7)
    camchain = kalibr.load(str(out / "camchain.yaml"))
    for got, want in zip(camchain["cameras"], calibration["cameras"]):
        assert np.allclose(got["imuToCamera"], want["imuToCamera"], atol=1e-15)
    chain = yaml.safe_load((out / "camchain.yaml").read_text())
    for camera in (0, 1):  # Kalibr: t_imu = t_cam + timeshift_cam_imu; the SDK: t_imu = t_cam - shift
        assert same_bits(chain[f"cam{camera}"]["timeshift_cam_imu"], -TIME_OFFSET)
        assert same_bits(camchain["cameras"][camera]["imuToCameraShiftSeconds"],
                         calibration["cameras"][camera]["imuToCameraShiftSeconds"])
    assert kalibr_target.load(str(out / "target.yaml")) == kalibr_target.read_kalibr_target(CHECKERBOARD)
    assert yaml.safe_load((out / "imu.yaml").read_text())["update_rate"] == IMU_RATE


# --------------------------------------------------------------------------------------------
# OpenCV finds the target and recovers the truth


def _intrinsics_errors(camera_matrix, truth: dict) -> list[float]:
    got = [camera_matrix[0, 0], camera_matrix[1, 1], camera_matrix[0, 2], camera_matrix[1, 2]]
    want = [truth["focalLengthX"], truth["focalLengthY"], truth["principalPointX"], truth["principalPointY"]]
    return [abs(g - w) / w for g, w in zip(got, want)]


def _planned_views(out: Path, target) -> list:
    """The planner's ``corner_views`` of a recording, remade from its recording.json."""
    info = json.loads((out / "recording.json").read_text())
    calibration = json.loads((out / "calibration.json").read_text())
    plan = recording.make_plan(document.parse_calibration(calibration), target,
                               trajectory.check_timing(info["length"], info["fps"], info["imuRate"]), info["seed"])
    return trajectory.corner_views(plan.trajectory, calibration, plan.layout, plan.timing.frame_times())


def test_fisheye_calibration_recovers_the_kannala_brandt_lens(kb4):
    """OpenCV finds the tags the planner says a detector finds, and calibrates the lens from them."""
    out, _reports = kb4
    grid = kalibr_target.read_kalibr_target(APRILGRID)
    truth = _kb4_calibration()["cameras"][0]
    view = _planned_views(out, grid)[0]
    planned = view.found[:, trajectory._tag_corners(grid)].all(-1)  # (frames, tags)
    detected = np.zeros_like(planned)
    found, wrong = [], 0
    for k, (_ns, gray) in enumerate(_frames(out, 0)):
        detection = _detect_aprilgrid(gray, grid)
        if detection is None:
            continue
        object_points, pixels, tags = detection
        # a tag whose corners are not where the truth puts them was taken for another
        good = (np.linalg.norm(pixels - _true_pixels(out, 0, k, object_points), axis=1) < 2.0).reshape(-1, 4).all(-1)
        wrong += int((~good).sum())
        detected[k, np.array(tags)[good]] = True
        keep = np.repeat(good, 4)
        if keep.sum() >= 16:
            found.append((object_points[keep], pixels[keep]))
    frames_planned = planned.sum(-1) >= 4
    print(f"fisheye: the planner's tags found {(detected & planned).sum()}/{planned.sum()}, beyond them "
          f"{(detected & ~planned).sum()}, misplaced {wrong}; frames with 4 tags planned {frames_planned.sum()}, "
          f"found {len(found)}")
    assert (detected & planned).sum() >= 0.85 * planned.sum()  # the planner's detectability rule holds
    assert wrong <= 0.02 * detected.sum()
    assert frames_planned.sum() >= 0.75 * len(planned)  # the short recording keeps the tags big enough
    assert len(found) >= 0.9 * frames_planned.sum()
    object_points = [d[0].reshape(-1, 1, 3) for d in found]
    image_points = [d[1].reshape(-1, 1, 2) for d in found]
    rms, camera_matrix, coefficients, _r, _t = cv2.fisheye.calibrate(
        object_points, image_points, (480, 300), None, None,
        flags=cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12))
    errors = _intrinsics_errors(camera_matrix, truth)
    print(f"fisheye: {len(found)}/{len(planned)} frames, rms {rms:.4f} px, fx fy cx cy errors "
          + ", ".join(f"{100 * e:.4f} %" for e in errors) + f", k {coefficients.ravel()}")
    assert rms < 0.3
    assert max(errors) < 0.003


def test_calibrate_and_stereo_calibrate_recover_the_pair(stereo):
    out, _report = stereo
    board = kalibr_target.read_kalibr_target(CHECKERBOARD)
    points = targets.checkerboard_points(board).astype(np.float32)
    truth = _stereo_calibration()["cameras"]
    detected = {}
    for camera in (0, 1):
        frames = _frames(out, camera)
        detected[camera] = [_detect_checkerboard(gray, board, _true_pixels(out, camera, k, points))
                            for k, (_ns, gray) in enumerate(frames)]
        print(f"cam{camera}: the board found in {sum(d is not None for d in detected[camera])} of {len(frames)} frames")
        assert sum(d is not None for d in detected[camera]) >= 0.9 * len(frames)
    results = []
    for camera in (0, 1):
        views = [d.astype(np.float32) for d in detected[camera] if d is not None]
        rms, camera_matrix, coefficients, _r, _t = cv2.calibrateCamera(
            [points] * len(views), views, (400, 300), None, None, flags=cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
            criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12))
        errors = _intrinsics_errors(camera_matrix, truth[camera])
        print(f"cam{camera}: {len(views)} frames, rms {rms:.4f} px, fx fy cx cy errors "
              + ", ".join(f"{100 * e:.4f} %" for e in errors) + f", k1 k2 p1 p2 {coefficients.ravel()[:4]}")
        assert rms < 0.3
        assert max(errors) < 0.003
        results.append((camera_matrix, coefficients))
    both = [k for k in range(len(detected[0])) if detected[0][k] is not None and detected[1][k] is not None]
    # jointly: both cameras' intrinsics refined with the pair (started from their own calibrations)
    rms, *_cams, rotation, translation, _e, _f = cv2.stereoCalibrate(
        [points] * len(both), [detected[0][k].astype(np.float32) for k in both],
        [detected[1][k].astype(np.float32) for k in both], results[0][0], results[0][1], results[1][0], results[1][1],
        (400, 300), flags=cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12))
    angle = math.degrees(np.linalg.norm(cv2.Rodrigues(rotation @ CAM0_TO_CAM1[:3, :3].T)[0]))
    offset = np.linalg.norm(translation.ravel() - CAM0_TO_CAM1[:3, 3])
    print(f"stereo: {len(both)} frames, rms {rms:.4f} px, T_0->1 rotation error {angle:.5f} deg, "
          f"translation error {offset * 1000:.4f} mm")
    assert angle < 0.1
    assert offset < 0.001


# --------------------------------------------------------------------------------------------
# the IMU against the ground truth


def _rotation_over_two_steps(omega0, omega1, omega2, dt):
    """The rotation over two sample steps from the body rates at their ends and middle: 4th-order
    Magnus (Simpson's rule and the commutator term), ``R(t + 2 dt) = R(t) Exp(theta)``."""
    h = 2.0 * dt
    theta = h / 6.0 * (omega0 + 4.0 * omega1 + omega2) + h * h / 12.0 * np.cross(omega0, omega2)
    return cv2.Rodrigues(theta)[0]


def test_gyroscope_integrates_to_the_relative_rotation(kb4):
    out, _reports = kb4
    lines = _lines(out)
    gyro = np.array([l["sensor"]["values"] for l in lines if l.get("sensor", {}).get("type") == "gyroscope"])
    times, poses = _ground_truth(out)
    worst = 0.0
    for a, b in ((0, 1), (5, 6), (11, 12), (14, 15)):
        i0, i1 = (int(round((k + 0.5) / FPS * IMU_RATE)) for k in (a, b))  # frames a and b: on IMU samples here
        assert (i1 - i0) % 2 == 0
        rotation = np.eye(3)
        for i in range(i0, i1, 2):
            rotation = rotation @ _rotation_over_two_steps(gyro[i], gyro[i + 1], gyro[i + 2], 1.0 / IMU_RATE)
        relative = poses[i0, :3, :3].T @ poses[i1, :3, :3]
        error = rotation_angle(rotation.T @ relative)  # (cv2.Rodrigues reads angles below 1e-5 as 0)
        angle = rotation_angle(relative)
        assert angle > 0.02  # the rig did turn
        worst = max(worst, error)
    print(f"gyro integration: worst error {worst:.3g} rad")
    assert worst < 1e-6


def test_accelerometer_is_the_second_derivative_plus_gravity(kb4):
    out, _reports = kb4
    lines = _lines(out)
    accel = np.array([l["sensor"]["values"] for l in lines if l.get("sensor", {}).get("type") == "accelerometer"])
    times, poses = _ground_truth(out)
    dt = 1.0 / IMU_RATE
    p = poses[:, :3, 3]
    second = (p[2:] - 2.0 * p[1:-1] + p[:-2]) / (dt * dt)
    expected = np.einsum("nji,nj->ni", poses[1:-1, :3, :3], second + [0.0, 0.0, trajectory.GRAVITY])
    error = np.abs(expected - accel[1:-1]).max()
    print(f"accelerometer vs finite differences: {error:.3g} m/s^2 (of {np.abs(accel).max():.2f})")
    assert error < 1e-4
    assert np.ptp(second, axis=0).min() > 0.1  # every translation axis is excited


# --------------------------------------------------------------------------------------------
# the core, without Blender


def test_trajectory_excites_every_axis_and_its_derivatives_are_exact():
    layout = targets.layout(kalibr_target.read_kalibr_target(APRILGRID))
    timing = trajectory.check_timing(LENGTH, FPS, IMU_RATE)
    path = trajectory.make_trajectory(_kb4_calibration(), layout, 3, timing.frame_times())
    t = np.linspace(0.0, LENGTH, 801)
    h = 1e-4
    now, ahead, behind = path.motion(t), path.motion(t + h), path.motion(t - h)
    assert np.abs((ahead.position - behind.position) / (2 * h) - now.velocity).max() < 1e-6
    assert np.abs((ahead.position - 2 * now.position + behind.position) / h**2 - now.acceleration).max() < 1e-5
    d_rotation = (ahead.rotation - behind.rotation) / (2 * h)
    skew = np.einsum("nij,nkj->nik", d_rotation, now.rotation)
    omega = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1)
    assert np.abs(omega - now.angular_velocity).max() < 1e-6
    gyro = now.gyroscope()
    assert (np.ptp(gyro, axis=0) > 0.3).all()  # every rotation axis, in the IMU frame
    assert (np.ptp(now.position, axis=0) > 0.05).all()  # every translation axis
    rest = trajectory.Motion(np.eye(4)[None], np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
    assert np.allclose(rest.accelerometer(), [[0.0, 0.0, trajectory.GRAVITY]])  # at rest, level: +g up


def test_imu_noise_from_kalibr_yaml(tmp_path):
    path = tmp_path / "imu.yaml"
    path.write_text("rostopic: /imu0\nupdate_rate: 200.0\naccelerometer_noise_density: 2.0e-3\n"
                    "accelerometer_random_walk: 3.0e-4\ngyroscope_noise_density: 1.7e-4\ngyroscope_random_walk: 2.0e-5\n")
    noise = trajectory.load_imu_noise(str(path))
    rate, n = 200.0, 200_000
    zeros = np.zeros((n, 3))
    gyro, accel, gyro_bias, accel_bias = noise.apply(zeros, zeros, rate, seed=5)
    white = np.diff(gyro - gyro_bias, axis=0).std() / math.sqrt(2.0)
    assert white == pytest.approx(1.7e-4 * math.sqrt(rate), rel=0.02)
    assert (accel - accel_bias).std() == pytest.approx(2.0e-3 * math.sqrt(rate), rel=0.02)
    assert np.diff(accel_bias, axis=0).std() == pytest.approx(3.0e-4 / math.sqrt(rate), rel=0.02)
    again = noise.apply(zeros, zeros, rate, seed=5)[0]
    assert np.array_equal(gyro, again)  # the seed decides
    path.write_text("accelerometer_noise_density: 2.0e-3\naccelerometer_random_walk: -1\n"
                    "gyroscope_noise_density: 1.7e-4\ngyroscope_random_walk: 2.0e-5\n")
    with pytest.raises(CalibrationError, match=r"imu\.yaml: accelerometer_random_walk: must not be negative"):
        trajectory.load_imu_noise(str(path))
    path.write_text("accelerometer_noise_density: 2.0e-3\ngyroscope_noise_density: 1.7e-4\ngyroscope_random_walk: 2\n")
    with pytest.raises(CalibrationError, match=r"imu\.yaml: accelerometer_random_walk: missing field"):
        trajectory.load_imu_noise(str(path))


def test_target_textures_are_what_opencv_detects():
    grid = kalibr_target.read_kalibr_target(APRILGRID)
    layout = targets.layout(grid)
    scale = 8
    image = cv2.resize(layout.texture, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    corners, ids, _ = targets.aruco_detector().detectMarkers(image)
    assert sorted(ids.ravel()) == list(range(12))
    corners = cv2.cornerSubPix(image, np.concatenate(corners).reshape(-1, 1, 2), (3, 3), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)).reshape(-1, 4, 2)
    x0, _y0, _x1, y1 = layout.extent
    texel = (layout.extent[2] - x0) / layout.texture.shape[1]
    for tag_id, found in zip(ids.ravel(), corners):
        points = targets.aruco_object_points(grid, tag_id)
        pixels = np.column_stack([(points[:, 0] - x0) / texel, (y1 - points[:, 1]) / texel]) * scale - 0.5
        assert np.abs(found - pixels).max() < 0.05  # the corners where the layout says
    assert set(map(tuple, np.round(layout.points[:, :2], 12))) == {
        tuple(np.round(p[:2], 12)) for i in range(12) for p in targets.aruco_object_points(grid, i)}
    board = kalibr_target.read_kalibr_target(CHECKERBOARD)
    layout = targets.layout(board)
    image = cv2.resize(layout.texture, None, fx=20, fy=20, interpolation=cv2.INTER_NEAREST)
    found, corners = cv2.findChessboardCorners(image, (9, 6))
    assert found and len(corners) == 54 == len(layout.points)


def test_bad_options_are_refused_by_name():
    timing = trajectory.check_timing(2.0, 10.0, 500.0)
    assert list(trajectory.parse_frames("5:", timing.frame_count)) == list(range(5, 20))
    for text in ("9:3", "0:21", "a:b", "4", "-1:3"):
        with pytest.raises(CalibrationError, match=r"^--frames: "):
            trajectory.parse_frames(text, timing.frame_count)
    for args, option in (((0, 10, 500), "--length"), ((2, -1, 500), "--fps"), ((2, 10, float("nan")), "--imu-rate"),
                         ((2, 10, 1e9), "--imu-rate"), ((0.01, 10, 500), "--length")):
        with pytest.raises(CalibrationError, match=f"^{option}: "):
            trajectory.check_timing(*args)


def test_record_command_refuses_bad_input_and_writes_nothing(extension, tmp_path, capfd):
    handler = extension.blender.cli.cli_handler
    (tmp_path / "aprilgrid.yaml").write_text(APRILGRID)
    (tmp_path / "bad-target.yaml").write_text("target_type: 'aprilgrid'\ntagCols: 4\ntagRows: 3\ntagSpacing: 0.3\n")
    (tmp_path / "bad-imu.yaml").write_text("gyroscope_noise_density: fast\n")
    out = tmp_path / "recording"
    base = ["record", EXAMPLE, "-o", out]
    for extra, expected in (
            (["--target", tmp_path / "bad-target.yaml"], "bad-target.yaml: tagSize: missing field"),
            (["--target", tmp_path / "aprilgrid.yaml", "--imu-noise", tmp_path / "bad-imu.yaml"],
             "bad-imu.yaml: accelerometer_noise_density: missing field"),
            (["--target", tmp_path / "aprilgrid.yaml", "--frames", "50:10"], "--frames: "),
            (["--target", tmp_path / "aprilgrid.yaml", "--imu-rate", "-500"], "--imu-rate: must be a positive number"),
            (["--target", tmp_path / "aprilgrid.yaml", "--fps", "0"], "--fps: must be a positive number")):
        code = handler([*map(str, base + extra), "--json"])
        captured = capfd.readouterr()
        report = json.loads(captured.out)
        assert code == 1 and not report["passed"], captured.out
        error = report["files"][0]["error"]
        assert expected in ": ".join(p for p in (error["file"], error["path"], error["message"]) if p)
        assert not out.exists()  # refused before anything is written
    (tmp_path / "imu.yaml").write_text("update_rate: 200.0\naccelerometer_noise_density: 2.0e-3\n"
                                       "accelerometer_random_walk: 3.0e-4\ngyroscope_noise_density: 1.7e-4\n"
                                       "gyroscope_random_walk: 2.0e-5\n")
    code, report = _handler_json(handler, ["validate", tmp_path / "imu.yaml", tmp_path / "bad-imu.yaml"])
    assert code == 1 and [f["ok"] for f in report["files"]] == [True, False]  # validate reads imu.yaml too
    assert report["files"][1]["error"]["path"] == "accelerometer_noise_density"
    capfd.readouterr()
    code = handler([*map(str, base), "--json"])  # no --target: a usage error
    captured = capfd.readouterr()
    assert code == 2 and "--target" in json.loads(captured.out)["usage_error"]


def test_operator_records_the_rig_in_its_scene_with_cad_parts_occluding(bpy_scene, tmp_path):
    """A CAD part under the rig hides part of cam0's view in the frames; afterwards the scene is
    as it was (the rig where it stood, no target, no preview images)."""
    from blender_helpers import data_snapshot

    bpy = bpy_scene
    doc = _kb4_calibration()
    camera = doc["cameras"][0]
    for key in ("focalLengthX", "focalLengthY", "principalPointX", "principalPointY"):
        camera[key] = (camera[key] + 0.5) / 3.0 - 0.5 if key.startswith("principal") else camera[key] / 3.0
    camera.update(imageWidth=160, imageHeight=100)
    path = tmp_path / "small.json"
    path.write_text(json.dumps(doc))
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
    imu = bpy.data.objects["imu"]
    cam0 = bpy.data.objects["cam0"]
    # a grey emissive block 3 cm in front of cam0's lower half, parented to the IMU like a housing
    bpy.ops.mesh.primitive_cube_add(size=1.0)
    part = bpy.context.active_object
    part.name = "housing"
    part.data.materials.append(emissive_material(bpy, "housing", color=(0.2, 0.2, 0.2, 1.0)))
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    camera_to_world = np.array(cam0.matrix_world) @ flip  # OpenCV camera frame
    block = np.eye(4)
    block[:3, :3] = np.diag([0.2, 0.02, 0.005])
    block[:3, 3] = [0.0, 0.012, 0.03]  # below the optical axis (OpenCV Y down), 3 cm ahead
    from mathutils import Matrix
    part.matrix_world = Matrix((camera_to_world @ block).tolist())
    part.parent = imu
    part.matrix_parent_inverse = imu.matrix_world.inverted()
    bpy.context.view_layer.objects.active = imu
    (tmp_path / "aprilgrid.yaml").write_text(APRILGRID)
    before_pose = np.array(imu.matrix_world)
    before = data_snapshot(bpy)
    out = tmp_path / "recording"
    assert bpy.ops.calibration.record(directory=str(out), target=str(tmp_path / "aprilgrid.yaml"), length=1.0, fps=2.0,
                                      samples=1, supersample=1.0, exposure=0.0, read_noise=0.0,
                                      gain=0.0) == {"FINISHED"}
    assert data_snapshot(bpy) == before
    assert np.array_equal(np.array(imu.matrix_world), before_pose)
    frames = _frames(out, 0)
    assert len(frames) == 2 and (out / "data.mkv").is_file()
    for _ns, gray in frames:
        lower, upper = gray[70:, :], gray[:30, :]
        housing = round(255 * 0.2 ** (1 / 2.4) * 1.055 - 0.055 * 255)  # 0.2 linear in sRGB
        assert (np.abs(lower.astype(int) - housing) <= 2).mean() > 0.9  # the housing hides the lower part
        assert (np.abs(upper.astype(int) - housing) <= 2).mean() < 0.05


def test_a_millimetre_scene_records_the_same_frames(bpy_scene, tmp_path):
    """The recording is in metres whatever the scene's unit scale: a CAD scene in millimetres
    gives the frames a metre scene gives."""
    bpy = bpy_scene
    doc = _kb4_calibration()
    camera = doc["cameras"][0]
    for key in ("focalLengthX", "focalLengthY"):
        camera[key] /= 3.0
    for key in ("principalPointX", "principalPointY"):
        camera[key] = (camera[key] + 0.5) / 3.0 - 0.5
    camera.update(imageWidth=160, imageHeight=100)
    path = tmp_path / "small.json"
    path.write_text(json.dumps(doc))
    (tmp_path / "aprilgrid.yaml").write_text(APRILGRID)
    frames = {}
    for scale in (1.0, 0.001):
        bpy.ops.wm.read_homefile(use_empty=True)
        bpy.context.scene.unit_settings.scale_length = scale
        assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}
        bpy.context.view_layer.objects.active = bpy.data.objects["imu"]
        out = tmp_path / f"scale-{scale:g}"
        assert bpy.ops.calibration.record(directory=str(out), target=str(tmp_path / "aprilgrid.yaml"), length=0.5,
                                          fps=2.0, samples=1, supersample=1.0, exposure=0.0) == {"FINISHED"}
        frames[scale] = _frames(out, 0)[0][1]
    assert (frames[1.0] < 60).mean() > 0.05  # the target's black is in view
    assert np.abs(frames[1.0].astype(int) - frames[0.001].astype(int)).mean() < 1.0


def test_a_scene_with_the_file_imported_twice_is_refused_naming_the_operator(bpy_scene, extension, tmp_path):
    """``record`` and ``preview`` with ``--scene`` use the scene's rig imported from the file; two
    such rigs are refused (which one is meant cannot be told), each naming its operator."""
    import importlib

    bpy = bpy_scene
    recording = importlib.import_module(extension.__name__ + ".blender.recording")
    preview_render = importlib.import_module(extension.__name__ + ".blender.preview")
    path = tmp_path / "rig.json"
    path.write_text(Path(EXAMPLE).read_text())
    for _ in range(2):
        assert bpy.ops.import_scene.calibration_json(filepath=str(path), update_existing=False) == {"FINISHED"}
    blend = tmp_path / "two.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    (tmp_path / "aprilgrid.yaml").write_text(APRILGRID)
    recorded = recording.record_file(str(path), str(tmp_path / "aprilgrid.yaml"), str(tmp_path / "out"),
                                               scene_blend=str(blend), length=0.5, fps=2.0)
    previewed = preview_render.preview_file(str(path), 0, str(blend), str(tmp_path / "p.png"), samples=1,
                                                      scale=0.1)
    for result, operator in ((recorded, "record one with the operator calibration.record"),
                             (previewed, "render one with the operator calibration.render_preview")):
        assert not result.ok and result.error.file == "rig.json"
        assert result.error.message.startswith("the scene has 2 rigs imported from rig.json (")
        assert result.error.message.endswith(f"): {operator}")
    assert not (tmp_path / "out").exists() and not (tmp_path / "p.png").exists()
