"""The output frame and the tolerance a rig stores: the output empty and what it exports."""

from __future__ import annotations

import json

import bpy
import numpy as np

from ...addon.calibration import document
from ...addon.geometry import extrinsics, output_frame
from ...addon.errors import CalibrationError
from .cameras import ROLE_OUTPUT, _snapshot, current_imu_to_camera, current_imu_to_output, role
from .rig import _attach_output, _place
from .rig_index import rig_cameras, rig_members, rig_objects_changed
from .units import sensor_in_imu_units, world_direction_in_imu, world_point_in_imu


#: the IMU's custom property holding the last tolerance check (JSON, with the poses' fingerprint)
TOLERANCE_KEY = "calibration_tolerance"
#: the output empty's custom property: how its frame was made and the camera its angles are to (JSON)
FRD_KEY = "calibration_frd"


def current_imu_to_cameras(scene: bpy.types.Scene, imu: bpy.types.Object) -> list[np.ndarray]:
    """``imuToCamera`` of each camera of the rig as export would write it now, in order."""
    return [current_imu_to_camera(imu, obj, scene)[0] for obj in rig_cameras(scene, imu)]


def store_tolerance(scene: bpy.types.Scene, imu: bpy.types.Object, result: dict) -> None:
    """Keep a tolerance check on the rig, with the fingerprint of the poses it was made for."""
    result = dict(result, fingerprint=extrinsics.pose_fingerprint(current_imu_to_cameras(scene, imu)))
    imu[TOLERANCE_KEY] = json.dumps(result)


def current_tolerance(scene: bpy.types.Scene, imu: bpy.types.Object) -> dict | None:
    """The rig's last tolerance check, while its cameras are where they were for it (else None)."""
    text = imu.get(TOLERANCE_KEY)
    if not isinstance(text, str) or not text:
        return None
    result = json.loads(text)
    try:
        poses = current_imu_to_cameras(scene, imu)
    except CalibrationError:
        return None
    return result if result.get("fingerprint") == extrinsics.pose_fingerprint(poses) else None


def add_output_frame(context: bpy.types.Context, imu: bpy.types.Object) -> bpy.types.Object:
    """An ``output`` empty at the IMU (``imuToOutput`` = identity), to be moved where wanted."""
    scene = context.scene
    if any(role(o) == ROLE_OUTPUT for o in rig_members(scene, imu)):
        raise CalibrationError(f"rig {imu.name!r} has an output frame already")
    output = bpy.data.objects.new("output", None)
    for collection in imu.users_collection:
        collection.objects.link(output)
    output.show_name = True
    output.calibration.role = ROLE_OUTPUT
    rig_objects_changed()
    output.calibration.rig_id = imu.calibration.rig_id
    _attach_output(output, imu, document.IDENTITY4, imu.empty_display_size / 0.75, scene)
    context.view_layer.update()
    _snapshot(imu, output)
    return output


def set_output_frame(context: bpy.types.Context, imu: bpy.types.Object, imu_to_output) -> bpy.types.Object:
    """Place the rig's ``output`` empty (added first if the rig has none) at ``imu_to_output``
    (metres), keeping its exact float64 values for export."""
    scene = context.scene
    outputs = [o for o in rig_members(scene, imu) if role(o) == ROLE_OUTPUT]
    if len(outputs) > 1:
        raise CalibrationError(f"rig {imu.name!r} has {len(outputs)} output frames; keep one")
    imu_to_output = np.array(document.parse_rigid_matrix(np.asarray(imu_to_output, dtype=np.float64).tolist(),
                                                         "imuToOutput"), dtype=np.float64)
    output = outputs[0] if outputs else add_output_frame(context, imu)
    output.calibration.data_json = json.dumps(imu_to_output.tolist())
    _place(imu, output, sensor_in_imu_units(imu_to_output, scene, flip=False))  # keeps a CAD parent
    context.view_layer.update()
    _snapshot(imu, output)
    return output


def scene_frd(scene: bpy.types.Scene, imu: bpy.types.Object, toward, origin=None) -> np.ndarray:
    """``imuToOutput`` of the FRD frame of a CAD scene: down the scene's -Z (gravity in the CAD's
    world), forward from ``origin`` toward the world point ``toward``, made level, the origin at
    the world point ``origin`` (the centre of gravity; None: the IMU). Points in Blender units."""
    origin_imu = np.zeros(3) if origin is None else world_point_in_imu(imu, origin, scene)
    toward_imu = world_point_in_imu(imu, toward, scene)
    if not np.linalg.norm(toward_imu - origin_imu) > 1e-9:
        raise CalibrationError("the point forward is at the origin: it gives no direction", "toward")
    down = world_direction_in_imu(imu, (0.0, 0.0, -1.0))
    return output_frame.frd_from_down_forward(down, toward_imu - origin_imu, origin_imu, path="toward")


def store_frd_method(output: bpy.types.Object, method: str, camera: int) -> None:
    """Keep on the output empty how its frame was made and which camera its angles are to."""
    output[FRD_KEY] = json.dumps({"method": method, "camera": int(camera)})


def output_frame_angles(scene: bpy.types.Scene, imu: bpy.types.Object) -> dict | None:
    """The panel's figures: how the rig's output frame was made and how far its forward (X) and
    down (Z) are from its camera's Z and Y now (``output_frame.frd_to_camera_axes``); None
    without an output frame or that camera."""
    outputs = [o for o in rig_members(scene, imu) if role(o) == ROLE_OUTPUT]
    if len(outputs) != 1:
        return None
    text = outputs[0].get(FRD_KEY)
    made = json.loads(text) if isinstance(text, str) and text else {"method": "", "camera": 0}
    try:
        camera = {o.calibration.index: o for o in rig_cameras(scene, imu)}.get(made.get("camera", 0))
        if camera is None:
            return None
        imu_to_output, _untouched = current_imu_to_output(imu, outputs[0], scene)
        imu_to_camera, _untouched = current_imu_to_camera(imu, camera, scene)
    except CalibrationError:
        return None
    return {**made, **output_frame.frd_to_camera_axes(imu_to_output, imu_to_camera)}
