"""The locked stereo pair: cam1 follows cam0 by the calibrated cam0-to-cam1 transform."""

from __future__ import annotations

import json

import bpy
import numpy as np

from ...addon.geometry.extrinsics import camera_to_camera
from ...addon.calibration.document import Calibration
from ...addon.errors import CalibrationError
from ...addon.geometry.transforms import invert_rigid, rigid_part, sensor_centre
from .units import (_imu_to_sensor, _same_pose, _world, imu_to_sensor_from_scene, sensor_edit, sensor_in_imu_units,
                    to_blender, to_numpy)
from .rig_index import _sorted_cameras, rig_members, rigs
from .cameras import camera_entry, current_imu_to_camera


#: float64 round-off allowed between two computations of the same product of rigid transforms
_FLOAT64_NOISE = 64.0 * 2.0**-53


# --------------------------------------------------------------------------------------------
# the locked stereo pair: cam0 and cam1 move as one, keeping the calibrated T_0->1


def _lock_calibrated_pair(imu: bpy.types.Object, calibration: Calibration) -> None:
    """After an import: lock cam0 and cam1 with the file's own ``T_0->1`` (exact)."""
    if len(calibration.cameras) < 2:
        imu.calibration.stereo_locked = False
        return
    first, second = (c.imu_to_camera_matrix for c in calibration.cameras[:2])
    imu.calibration.stereo_json = json.dumps(camera_to_camera(first, second).tolist())
    imu.calibration.stereo_locked = True
    imu.calibration.stereo_leader = 0
    _forget_pair(imu)


def stereo_pair(scene: bpy.types.Scene, imu: bpy.types.Object) -> tuple[bpy.types.Object, bpy.types.Object] | None:
    """cam0 and cam1 of the rig, if it has both."""
    by_index = {obj.calibration.index: obj for obj in _sorted_cameras(rig_members(scene, imu))}
    return (by_index[0], by_index[1]) if 0 in by_index and 1 in by_index else None


def cam0_to_cam1(imu: bpy.types.Object) -> np.ndarray | None:
    """The locked pair's ``T_0->1`` (metres), None when the pair is not locked."""
    if not imu.calibration.stereo_locked or not imu.calibration.stereo_json:
        return None
    return np.array(json.loads(imu.calibration.stereo_json), dtype=np.float64)


def set_stereo_lock(scene: bpy.types.Scene, imu: bpy.types.Object, lock: bool) -> None:
    """Lock (keeping ``T_0->1`` as the pair is now) or unlock the rig's first two cameras."""
    pair = stereo_pair(scene, imu)
    if lock and pair is None:
        raise CalibrationError(f"rig {imu.name!r} has no cam0 and cam1 to lock")
    if lock:
        first, second = (current_imu_to_camera(imu, obj, scene)[0] for obj in pair)
        imu.calibration.stereo_json = json.dumps(camera_to_camera(first, second).tolist())
        imu.calibration.stereo_leader = 0
    imu.calibration.stereo_locked = lock
    _forget_pair(imu)


def _locked_pair_poses(imu, cameras, poses, scene) -> None:
    """Export of a locked pair that was moved: the camera moved last exports its pose, the other
    ``T_0->1`` from it, in float64 (not from its float32 object). Untouched, both as imported.
    When the lock is the one of the two stored poses (``T_0->1`` computed from them, as an import
    does), the other camera gets the leader's edit about the leader's centre instead: the same
    pose, with what the edit did not change kept bit-for-bit (a moved pair keeps both rotations)."""
    cam0_to_1 = cam0_to_cam1(imu)
    if cam0_to_1 is None or len(cameras) < 2 or [c.calibration.index for c in cameras[:2]] != [0, 1]:
        return
    if poses[0][1] and poses[1][1]:
        return
    leader = imu.calibration.stereo_leader
    stored = [camera_entry(obj).imu_to_camera_matrix for obj in cameras[:2]]
    edit = sensor_edit(imu, cameras[leader], scene)
    if edit is not None and _same_in_float64(camera_to_camera(*stored), cam0_to_1):
        lead_centre = sensor_centre(stored[leader])
        poses[1 - leader] = (edit.applied_to(stored[1 - leader], pivot=lead_centre), False)
    else:
        poses[1 - leader] = (_follower_pose(cam0_to_1, leader, poses[leader][0]), False)


#: rig -> the world matrices of its locked pair as last seen (to tell which camera moved)
_pair_poses: dict[tuple, tuple] = {}


def _pair_key(imu: bpy.types.Object) -> tuple:
    return (imu.as_pointer(), imu.calibration.rig_id)


def _forget_pair(imu: bpy.types.Object) -> None:
    """The pair's cameras are moved here, on purpose: neither follows the other this time."""
    _pair_poses.pop(_pair_key(imu), None)
    _pair_bases.pop(_pair_key(imu), None)


