"""Numbers are sacred, also after an edit: exporting a rig after a move, a turn or a parent's
move keeps what the edit did not change bit-for-bit (a move keeps the rotation, a turn about
the camera's centre keeps the centre) and computes the rest in float64 from the imported
numbers and the edit. The edit is read from Blender's float32 matrices: that is the only
float32 error allowed, and each test bounds it against the edit that was made."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from addon.geometry.extrinsics import camera_to_camera
from addon.geometry.transforms import (edited_imu_to_sensor, invert_rigid, nearest_rotation, rigid, rigid_part,
                                       sensor_centre)
from blender_helpers import export_file, import_file, matrix
from samples import EXAMPLE, example, rotation, same_bits

EUROC = Path(__file__).resolve().parents[1] / "data" / "formats" / "euroc_kalibr_imucam_chain_openvins.yaml"
RIGS = pytest.mark.parametrize("source", [EUROC, EXAMPLE], ids=["euroc", "example"])
SCALES = pytest.mark.parametrize("metres_per_unit", [1.0, 0.001], ids=["metres", "millimetres"])

#: float32 unit round-off, and the float64 one
F32 = 2.0**-24
F64 = 2.0**-53
#: what "computed in float64" allows: relative to the numbers' size
FLOAT64_TOLERANCE = 1e-12


def test_an_edit_in_float64_is_the_rigid_motion_it_stands_for():
    """The core's composition: a turn about a pivot then a shift is that rigid motion of the
    sensor in the IMU frame; an unturned pose keeps its rotation bits, a turn about the
    sensor's own centre keeps the centre."""
    imu_to_sensor = rigid(rotation(0.4, -1.2, 2.5), [0.031, -0.12, 0.07])
    turn, shift, pivot = rotation(0.02, -0.01, 0.03), np.array([0.001, -0.002, 0.0005]), np.array([0.1, 0.05, -0.02])

    def moved(point):
        return rigid(np.eye(3), point)

    motion = moved(shift) @ moved(pivot) @ rigid(turn, np.zeros(3)) @ moved(-pivot)  # sensor_to_imu' = motion . sensor_to_imu
    expected = invert_rigid(motion @ invert_rigid(imu_to_sensor))
    assert np.abs(edited_imu_to_sensor(imu_to_sensor, turn, shift, pivot) - expected).max() <= 1e-15
    centre = sensor_centre(imu_to_sensor)
    about_itself = edited_imu_to_sensor(imu_to_sensor, turn)
    assert np.abs(sensor_centre(about_itself) - centre).max() <= 4 * F64 * np.abs(centre).max()
    assert np.abs(about_itself[:3, :3] - imu_to_sensor[:3, :3] @ turn.T).max() == 0.0
    shifted = edited_imu_to_sensor(imu_to_sensor, shift=shift)
    assert np.array_equal(shifted[:3, :3], imu_to_sensor[:3, :3])
    assert np.abs(sensor_centre(shifted) - (centre + shift)).max() <= 4 * F64 * np.abs(centre).max()


def _rig(bpy, tmp_path, source, metres_per_unit, locked=False) -> dict:
    """Import ``source`` into a scene of that unit scale, its IMU away from the origin (so that
    the world matrices carry float32 round-off), and return its export before any edit."""
    scene = bpy.context.scene
    scene.unit_settings.scale_length = metres_per_unit
    if metres_per_unit != 1.0:
        scene.unit_settings.length_unit = "MILLIMETERS"
    scene.cursor.location = tuple(v / metres_per_unit for v in (0.4, -0.3, 0.2))
    import_file(bpy, source)
    if not locked:
        assert bpy.ops.calibration.stereo_lock(lock=False) == {"FINISHED"}
    before = export_file(bpy, tmp_path / "before.json")
    if source == EXAMPLE:
        assert same_bits(before, example())  # no edit: bit-for-bit, as ever
    return before


def _centre(imu_to_sensor) -> np.ndarray:
    """The sensor's position in the IMU frame (metres): the point ``x`` with ``R x + t = 0``."""
    imu_to_sensor = np.array(imu_to_sensor, dtype=np.float64)
    return -np.linalg.solve(imu_to_sensor[:3, :3], imu_to_sensor[:3, 3])


