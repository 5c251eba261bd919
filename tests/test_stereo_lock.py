"""The locked stereo pair: after an import cam0 and cam1 move as one, keeping the calibrated
T_0->1, whichever of them moves and however (a script's matrix_world, a moved CAD parent);
unlocked, each moves alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from addon.extrinsics import camera_to_camera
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