def _same_in_float64(a: np.ndarray, b: np.ndarray) -> bool:
    # float64 round-off of the same product computed again (an edited pose differs by far more)
    return float(np.abs(a - b).max()) <= _FLOAT64_NOISE * (1.0 + float(np.abs(a[:3, 3]).max()))


def _follower_pose(cam0_to_1: np.ndarray, leader: int, lead_pose: np.ndarray) -> np.ndarray:
    """``imuToCamera`` of the pair's other camera when camera ``leader`` has ``lead_pose``."""
    return cam0_to_1 @ lead_pose if leader == 0 else invert_rigid(cam0_to_1) @ lead_pose


def _locked_pairs(scene: bpy.types.Scene):
    """``(imu, T_0->1, (cam0, cam1))`` of every locked rig of the scene with both cameras."""
    for imu in rigs(scene):
        cam0_to_1 = cam0_to_cam1(imu)
        if cam0_to_1 is None:
            continue
        try:
            pair = stereo_pair(scene, imu)
        except CalibrationError:  # an ambiguous duplicate: export says so
            continue
        if pair is not None:
            yield imu, cam0_to_1, pair


#: rig -> the local matrices (and parents' world matrices) of its locked pair before the last update
_pair_bases: dict[tuple, tuple] = {}


def _local_state(obj: bpy.types.Object) -> tuple[np.ndarray, np.ndarray]:
    parent = to_numpy(obj.parent.matrix_world) if obj.parent is not None else np.eye(4)
    return to_numpy(obj.matrix_basis), parent @ to_numpy(obj.matrix_parent_inverse)


def keep_stereo_pairs_before_update(scene: bpy.types.Scene) -> None:
    """Before a depsgraph update: where one camera of a locked pair was moved by its own
    transform (grab, rotate, a script setting ``matrix_world``) and its parent was not, the other
    is moved in the same update, so that a locked pair costs Blender one evaluation, not two.
    What this cannot see before the update (a moved CAD parent) ``keep_stereo_pairs`` does after."""
    for imu, cam0_to_1, pair in _locked_pairs(scene):
        key = _pair_key(imu)
        now = [_local_state(obj) for obj in pair]
        before = _pair_bases.get(key)
        _pair_bases[key] = now
        if before is None:
            continue
        moved = [not _same_pose(now[i][0], before[i][0]) for i in (0, 1)]
        parents_moved = [not _same_pose(now[i][1], before[i][1]) for i in (0, 1)]
        if moved[0] == moved[1] or any(parents_moved):
            continue
        leader = 0 if moved[0] else 1
        imu.calibration.stereo_leader = leader
        leader_world = now[leader][1] @ now[leader][0]
        follower = pair[1 - leader]
        imu_world = rigid_part(to_numpy(imu.matrix_world))
        lead_pose = _imu_to_sensor(invert_rigid(imu_world) @ rigid_part(leader_world), scene, flip=True)
        follower_pose = _follower_pose(cam0_to_1, leader, lead_pose)
        follower_world = imu_world @ sensor_in_imu_units(follower_pose, scene, flip=True)
        follower_local = np.linalg.inv(now[1 - leader][1]) @ follower_world
        follower.matrix_basis = to_blender(follower_local)
        state = list(now)
        state[1 - leader] = (follower_local, now[1 - leader][1])
        _pair_bases[key] = state
        # what the update after this one will show: both moved, which ``keep_stereo_pairs`` leaves be
        _pair_poses[key] = None


def keep_stereo_pairs(depsgraph: bpy.types.Depsgraph) -> None:
    """After a depsgraph update: where one camera of a locked pair moved (grab, snap, a moved
    CAD parent, a script) and the other did not, the other follows. Costs what the scene's
    locked rigs cost, and nothing when no object moved."""
    if not depsgraph.id_type_updated("OBJECT"):
        return
    scene = depsgraph.scene
    for imu, cam0_to_1, pair in _locked_pairs(scene):
        key = _pair_key(imu)
        now = (_world(pair[0]), _world(pair[1]))
        before = _pair_poses.get(key)
        _pair_poses[key] = now
        if before is None:  # first seen, or moved together before this update
            continue
        moved = [not _same_pose(now[i], before[i]) for i in (0, 1)]
        if not any(moved) or all(moved):  # nothing, or the whole rig (the IMU, a common parent) moved
            continue
        leader = 0 if moved[0] else 1
        imu.calibration.stereo_leader = leader
        lead_pose = imu_to_sensor_from_scene(imu, pair[leader], scene, flip=True)
        follower_pose = _follower_pose(cam0_to_1, leader, lead_pose)
        follower = pair[1 - leader]
        # in the world (not as a local matrix), so that its world matrix is right at once
        follower.matrix_world = to_blender(rigid_part(to_numpy(imu.matrix_world))
                                           @ sensor_in_imu_units(follower_pose, scene, flip=True))
        _pair_poses[key] = (_world(pair[0]), _world(pair[1]))