def _in_imu(bpy, name) -> np.ndarray:
    """Object ``name``'s pose in the IMU frame from Blender's float32 world matrices (rigid parts,
    Blender units): what an edit is read from."""
    imu = bpy.data.objects["imu"]
    return invert_rigid(rigid_part(matrix(imu.matrix_world))) @ rigid_part(matrix(bpy.data.objects[name].matrix_world))


def _magnitude(bpy, metres_per_unit) -> float:
    """The largest world translation in the scene, metres: float32 rounds positions relative to it."""
    return max(float(np.abs(matrix(o.matrix_world)[:3, 3]).max()) for o in bpy.context.scene.objects) * metres_per_unit


def _assert_moved(out_matrix, in_matrix, shift):
    """``out`` is ``in`` moved by ``shift`` (IMU frame, metres): the same rotation bits, and the
    translation ``t - R shift`` computed in float64."""
    out, source = np.array(out_matrix), np.array(in_matrix)
    assert same_bits([row[:3] for row in out_matrix], [row[:3] for row in in_matrix])  # rotation: bit-for-bit
    expected = source[:3, 3] - source[:3, :3] @ shift
    assert np.abs(out[:3, 3] - expected).max() <= FLOAT64_TOLERANCE * np.abs(source[:3, 3]).max()


def _assert_shift(shift, intended, bpy, metres_per_unit):
    """The shift read from Blender is the intended one but for float32 rounding of positions."""
    assert np.abs(shift - intended).max() <= 8 * F32 * _magnitude(bpy, metres_per_unit)


@RIGS
@SCALES
def test_a_moved_camera_keeps_its_rotation_and_moves_by_the_edit(bpy_scene, tmp_path, source, metres_per_unit):
    bpy = bpy_scene
    before = _rig(bpy, tmp_path, source, metres_per_unit)
    rest = _in_imu(bpy, "cam1")
    bpy.data.objects["cam1"].location.x += 0.001 / metres_per_unit  # 1 mm along the IMU's x
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "out.json")
    shift = (_in_imu(bpy, "cam1")[:3, 3] - rest[:3, 3]) * metres_per_unit
    _assert_shift(shift, [0.001, 0.0, 0.0], bpy, metres_per_unit)
    _assert_moved(out["cameras"][1]["imuToCamera"], before["cameras"][1]["imuToCamera"], shift)
    assert same_bits(out["cameras"][0], before["cameras"][0])
    assert same_bits({k: v for k, v in out["cameras"][1].items() if k != "imuToCamera"},
                     {k: v for k, v in before["cameras"][1].items() if k != "imuToCamera"})
    assert same_bits(out.get("imuToOutput"), before.get("imuToOutput"))
    if source == EXAMPLE:  # the file as it was spelled, but for the three translations of cam1
        changed = [(a, b) for a, b in zip(EXAMPLE.read_text().splitlines(), (tmp_path / "out.json").read_text().splitlines())
                   if a != b]
        assert len(changed) == 3
        assert all(a.split(",")[:3] == b.split(",")[:3] for a, b in changed)  # the rotation as it was spelled


@RIGS
@SCALES
@pytest.mark.parametrize("angle", [math.radians(2.0), 2e-6], ids=["2deg", "2e-6rad"])
def test_a_camera_turned_about_its_centre_keeps_its_centre(bpy_scene, tmp_path, source, metres_per_unit, angle):
    """A turn of ``rotation_euler.z`` is a turn about the IMU's z through the camera's centre;
    2e-6 rad (0.4 arcsec) is a deliberate turn still, above float32 round-off of a rotation."""
    bpy = bpy_scene
    before = _rig(bpy, tmp_path, source, metres_per_unit)
    rest = _in_imu(bpy, "cam1")
    bpy.data.objects["cam1"].rotation_euler.z += angle
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "out.json")
    turn = nearest_rotation(_in_imu(bpy, "cam1")[:3, :3] @ rest[:3, :3].T)
    c, s = math.cos(angle), math.sin(angle)
    assert np.abs(turn - [[c, -s, 0], [s, c, 0], [0, 0, 1]]).max() <= 8 * F32
    new, old = np.array(out["cameras"][1]["imuToCamera"]), np.array(before["cameras"][1]["imuToCamera"])
    assert np.abs(new[:3, :3] - old[:3, :3] @ turn.T).max() <= FLOAT64_TOLERANCE  # R' = R turn^T, in float64
    assert np.abs(new[:3, :3] - old[:3, :3]).max() > angle / 10  # turned: not the imported rotation
    centre = _centre(before["cameras"][1]["imuToCamera"])
    assert np.abs(_centre(out["cameras"][1]["imuToCamera"]) - centre).max() <= 8 * F64 * np.abs(centre).max()
    assert same_bits(out["cameras"][0], before["cameras"][0])


