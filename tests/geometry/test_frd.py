"""FRD from gravity: a recording's rest period and a forward pixel (``calibration frd``, the core's
``batch.gravity_frd``), and the CAD scene's FRD (down = the scene's -Z, forward toward a point),
each checked against a truth computed here from the recording's own files or by hand."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from samples import EXAMPLE

from addon import batch
from addon.calibration import document
from addon.calibration.formats import kalibr_target
from addon.errors import CalibrationError
from addon.geometry import gravity, output_frame
from addon.lenses.camera_models import camera_model_from_json
from addon.synthetic import recording, targets, trajectory
from addon.synthetic.preview import scaled_camera

APRILGRID = "target_type: 'aprilgrid'\ntagCols: 4\ntagRows: 3\ntagSize: 0.05\ntagSpacing: 0.3\n"
REST = 1.5  # s at rest before the recorded motion
TILT = 4.6  # degrees: the camera looks this much down from the IMU's level


def _tilted_calibration() -> dict:
    """The manual's cam0 at 160 x 100, its camera pitched ``TILT`` degrees down about its X."""
    doc = json.loads(EXAMPLE.read_text())
    camera = scaled_camera(doc["cameras"][0], 0.125)
    a = math.radians(TILT)
    pitch = np.array([[1, 0, 0, 0], [0, math.cos(a), -math.sin(a), 0], [0, math.sin(a), math.cos(a), 0], [0, 0, 0, 1]])
    camera["imuToCamera"] = (pitch @ np.array(camera["imuToCamera"])).tolist()
    return {"cameras": [camera]}


def _angle(a, b) -> float:
    return math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))


@pytest.fixture(scope="module")
def moving(tmp_path_factory):
    """A recording's files without its frames (``write_metadata``): the trajectory moves from its
    first sample on."""
    folder = tmp_path_factory.mktemp("frd") / "moving"
    calibration = document.parse_calibration(_tilted_calibration())
    target = kalibr_target.read_kalibr_target(APRILGRID)
    plan = recording.make_plan(calibration, target, trajectory.check_timing(3.0, 4.0, 200.0), seed=2)
    recording.write_metadata(plan, str(folder))
    return folder, plan


def _with_rest(moving_folder: Path, out: Path, jitter: float = 0.0) -> Path:
    """The recording with ``REST`` seconds of the device held still at its first pose before it:
    the accelerometer reads gravity's reaction in the IMU frame, the gyroscope nothing (the core's
    ``Motion`` with zero velocity, acceleration and rotation rate); ``jitter`` adds a turn."""
    lines = (moving_folder / "data.jsonl").read_text().splitlines()
    first = next(json.loads(line) for line in lines if "groundTruth" in line)
    q = first["groundTruth"]["orientation"]
    imu_to_world = np.eye(4)
    imu_to_world[:3, :3] = trajectory.rotation_from_quaternion([q["w"], q["x"], q["y"], q["z"]])
    imu_to_world[:3, 3] = [first["groundTruth"]["position"][k] for k in "xyz"]
    rate = json.loads((moving_folder / "recording.json").read_text())["imuRate"]
    times = -REST + np.arange(int(REST * rate)) / rate
    n = len(times)
    still = trajectory.Motion(np.repeat(imu_to_world[None], n, axis=0), np.zeros((n, 3)), np.zeros((n, 3)),
                              np.zeros((n, 3)) + [0.0, 0.0, jitter])
    head = []
    for t, accel, gyro in zip(times, still.accelerometer(), still.gyroscope()):
        head.append(json.dumps({"sensor": {"type": "accelerometer", "values": accel.tolist()}, "time": float(t)}))
        head.append(json.dumps({"sensor": {"type": "gyroscope", "values": gyro.tolist()}, "time": float(t)}))
    out.mkdir()
    (out / "data.jsonl").write_text("\n".join(head + lines) + "\n")
    for name in ("calibration.json", "recording.json", "target.yaml"):
        (out / name).write_text((moving_folder / name).read_text())
    return out


