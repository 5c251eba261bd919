"""The rig in Blender: import, poses, Blender cameras, edits, export (through the operators)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from blender_helpers import FLIP, data_snapshot, export_file, import_file, matrix, pixel_errors, write
from samples import EXAMPLE, MODELS, example, model_document, mutated, rigid_list, same_bits
from test_document import _rejections


def _objects(bpy):
    return {o.name: o for o in bpy.context.scene.objects}


def test_import_builds_the_rig(bpy_scene, tmp_path):
    bpy = bpy_scene
    bpy.context.scene.cursor.location = (1.0, 2.0, 3.0)
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    assert set(objects) == {"imu", "cam0", "cam1", "output", "cam0_axes", "cam1_axes"}
    collection = bpy.data.collections["calibration"]
    assert set(o.name for o in collection.objects) == set(objects)
    imu = objects["imu"]
    assert tuple(imu.matrix_world.translation) == (1.0, 2.0, 3.0)
    for name in ("cam0", "cam1", "output"):
        assert objects[name].parent == imu
    assert objects["cam0"].type == "CAMERA" and objects["output"].type == "EMPTY"
    assert bpy.context.scene.camera == objects["cam0"]
    doc = example()
    for i in range(2):
        expected = matrix(imu.matrix_world) @ np.linalg.inv(np.array(doc["cameras"][i]["imuToCamera"])) @ FLIP
        assert np.abs(matrix(objects[f"cam{i}"].matrix_world) - expected).max() < 1e-6
        # the drawn axes are OpenCV's: X right, Y down, Z forward
        axes = matrix(objects[f"cam{i}_axes"].matrix_world)
        camera_to_world = matrix(imu.matrix_world) @ np.linalg.inv(np.array(doc["cameras"][i]["imuToCamera"]))
        assert np.abs(axes[:3, :3] - camera_to_world[:3, :3]).max() < 1e-6
    expected = matrix(imu.matrix_world) @ np.linalg.inv(np.array(doc["imuToOutput"]))
    assert np.abs(matrix(objects["output"].matrix_world) - expected).max() < 1e-6
    render = bpy.context.scene.render
    assert (render.resolution_x, render.resolution_y, render.resolution_percentage) == (1280, 800, 100)


def test_moving_the_imu_moves_the_rig_and_exports_the_same_numbers(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    before = matrix(objects["cam1"].matrix_world)
    objects["imu"].location = (10.0, -3.0, 0.5)
    objects["imu"].rotation_euler = (0.3, -0.2, 1.1)
    bpy.context.view_layer.update()
    assert np.abs(matrix(objects["cam1"].matrix_world) - before).max() > 1.0
    assert same_bits(export_file(bpy, tmp_path / "out.json"), example())


@pytest.mark.parametrize("model,count", MODELS)
def test_round_trip_through_the_scene_is_bit_for_bit(bpy_scene, tmp_path, model, count):
    bpy = bpy_scene
    source = model_document(model, count)
    import_file(bpy, write(tmp_path, source))
    assert same_bits(export_file(bpy, tmp_path / "out.json"), source)


@pytest.mark.parametrize("model,count", MODELS)
def test_blender_camera_matches_pinhole_part(bpy_scene, tmp_path, model, count):
    bpy = bpy_scene
    source = model_document(model, count)
    source["cameras"][0]["focalLengthY"] = source["cameras"][0]["focalLengthX"] * 1.07  # fx != fy
    source["cameras"][0]["principalPointX"] = 600.25
    import_file(bpy, write(tmp_path, source))
    objects = _objects(bpy)
    camera = source["cameras"][0]
    pinhole = None
    if model == "omnidir":
        xi = camera["distortionCoefficients"][3]
        pinhole = (camera["focalLengthX"] / (1 + xi), camera["focalLengthY"] / (1 + xi), camera["principalPointX"], camera["principalPointY"])
    if model == "doublesphere":  # the same paraxial focal length, xi first
        xi = camera["distortionCoefficients"][0]
        pinhole = (camera["focalLengthX"] / (1 + xi), camera["focalLengthY"] / (1 + xi), camera["principalPointX"], camera["principalPointY"])
    errors = pixel_errors(bpy, objects["cam0"], objects["imu"], camera, pinhole=pinhole)
    assert errors.max() < 1e-3, errors.max()


def test_look_through_switches_resolution_and_aspect(bpy_scene, tmp_path):
    bpy = bpy_scene
    source = example()
    source["cameras"][1].update(imageWidth=640, imageHeight=480, focalLengthX=500.0, focalLengthY=540.0, principalPointX=330.5, principalPointY=235.0)
    import_file(bpy, write(tmp_path, source))
    objects = _objects(bpy)
    assert bpy.ops.calibration.look_through(camera="cam1") == {"FINISHED"}
    scene = bpy.context.scene
    assert scene.camera == objects["cam1"]
    assert (scene.render.resolution_x, scene.render.resolution_y) == (640, 480)
    assert scene.render.pixel_aspect_x == pytest.approx(540.0 / 500.0)
    assert pixel_errors(bpy, objects["cam1"], objects["imu"], source["cameras"][1]).max() < 1e-3
    assert bpy.ops.calibration.look_through(camera="cam0") == {"FINISHED"}
    assert (scene.render.resolution_x, scene.render.resolution_y) == (1280, 800)
    assert pixel_errors(bpy, objects["cam0"], objects["imu"], source["cameras"][0]).max() < 1e-3


def _camera_pose_in_imu(doc_camera):
    return np.linalg.inv(np.array(doc_camera["imuToCamera"], dtype=np.float64))


@pytest.mark.parametrize("metres_per_unit", [1.0, 0.001])
def test_moved_camera_exports_new_extrinsics(bpy_scene, tmp_path, metres_per_unit):
    bpy = bpy_scene
    scene = bpy.context.scene
    scene.unit_settings.scale_length = metres_per_unit
    if metres_per_unit != 1.0:
        scene.unit_settings.length_unit = "MILLIMETERS"
    import_file(bpy, EXAMPLE)
    assert bpy.ops.calibration.stereo_lock(lock=False) == {"FINISHED"}  # cam1 moves alone here
    objects = _objects(bpy)
    imu, cam1 = objects["imu"], objects["cam1"]
    source = example()
    # the rig is built in metres of the file: cam1 sits 12.9 cm from cam0
    baseline = (cam1.matrix_world.translation - objects["cam0"].matrix_world.translation).length * metres_per_unit
    expected_baseline = np.linalg.norm(_camera_pose_in_imu(source["cameras"][1])[:3, 3] - _camera_pose_in_imu(source["cameras"][0])[:3, 3])
    assert baseline == pytest.approx(expected_baseline, rel=1e-6)
    # move cam1 by 1 cm along the IMU's x and turn it 2 degrees about its optical axis
    from mathutils import Matrix

    step = 0.01 / metres_per_unit
    cam1.matrix_world = Matrix.Translation((step, 0.0, 0.0)) @ cam1.matrix_world @ Matrix.Rotation(math.radians(2.0), 4, "Z")
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "out.json")
    assert same_bits(out["cameras"][0], source["cameras"][0])
    assert same_bits(out["imuToOutput"], source["imuToOutput"])
    new = np.array(out["cameras"][1]["imuToCamera"])
    rotation = new[:3, :3]
    assert np.abs(rotation.T @ rotation - np.eye(3)).max() < 1e-12
    assert np.linalg.det(rotation) > 0
    old_pose = _camera_pose_in_imu(source["cameras"][1])
    new_pose = np.linalg.inv(new)
    assert np.abs(new_pose[:3, 3] - (old_pose[:3, 3] + [0.01, 0.0, 0.0])).max() < 2e-6
    turn = old_pose[:3, :3].T @ new_pose[:3, :3]
    # a turn about the optical axis (OpenCV z is Blender's -z: the sign flips)
    assert np.degrees(math.atan2(turn[1, 0], turn[0, 0])) == pytest.approx(-2.0, abs=1e-4)
    assert out["cameras"][1]["distortionCoefficients"] == source["cameras"][1]["distortionCoefficients"]


def test_millimetre_scene_round_trip_and_scale(bpy_scene, tmp_path):
    bpy = bpy_scene
    bpy.context.scene.unit_settings.scale_length = 0.001
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    pose = _camera_pose_in_imu(example()["cameras"][1])
    assert np.abs(matrix(objects["cam1"].matrix_world)[:3, 3] - pose[:3, 3] * 1000.0).max() < 1e-3
    assert same_bits(export_file(bpy, tmp_path / "out.json"), example())


def test_reparented_and_snapped_camera(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    assert bpy.ops.calibration.stereo_lock(lock=False) == {"FINISHED"}  # cam0 moves alone here
    objects = _objects(bpy)
    cam0 = objects["cam0"]
    # a CAD part somewhere; parent the camera to it, keeping its world pose
    part = bpy.data.objects.new("bracket", None)
    bpy.context.scene.collection.objects.link(part)
    part.location = (0.2, 0.1, -0.05)
    part.rotation_euler = (0.1, 0.2, 0.3)
    bpy.context.view_layer.update()
    world = cam0.matrix_world.copy()
    cam0.parent = part
    cam0.matrix_world = world
    bpy.context.view_layer.update()
    assert same_bits(export_file(bpy, tmp_path / "same.json"), example())
    # snapped onto the part's mounting point: exports the part's pose
    from mathutils import Matrix

    mount = Matrix.Translation((0.0, 0.03, 0.0))
    cam0.matrix_parent_inverse = Matrix.Identity(4)
    cam0.matrix_basis = mount
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "snapped.json")
    camera_world = matrix(part.matrix_world) @ matrix(mount)
    expected = np.linalg.inv(camera_world @ FLIP) @ matrix(objects["imu"].matrix_world)
    assert np.abs(np.array(out["cameras"][0]["imuToCamera"]) - expected).max() < 1e-6
    assert same_bits(out["cameras"][1], example()["cameras"][1])


def test_edit_intrinsics_in_the_panel_fields(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    cam0 = _objects(bpy)["cam0"]
    props = cam0.calibration
    assert props.focal_length_x == "689.9600212721717"
    props.focal_length_x = "700.123456789012345"
    props.principal_point_y = "400.5"
    assert props.edit_error == ""
    source = example()
    source["cameras"][0]["focalLengthX"] = 700.123456789012345
    source["cameras"][0]["principalPointY"] = 400.5
    assert pixel_errors(bpy, cam0, _objects(bpy)["imu"], source["cameras"][0]).max() < 1e-3
    props.focal_length_y = "-3"
    assert "must be positive" in props.edit_error
    props.distortion_coefficients = "0.1, 0.2"
    assert "takes 4 coefficients" in props.edit_error
    props.distortion_coefficients = "0.1, 0.2, 0.3, 0.4"
    props.image_width = "1281.5"
    assert "not a whole number" in props.edit_error
    props.model = "brown-conrady"  # fisheye terms are not Brown-Conrady's: zeroed
    out = export_file(bpy, tmp_path / "out.json")
    source["cameras"][0]["model"] = "brown-conrady"
    source["cameras"][0]["distortionCoefficients"] = [0.0] * 8  # the manual's form, which the SDK reads
    assert same_bits(out, source)


@pytest.mark.parametrize("start,count,steps", [
    ("kannala-brandt4", 4, [("omnidir", lambda c: [0.0] * 6)]),
    ("brown-conrady", 5, [("omnidir", lambda c: [c[0], c[1], 0.0, 0.0, c[2], c[3]]),
                          ("brown-conrady", lambda c: c[:4] + [0.0] * 4)]),
    ("omnidir", 6, [("brown-conrady", lambda c: [c[0], c[1], c[4], c[5]] + [0.0] * 4)]),
    ("kannala-brandt4", 4, [("kannala-brandt18", lambda c: c + [0.0] * 14), ("kannala-brandt4", lambda c: c)]),
    ("kannala-brandt18", 18, [("kannala-brandt4", lambda c: c[:4])]),
    ("pinhole", 3, [("brown-conrady", lambda c: [c[0], c[1], 0.0, 0.0, c[2], 0.0, 0.0, 0.0])]),
    ("doublesphere", 2, [("eucm", lambda c: [c[1], 1.0]), ("omnidir", lambda c: [0.0] * 6),
                         ("doublesphere", lambda c: [0.0, 0.0])]),
])
def test_changing_the_model_in_the_sidebar_keeps_coefficients_by_meaning(bpy_scene, tmp_path, start, count, steps):
    bpy = bpy_scene
    source = model_document(start, count)
    import_file(bpy, write(tmp_path, source))
    objects = _objects(bpy)
    props = objects["cam0"].calibration
    original = list(source["cameras"][0]["distortionCoefficients"])
    for model, expected in steps:
        props.model = model  # what the sidebar's Model menu sets
        assert props.edit_error == ""
        assert props.model == model
        out = export_file(bpy, tmp_path / "out.json")
        wanted = expected(original)
        assert same_bits(out["cameras"][0]["distortionCoefficients"], wanted), (model, out["cameras"][0]["distortionCoefficients"])
        assert out["cameras"][0]["model"] == model
        assert same_bits(out["cameras"][1], source["cameras"][1])  # the other camera is left alone
        if model == "omnidir":  # xi is 0: the Blender camera is the pinhole of fx, fy
            assert pixel_errors(bpy, objects["cam0"], objects["imu"], out["cameras"][0]).max() < 1e-3


def test_multi_file_import_and_choosing_the_rig_to_export(bpy_scene, tmp_path):
    bpy = bpy_scene
    first = write(tmp_path, example(), "left.json")
    other = model_document("brown-conrady", 8)
    second = write(tmp_path, other, "right.json")
    assert bpy.ops.import_scene.calibration_json(directory=str(tmp_path), files=[{"name": "left.json"}, {"name": "right.json"}]) == {"FINISHED"}
    assert {"left", "right"} <= set(bpy.data.collections.keys())
    imus = [o for o in bpy.context.scene.objects if o.calibration.role == "IMU"]
    assert len(imus) == 2
    # with two rigs and nothing of one active, export refuses and says why
    bpy.context.view_layer.objects.active = None
    with pytest.raises(RuntimeError, match="has 2 rigs"):
        bpy.ops.export_scene.calibration_json(filepath=str(tmp_path / "x.json"))
    right_imu = next(o for o in imus if o.users_collection[0].name == "right")
    assert same_bits(export_file(bpy, tmp_path / "r.json", rig=right_imu.name), other)
    cam = next(o for o in bpy.data.collections["left"].objects if o.calibration.role == "CAMERA")
    bpy.context.view_layer.objects.active = cam
    assert same_bits(export_file(bpy, tmp_path / "l.json"), example())
    assert first.exists()


@pytest.mark.parametrize("bad,path,message", _rejections())
def test_rejected_file_leaves_scene_unchanged(bpy_scene, tmp_path, bad, path, message):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)  # something already there
    before = data_snapshot(bpy)
    bad_file = write(tmp_path, bad, "calib.json")
    with pytest.raises(RuntimeError) as caught:
        bpy.ops.import_scene.calibration_json(filepath=str(bad_file))
    assert "calib.json: " + (f"{path}: " if path else "") in str(caught.value)
    assert message in str(caught.value)
    assert data_snapshot(bpy) == before


def test_multi_file_import_with_one_bad_file_imports_nothing(bpy_scene, tmp_path):
    bpy = bpy_scene
    write(tmp_path, example(), "good.json")
    (tmp_path / "bad.json").write_text('{"cameras": [')
    before = data_snapshot(bpy)
    with pytest.raises(RuntimeError, match="bad.json: invalid JSON"):
        bpy.ops.import_scene.calibration_json(directory=str(tmp_path), files=[{"name": "good.json"}, {"name": "bad.json"}])
    assert data_snapshot(bpy) == before


def test_failed_export_leaves_existing_file(bpy_scene, tmp_path):
    bpy = bpy_scene
    out = tmp_path / "out.json"
    out.write_text("keep me")
    with pytest.raises(RuntimeError, match="no calibration rig"):
        bpy.ops.export_scene.calibration_json(filepath=str(out))
    import_file(bpy, EXAMPLE)
    cam0 = _objects(bpy)["cam0"]
    cam0.calibration.data_json = json.dumps(mutated(example()["cameras"][0], ["focalLengthX"], -5.0))
    with pytest.raises(RuntimeError, match="focalLengthX: must be positive"):
        bpy.ops.export_scene.calibration_json(filepath=str(out))
    assert out.read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_deleted_camera_and_output_are_left_out(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    bpy.data.objects.remove(objects["cam0"])
    bpy.data.objects.remove(objects["output"])
    out = export_file(bpy, tmp_path / "out.json")
    assert "imuToOutput" not in out
    assert same_bits(out["cameras"], [example()["cameras"][1]])


def test_file_menu_and_drag_and_drop_are_registered(bpy_scene):
    bpy = bpy_scene
    handler = bpy.types.FileHandler.bl_rna_get_subclass_py("CALIBRATION_FH_json")
    assert handler is not None
    assert handler.bl_import_operator == "import_scene.calibration_json"
    assert ".json" in handler.bl_file_extensions
    import_menu_draw = [f.__name__ for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()]
    assert "_menu_import" in import_menu_draw
    assert bpy.types.Panel.bl_rna_get_subclass_py("CALIBRATION_PT_sidebar").bl_category == "Calibration"


def test_resolution_follows_the_scene_camera(bpy_scene, tmp_path):
    bpy = bpy_scene
    source = example()
    source["cameras"][1].update(imageWidth=640, imageHeight=480, focalLengthY=700.0)
    import_file(bpy, write(tmp_path, source))
    scene = bpy.context.scene
    objects = _objects(bpy)
    scene.camera = objects["cam1"]  # as Ctrl+Numpad0 or a script would
    bpy.context.view_layer.update()
    assert (scene.render.resolution_x, scene.render.resolution_y) == (640, 480)
    assert pixel_errors(bpy, objects["cam1"], objects["imu"], source["cameras"][1]).max() < 1e-3
    scene.render.resolution_percentage = 50  # the user's choice afterwards is kept
    bpy.context.view_layer.update()
    assert scene.render.resolution_percentage == 50
    scene.camera = objects["cam0"]
    bpy.context.view_layer.update()
    assert (scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage) == (1280, 800, 100)


def test_duplicated_rig_exports_each_copy(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    scene = bpy.context.scene
    originals = [o for o in scene.objects]
    copies = {}
    for obj in originals:  # what Shift+D on the whole rig makes: same properties, copied objects
        copy = obj.copy()
        if obj.data is not None:
            copy.data = obj.data.copy()
        scene.collection.objects.link(copy)
        copies[obj] = copy
    for obj, copy in copies.items():
        if obj.parent in copies:
            copy.parent = copies[obj.parent]
    imu_copy = copies[_objects(bpy)["imu"]]
    imu_copy.calibration.stereo_locked = False  # cam1 of the copy moves alone (locked, cam0 would lead it back)
    imu_copy.location = (2.0, 0.0, 0.0)
    cam1_copy = next(c for o, c in copies.items() if o.name == "cam1")
    cam1_copy.location.x += 0.01
    bpy.context.view_layer.update()
    assert same_bits(export_file(bpy, tmp_path / "a.json", rig="imu"), example())
    moved = export_file(bpy, tmp_path / "b.json", rig=imu_copy.name)
    assert same_bits(moved["cameras"][0], example()["cameras"][0])
    assert not same_bits(moved["cameras"][1]["imuToCamera"], example()["cameras"][1]["imuToCamera"])
    # an object taken out from under a duplicated rig is ambiguous: export says so
    cam1_copy.parent = None
    bpy.context.view_layer.update()
    with pytest.raises(RuntimeError, match="was duplicated"):
        bpy.ops.export_scene.calibration_json(filepath=str(tmp_path / "c.json"), rig="imu")


def test_camera_changed_by_hand_is_noticed_and_reset(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    cam0 = _objects(bpy)["cam0"]
    package = __import__("sys").modules["bl_ext.user_default.camera_imu_calibration"]
    assert package.blender.binding.camera_in_sync(cam0)
    cam0.data.lens = 50.0
    cam0.data.shift_x = 0.2
    assert not package.blender.binding.camera_in_sync(cam0)
    assert same_bits(export_file(bpy, tmp_path / "out.json"), example())  # the calibration is the truth
    assert bpy.ops.calibration.reset_camera(camera="cam0") == {"FINISHED"}
    assert package.blender.binding.camera_in_sync(cam0)
    assert pixel_errors(bpy, cam0, _objects(bpy)["imu"], example()["cameras"][0]).max() < 1e-3


class _Layout:
    """Stands in for a UI layout: records what a panel draws, checks every property it names."""

    def __init__(self, log):
        self.log = log

    def __getattr__(self, name):
        def call(*args, **kwargs):
            if name == "prop":
                owner, attribute = args[0], args[1]
                assert attribute in owner.bl_rna.properties, attribute
                self.log.append(("prop", attribute, getattr(owner, attribute)))
            elif name == "label":
                self.log.append(("label", kwargs.get("text", "")))
            elif name == "operator":
                assert args[0].split(".")[0] in ("calibration", "import_scene", "export_scene")
                self.log.append(("operator", args[0]))
                return type("Props", (), {})()
            return _Layout(self.log)

        return call


def _draw(bpy, active):
    from types import SimpleNamespace

    panel_class = bpy.types.Panel.bl_rna_get_subclass_py("CALIBRATION_PT_sidebar")
    log = []
    context = SimpleNamespace(scene=bpy.context.scene, active_object=active)
    panel_class.draw(SimpleNamespace(layout=_Layout(log), _draw_camera=lambda *a: panel_class._draw_camera(None, *a)), context)
    return log


def test_sidebar_panel_draws_each_role(bpy_scene, tmp_path):
    bpy = bpy_scene
    source = model_document("omnidir", 6)
    source["cameras"][0]["distortionCoefficients"][2] = 0.5  # skew
    import_file(bpy, write(tmp_path, source))
    objects = _objects(bpy)
    log = _draw(bpy, objects["cam0"])
    assert ("prop", "focal_length_x", repr(source["cameras"][0]["focalLengthX"])) in log
    assert ("prop", "model", "omnidir") in log
    labels = [entry[1] for entry in log if entry[0] == "label"]
    assert any("fx/(1+xi)" in text for text in labels) and any("no skew" in text for text in labels)
    assert "imuToCamera" in labels and "as imported" in labels
    buttons = [entry[1] for entry in log if entry[0] == "operator"]
    for operator in ("calibration.render_preview", "calibration.show_field_of_view", "calibration.occlusion_check"):
        assert operator in buttons
    objects["cam0"].data.lens = 10.0
    objects["cam0"].location.x += 0.1
    bpy.context.view_layer.update()
    labels = [entry[1] for entry in _draw(bpy, objects["cam0"]) if entry[0] == "label"]
    assert "edited in scene" in labels and any("changed by hand" in text for text in labels)
    labels = [entry[1] for entry in _draw(bpy, objects["output"]) if entry[0] == "label"]
    assert "imuToOutput" in labels
    labels = [entry[1] for entry in _draw(bpy, objects["imu"]) if entry[0] == "label"]
    assert "2 camera(s)" in labels
    assert any("Select an object" in entry[1] for entry in _draw(bpy, None) if entry[0] == "label")


def test_moved_output_frame_exports_new_imu_to_output(bpy_scene, tmp_path):
    bpy = bpy_scene
    from mathutils import Matrix

    bpy.context.scene.unit_settings.scale_length = 0.001
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    output = objects["output"]
    output.matrix_world = Matrix.Translation((0.0, 0.0, 50.0)) @ output.matrix_world @ Matrix.Rotation(math.radians(90.0), 4, "X")
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "out.json")
    assert same_bits(out["cameras"], example()["cameras"])
    old = np.linalg.inv(np.array(example()["imuToOutput"]))
    new = np.linalg.inv(np.array(out["imuToOutput"]))  # output pose in the IMU frame, metres
    assert np.abs(new[:3, 3] - (old[:3, 3] + [0.0, 0.0, 0.05])).max() < 1e-6
    turn = old[:3, :3].T @ new[:3, :3]
    assert np.abs(turn - np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])).max() < 1e-6
    rotation = np.array(out["imuToOutput"])[:3, :3]
    assert np.abs(rotation.T @ rotation - np.eye(3)).max() < 1e-12


def _hand_placed_rig(bpy, metres_per_unit=1.0):
    """An empty and two cameras placed by hand, as on a CAD model (cam_b turned and shifted)."""
    from mathutils import Euler

    scene = bpy.context.scene
    scene.unit_settings.scale_length = metres_per_unit
    scene.render.resolution_x, scene.render.resolution_y = 1024, 768
    scene.render.pixel_aspect_x = 1.0
    mount = bpy.data.objects.new("imu_mount", None)
    scene.collection.objects.link(mount)
    mount.location = (0.3 / metres_per_unit, 0.1 / metres_per_unit, 0.0)
    mount.rotation_euler = Euler((0.1, 0.0, 0.4))
    cameras = []
    for name, offset, lens, shift in (("cam_a", 0.0, 24.0, (0.0, 0.0)), ("cam_b", 0.08, 18.5, (0.02, -0.01))):
        data = bpy.data.cameras.new(name)
        data.lens, data.shift_x, data.shift_y = lens, *shift
        obj = bpy.data.objects.new(name, data)
        scene.collection.objects.link(obj)
        obj.location = (0.3 / metres_per_unit + offset / metres_per_unit, 0.1 / metres_per_unit, 0.05 / metres_per_unit)
        obj.rotation_euler = Euler((math.radians(85.0), 0.0, math.radians(10.0 + 20.0 * offset)))
        cameras.append(obj)
    bpy.context.view_layer.update()
    for obj in bpy.context.scene.objects:
        obj.select_set(obj in cameras)
    bpy.context.view_layer.objects.active = mount
    return mount, cameras


@pytest.mark.parametrize("metres_per_unit", [1.0, 0.001])
def test_make_rig_from_hand_placed_objects(bpy_scene, tmp_path, metres_per_unit):
    bpy = bpy_scene
    mount, cameras = _hand_placed_rig(bpy, metres_per_unit)
    before = data_snapshot(bpy)
    assert bpy.ops.calibration.make_rig() == {"FINISHED"}
    assert data_snapshot(bpy) == before  # nothing created, nothing re-parented
    out = export_file(bpy, tmp_path / "designed.json")
    assert [c["model"] for c in out["cameras"]] == ["pinhole", "pinhole"]
    for obj, camera in zip(cameras, out["cameras"]):
        assert (camera["imageWidth"], camera["imageHeight"]) == (1024, 768)
        assert camera["focalLengthX"] == pytest.approx(obj.data.lens * 1024 / 36.0, rel=1e-6)
        expected = np.linalg.inv(np.linalg.inv(matrix(mount.matrix_world)) @ matrix(obj.matrix_world) @ FLIP)
        expected[:3, 3] *= metres_per_unit
        assert np.abs(np.array(camera["imuToCamera"]) - expected).max() < 1e-6
        bpy.context.scene.camera = obj
        bpy.context.view_layer.update()
        assert pixel_errors(bpy, obj, mount, camera, metres_per_unit=metres_per_unit).max() < 1e-3
    # untouched since: the same numbers again, bit for bit
    assert same_bits(export_file(bpy, tmp_path / "again.json"), out)


def test_make_rig_refusals_change_nothing(bpy_scene, tmp_path):
    bpy = bpy_scene
    mount, cameras = _hand_placed_rig(bpy)
    cameras[1].data.type = "ORTHO"
    before = data_snapshot(bpy)
    with pytest.raises(RuntimeError, match=r"cameras\[1\]: 'cam_b' is a ortho camera"):
        bpy.ops.calibration.make_rig()
    assert data_snapshot(bpy) == before
    assert all(o.calibration.role == "NONE" for o in bpy.context.scene.objects)
    bpy.context.view_layer.objects.active = cameras[0]
    with pytest.raises(RuntimeError, match="the active object is not an empty: make the IMU's empty active"):
        bpy.ops.calibration.make_rig()


def test_as_designed_rig_composed_with_a_device_calibration(bpy_scene, tmp_path):
    """The mechanical engineer's job: as-designed extrinsics from CAD + per-device stereo."""
    bpy = bpy_scene
    mount, cameras = _hand_placed_rig(bpy)
    assert bpy.ops.calibration.make_rig() == {"FINISHED"}
    assert bpy.ops.calibration.add_output() == {"FINISHED"}
    output = bpy.context.scene.objects["output"]
    output.location = (0.0, 0.0, -0.04)  # 4 cm below the IMU, in its frame
    bpy.context.view_layer.update()
    designed = export_file(bpy, tmp_path / "designed.json")
    assert np.abs(np.linalg.inv(np.array(designed["imuToOutput"]))[:3, 3] - [0.0, 0.0, -0.04]).max() < 1e-6
    device = write(tmp_path, model_document("kannala-brandt4", 4), "device.json")
    package = __import__("sys").modules["bl_ext.user_default.camera_imu_calibration"]
    result = package.addon.batch.compose(str(device), str(tmp_path / "designed.json"), str(tmp_path / "merged.json"))
    assert result.ok, result.line()
    merged = json.loads((tmp_path / "merged.json").read_text())
    assert same_bits(merged["cameras"][0]["imuToCamera"], designed["cameras"][0]["imuToCamera"])
    assert same_bits(merged["imuToOutput"], designed["imuToOutput"])
    assert merged["cameras"][0]["model"] == "kannala-brandt4"