@RIGS
@SCALES
def test_a_moved_and_turned_imu_with_a_moved_camera(bpy_scene, tmp_path, source, metres_per_unit):
    """The IMU moved and turned carries its cameras (their numbers stay); a camera moved too
    moves in the IMU's frame, keeping its rotation."""
    bpy = bpy_scene
    before = _rig(bpy, tmp_path, source, metres_per_unit)
    imu, cam1 = bpy.data.objects["imu"], bpy.data.objects["cam1"]
    rest = _in_imu(bpy, "cam1")
    imu.location = tuple(v / metres_per_unit for v in (2.0, -1.5, 0.7))
    imu.rotation_euler = (0.3, -0.2, 1.1)
    bpy.context.view_layer.update()
    assert same_bits(export_file(bpy, tmp_path / "imu.json"), before)
    cam1.location.y -= 0.002 / metres_per_unit  # in the IMU's frame: cam1's parent is the IMU
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "out.json")
    shift = (_in_imu(bpy, "cam1")[:3, 3] - rest[:3, 3]) * metres_per_unit
    _assert_shift(shift, [0.0, -0.002, 0.0], bpy, metres_per_unit)
    _assert_moved(out["cameras"][1]["imuToCamera"], before["cameras"][1]["imuToCamera"], shift)
    assert same_bits(out["cameras"][0], before["cameras"][0])


def _parent_keeping_world(bpy, child, parent):
    world = child.matrix_world.copy()
    child.parent = parent
    child.matrix_world = world
    bpy.context.view_layer.update()


@RIGS
@SCALES
def test_a_moved_cad_parent_moves_its_camera_and_a_moved_imu_the_cameras_off_it(bpy_scene, tmp_path, source,
                                                                                 metres_per_unit):
    """cam1 on a CAD bracket: moving the bracket moves cam1 alone (in the IMU's frame, which is
    turned against the world's). Then both cameras on the bracket and the IMU moved: both
    cameras move the other way in the IMU's frame, keeping their rotations."""
    bpy = bpy_scene
    before = _rig(bpy, tmp_path, source, metres_per_unit)
    rest = {name: _in_imu(bpy, name) for name in ("cam0", "cam1")}  # as imported: what edits are read against
    imu = bpy.data.objects["imu"]
    imu.rotation_euler = (0.2, 0.5, -0.8)
    bracket = bpy.data.objects.new("bracket", None)
    bpy.context.scene.collection.objects.link(bracket)
    bracket.location = tuple(v / metres_per_unit for v in (0.3, 0.1, -0.1))
    bpy.context.view_layer.update()
    _parent_keeping_world(bpy, bpy.data.objects["cam1"], bracket)
    assert same_bits(export_file(bpy, tmp_path / "parented.json"), before)
    imu_rotation = rigid_part(matrix(imu.matrix_world))[:3, :3]

    bracket.location.x += 0.001 / metres_per_unit  # world x
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "bracket.json")
    shift = (_in_imu(bpy, "cam1")[:3, 3] - rest["cam1"][:3, 3]) * metres_per_unit
    _assert_shift(shift, imu_rotation.T @ [0.001, 0.0, 0.0], bpy, metres_per_unit)
    _assert_moved(out["cameras"][1]["imuToCamera"], before["cameras"][1]["imuToCamera"], shift)
    assert same_bits(out["cameras"][0], before["cameras"][0])

    _parent_keeping_world(bpy, bpy.data.objects["cam0"], bracket)
    imu.location.z += 0.003 / metres_per_unit  # the IMU moves; the cameras on the bracket stay
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "imu.json")
    for index, (name, bracket_x) in enumerate((("cam0", 0.0), ("cam1", 0.001))):
        shift = (_in_imu(bpy, name)[:3, 3] - rest[name][:3, 3]) * metres_per_unit
        _assert_shift(shift, imu_rotation.T @ [bracket_x, 0.0, -0.003], bpy, metres_per_unit)
        _assert_moved(out["cameras"][index]["imuToCamera"], before["cameras"][index]["imuToCamera"], shift)
    assert same_bits(out.get("imuToOutput"), before.get("imuToOutput"))  # the output frame is the IMU's child