def _truth(folder: Path, camera: int = 0):
    """From the recording's own files: the IMU's first pose (ground truth), gravity in the world
    and the target's centre (recording.json, target.yaml); the centre's pixel in ``camera``."""
    info = json.loads((folder / "recording.json").read_text())
    first = next(json.loads(line) for line in (folder / "data.jsonl").read_text().splitlines() if "groundTruth" in line)
    q = first["groundTruth"]["orientation"]
    imu_to_world = np.eye(4)
    imu_to_world[:3, :3] = trajectory.rotation_from_quaternion([q["w"], q["x"], q["y"], q["z"]])
    imu_to_world[:3, 3] = [first["groundTruth"]["position"][k] for k in "xyz"]
    layout = targets.layout(kalibr_target.load(folder / "target.yaml"))
    centre_world = np.array(info["targetToWorld"]) @ np.append(layout.centre, 1.0)
    entry = json.loads((folder / "calibration.json").read_text())["cameras"][camera]
    imu_to_camera = np.array(entry["imuToCamera"])
    centre_camera = (imu_to_camera @ np.linalg.inv(imu_to_world) @ centre_world)[:3]
    pixel = camera_model_from_json(entry).project(centre_camera[None])[0]
    down_imu = imu_to_world[:3, :3].T @ (np.array(info["gravity"]) / np.linalg.norm(info["gravity"]))
    ray_imu = imu_to_camera[:3, :3].T @ (centre_camera / np.linalg.norm(centre_camera))
    return pixel, down_imu, ray_imu, imu_to_camera


def test_gravity_frd_matches_the_recordings_truth(moving, tmp_path):
    folder = _with_rest(moving[0], tmp_path / "rest")
    pixel, down_truth, ray_truth, imu_to_camera = _truth(folder)
    result = batch.gravity_frd(str(folder), 0, pixel.tolist())
    rows = result.imu_to_output[:3, :3]
    assert _angle(rows[2], down_truth) < 0.01
    level = ray_truth - np.dot(ray_truth, down_truth) * down_truth
    assert _angle(rows[0], level) < 0.01
    assert np.abs(rows @ rows.T - np.eye(3)).max() < 1e-14 and np.linalg.det(rows) > 0
    assert np.array_equal(result.imu_to_output[:3, 3], np.zeros(3))  # the origin at the IMU, as calibrate-frd's
    figures = result.figures()
    assert abs(figures["forward_to_camera_z_deg"] - _angle(level, imu_to_camera[2, :3])) < 0.01
    assert abs(figures["down_to_camera_y_deg"] - _angle(down_truth, imu_to_camera[1, :3])) < 0.01
    # the default window: one second from the first sample, both ends in
    assert figures["rest"]["gyroscope_samples"] == int(gravity.DEFAULT_REST_SECONDS * 200.0) + 1
    assert result.calibration.extra["imuForward"] == rows[0].tolist()


def test_a_device_that_moves_is_refused(moving, tmp_path):
    folder, _plan = moving
    with pytest.raises(CalibrationError) as caught:
        batch.gravity_frd(str(folder), 0, (80.0, 50.0))
    assert caught.value.file == "data.jsonl" and caught.value.path == "gyroscope", str(caught.value)
    turning = _with_rest(folder, tmp_path / "turning", jitter=0.2)
    with pytest.raises(CalibrationError, match="not at rest") as caught:
        batch.gravity_frd(str(turning), 0, (80.0, 50.0))
    assert caught.value.path == "gyroscope"
    # a window that reaches into the motion is refused; a shorter one passes
    still = _with_rest(folder, tmp_path / "still")
    with pytest.raises(CalibrationError, match="not at rest"):
        gravity.rest_down(still / "data.jsonl", REST + 1.0)
    assert gravity.rest_down(still / "data.jsonl", 0.5).gyroscope_samples == 101


@pytest.mark.parametrize("pixel, message", [((500.0, 50.0), "outside camera 0's 160x100 image"),
                                            ((float("nan"), 1.0), "outside")])