def test_preferences_are_keyed_by_the_package_and_give_defaults(bpy_scene, tmp_path):
    bpy = bpy_scene
    package = "bl_ext.user_default.camera_imu_calibration"
    prefs = bpy.context.preferences.addons[package].preferences
    assert prefs.bl_rna.identifier == "CalibrationPreferences"
    prefs.import_at_cursor = False
    try:
        bpy.context.scene.cursor.location = (5.0, 0.0, 0.0)
        # the preference decides unless the caller chose
        bpy.ops.import_scene.calibration_json(directory=str(EXAMPLE.parent), files=[{"name": EXAMPLE.name}])
        imu = next(o for o in bpy.context.scene.objects if o.calibration.role == "IMU")
        assert tuple(imu.matrix_world.translation) == (0.0, 0.0, 0.0)
        bpy.ops.import_scene.calibration_json(directory=str(EXAMPLE.parent), files=[{"name": EXAMPLE.name}], at_cursor=True,
                                              update_existing=False)
        imus = [o for o in bpy.context.scene.objects if o.calibration.role == "IMU"]
        assert sorted(tuple(o.matrix_world.translation) for o in imus) == [(0.0, 0.0, 0.0), (5.0, 0.0, 0.0)]
    finally:
        prefs.import_at_cursor = True