@SCALES
def test_a_moved_output_frame_keeps_its_rotation(bpy_scene, tmp_path, metres_per_unit):
    bpy = bpy_scene
    before = _rig(bpy, tmp_path, EXAMPLE, metres_per_unit)
    rest = _in_imu(bpy, "output")
    bpy.data.objects["output"].location.z += 0.05 / metres_per_unit
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "out.json")
    shift = (_in_imu(bpy, "output")[:3, 3] - rest[:3, 3]) * metres_per_unit
    _assert_shift(shift, [0.0, 0.0, 0.05], bpy, metres_per_unit)
    _assert_moved(out["imuToOutput"], before["imuToOutput"], shift)
    assert same_bits(out["cameras"], before["cameras"])


@RIGS
@SCALES
def test_a_locked_pair_moved_keeps_both_rotations_and_turned_keeps_the_leaders_centre(bpy_scene, tmp_path, source,
                                                                                      metres_per_unit):
    bpy = bpy_scene
    before = _rig(bpy, tmp_path, source, metres_per_unit, locked=True)
    stereo = camera_to_camera(*(np.array(c["imuToCamera"]) for c in before["cameras"][:2]))
    rest = _in_imu(bpy, "cam0")
    bpy.data.objects["cam0"].location.x += 0.001 / metres_per_unit  # cam1 follows
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "moved.json")
    shift = (_in_imu(bpy, "cam0")[:3, 3] - rest[:3, 3]) * metres_per_unit
    _assert_shift(shift, [0.001, 0.0, 0.0], bpy, metres_per_unit)
    for index in (0, 1):  # both by cam0's shift: T_0->1 holds in float64
        _assert_moved(out["cameras"][index]["imuToCamera"], before["cameras"][index]["imuToCamera"], shift)

    bpy.data.objects["cam0"].location.x -= 0.001 / metres_per_unit
    bpy.data.objects["cam0"].rotation_euler.z += math.radians(3.0)
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "turned.json")
    first, second = (np.array(c["imuToCamera"]) for c in out["cameras"][:2])
    centre = _centre(before["cameras"][0]["imuToCamera"])
    assert np.abs(_centre(first) - centre).max() <= 8 * F64 * np.abs(centre).max()
    assert np.abs(second - stereo @ first).max() <= FLOAT64_TOLERANCE
    assert np.abs(first[:3, :3] - np.array(before["cameras"][0]["imuToCamera"])[:3, :3]).max() > 0.01


def test_a_moved_camera_of_the_rectified_ghost_rig_keeps_its_rotation(bpy_scene, tmp_path):
    bpy = bpy_scene
    _rig(bpy, tmp_path, EXAMPLE, 1.0, locked=True)
    assert bpy.ops.calibration.rectify_stereo(alpha=0.0) == {"FINISHED"}
    ghost = {o.calibration.index: o for o in bpy.data.collections["calibration rectified"].objects
             if o.calibration.role == "CAMERA"}
    bpy.context.view_layer.objects.active = ghost[0]
    before = export_file(bpy, tmp_path / "ghost.json")
    ghost_imu = next(o for o in bpy.data.collections["calibration rectified"].objects if o.calibration.role == "IMU")

    def in_ghost_imu(obj):
        return invert_rigid(rigid_part(matrix(ghost_imu.matrix_world))) @ rigid_part(matrix(obj.matrix_world))

    rest = in_ghost_imu(ghost[1])
    ghost[1].location.y += 0.001  # the ghost pair is locked: its cam0 follows
    bpy.context.view_layer.update()
    out = export_file(bpy, tmp_path / "moved.json")
    shift = in_ghost_imu(ghost[1])[:3, 3] - rest[:3, 3]
    _assert_shift(shift, [0.0, 0.001, 0.0], bpy, 1.0)
    for index in (0, 1):
        _assert_moved(out["cameras"][index]["imuToCamera"], before["cameras"][index]["imuToCamera"], shift)
