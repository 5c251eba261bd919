"""The locked stereo pair: after an import cam0 and cam1 move as one, keeping the calibrated
T_0->1, whichever of them moves and however (a script's matrix_world, a moved CAD parent);
unlocked, each moves alone."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from addon.geometry.extrinsics import camera_to_camera
from blender_helpers import export_file, import_file
from samples import EXAMPLE, example, same_bits

CALIBRATED = camera_to_camera(*(np.array(c["imuToCamera"]) for c in example()["cameras"][:2]))


def _scene(bpy, metres_per_unit):
    scene = bpy.context.scene
    scene.unit_settings.scale_length = metres_per_unit
    if metres_per_unit != 1.0:
        scene.unit_settings.length_unit = "MILLIMETERS"
    import_file(bpy, EXAMPLE)
    return scene


def _motion(seed, unit):
    from mathutils import Euler, Matrix

    rng = np.random.default_rng(seed)
    return Matrix.Translation(tuple(rng.uniform(-0.3, 0.3, 3) / unit)) @ Euler(tuple(rng.uniform(-1, 1, 3))).to_matrix().to_4x4()


@pytest.mark.parametrize("metres_per_unit", [1.0, 0.001])
def test_moving_cam0_by_any_rigid_motion_carries_cam1(bpy_scene, tmp_path, metres_per_unit):
    bpy = bpy_scene
    _scene(bpy, metres_per_unit)
    cam0, cam1 = bpy.data.objects["cam0"], bpy.data.objects["cam1"]
    assert bpy.data.objects["imu"].calibration.stereo_locked
    untouched = export_file(bpy, tmp_path / "untouched.json")
    assert same_bits(untouched, example())  # an untouched pair: bit-for-bit
    for seed in range(4):
        before = cam1.matrix_world.copy()
        cam0.matrix_world = _motion(seed, metres_per_unit) @ cam0.matrix_world
        bpy.context.view_layer.update()
        assert (cam1.matrix_world.translation - before.translation).length > 1e-6, seed  # cam1 came along
        out = export_file(bpy, tmp_path / f"moved{seed}.json")
        first, second = (np.array(c["imuToCamera"]) for c in out["cameras"][:2])
        assert np.abs(second - CALIBRATED @ first).max() < 1e-9
        assert np.abs(first - np.array(example()["cameras"][0]["imuToCamera"])).max() > 1e-3
        # the scene shows it too: cam1 sits where T_0->1 puts it (float32)
        relative = np.array(cam0.matrix_world.inverted() @ cam1.matrix_world)
        baseline = np.linalg.norm(relative[:3, 3]) * metres_per_unit
        assert baseline == pytest.approx(np.linalg.norm(CALIBRATED[:3, 3]), abs=1e-5)


def test_moving_cam1_carries_cam0_and_a_moved_cad_parent_too(bpy_scene, tmp_path):
    bpy = bpy_scene
    _scene(bpy, 1.0)
    cam0, cam1 = bpy.data.objects["cam0"], bpy.data.objects["cam1"]
    cam1.matrix_world = _motion(7, 1.0) @ cam1.matrix_world
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "a.json")
    first, second = (np.array(c["imuToCamera"]) for c in out["cameras"][:2])
    assert np.abs(second - CALIBRATED @ first).max() < 1e-9
    assert np.abs(second - np.array(example()["cameras"][1]["imuToCamera"])).max() > 1e-3
    # cam0 on a CAD bracket: moving the bracket moves cam0, and cam1 follows
    bracket = bpy.data.objects.new("bracket", None)
    bpy.context.scene.collection.objects.link(bracket)
    bpy.context.view_layer.update()
    world = cam0.matrix_world.copy()
    cam0.parent = bracket
    cam0.matrix_world = world
    bpy.context.view_layer.update()
    bracket.rotation_euler.z += math.radians(20)
    bracket.location.x += 0.2
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "b.json")
    first, second = (np.array(c["imuToCamera"]) for c in out["cameras"][:2])
    assert np.abs(second - CALIBRATED @ first).max() < 1e-9


def test_unlocked_each_camera_moves_alone_and_locking_again_keeps_the_pair_as_it_is(bpy_scene, tmp_path):
    bpy = bpy_scene
    _scene(bpy, 1.0)
    imu, cam0, cam1 = (bpy.data.objects[n] for n in ("imu", "cam0", "cam1"))
    assert bpy.ops.calibration.stereo_lock(lock=False) == {"FINISHED"}
    assert not imu.calibration.stereo_locked
    before = cam1.matrix_world.copy()
    cam0.location.x += 0.05
    bpy.context.view_layer.update()
    assert cam1.matrix_world == before
    out = export_file(bpy, tmp_path / "alone.json")
    assert same_bits(out["cameras"][1], example()["cameras"][1])
    # locked again: the pair as it is now is what is kept
    assert bpy.ops.calibration.stereo_lock(lock=True) == {"FINISHED"}
    now = camera_to_camera(*(np.array(c["imuToCamera"]) for c in out["cameras"][:2]))
    cam0.rotation_euler.x += 0.3
    bpy.context.view_layer.update()
    moved = export_file(bpy, tmp_path / "relocked.json")
    first, second = (np.array(c["imuToCamera"]) for c in moved["cameras"][:2])
    assert np.abs(second - now @ first).max() < 1e-9


def test_the_panel_shows_the_lock(bpy_scene):
    from test_scene import _draw

    bpy = bpy_scene
    _scene(bpy, 1.0)
    labels = [entry[1] for entry in _draw(bpy, bpy.data.objects["imu"]) if entry[0] == "label"]
    assert "Stereo pair locked: cam0 and cam1 move as one" in labels
    assert ("operator", "calibration.stereo_lock") in _draw(bpy, bpy.data.objects["cam1"])
    bpy.ops.calibration.stereo_lock(lock=False)
    labels = [entry[1] for entry in _draw(bpy, bpy.data.objects["cam0"]) if entry[0] == "label"]
    assert "Stereo pair unlocked" in labels


def test_a_locked_pair_costs_blender_one_evaluation_per_move(bpy_scene):
    """The follower is moved before the update (depsgraph_update_pre) when the leader moved by
    its own transform, so that moving one camera of a locked pair evaluates the scene once, as
    with the add-on disabled (a big CAD scene pays for every evaluation)."""
    from mathutils import Matrix

    bpy = bpy_scene
    _scene(bpy, 1.0)
    cam0, cam1 = bpy.data.objects["cam0"], bpy.data.objects["cam1"]
    bpy.context.view_layer.update()
    evaluations = []

    def count(_scene, _depsgraph=None):
        evaluations.append(1)

    bpy.app.handlers.depsgraph_update_post.append(count)
    try:
        for leader, follower in ((cam0, cam1), (cam1, cam0)):
            before = follower.matrix_world.copy()
            evaluations.clear()
            leader.matrix_world = Matrix.Translation((0.05, -0.02, 0.01)) @ leader.matrix_world
            bpy.context.view_layer.update()
            assert len(evaluations) == 1
            assert (follower.matrix_world.translation - before.translation).length > 0.01
    finally:
        bpy.app.handlers.depsgraph_update_post.remove(count)


# --------------------------------------------------------------------------------------------
# the locked pair's stereo overlap: mesh <rig>_overlap under cam0 and its figures in the panel


def _opencv_pixels(camera: dict, points_in_camera: np.ndarray) -> np.ndarray:
    import cv2

    k = np.array([[camera["focalLengthX"], 0, camera["principalPointX"]],
                  [0, camera["focalLengthY"], camera["principalPointY"]], [0, 0, 1.0]])
    pixels, _ = cv2.fisheye.projectPoints(points_in_camera.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k,
                                          np.array(camera["distortionCoefficients"], dtype=np.float64))
    return pixels.reshape(-1, 2)


def _assert_in_both_cones(bpy, mesh_obj, distance_m, unit):
    """Every vertex of the overlap mesh, in each camera's OpenCV frame, in front of it and
    projected by OpenCV's own fisheye model into its image (within 1.5 px: the 64-ray cone's
    chords), and reaching to the distance along the pair's forward axis, no further."""
    bpy.context.view_layer.update()  # a new object's matrix_world
    world = np.array(mesh_obj.matrix_world) @ np.c_[np.array([v.co for v in mesh_obj.data.vertices]), np.ones(len(mesh_obj.data.vertices))].T
    assert world.shape[1] > 100
    centres, axes = [], []
    for name in ("cam0", "cam1"):
        camera_obj = bpy.data.objects[name]
        entry = json.loads(camera_obj.calibration.data_json)
        in_camera = np.diag([1.0, -1.0, -1.0, 1.0]) @ np.linalg.inv(np.array(camera_obj.matrix_world)) @ world
        points = in_camera[:3].T
        assert (points[:, 2] > 0).all(), name
        pixels = _opencv_pixels(entry, points)
        margin = 1.5
        assert (pixels >= -margin).all() and (pixels[:, 0] <= entry["imageWidth"] - 1 + margin).all() \
            and (pixels[:, 1] <= entry["imageHeight"] - 1 + margin).all(), name
        centres.append(np.array(camera_obj.matrix_world.translation))
        axes.append(-np.array(camera_obj.matrix_world.col[2][:3]))  # a Blender camera looks down -Z
    forward = (axes[0] + axes[1]) / np.linalg.norm(axes[0] + axes[1])
    depth = (world[:3].T - (centres[0] + centres[1]) / 2) @ forward
    assert distance_m - 1e-5 <= depth.max() * unit <= distance_m + 1e-5 and depth.min() > 0.0  # its far cap at the distance