def test_a_bad_pixel_or_camera_is_refused_by_option(moving, tmp_path, pixel, message):
    folder = _with_rest(moving[0], tmp_path / "rest")
    with pytest.raises(CalibrationError, match=message) as caught:
        batch.gravity_frd(str(folder), 0, pixel)
    assert caught.value.path == "--pixel"
    with pytest.raises(CalibrationError) as caught:
        batch.gravity_frd(str(folder), 1, (80.0, 50.0))
    assert caught.value.path == "--camera" and caught.value.file == "calibration.json"


def test_a_bad_imu_line_names_the_file_and_line(tmp_path):
    path = tmp_path / "data.jsonl"
    path.write_text('{"sensor": {"type": "gyroscope", "values": [0, 0, 0]}, "time": 0}\n'
                    '{"sensor": {"type": "accelerometer", "values": [0, 9.8]}, "time": 0.01}\n')
    with pytest.raises(CalibrationError) as caught:
        gravity.rest_down(path)
    assert (caught.value.file, caught.value.path) == ("data.jsonl", "line 2")


def test_frd_from_down_forward_is_the_level_forward_right_down():
    down = np.array([0.1, -0.2, 0.97])
    forward = np.array([0.9, 0.3, 0.4])
    origin = np.array([0.02, -0.01, 0.05])
    frame = output_frame.frd_from_down_forward(down, forward, origin)
    d = down / np.linalg.norm(down)
    f = forward - np.dot(forward, d) * d
    f /= np.linalg.norm(f)
    assert np.abs(frame[:3, :3] - np.stack([f, np.cross(d, f), d])).max() < 1e-15
    assert np.abs(frame[:3, :3] @ origin + frame[:3, 3]).max() < 1e-17  # the origin maps to 0
    with pytest.raises(CalibrationError, match="vertical") as caught:
        output_frame.frd_from_down_forward(down, -down * 3 + 1e-4, path="--pixel")
    assert caught.value.path == "--pixel"


def _handler_json(handler, args) -> tuple[int, dict]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = handler([*map(str, args), "--json"])
    return code, json.loads(out.getvalue())


def test_frd_command_writes_the_frame_and_says_its_angles(extension, moving, tmp_path):
    handler = extension.blender.cli.cli_handler
    folder = _with_rest(moving[0], tmp_path / "rest")
    pixel, down_truth, _ray, imu_to_camera = _truth(folder)
    out = tmp_path / "frd.json"
    code, report = _handler_json(handler, ["frd", folder, "--camera", 0, "--pixel", *pixel, "-o", out])
    assert code == 0 and report["passed"], report
    entry = report["files"][0]
    written = json.loads(out.read_text())
    assert written["imuToOutput"] == entry["imu_to_output"]
    assert written["cameras"] == json.loads((folder / "calibration.json").read_text())["cameras"]
    assert _angle(np.array(written["imuToOutput"])[2, :3], down_truth) < 0.01
    assert abs(entry["down_to_camera_y_deg"] - _angle(down_truth, imu_to_camera[1, :3])) < 0.01
    # the moving recording: exit 1, the file and field named, nothing written
    code, report = _handler_json(handler, ["frd", moving[0], "--pixel", 80, 50, "-o", tmp_path / "no.json"])
    assert code == 1 and report["files"][0]["error"]["path"] == "gyroscope"
    assert report["files"][0]["error"]["file"] == "data.jsonl" and not (tmp_path / "no.json").exists()
    # usage errors: exit 2
    code, report = _handler_json(handler, ["frd", folder, "--pixel", 80, "-o", out])
    assert code == 2 and "usage_error" in report


# --------------------------------------------------------------------------------------------
# the scene: the operators through the bpy module


