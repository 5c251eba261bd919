"""The manual's extrinsic identities on a rig, through the operators: a per-device calibration
on an as-designed rig, one camera re-posed from the other, T_0->1 copied, the tolerance check."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from blender_helpers import data_snapshot, export_file, import_file, matrix, pixel_errors, write
from samples import EXAMPLE, example, same_bits

from addon.geometry import extrinsics
from addon.geometry.transforms import invert_rigid, rigid

ROOT = Path(__file__).resolve().parents[2]
DESIGNED = ROOT / "examples" / "as-designed.json"
DEVICE = ROOT / "examples" / "device.json"
INTRINSIC_FIELDS = ("imageWidth", "imageHeight", "focalLengthX", "focalLengthY", "principalPointX", "principalPointY",
                    "model", "distortionCoefficients")


def _bits(values):
    return [struct.pack("<d", float(v)) for v in values]


def _turn(axis: str, degrees: float) -> np.ndarray:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


# --------------------------------------------------------------------------------------------
# the core, without Blender


def test_device_identity_keeps_the_reference_and_carries_the_pair():
    device = [np.array(c["imuToCamera"]) for c in json.loads(DEVICE.read_text())["cameras"]]
    designed = rigid(_turn("z", 30.0) @ _turn("x", -90.0), [0.01, -0.02, 0.03])
    for reference in (0, 1):
        out = extrinsics.imu_to_cameras_from_device(designed, device, reference)
        assert _bits(out[reference].ravel()) == _bits(designed.ravel())
        other = 1 - reference
        pair = device[other] @ invert_rigid(device[reference])
        assert np.abs(out[other] - pair @ designed).max() < 1e-12
        assert np.abs(extrinsics.camera_to_camera(out[reference], out[other]) - pair).max() < 1e-12
    with pytest.raises(ValueError, match="no camera 2"):
        extrinsics.imu_to_cameras_from_device(designed, device, 2)


def test_describe_camera_to_camera():
    cam0_to_cam1 = rigid(_turn("z", 2.0), [-0.1, 0.0, 0.0])
    pose = extrinsics.describe_camera_to_camera(cam0_to_cam1)
    assert pose.baseline_m == pytest.approx(0.1) and pose.rotation_deg == pytest.approx(2.0)
    assert np.abs(pose.direction_in_a - invert_rigid(cam0_to_cam1)[:3, 3] / 0.1).max() < 1e-15
    back = extrinsics.describe_camera_to_camera(invert_rigid(cam0_to_cam1))
    assert back.baseline_m == pytest.approx(0.1) and back.rotation_deg == pytest.approx(2.0)


def test_pose_fingerprint_sees_a_move_not_float_noise():
    poses = [np.array(c["imuToCamera"]) for c in example()["cameras"]]
    same = [p * (1 + 1e-16) for p in poses]
    moved = [poses[0], poses[1] + np.pad([[1e-6]], ((0, 3), (3, 0)))]
    assert extrinsics.pose_fingerprint(poses) == extrinsics.pose_fingerprint(same)
    assert extrinsics.pose_fingerprint(poses) != extrinsics.pose_fingerprint(moved)
    assert extrinsics.pose_fingerprint(poses) != extrinsics.pose_fingerprint(poses[:1])


# --------------------------------------------------------------------------------------------
# in Blender, through the operators


def _objects(bpy):
    return {o.name: o for o in bpy.context.scene.objects}


def _designed_rig(bpy, metres_per_unit: float):
    """The as-designed rig, its cam0 then moved by hand to where the CAD model says."""
    from mathutils import Matrix

    scene = bpy.context.scene
    scene.unit_settings.scale_length = metres_per_unit
    import_file(bpy, DESIGNED)
    cam0 = _objects(bpy)["cam0"]
    cam0.matrix_world = (Matrix.Translation((0.004 / metres_per_unit, -0.002 / metres_per_unit, 0.001 / metres_per_unit))
                         @ cam0.matrix_world @ Matrix.Rotation(math.radians(1.5), 4, "Y"))
    bpy.context.view_layer.update()
    return _objects(bpy)


@pytest.mark.parametrize("metres_per_unit", [1.0, 0.001])
def test_apply_device_calibration_on_an_as_designed_rig(bpy_scene, tmp_path, metres_per_unit):
    bpy = bpy_scene
    objects = _designed_rig(bpy, metres_per_unit)
    designed = export_file(bpy, tmp_path / "designed.json")  # what the scene pose gives
    bpy.context.view_layer.objects.active = objects["cam1"]
    assert bpy.ops.calibration.apply_device_calibration(filepath=str(DEVICE)) == {"FINISHED"}
    out = export_file(bpy, tmp_path / "out.json")
    device = json.loads(DEVICE.read_text())
    assert same_bits(out["cameras"][0]["imuToCamera"], designed["cameras"][0]["imuToCamera"])
    imu_to_cam0 = np.array(out["cameras"][0]["imuToCamera"])
    cam0_to_cam1 = np.array(device["cameras"][1]["imuToCamera"]) @ np.linalg.inv(np.array(device["cameras"][0]["imuToCamera"]))
    assert np.abs(np.array(out["cameras"][1]["imuToCamera"]) - cam0_to_cam1 @ imu_to_cam0).max() < 1e-12
    for ours, theirs in zip(out["cameras"], device["cameras"]):
        for name in INTRINSIC_FIELDS:
            assert same_bits(ours[name], theirs[name]), name
    assert same_bits(out["imuToOutput"], designed["imuToOutput"])  # the output frame stays as designed
    # the camera objects moved to match: each Blender camera sees as its calibration says
    for index in (0, 1):
        obj = objects[f"cam{index}"]
        assert bpy.ops.calibration.look_through(camera=obj.name) == {"FINISHED"}
        errors = pixel_errors(bpy, obj, objects["imu"], out["cameras"][index], metres_per_unit=metres_per_unit,
                              pinhole=None)
        assert errors.max() < 1e-3
    # the same file again changes nothing: cam0 is now where its entry says
    assert bpy.ops.calibration.apply_device_calibration(filepath=str(DEVICE)) == {"FINISHED"}
    assert same_bits(export_file(bpy, tmp_path / "again.json"), out)


def test_apply_device_calibration_refuses_another_camera_count(bpy_scene, tmp_path):
    bpy = bpy_scene
    objects = _designed_rig(bpy, 1.0)
    three = json.loads(DEVICE.read_text())
    three["cameras"].append(three["cameras"][1])
    path = write(tmp_path, three, "three.json")
    before = data_snapshot(bpy)
    poses = {name: matrix(obj.matrix_world) for name, obj in objects.items()}
    entries = {name: obj.calibration.data_json for name, obj in objects.items()}
    with pytest.raises(RuntimeError, match=r"three\.json: cameras: has 3 camera\(s\), rig 'imu' has 2: cameras are matched by index \(nothing changed\)"):
        bpy.ops.calibration.apply_device_calibration(filepath=str(path))
    with pytest.raises(RuntimeError, match="has no camera 5 to use as the reference"):
        bpy.ops.calibration.apply_device_calibration(filepath=str(DEVICE), reference=5)
    assert data_snapshot(bpy) == before
    for name, obj in _objects(bpy).items():
        assert (matrix(obj.matrix_world) == poses[name]).all(), name
        assert obj.calibration.data_json == entries[name], name


def test_copy_transform_puts_the_stereo_extrinsic_as_json(bpy_scene, capfd):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    cameras = [np.array(c["imuToCamera"]) for c in example()["cameras"]]
    cam0_to_cam1 = cameras[1] @ invert_rigid(cameras[0])
    capfd.readouterr()
    for which, expected in (("T_0_TO_1", cam0_to_cam1), ("T_1_TO_0", invert_rigid(cam0_to_cam1))):
        assert bpy.ops.calibration.copy_transform(which=which) == {"FINISHED"}
        report = capfd.readouterr()
        text = (report.out + report.err).split(": ", 2)[-1].strip()
        copied = np.array(json.loads(text))
        assert copied.shape == (4, 4) and np.abs(copied - expected).max() < 1e-15
        clipboard = bpy.context.window_manager.clipboard
        if clipboard:  # headless Blender has no clipboard; the report says what was copied
            assert np.array_equal(np.array(json.loads(clipboard)), copied)


def test_camera_from_pair_reposes_the_target_by_the_stored_pair(bpy_scene, tmp_path):
    from mathutils import Matrix

    bpy = bpy_scene
    bpy.context.scene.unit_settings.scale_length = 0.001
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    stored = [np.array(c["imuToCamera"]) for c in example()["cameras"]]
    cam0_to_cam1 = stored[1] @ invert_rigid(stored[0])
    for source, target in ((0, 1), (1, 0)):
        moved = objects[f"cam{source}"]
        moved.matrix_world = Matrix.Translation((3.0, -2.0, 1.0)) @ moved.matrix_world @ Matrix.Rotation(0.05, 4, "X")
        bpy.context.view_layer.update()
        assert bpy.ops.calibration.camera_from_pair(source=source, target=target) == {"FINISHED"}
        out = export_file(bpy, tmp_path / "out.json")
        imu_to = [np.array(c["imuToCamera"]) for c in out["cameras"]]
        pair = cam0_to_cam1 if source == 0 else invert_rigid(cam0_to_cam1)
        assert np.abs(imu_to[target] - pair @ imu_to[source]).max() < 1e-9
        # the manual's T_IMU->Cam,0 = T_0->1^-1 . T_IMU->Cam,1, and the pair is the stored one still
        assert np.abs(imu_to[0] - np.linalg.inv(cam0_to_cam1) @ imu_to[1]).max() < 1e-9
        assert np.abs(imu_to[source] - stored[source]).max() > 1e-3  # it was moved, and stays so
    with pytest.raises(RuntimeError, match="rig 'imu' has no camera 2"):
        bpy.ops.calibration.camera_from_pair(source=0, target=2)


def _draw_identities(bpy, active):
    from types import SimpleNamespace

    from test_scene import _Layout

    panel_class = bpy.types.Panel.bl_rna_get_subclass_py("CALIBRATION_PT_identities")
    context = SimpleNamespace(scene=bpy.context.scene, active_object=active)
    assert panel_class.bl_parent_id == "CALIBRATION_PT_sidebar" and panel_class.poll(context)
    log = []
    panel_class.draw(SimpleNamespace(layout=_Layout(log)), context)
    return [entry[1] for entry in log if entry[0] == "label"]


def test_panel_shows_the_pair(bpy_scene):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    labels = _draw_identities(bpy, _objects(bpy)["cam0"])
    cameras = [np.array(c["imuToCamera"]) for c in example()["cameras"]]
    pose = extrinsics.describe_camera_to_camera(cameras[1] @ invert_rigid(cameras[0]))
    assert "T_0->1" in labels and "T_1->0" in labels
    assert f"baseline {pose.baseline_m * 1000:.3f} mm, rotation {pose.rotation_deg:.4f} deg" in labels
    x, y, z = pose.direction_in_a
    assert f"cam1 from cam0: ({x:+.4f}, {y:+.4f}, {z:+.4f})" in labels
    assert pose.direction_in_a[0] > 0.99  # cam1 is to the right of cam0 (OpenCV X)


def _check(bpy, path, indoor=False):
    assert bpy.ops.calibration.check_tolerance(filepath=str(path), indoor=indoor) == {"FINISHED"}
    imu = _objects(bpy)["imu"]
    labels = _draw_identities(bpy, imu)
    return [text for text in labels if text.startswith("cam") and text.endswith(("pass", "FAIL"))]


def test_check_tolerance_against_a_reference(bpy_scene, tmp_path):
    from mathutils import Matrix

    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    assert bpy.ops.calibration.stereo_lock(lock=False) == {"FINISHED"}  # one camera moves at a time here
    reference = write(tmp_path, example(), "reference.json")
    assert _check(bpy, reference) == ["cam0: pass", "cam1: pass"]
    result = json.loads(_objects(bpy)["imu"]["calibration_tolerance"])
    assert [c["ok"] for c in result["cameras"]] == [True, True] and result["cameras"][1]["rotationDeg"] == 0.0

    cam1 = _objects(bpy)["cam1"]
    cam1.matrix_world = cam1.matrix_world @ Matrix.Rotation(math.radians(2.0), 4, "Y")  # about its own centre
    bpy.context.view_layer.update()
    assert not any(text.endswith(("pass", "FAIL")) for text in _draw_identities(bpy, cam1))  # the rig changed
    assert _check(bpy, reference) == ["cam0: pass", "cam1: FAIL"]
    camera = json.loads(_objects(bpy)["imu"]["calibration_tolerance"])["cameras"][1]
    assert camera["rotationDeg"] == pytest.approx(2.0, abs=1e-4) and camera["translationMm"] < 1e-3
    assert _check(bpy, reference, indoor=True) == ["cam0: pass", "cam1: pass"]

    cam0 = _objects(bpy)["cam0"]
    cam0.matrix_world = Matrix.Translation((0.0, 0.0, 0.010)) @ cam0.matrix_world  # 10 mm up
    bpy.context.view_layer.update()
    assert not any(text.endswith(("pass", "FAIL")) for text in _draw_identities(bpy, cam0))
    assert _check(bpy, reference, indoor=True) == ["cam0: FAIL", "cam1: pass"]
    camera = json.loads(_objects(bpy)["imu"]["calibration_tolerance"])["cameras"][0]
    assert camera["translationMm"] == pytest.approx(10.0, abs=1e-3)
    assert camera["translationPercent"] == pytest.approx(100 * 10.0 / (1000 * np.linalg.norm(
        invert_rigid(np.array(example()["cameras"][0]["imuToCamera"]))[:3, 3])), rel=1e-4)


def test_check_tolerance_refusals(bpy_scene, tmp_path):
    bpy = bpy_scene
    assert not bpy.ops.calibration.check_tolerance.poll()
    import_file(bpy, EXAMPLE)
    one = example()
    del one["cameras"][1]
    with pytest.raises(RuntimeError, match=r"one\.json: cameras: has 1 camera\(s\), rig 'imu' has 2"):
        bpy.ops.calibration.check_tolerance(filepath=str(write(tmp_path, one, "one.json")))
    assert "calibration_tolerance" not in _objects(bpy)["imu"]


def test_the_operators_say_why_they_are_unavailable(bpy_scene, tmp_path):
    from test_scene import _refused

    bpy = bpy_scene
    ops = bpy.ops.calibration
    for operator, kwargs in ((ops.apply_device_calibration, {"filepath": str(DEVICE)}), (ops.copy_transform, {}),
                             (ops.camera_from_pair, {}), (ops.check_tolerance, {"filepath": str(DEVICE)})):
        _refused(bpy, operator, "no calibration rig in the scene", **kwargs)
    one = example()
    del one["cameras"][1]
    import_file(bpy, write(tmp_path, one, "one.json"))
    with pytest.raises(RuntimeError, match="rig 'imu' has fewer than two cameras"):
        ops.copy_transform()
    with pytest.raises(RuntimeError, match="rig 'imu' has no camera 1"):
        ops.camera_from_pair(source=0, target=1)
    with pytest.raises(RuntimeError, match="source and target are the same camera"):
        ops.camera_from_pair(source=0, target=0)
    labels = _draw_identities(bpy, _objects(bpy)["imu"])
    assert not any(text.startswith("T_") for text in labels)  # no pair to show