@pytest.mark.parametrize("unit", [1.0, 0.001])
def test_the_overlap_mesh_of_a_locked_pair_follows_it_and_its_edits(bpy_scene, unit):
    """In a metre and a millimetre scene (the mesh is in scene units)."""
    from mathutils import Matrix

    bpy = bpy_scene
    _scene(bpy, unit)
    imu, cam0, cam1 = (bpy.data.objects[n] for n in ("imu", "cam0", "cam1"))
    bpy.context.view_layer.update()
    assert "imu_overlap" not in bpy.data.objects  # off by default: the figures alone
    imu.calibration.show_overlap = True  # the panel's toggle
    mesh_obj = bpy.data.objects["imu_overlap"]
    assert mesh_obj.parent == cam0 and mesh_obj.hide_render and mesh_obj.hide_select
    _assert_in_both_cones(bpy, mesh_obj, 1.0, unit)
    imu.calibration.overlap_distance = 0.4
    _assert_in_both_cones(bpy, bpy.data.objects["imu_overlap"], 0.4, unit)
    # a rigid move of the locked pair carries it, without a rebuild
    mesh_data = mesh_obj.data.name
    cam1.matrix_world = Matrix.Translation((0.3 / unit, -0.2 / unit, 0.1 / unit)) @ Matrix.Rotation(0.7, 4, "Z") @ cam1.matrix_world
    bpy.context.view_layer.update()
    assert mesh_obj.data.name == mesh_data
    _assert_in_both_cones(bpy, mesh_obj, 0.4, unit)
    # cam1's intrinsics: rebuilt (the handler after the edit's update)
    volume = json_figures(imu)["volume_m3"]
    cam1.calibration.focal_length_x = repr(1.5 * float(cam1.calibration.focal_length_x))
    bpy.context.view_layer.update()
    assert json_figures(imu)["volume_m3"] < volume and bpy.data.objects["imu_overlap"].data.name != mesh_data
    _assert_in_both_cones(bpy, bpy.data.objects["imu_overlap"], 0.4, unit)
    # unlock: removed; turn cam1 about its own centre, lock again: rebuilt with the new T_0->1
    bpy.ops.calibration.stereo_lock(lock=False, rig="imu")
    assert "imu_overlap" not in bpy.data.objects and json_figures(imu) is None
    centre = cam1.matrix_world.translation.copy()
    cam1.matrix_world = Matrix.Translation(centre) @ Matrix.Rotation(0.15, 4, "Y") @ Matrix.Translation(-centre) @ cam1.matrix_world
    bpy.context.view_layer.update()
    assert "imu_overlap" not in bpy.data.objects
    bpy.ops.calibration.stereo_lock(lock=True, rig="imu")
    turned = json_figures(imu)["volume_m3"]
    assert abs(turned - volume) > 1e-3 * volume
    _assert_in_both_cones(bpy, bpy.data.objects["imu_overlap"], 0.4, unit)


def json_figures(imu):
    return json.loads(imu["calibration_overlap"]) if "calibration_overlap" in imu else None


def test_the_identities_panel_shows_the_overlap_volume_and_where_it_starts(bpy_scene):
    from test_identities import _draw_identities

    from addon.lenses import stereo_overlap
    from addon.lenses.camera_models import camera_model_from_json

    bpy = bpy_scene
    _scene(bpy, 1.0)
    bpy.context.view_layer.update()  # the handler computes the figures, the panel only draws them
    cameras = example()["cameras"][:2]
    core = stereo_overlap.overlap(*(camera_model_from_json(c) for c in cameras), CALIBRATED, 1.0, 64, mesh=False)
    labels = _draw_identities(bpy, bpy.data.objects["cam1"])
    assert f"Overlap volume {core.volume_m3:.4f} m³ within 1 m" in labels
    assert f"Overlap starts at {core.near_m * 1000:.1f} mm" in labels
    bpy.ops.calibration.stereo_lock(lock=False, rig="imu")
    assert not any(text.startswith("Overlap") for text in _draw_identities(bpy, bpy.data.objects["cam1"]))