def _refused(bpy, operator, message, **kwargs):
    """``operator`` is unavailable, and says ``message`` (its poll message) when called."""
    assert not operator.poll()
    with pytest.raises(RuntimeError) as caught:
        operator(**kwargs)
    assert f"{operator.idname_py()}.poll() {message}" in str(caught.value), str(caught.value)


def test_each_operator_says_why_it_is_unavailable(bpy_scene, tmp_path):
    bpy = bpy_scene
    ops = bpy.ops
    scene = bpy.context.scene
    # an empty scene: nothing to export, look through, reset, preview or add an output to
    _refused(bpy, ops.export_scene.calibration_json, "no calibration rig in the scene", filepath=str(tmp_path / "x.json"))
    _refused(bpy, ops.calibration.look_through, "no camera in the scene")
    _refused(bpy, ops.calibration.reset_camera, "no camera of a calibration rig in the scene")
    _refused(bpy, ops.calibration.render_preview, "no camera of a calibration rig in the scene")
    _refused(bpy, ops.calibration.add_output, "no calibration rig in the scene")
    _refused(bpy, ops.calibration.make_rig, "no active object: make the IMU's empty active, with the cameras selected")
    # import makes the new IMU active: not while a mesh is being edited
    bpy.ops.mesh.primitive_cube_add()
    bpy.ops.object.mode_set(mode="EDIT")
    _refused(bpy, ops.import_scene.calibration_json, "switch to Object Mode to import a calibration", filepath=str(EXAMPLE))
    bpy.ops.object.mode_set(mode="OBJECT")
    assert ops.import_scene.calibration_json.poll()
    # Make Rig from Selection: an empty outside a rig, with cameras selected
    mount = bpy.data.objects.new("mount", None)
    scene.collection.objects.link(mount)
    bpy.context.view_layer.objects.active = mount
    _refused(bpy, ops.calibration.make_rig, "no camera is selected: select the rig's cameras, with the IMU's empty active")
    # a plain camera can be looked through, but not reset or previewed
    plain = bpy.data.objects.new("plain", bpy.data.cameras.new("plain"))
    scene.collection.objects.link(plain)
    assert ops.calibration.look_through.poll()
    _refused(bpy, ops.calibration.reset_camera, "no camera of a calibration rig in the scene")
    plain.select_set(True)
    assert ops.calibration.make_rig.poll()
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    for operator in (ops.export_scene.calibration_json, ops.calibration.look_through, ops.calibration.reset_camera,
                     ops.calibration.render_preview):
        assert operator.poll(), operator.idname_py()
    # the rig's IMU active: it has an output frame already, and is no IMU to be
    bpy.context.view_layer.objects.active = objects["imu"]
    _refused(bpy, ops.calibration.add_output, "rig 'imu' has an output frame already")
    _refused(bpy, ops.calibration.make_rig, "the active object is part of a calibration rig already")
    bpy.context.view_layer.objects.active = objects["cam0"]
    _refused(bpy, ops.calibration.add_output, "the active object is not the IMU of a rig")
    _refused(bpy, ops.calibration.make_rig, "the active object is not an empty: make the IMU's empty active, with the cameras selected")
    bpy.data.objects.remove(objects["output"])
    bpy.context.view_layer.objects.active = objects["imu"]
    assert ops.calibration.add_output.poll()
    # available, but the options (or the active object) name no rig camera: execute says so
    with pytest.raises(RuntimeError, match="the active object is not a camera of a calibration rig"):
        ops.calibration.reset_camera()
    with pytest.raises(RuntimeError, match="'plain' is not a camera of a calibration rig"):
        ops.calibration.render_preview(camera="plain")
    with pytest.raises(RuntimeError, match="the active object is not a camera"):
        ops.calibration.look_through()


