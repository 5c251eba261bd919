"""The output frame core (no bpy): presets, vio_config.yaml, ENU to NED poses."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from samples import example, rotation
from addon.calibration import document
from addon.geometry import output_frame
from addon.errors import CalibrationError

IMU_TO_CAMERA = np.array(example()["cameras"][0]["imuToCamera"], dtype=np.float64)


def test_frd_is_the_manuals_formula():
    d, l, h = 0.123, -0.045, 0.067
    camera_to_output = np.array([[0, 0, 1, d], [1, 0, 0, l], [0, 1, 0, h], [0, 0, 0, 1]], dtype=np.float64)
    frd = output_frame.imu_to_output_preset("FRD", IMU_TO_CAMERA, d, l, h)
    assert np.abs(frd - camera_to_output @ IMU_TO_CAMERA).max() < 1e-12
    # the camera's centre sits at (d, l, h) in the output frame, its optical axis along out X
    camera_to_imu = np.linalg.inv(IMU_TO_CAMERA)
    assert np.abs((frd @ camera_to_imu)[:3, 3] - [d, l, h]).max() < 1e-12
    assert np.abs((frd @ camera_to_imu)[:3, 2] - [1, 0, 0]).max() < 1e-12


def test_flu_camera_and_imu_presets():
    frd = output_frame.imu_to_output_preset("FRD", IMU_TO_CAMERA, 0.1, 0.2, 0.3)
    flu = output_frame.imu_to_output_preset("FLU", IMU_TO_CAMERA, 0.1, 0.2, 0.3)
    assert np.array_equal(flu, np.diag([1.0, -1.0, -1.0, 1.0]) @ frd)
    assert np.array_equal(output_frame.imu_to_output_preset("CAMERA", IMU_TO_CAMERA, 0.1, 0.2, 0.3), IMU_TO_CAMERA)
    assert np.array_equal(output_frame.imu_to_output_preset("IMU"), np.eye(4))
    for matrix in (frd, flu):
        document.parse_rigid_matrix(matrix.tolist(), "imuToOutput")  # a rigid transform the file can hold
    with pytest.raises(CalibrationError, match="unknown preset"):
        output_frame.imu_to_output_preset("NWU", IMU_TO_CAMERA)
    with pytest.raises(CalibrationError, match="forward: must be finite"):
        output_frame.imu_to_output_preset("FRD", IMU_TO_CAMERA, math.nan)


def test_output_camera_pose_follows_the_frame():
    doc = example()
    calibration = document.parse_calibration(doc)
    assert output_frame.output_camera_pose_for(calibration) is False  # a custom imuToOutput
    del doc["imuToOutput"]
    assert output_frame.output_camera_pose_for(document.parse_calibration(doc)) is True
    doc["imuToOutput"] = doc["cameras"][0]["imuToCamera"]
    assert output_frame.output_camera_pose_for(document.parse_calibration(doc)) is True
    doc["imuToOutput"] = doc["cameras"][1]["imuToCamera"]
    assert output_frame.output_camera_pose_for(document.parse_calibration(doc)) is False


def test_vio_config_text_keeps_other_keys_and_comments():
    assert output_frame.vio_config_text(None, False) == "outputCameraPose: false\n"
    existing = "# tuned for the drone\nuseSlam: true   # keep\nmaxMapSize: 250\noutputCameraPose: true  # was on\nfps: 30.5\n"
    text = output_frame.vio_config_text(existing, False)
    assert text == existing.replace("outputCameraPose: true  # was on", "outputCameraPose: false  # was on")
    appended = output_frame.vio_config_text("useSlam: true\nfps: 30", True)
    assert appended == "useSlam: true\nfps: 30\noutputCameraPose: true\n"
    # a layout a line edit cannot handle: the values are kept
    flow = output_frame.vio_config_text("{useSlam: true, outputCameraPose: true}\n", False)
    from addon.calibration.formats import parse_yaml

    assert parse_yaml(flow) == {"useSlam": True, "outputCameraPose": False}


@pytest.mark.parametrize("text,message", [
    ("a: [1, 2\n", "not valid YAML"),
    ("- 1\n- 2\n", "expected a mapping"),
    ("a: &x [1]\nb: *x\nc: 1\nc: 2\n", "duplicate key"),
    ("a: !!python/object:os.system 1\n", "not valid YAML"),
    ("a: &a [*a]\n", "not valid YAML|cycle"),
])
def test_hostile_vio_config_is_refused(text, message):
    with pytest.raises(CalibrationError, match=message) as caught:
        output_frame.vio_config_text(text, True, "vio_config.yaml")
    assert str(caught.value).startswith("vio_config.yaml: ")


def _pose_line(pose, time=1.5):
    return json.dumps({"time": time, "pose": np.asarray(pose).tolist()})


def test_poses_enu_to_ned_full_and_orientation_only():
    enu_to_ned = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]], dtype=np.float64)
    poses = []
    for i, angles in enumerate([(0.0, 0.0, 0.0), (0.3, -0.2, 1.1), (2.9, 1.2, -0.7)]):
        pose = np.eye(4)
        pose[:3, :3] = rotation(*angles)
        pose[:3, 3] = [1.0 + i, -2.5, 0.75 * i]
        poses.append(pose)
    text = "\n".join(_pose_line(p, 10.0 + i) for i, p in enumerate(poses)) + "\n\n"
    full, count = output_frame.convert_pose_lines(text)
    assert count == 3
    only, _ = output_frame.convert_pose_lines(text, orientation_only=True)
    for i, (line_full, line_only) in enumerate(zip(full.splitlines(), only.splitlines())):
        record, record_only = json.loads(line_full), json.loads(line_only)
        assert record["time"] == 10.0 + i and list(record) == ["time", "pose"]
        assert np.abs(np.array(record["pose"]) - enu_to_ned @ poses[i]).max() < 1e-12
        expected = poses[i].copy()
        expected[:3, :3] = enu_to_ned[:3, :3] @ poses[i][:3, :3]
        assert np.abs(np.array(record_only["pose"]) - expected).max() < 1e-12
    # a point one metre east, north and up: north, east, down
    moved = np.eye(4)
    moved[:3, 3] = [1.0, 2.0, 3.0]
    record = json.loads(output_frame.convert_pose_lines(_pose_line(moved))[0])
    assert record["pose"][0][3] == 2.0 and record["pose"][1][3] == 1.0 and record["pose"][2][3] == -3.0


def test_quaternion_poses_are_normalised_and_match_the_matrix():
    pose = np.eye(4)
    pose[:3, :3] = rotation(0.4, -1.1, 2.2)
    pose[:3, 3] = [3.0, -1.0, 0.5]
    w, x, y, z = output_frame.rotation_to_quaternion(pose[:3, :3])
    scale = 1.0 + 2e-4  # a quaternion written with few digits: read as its unit quaternion
    line = json.dumps({"time": "12:00:01.5", "position": pose[:3, 3].tolist(),
                       "orientation": {"w": w * scale, "x": x * scale, "y": y * scale, "z": z * scale}})
    for orientation_only in (False, True):
        record = json.loads(output_frame.convert_pose_lines(line, orientation_only)[0])
        matrix_record = json.loads(output_frame.convert_pose_lines(_pose_line(pose), orientation_only)[0])
        assert record["time"] == "12:00:01.5"
        q = record["orientation"]
        assert abs(math.sqrt(q["w"] ** 2 + q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2) - 1.0) < 1e-15
        expected = np.array(matrix_record["pose"])
        got = output_frame.quaternion_to_rotation(q["w"], q["x"], q["y"], q["z"])
        assert np.abs(got - expected[:3, :3]).max() < 1e-12
        assert np.abs(np.array(record["position"]) - expected[:3, 3]).max() < 1e-12
    # the quaternion round trip on the hard cases (w near 0, 180-degree turns)
    for angles in [(math.pi, 0, 0), (0, math.pi, 0), (0, 0, math.pi), (math.pi / 2, math.pi, 0.1)]:
        r = rotation(*angles)
        assert np.abs(output_frame.quaternion_to_rotation(*output_frame.rotation_to_quaternion(r)) - r).max() < 1e-12


@pytest.mark.parametrize("line,where", [
    ('{"time": 1, "pose": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]}', "line 2: pose: must be a 4x4 matrix"),
    ('{"time": 1, "pose": [[1, 0, 0, "x"], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}', "line 2: pose[0][3]: must be a number"),
    ('{"position": [1, 2], "orientation": {"w": 1, "x": 0, "y": 0, "z": 0}}', "line 2: position: must be a list of 3"),
    ('{"position": [1, 2, 3], "orientation": {"w": 1, "x": 0, "y": 0}}', "line 2: orientation.z: missing field"),
    ('{"position": [1, 2, 3], "orientation": {"w": 2, "x": 0, "y": 0, "z": 0}}', "line 2: orientation: must be a unit quaternion"),
    ('{"position": [1, 2, true], "orientation": {"w": 1, "x": 0, "y": 0, "z": 0}}', "line 2: position[2]: must be a number"),
    ('{"position": [1, 2, NaN], "orientation": {"w": 1, "x": 0, "y": 0, "z": 0}}', "line 2: not valid JSON"),
    ('{"time": 3}', "line 2: needs \"pose\""),
    ('[1, 2]', "line 2: must be a JSON object"),
    ('{"pose": ', "line 2: not valid JSON"),
])
def test_a_bad_pose_line_names_the_file_line_and_field(tmp_path, line, where):
    source = tmp_path / "poses.jsonl"
    source.write_text(_pose_line(np.eye(4)) + "\n" + line + "\n")
    target = tmp_path / "ned.jsonl"
    with pytest.raises(CalibrationError) as caught:
        output_frame.convert_pose_file(source, target)
    assert str(caught.value).startswith(f"poses.jsonl: {where}"), str(caught.value)
    assert not target.exists()


def test_typed_value_is_the_decimal_typed_into_a_float32_field():
    for typed in (0.15, -0.02, 0.05, 1e-7, 123.456, 0.0, 2.5):
        assert output_frame.typed_value(float(np.float32(typed))) == typed