def test_scene_frd_is_the_hand_computed_frame_in_a_millimetre_scene(bpy_scene, tmp_path):
    from blender_helpers import export_file, import_file

    bpy = bpy_scene
    scene = bpy.context.scene
    scene.unit_settings.scale_length = 0.001
    import_file(bpy, EXAMPLE)
    imu = scene.objects["imu"]
    imu.location = (1000.0, 0.0, 0.0)  # 1 m along world X
    imu.rotation_euler = (0.0, 0.0, math.pi / 2)  # IMU X = world Y, IMU Y = world -X, IMU Z = world Z
    cg = bpy.data.objects.new("cg", None)
    scene.collection.objects.link(cg)
    cg.location = (1000.0, 500.0, -200.0)  # in the IMU: (0.5, 0, -0.2) m
    scene.cursor.location = (1000.0, 5000.0, 800.0)  # ahead along world Y, and up: forward is made level
    bpy.context.view_layer.update()
    bpy.context.view_layer.objects.active = imu
    assert bpy.ops.calibration.output_frd_scene(toward="CURSOR", origin_object="cg", camera=1) == {"FINISHED"}
    # forward = world Y = IMU X, right = world X = IMU -Y, down = world -Z = IMU -Z; the cg maps to 0
    hand = np.array([[1, 0, 0, -0.5], [0, -1, 0, 0], [0, 0, -1, -0.2], [0, 0, 0, 1]], dtype=np.float64)
    out = export_file(bpy, tmp_path / "out.json")
    assert np.abs(np.array(out["imuToOutput"]) - hand).max() < 1e-6
    # the panel's figures: forward and down against camera 1's axes, as exported
    package = __import__("sys").modules["bl_ext.user_default.camera_imu_calibration"]
    angles = package.blender.binding.output_frame_angles(scene, imu)
    imu_to_camera = np.array(out["cameras"][1]["imuToCamera"])
    assert angles["camera"] == 1 and angles["method"] == "FRD from the scene"
    assert abs(angles["forward_to_camera_z_deg"] - _angle(hand[0, :3], imu_to_camera[2, :3])) < 1e-4
    assert abs(angles["down_to_camera_y_deg"] - _angle(hand[2, :3], imu_to_camera[1, :3])) < 1e-4
    # toward an object, the origin at the IMU: forward IMU Y, right = down x forward = IMU X
    target = bpy.data.objects.new("nose", None)
    scene.collection.objects.link(target)
    target.location = (0.0, 0.0, -300.0)  # world -X from the IMU: IMU +Y, and below
    bpy.context.view_layer.update()
    assert bpy.ops.calibration.output_frd_scene(toward="OBJECT", toward_object="nose") == {"FINISHED"}
    out = export_file(bpy, tmp_path / "nose.json")
    hand_nose = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]], dtype=np.float64)
    assert np.abs(np.array(out["imuToOutput"]) - hand_nose).max() < 1e-6
    # refusals name the option and change nothing
    before = out["imuToOutput"]
    with pytest.raises(RuntimeError, match="Forward Object: no object 'tail'"):
        bpy.ops.calibration.output_frd_scene(toward="OBJECT", toward_object="tail")
    scene.cursor.location = (1000.0, 0.0, 5000.0)  # straight above the IMU: no heading
    with pytest.raises(RuntimeError, match="toward: is .* from down"):
        bpy.ops.calibration.output_frd_scene(toward="CURSOR")
    assert export_file(bpy, tmp_path / "same.json")["imuToOutput"] == before


def test_recording_operator_places_the_recordings_frd(bpy_scene, moving, tmp_path):
    from blender_helpers import export_file, import_file

    bpy = bpy_scene
    folder = _with_rest(moving[0], tmp_path / "rest")
    import_file(bpy, folder / "calibration.json")
    pixel, down_truth, _ray, _imu_to_camera = _truth(folder)
    bpy.context.view_layer.objects.active = bpy.context.scene.objects["imu"]
    assert bpy.ops.calibration.output_frd_recording(directory=str(folder), camera=0, pixel=pixel.tolist()) == {"FINISHED"}
    out = export_file(bpy, tmp_path / "out.json")
    # the operator's float32 pixel moves the ray by at most ~1e-5 px
    assert _angle(np.array(out["imuToOutput"])[2, :3], down_truth) < 0.01
    core = batch.gravity_frd(str(folder), 0, pixel.tolist())
    assert np.abs(np.array(out["imuToOutput"]) - core.imu_to_output).max() < 1e-6
    with pytest.raises(RuntimeError, match="gyroscope: .*not at rest"):
        bpy.ops.calibration.output_frd_recording(directory=str(moving[0]), pixel=(80.0, 50.0))