def _two_rigs(bpy, tmp_path):
    """Rigs ``left`` (the example) and ``right`` (brown-conrady 8); a camera of ``left`` active."""
    other = model_document("brown-conrady", 8)
    write(tmp_path, example(), "left.json")
    write(tmp_path, other, "right.json")
    assert bpy.ops.import_scene.calibration_json(directory=str(tmp_path), files=[{"name": "left.json"}, {"name": "right.json"}]) == {"FINISHED"}
    left_camera = next(o for o in bpy.data.collections["left"].objects if o.calibration.role == "CAMERA")
    bpy.context.view_layer.objects.active = left_camera
    return other


def test_export_takes_the_collection_blender_passes(bpy_scene, tmp_path):
    bpy = bpy_scene
    other = _two_rigs(bpy, tmp_path)
    # the collection decides, not the active object (a camera of the other rig)
    assert same_bits(export_file(bpy, tmp_path / "r.json", collection="right"), other)
    assert same_bits(export_file(bpy, tmp_path / "l.json", collection="left"), example())
    assert same_bits(export_file(bpy, tmp_path / "a.json"), example())  # no collection: the active rig
    # a rig whose IMU was moved to another collection still belongs to the collection of its sensors
    right_imu = next(o for o in bpy.data.collections["right"].objects if o.calibration.role == "IMU")
    cad = bpy.data.collections.new("cad")
    bpy.context.scene.collection.children.link(cad)
    cad.objects.link(right_imu)
    bpy.data.collections["right"].objects.unlink(right_imu)
    assert same_bits(export_file(bpy, tmp_path / "r2.json", collection="right"), other)
    assert same_bits(export_file(bpy, tmp_path / "r3.json", collection="cad"), other)
    empty = bpy.data.collections.new("empty")
    bpy.context.scene.collection.children.link(empty)
    with pytest.raises(RuntimeError, match="collection 'empty' holds no calibration rig"):
        bpy.ops.export_scene.calibration_json(filepath=str(tmp_path / "x.json"), collection="empty")
    with pytest.raises(RuntimeError, match="no collection named 'nothing'"):
        bpy.ops.export_scene.calibration_json(filepath=str(tmp_path / "x.json"), collection="nothing")
    # a collection holding both rigs: the active object's, else refused
    both = bpy.data.collections.new("both")
    bpy.context.scene.collection.children.link(both)
    both.children.link(bpy.data.collections["left"])
    both.children.link(bpy.data.collections["right"])
    assert same_bits(export_file(bpy, tmp_path / "b.json", collection="both"), example())
    bpy.context.view_layer.objects.active = None
    with pytest.raises(RuntimeError, match="collection 'both' holds 2 rigs"):
        bpy.ops.export_scene.calibration_json(filepath=str(tmp_path / "x.json"), collection="both")
    assert not (tmp_path / "x.json").exists()


