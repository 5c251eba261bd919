"""The output frame in Blender: the presets operator and export's vio_config.yaml (through the operators)."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from blender_helpers import export_file, import_file, matrix, write
from samples import EXAMPLE, example, mutated


def _objects(bpy):
    return {o.name: o for o in bpy.context.scene.objects}


def _bits(rows):
    return [struct.pack("<d", float(v)) for row in rows for v in row]


def _camera_to_frd(d, l, h):
    return np.array([[0, 0, 1, d], [1, 0, 0, l], [0, 1, 0, h], [0, 0, 0, 1]], dtype=np.float64)


@pytest.mark.parametrize("metres_per_unit", [1.0, 0.001])
@pytest.mark.parametrize("preset", ["FRD", "FLU", "CAMERA", "IMU"])
def test_preset_places_the_output_and_exports_it_bit_for_bit(bpy_scene, tmp_path, preset, metres_per_unit):
    bpy = bpy_scene
    bpy.context.scene.unit_settings.scale_length = metres_per_unit
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    imu = objects["imu"]
    imu.location = (0.5 / metres_per_unit, -0.25 / metres_per_unit, 1.0 / metres_per_unit)
    imu.rotation_euler = (0.2, -0.4, 0.9)
    bpy.context.view_layer.update()
    bpy.context.view_layer.objects.active = objects["cam1"]
    d, l, h = 0.15, -0.02, 0.05
    assert bpy.ops.calibration.output_preset(preset=preset, camera=1, forward=d, lateral=l, height=h) == {"FINISHED"}
    imu_to_camera = np.array(example()["cameras"][1]["imuToCamera"], dtype=np.float64)
    expected = {"FRD": _camera_to_frd(d, l, h) @ imu_to_camera,
                "FLU": np.diag([1.0, -1.0, -1.0, 1.0]) @ _camera_to_frd(d, l, h) @ imu_to_camera,
                "CAMERA": imu_to_camera, "IMU": np.eye(4)}[preset]
    out = export_file(bpy, tmp_path / "out.json")
    stored = np.array(out["imuToOutput"], dtype=np.float64)
    assert np.abs(stored - expected).max() < 1e-12
    # export writes what the operator computed, bit for bit
    package = __import__("sys").modules["bl_ext.user_default.camera_imu_calibration"]
    computed = package.addon.geometry.output_frame.imu_to_output_preset(preset, imu_to_camera, d, l, h)
    assert _bits(out["imuToOutput"]) == _bits(computed)
    if preset == "CAMERA":
        assert _bits(out["imuToOutput"]) == _bits(example()["cameras"][1]["imuToCamera"])
    # the empty sits there in the scene, in scene units
    output = objects["output"]
    pose_in_imu = np.linalg.inv(expected)
    pose_in_imu[:3, 3] /= metres_per_unit
    want = matrix(imu.matrix_world) @ pose_in_imu
    scale = max(1.0, float(np.abs(want[:3, 3]).max()))
    assert np.abs(matrix(output.matrix_world) - want).max() < 4 * 2.0**-24 * scale * 4
    # the other values are untouched
    assert out["cameras"] == example()["cameras"]


def test_preset_creates_the_output_frame_or_moves_the_one_there(bpy_scene, tmp_path):
    bpy = bpy_scene
    source = example()
    del source["imuToOutput"]
    import_file(bpy, write(tmp_path, source))
    assert "output" not in _objects(bpy)
    assert bpy.ops.calibration.output_preset(preset="FRD", forward=0.1, height=0.02) == {"FINISHED"}
    output = _objects(bpy)["output"]
    assert output.parent == _objects(bpy)["imu"] and output.calibration.role == "OUTPUT"
    imu_to_camera = np.array(source["cameras"][0]["imuToCamera"])
    out = export_file(bpy, tmp_path / "out.json")
    assert np.abs(np.array(out["imuToOutput"]) - _camera_to_frd(0.1, 0.0, 0.02) @ imu_to_camera).max() < 1e-12
    # a second preset moves the same empty: still one output frame
    assert bpy.ops.calibration.output_preset(preset="IMU") == {"FINISHED"}
    assert sum(o.calibration.role == "OUTPUT" for o in bpy.context.scene.objects) == 1
    assert export_file(bpy, tmp_path / "out.json")["imuToOutput"] == np.eye(4).tolist()
    package = __import__("sys").modules["bl_ext.user_default.camera_imu_calibration"]
    assert {"REGISTER", "UNDO"} <= package.operators.output.CALIBRATION_OT_output_preset.bl_options


def test_a_moved_output_frame_takes_the_sdks_imu_forward_along(bpy_scene, tmp_path):
    """calibrate-frd writes ``imuForward`` = imuToOutput's first row and the SDK warns when they
    differ: an untouched frame keeps both as read, a moved one writes its own first row."""
    bpy = bpy_scene
    source = example()
    source["imuForward"] = [0.1, 0.2, 0.9746794344808963]  # as read, even when it disagrees
    import_file(bpy, write(tmp_path, source))
    out = export_file(bpy, tmp_path / "same.json")
    assert out["imuForward"] == source["imuForward"] and out["imuToOutput"] == source["imuToOutput"]
    assert bpy.ops.calibration.output_preset(preset="FRD", forward=0.1, height=0.02) == {"FINISHED"}
    out = export_file(bpy, tmp_path / "moved.json")
    assert out["imuForward"] == out["imuToOutput"][0][:3]
    assert out["imuToOutput"] != source["imuToOutput"]


def test_preset_refusals(bpy_scene, tmp_path):
    bpy = bpy_scene
    assert not bpy.ops.calibration.output_preset.poll()
    with pytest.raises(RuntimeError, match="no calibration rig in the scene"):
        bpy.ops.calibration.output_preset(preset="FRD")
    import_file(bpy, EXAMPLE)
    with pytest.raises(RuntimeError, match=r"rig 'imu' has no camera 5 \(cameras: 0, 1\)"):
        bpy.ops.calibration.output_preset(preset="FRD", camera=5)
    # nothing changed: the imported imuToOutput is exported as it was
    assert export_file(bpy, tmp_path / "out.json")["imuToOutput"] == example()["imuToOutput"]


def test_export_writes_a_new_vio_config(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    export_file(bpy, tmp_path / "out.json")
    assert not (tmp_path / "vio_config.yaml").exists()  # off by default
    export_file(bpy, tmp_path / "out.json", write_vio_config=True)
    assert (tmp_path / "vio_config.yaml").read_text() == "outputCameraPose: false\n"  # a custom imuToOutput
    assert bpy.ops.calibration.output_preset(preset="CAMERA") == {"FINISHED"}
    export_file(bpy, tmp_path / "out.json", write_vio_config=True)
    assert (tmp_path / "vio_config.yaml").read_text() == "outputCameraPose: true\n"
    # no output frame: true, the camera's frame (Replay without the key: the IMU's; benchmarks/vio_config_check.py)
    bpy.data.objects.remove(_objects(bpy)["output"])
    (tmp_path / "vio_config.yaml").unlink()
    out = export_file(bpy, tmp_path / "out.json", write_vio_config=True)
    assert "imuToOutput" not in out
    assert (tmp_path / "vio_config.yaml").read_text() == "outputCameraPose: true\n"


def test_export_keeps_the_other_keys_of_an_existing_vio_config(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    existing = "# drone settings\nuseSlam: true\noutputCameraPose: true # from the wrapper\nmaxMapKeyframes: 100\n"
    (tmp_path / "vio_config.yaml").write_text(existing)
    assert bpy.ops.calibration.output_preset(preset="FRD", forward=0.2) == {"FINISHED"}
    export_file(bpy, tmp_path / "out.json", write_vio_config=True)
    assert (tmp_path / "vio_config.yaml").read_text() == existing.replace(
        "outputCameraPose: true # from", "outputCameraPose: false # from")


def test_a_bad_existing_vio_config_writes_nothing(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    bad = "useSlam: true\nuseSlam: false\n"
    (tmp_path / "vio_config.yaml").write_text(bad)
    with pytest.raises(RuntimeError, match=r"vio_config.yaml: useSlam: not valid YAML: duplicate key 'useSlam' \(line 2.*\(out.json not written\)"):
        bpy.ops.export_scene.calibration_json(filepath=str(tmp_path / "out.json"), write_vio_config=True)
    assert not (tmp_path / "out.json").exists()
    assert (tmp_path / "vio_config.yaml").read_text() == bad
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vio_config.yaml"]  # no temp file left either


class _Recorder:
    """Stands in for a UI layout: records the operator buttons a panel draws and their options."""

    def __init__(self, buttons):
        self.buttons = buttons

    def __getattr__(self, name):
        def call(*args, **kwargs):
            if name == "operator":
                props = type("Props", (), {})()
                self.buttons.append((args[0], kwargs.get("text"), props))
                return props
            if name == "label":
                self.buttons.append(("label", kwargs.get("text"), None))
            return _Recorder(self.buttons)

        return call


def test_output_panel_is_a_sub_panel_with_a_button_per_preset(bpy_scene, tmp_path):
    from types import SimpleNamespace

    bpy = bpy_scene
    panel = bpy.types.Panel.bl_rna_get_subclass_py("CALIBRATION_PT_output")
    assert panel.bl_parent_id == "CALIBRATION_PT_sidebar" and panel.bl_category == "Calibration"
    assert not panel.poll(SimpleNamespace(scene=bpy.context.scene, active_object=None))
    import_file(bpy, EXAMPLE)
    context = SimpleNamespace(scene=bpy.context.scene, active_object=_objects(bpy)["cam0"])
    assert panel.poll(context)
    buttons = []
    panel.draw(SimpleNamespace(layout=_Recorder(buttons)), context)
    operators = [b for b in buttons if b[0] != "label"]
    assert [(b[0], b[2].preset) for b in operators[:4]] == [("calibration.output_preset", p) for p in ("FRD", "FLU", "CAMERA", "IMU")]
    assert [b[0] for b in operators[4:]] == ["calibration.output_frd_scene", "calibration.output_frd_recording"]
    # the example's imuToOutput against camera 0's axes, in degrees
    imu_to_output = np.array(example()["imuToOutput"])
    imu_to_camera = np.array(example()["cameras"][0]["imuToCamera"])

    def degrees(a, b):
        return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))

    labels = [b[1] for b in buttons if b[0] == "label"]
    assert f"Forward: {degrees(imu_to_output[0, :3], imu_to_camera[2, :3]):.3f}\u00b0 from cam0 Z" in labels
    assert f"Down: {degrees(imu_to_output[2, :3], imu_to_camera[1, :3]):.3f}\u00b0 from cam0 Y" in labels