def test_collection_exporter_exports_its_collections_rig(bpy_scene, tmp_path):
    bpy = bpy_scene
    handler = bpy.types.FileHandler.bl_rna_get_subclass_py("CALIBRATION_FH_json")
    assert handler.bl_export_operator == "export_scene.calibration_json"
    other = _two_rigs(bpy, tmp_path)
    view_layer = bpy.context.view_layer
    for name in ("right", "left"):  # an exporter on each rig's collection, as the Properties editor adds
        view_layer.active_layer_collection = view_layer.layer_collection.children[name]
        assert bpy.context.collection.name == name
        assert bpy.ops.collection.exporter_add(name="CALIBRATION_FH_json") == {"FINISHED"}
        exporters = bpy.data.collections[name].exporters
        assert len(exporters) == 1
        exporters[0].export_properties.filepath = str(tmp_path / f"{name}_exported.json")
    bpy.context.view_layer.objects.active = next(o for o in bpy.data.collections["left"].objects if o.calibration.role == "CAMERA")
    view_layer.active_layer_collection = view_layer.layer_collection.children["right"]
    assert bpy.ops.collection.export_all() == {"FINISHED"}  # the active collection's exporters
    assert same_bits(json.loads((tmp_path / "right_exported.json").read_text()), other)
    assert not (tmp_path / "left_exported.json").exists()
    view_layer.active_layer_collection = view_layer.layer_collection.children["left"]
    assert bpy.ops.collection.export_all() == {"FINISHED"}
    assert same_bits(json.loads((tmp_path / "left_exported.json").read_text()), example())
    # File > Export All Collections: every exporter, each its collection's rig
    for name in ("left", "right"):
        (tmp_path / f"{name}_exported.json").unlink()
    assert bpy.ops.wm.collection_export_all() == {"FINISHED"}
    assert same_bits(json.loads((tmp_path / "right_exported.json").read_text()), other)
    assert same_bits(json.loads((tmp_path / "left_exported.json").read_text()), example())


FORMATS_DATA = Path(__file__).resolve().parents[1] / "data" / "formats"


@pytest.mark.parametrize("name,fmt", [("euroc_kalibr_imucam_chain_openvins.yaml", "kalibr"),
                                      ("euroc_cam0_camera_info.yaml", "ros"),
                                      ("euroc_stereo_opencv.yaml", "opencv")])
def test_import_reads_kalibr_ros_and_opencv_yaml(bpy_scene, tmp_path, name, fmt):
    bpy = bpy_scene
    batch = __import__("sys").modules["bl_ext.user_default.camera_imu_calibration.addon.batch"]
    path = FORMATS_DATA / name
    calibration, found = batch.load_any(str(path))
    assert found == fmt
    import_file(bpy, path)
    stem = path.stem
    assert stem in bpy.data.collections
    objects = {o.name: o for o in bpy.data.collections[stem].objects}
    imu = objects["imu"]
    cameras = sorted((o for o in objects.values() if o.calibration.role == "CAMERA"), key=lambda o: o.calibration.index)
    assert len(cameras) == len(calibration.cameras) >= 1
    for obj, camera in zip(cameras, calibration.cameras):
        expected = camera.to_json()
        assert same_bits(json.loads(obj.calibration.data_json), expected)
        pose = matrix(imu.matrix_world) @ np.linalg.inv(np.array(expected["imuToCamera"])) @ FLIP
        assert np.abs(matrix(obj.matrix_world) - pose).max() < 1e-6
        bpy.context.scene.camera = obj
        bpy.context.view_layer.update()
        assert pixel_errors(bpy, obj, imu, expected).max() < 1e-3
    assert same_bits(export_file(bpy, tmp_path / "out.json"), calibration.to_json())


@pytest.mark.parametrize("count", [4, 5, 12])
def test_brown_conrady_outside_the_manuals_form_imports_with_a_warning_and_exports_as_it_is(bpy_scene, tmp_path,
                                                                                          capfd, count):
    """A calibration.json of OpenCV's 4, 5 or 12 brown-conrady coefficients: the import reports a
    WARNING per camera (the SDK reads 8 or 14), the export writes the file's bytes again."""
    bpy = bpy_scene
    path = tmp_path / "rig.json"
    text = json.dumps(model_document("brown-conrady", count), indent=2) + "\n"
    path.write_text(text)
    capfd.readouterr()
    import_file(bpy, path)
    warnings = [line for line in capfd.readouterr().out.splitlines() if line.startswith("Warning: ")]
    assert [line.split(": ")[2] for line in warnings] == [f"cameras[{i}].distortionCoefficients" for i in (0, 1)]
    assert all(f"rig.json: cameras[{i}].distortionCoefficients: brown-conrady with {count} coefficients: the Spectacular "
               "AI SDK reads 8 or 14" in line for i, line in enumerate(warnings))
    export_file(bpy, tmp_path / "out.json")
    assert (tmp_path / "out.json").read_text() == text
    imported = FORMATS_DATA / "euroc_stereo_opencv.yaml"  # another format's file: the manual's 8, no such warning
    import_file(bpy, imported)
    assert "Spectacular AI SDK" not in capfd.readouterr().out


def test_bad_yaml_is_refused_naming_the_file_and_field(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    before = data_snapshot(bpy)
    text = (FORMATS_DATA / "euroc_kalibr_imucam_chain_openvins.yaml").read_text()
    bad = tmp_path / "rig-camchain.yaml"
    bad.write_text(text.replace("intrinsics: [458.654,", "intrinsics: [1.0, 458.654,", 1))
    with pytest.raises(RuntimeError, match=r"rig-camchain\.yaml: cam0\.intrinsics: expected 4 numbers, got 5 \(nothing imported\)"):
        bpy.ops.import_scene.calibration_json(filepath=str(bad))
    assert data_snapshot(bpy) == before
    unknown = tmp_path / "notes.yml"
    unknown.write_text("what: [1, 2]\n")
    with pytest.raises(RuntimeError, match=r"notes\.yml: cannot tell the format"):
        bpy.ops.import_scene.calibration_json(filepath=str(unknown))
    # one bad file among several: nothing is imported
    good = tmp_path / "euroc_cam0_camera_info.yaml"
    good.write_text((FORMATS_DATA / good.name).read_text())
    with pytest.raises(RuntimeError, match="rig-camchain.yaml: cam0.intrinsics"):
        bpy.ops.import_scene.calibration_json(directory=str(tmp_path), files=[{"name": good.name}, {"name": bad.name}])
    assert data_snapshot(bpy) == before


def test_drop_on_the_viewport_or_the_outliner(bpy_scene, tmp_path):
    bpy = bpy_scene
    handler = bpy.types.FileHandler.bl_rna_get_subclass_py("CALIBRATION_FH_json")
    assert handler.bl_file_extensions == ".json;.yaml;.yml"
    assert bpy.ops.import_scene.calibration_json.get_rna_type().properties["filter_glob"].default == "*.json;*.yaml;*.yml"
    areas = {area.type: area for area in bpy.context.screen.areas}
    assert {"VIEW_3D", "OUTLINER", "PROPERTIES"} <= set(areas)
    accepted = {}
    for kind, area in areas.items():
        with bpy.context.temp_override(area=area):
            accepted[kind] = handler.poll_drop(bpy.context)
    assert accepted["VIEW_3D"] and accepted["OUTLINER"] and not accepted["PROPERTIES"]
    # what a drop runs: the operator invoked with the dropped files, no file browser
    for kind, name in (("OUTLINER", "euroc_stereo_opencv.yaml"), ("VIEW_3D", "euroc_cam0_camera_info.yaml")):
        with bpy.context.temp_override(area=areas[kind]):
            assert bpy.ops.import_scene.calibration_json("INVOKE_DEFAULT", directory=str(FORMATS_DATA), files=[{"name": name}]) == {"FINISHED"}
        assert Path(name).stem in bpy.data.collections
    imus = [o for o in bpy.context.scene.objects if o.calibration.role == "IMU"]
    assert len(imus) == 2


def _modified_example() -> dict:
    """The example with cam0's fx and cam1's imuToCamera changed, and a new unknown field."""
    doc = example()
    doc["cameras"][0]["focalLengthX"] = 702.1234567890123
    doc["cameras"][1]["imuToCamera"] = rigid_list(0.02, -0.01, 0.03, [-0.131, 0.0021, -0.0049])
    doc["deviceSerial"] = "re-calibrated"
    return doc


def _cad_base(bpy, name="cad_base", location=(0.5, -0.2, 0.1)):
    base = bpy.data.objects.new(name, None)
    bpy.context.scene.collection.objects.link(base)
    base.location = location
    base.rotation_euler = (0.2, -0.1, 0.7)
    bpy.context.view_layer.update()
    return base


def _parent_keeping_world(bpy, child, parent):
    world = child.matrix_world.copy()
    child.parent = parent
    child.matrix_world = world
    bpy.context.view_layer.update()


def _imus(bpy):
    return [o for o in bpy.context.scene.objects if o.calibration.role == "IMU"]


def test_reimport_updates_the_rig_in_place(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    imu = objects["imu"]
    # the rig mounted on a CAD part, which is then moved; another object stands by
    base = _cad_base(bpy)
    _parent_keeping_world(bpy, imu, base)
    base.location = (1.5, 0.3, -0.4)
    bystander = _cad_base(bpy, "bystander", (3.0, 0.0, 0.0))
    bpy.context.view_layer.update()
    imu_world = matrix(imu.matrix_world)
    bystander_world = matrix(bystander.matrix_world)
    before = data_snapshot(bpy)
    modified = _modified_example()
    folder = tmp_path / "recalibrated"
    folder.mkdir()
    path = write(folder, modified, "calibration.json")  # the same name: the same rig
    import_file(bpy, path)
    bpy.context.view_layer.update()
    assert data_snapshot(bpy) == before  # one rig: nothing added, nothing removed
    assert _imus(bpy) == [imu] and bpy.context.view_layer.objects.active == imu
    assert imu.parent == base and np.array_equal(matrix(imu.matrix_world), imu_world)
    assert np.array_equal(matrix(bystander.matrix_world), bystander_world) and bystander.parent is None
    assert imu.calibration.source_path == str(path)
    for i, name in enumerate(("cam0", "cam1")):
        camera = modified["cameras"][i]
        obj = objects[name]
        assert obj.parent == imu
        assert same_bits(json.loads(obj.calibration.data_json), camera)
        pose = imu_world @ np.linalg.inv(np.array(camera["imuToCamera"])) @ FLIP
        assert np.abs(matrix(obj.matrix_world) - pose).max() < 1e-6
        bpy.ops.calibration.look_through(camera=name)
        assert pixel_errors(bpy, obj, imu, camera).max() < 1e-3
    assert same_bits(export_file(bpy, tmp_path / "out.json"), modified)
    # and back again: the first file's numbers, bit for bit
    import_file(bpy, EXAMPLE)
    assert _imus(bpy) == [imu] and imu.parent == base
    assert same_bits(export_file(bpy, tmp_path / "again.json"), example())


def test_reimport_keeps_sensors_on_cad_parts_and_adds_or_removes_cameras(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    imu = objects["imu"]
    bracket = _cad_base(bpy, "bracket", (0.1, 0.05, 0.0))
    _parent_keeping_world(bpy, objects["cam0"], bracket)
    # three cameras: cam0 moves on its bracket, cam2 is added
    three = _modified_example()
    three["cameras"].append(dict(three["cameras"][1], imuToCamera=rigid_list(0.1, 0.2, -0.3, [0.05, -0.02, 0.01]),
                                 model="brown-conrady", distortionCoefficients=[0.1, -0.02, 0.001, 0.0005]))
    three["cameras"][0]["imuToCamera"] = rigid_list(0.01, 0.0, 0.0, [0.02, 0.001, -0.003])
    folder = tmp_path / "three"
    folder.mkdir()
    import_file(bpy, write(folder, three, "calibration.json"))
    bpy.context.view_layer.update()
    objects = _objects(bpy)
    assert set(objects) == {"imu", "cam0", "cam1", "cam2", "output", "cam0_axes", "cam1_axes", "cam2_axes", "bracket"}
    assert objects["cam0"].parent == bracket and objects["cam2"].parent == imu
    assert objects["cam2_axes"].parent == objects["cam2"] and objects["cam2"].calibration.index == 2
    assert set(bpy.data.collections["calibration"].objects) >= {objects["cam2"], objects["cam2_axes"]}
    for i in range(3):
        pose = matrix(imu.matrix_world) @ np.linalg.inv(np.array(three["cameras"][i]["imuToCamera"])) @ FLIP
        assert np.abs(matrix(objects[f"cam{i}"].matrix_world) - pose).max() < 1e-6
    assert same_bits(export_file(bpy, tmp_path / "three.json"), three)
    # one camera and no output frame: cam1, cam2 and output go; a part mounted on cam1 stays put
    lens_cap = _cad_base(bpy, "lens_cap", (0.0, 0.0, 0.0))
    _parent_keeping_world(bpy, lens_cap, objects["cam1"])
    lens_cap_world = matrix(lens_cap.matrix_world)
    one = example()
    del one["cameras"][1]
    del one["imuToOutput"]
    folder = tmp_path / "one"
    folder.mkdir()
    bpy.ops.calibration.look_through(camera="cam2")  # the scene camera goes: cam0 takes over
    import_file(bpy, write(folder, one, "calibration.json"))
    bpy.context.view_layer.update()
    assert set(_objects(bpy)) == {"imu", "cam0", "cam0_axes", "bracket", "lens_cap"}
    assert "cam1" not in bpy.data.cameras and "cam2" not in bpy.data.cameras
    assert lens_cap.parent == imu and np.abs(matrix(lens_cap.matrix_world) - lens_cap_world).max() < 1e-6
    assert bpy.context.scene.camera == _objects(bpy)["cam0"]
    assert (bpy.context.scene.render.resolution_x, bpy.context.scene.render.resolution_y) == (1280, 800)
    assert same_bits(export_file(bpy, tmp_path / "one.json"), one)
    # the output frame comes back with a file that has one
    import_file(bpy, EXAMPLE)
    assert same_bits(export_file(bpy, tmp_path / "back.json"), example())
    assert _objects(bpy)["output"].parent == imu


def test_update_existing_off_imports_a_second_rig(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    modified = _modified_example()
    path = write(tmp_path, modified, "calibration.json")
    assert bpy.ops.import_scene.calibration_json(filepath=str(path), update_existing=False) == {"FINISHED"}
    assert len(_imus(bpy)) == 2 and "calibration.001" in bpy.data.collections
    # both rigs as they came
    assert same_bits(export_file(bpy, tmp_path / "a.json", collection="calibration"), example())
    assert same_bits(export_file(bpy, tmp_path / "b.json", collection="calibration.001"), modified)
    # a collection holding two rigs is not guessed at: refused, nothing changes
    bpy.data.collections["calibration"].children.link(bpy.data.collections["calibration.001"])
    before = data_snapshot(bpy)
    with pytest.raises(RuntimeError, match=r"calibration\.json: collection 'calibration' holds 2 rigs \(imu, imu\.001\): keep one, or turn off Update Existing Rig"):
        bpy.ops.import_scene.calibration_json(filepath=str(path))
    assert data_snapshot(bpy) == before
    assert same_bits(export_file(bpy, tmp_path / "c.json", collection="calibration.001"), modified)


def test_preview_dialog_options_and_the_preference_scale(bpy_scene):
    bpy = bpy_scene
    prefs = bpy.context.preferences.addons["bl_ext.user_default.camera_imu_calibration"].preferences
    assert prefs.bl_rna.properties["preview_scale"].default == 0.5 and prefs.preview_scale == 0.5
    properties = bpy.ops.calibration.render_preview.get_rna_type().properties
    # what the dialog shows (its non-hidden options), in order; the camera comes from the button
    shown = [p.name for p in properties if p.identifier != "rna_type" and not p.is_hidden]
    assert shown == ["Engine", "Quick", "Scale", "Samples", "Supersample", "Outside Colour", "File"]
    assert properties["camera"].is_hidden
    assert properties["scale"].default == 1.0  # a script's preview is full size unless it says otherwise


def test_every_option_has_a_tooltip_and_scene_changes_are_one_undo_step(bpy_scene):
    bpy = bpy_scene
    package = __import__("sys").modules["bl_ext.user_default.camera_imu_calibration"]
    operators = [cls for module in package.operators.modules for cls in module.classes if issubclass(cls, bpy.types.Operator)]
    assert len(operators) == 8 + sum(len(getattr(package.operators, m).classes) for m in ("identities", "output", "field_of_view", "occlusion", "review", "report", "record"))
    structs = [getattr(getattr(bpy.ops, cls.bl_idname.split(".")[0]), cls.bl_idname.split(".")[1]).get_rna_type()
               for cls in operators]
    prefs = bpy.context.preferences.addons["bl_ext.user_default.camera_imu_calibration"].preferences
    structs += [bpy.types.Object.bl_rna.properties["calibration"].fixed_type,
                prefs.bl_rna]
    for struct in structs:
        for prop in struct.properties:
            if prop.identifier not in ("rna_type", "bl_idname"):  # Blender's own
                assert prop.description, f"{struct.identifier}.{prop.identifier} has no tooltip"
    for cls in operators:
        assert cls.__doc__, cls.bl_idname
        if cls.bl_idname != "export_scene.calibration_json":  # export writes a file, not the scene
            assert {"REGISTER", "UNDO"} <= cls.bl_options, cls.bl_idname


def test_a_rig_that_cannot_be_updated_is_refused_before_anything_changes(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    objects = _objects(bpy)
    objects["cam1"].calibration.index = 0  # two cameras claim cameras[0]
    write(tmp_path, example(), "other.json")
    write(tmp_path, _modified_example(), "calibration.json")
    before = data_snapshot(bpy)
    with pytest.raises(RuntimeError, match=r"calibration\.json: rig 'imu' has two cameras with index 0 \(cam0, cam1\)"):
        bpy.ops.import_scene.calibration_json(directory=str(tmp_path), files=[{"name": "other.json"}, {"name": "calibration.json"}])
    assert data_snapshot(bpy) == before  # other.json was not imported either
    assert bpy.ops.import_scene.calibration_json(filepath=str(tmp_path / "calibration.json"), update_existing=False) == {"FINISHED"}
    assert len(_imus(bpy)) == 2


def test_export_keeps_the_imported_text_where_nothing_changed(bpy_scene, tmp_path):
    """File > Export writes an untouched rig byte for byte as the file it came from (spacing,
    number spelling), and a moved camera changes only that camera's imuToCamera lines; with
    Keep Unchanged Text off (or `export --reformat`) it writes this add-on's own layout."""
    import difflib

    from addon.calibration import document, json_text
    from test_json_text import ODD

    bpy = bpy_scene
    source = tmp_path / "odd.json"
    source.write_text(ODD)
    import_file(bpy, source)
    out = tmp_path / "out.json"
    assert bpy.ops.export_scene.calibration_json(filepath=str(out)) == {"FINISHED"}
    assert out.read_text() == ODD
    assert bpy.ops.export_scene.calibration_json(filepath=str(out), keep_text=False) == {"FINISHED"}
    assert out.read_text() == json_text.dumps(document.loads(ODD))

    example_copy = tmp_path / "calibration.json"
    example_copy.write_text(EXAMPLE.read_text())
    bpy.ops.wm.read_homefile(use_empty=True)
    import_file(bpy, example_copy)
    assert bpy.ops.calibration.stereo_lock(lock=False) == {"FINISHED"}
    cam1 = bpy.data.objects["cam1"]
    cam1.location.x += 0.01
    bpy.context.view_layer.update()
    assert bpy.ops.export_scene.calibration_json(filepath=str(out)) == {"FINISHED"}
    changed = [line for line in difflib.unified_diff(EXAMPLE.read_text().splitlines(), out.read_text().splitlines(), n=0, lineterm="")
               if line[:1] in "+-" and not line.startswith(("+++", "---"))]
    assert 2 <= len(changed) <= 6 and all("," in line and line.strip("+- ").startswith("[") for line in changed), changed
    assert same_bits(json.loads(out.read_text())["cameras"][0], example()["cameras"][0])


def test_the_time_shift_survives_import_and_export_and_is_edited_in_the_panel(bpy_scene, tmp_path):
    """``imuToCameraShiftSeconds`` is kept per camera bit for bit (a long double, -0.0), drawn in
    the camera's panel, edited there as text (empty removes it); a Kalibr file's
    ``timeshift_cam_imu`` imports as it negated."""
    bpy = bpy_scene
    source = example()
    source["cameras"][0]["imuToCameraShiftSeconds"] = 0.009991234567891234
    source["cameras"][1]["imuToCameraShiftSeconds"] = -0.0
    import_file(bpy, write(tmp_path, source))
    objects = _objects(bpy)
    assert same_bits(export_file(bpy, tmp_path / "out.json"), source)
    props = objects["cam0"].calibration
    assert props.imu_to_camera_shift_seconds == "0.009991234567891234"
    assert ("prop", "imu_to_camera_shift_seconds", "0.009991234567891234") in _draw(bpy, objects["cam0"])
    props.imu_to_camera_shift_seconds = "soon"
    assert "imuToCameraShiftSeconds: 'soon' is not a number" in props.edit_error
    props.imu_to_camera_shift_seconds = "-0.0125"
    objects["cam1"].calibration.imu_to_camera_shift_seconds = ""
    assert props.edit_error == ""
    source["cameras"][0]["imuToCameraShiftSeconds"] = -0.0125
    del source["cameras"][1]["imuToCameraShiftSeconds"]
    assert same_bits(export_file(bpy, tmp_path / "edited.json"), source)
    kalibr_file = FORMATS_DATA / "kalibr_wiki_chain.yaml"
    import_file(bpy, kalibr_file)
    cameras = sorted((o for o in bpy.data.collections[kalibr_file.stem].objects if o.calibration.role == "CAMERA"),
                     key=lambda o: o.calibration.index)
    assert [json.loads(o.calibration.data_json)["imuToCameraShiftSeconds"] for o in cameras] == [8.121e-05, 8.681e-05]
