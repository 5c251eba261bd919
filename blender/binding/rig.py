"""Building and updating a rig from a calibration, reading it back for export, and opening
a .blend with rigs."""

from __future__ import annotations

import json
import os
import uuid
from typing import Iterable

import bpy
import numpy as np
from mathutils import Matrix

from ...addon.calibration import document, files
from ...addon.lenses import intrinsics
from ...addon.calibration.document import Calibration, Camera
from ...addon.errors import CalibrationError
from ...addon.geometry.transforms import invert_rigid, rigid_part
from .units import (OPENCV_TO_BLENDER_CAMERA, imu_to_sensor_from_scene, metres_per_unit, sensor_in_imu_units,
                    to_blender, to_numpy)
from .cameras import (ROLE_AXES, ROLE_CAMERA, ROLE_IMU, ROLE_OUTPUT, _snapshot, apply_intrinsics,
                      blender_camera_settings, camera_entry, current_imu_to_camera, current_imu_to_output, look_through,
                      role, set_camera_entry)
from .stereo_lock import _forget_pair, _lock_calibrated_pair, _locked_pair_poses, set_stereo_lock
from .rig_index import _sorted_cameras, rig_members, rig_objects_changed, rigs, rigs_in_collection


# --------------------------------------------------------------------------------------------
# building a rig


def _attach_output(output: bpy.types.Object, imu: bpy.types.Object, imu_to_output, size: float, scene) -> None:
    """Make ``output`` (an empty) the output frame of ``imu``'s rig, at ``imuToOutput``."""
    output.empty_display_type = "ARROWS"
    output.empty_display_size = size
    output.calibration.data_json = json.dumps([list(row) for row in imu_to_output])
    output.parent = imu
    output.matrix_parent_inverse = Matrix.Identity(4)
    output.matrix_basis = to_blender(sensor_in_imu_units(np.array(imu_to_output, dtype=np.float64), scene, flip=False))


def _display_size(calibration: Calibration) -> float:
    """A size in metres that fits the rig: a fraction of its extent, within 1 cm and 20 cm."""
    points = [invert_rigid(c.imu_to_camera_matrix)[:3, 3] for c in calibration.cameras]
    points.append(np.zeros(3))
    if calibration.imu_to_output is not None:
        points.append(invert_rigid(calibration.imu_to_output_matrix)[:3, 3])
    points = np.array(points)
    extent = float(np.max(np.linalg.norm(points[:, None] - points[None], axis=-1)))
    return min(max(0.4 * extent, 0.01), 0.2)


def _new_member(collection, name: str, data, obj_role: str, rig_id: str, created: list) -> bpy.types.Object:
    obj = bpy.data.objects.new(name, data)
    created.append(obj)
    collection.objects.link(obj)
    obj.calibration.role = obj_role
    rig_objects_changed()
    obj.calibration.rig_id = rig_id
    obj.show_name = obj_role != ROLE_AXES
    return obj


def _header_json(calibration: Calibration) -> str:
    header = calibration.to_json()
    header["cameras"] = len(calibration.cameras)  # the cameras live on their objects
    return json.dumps(header)


def _add_camera(collection, imu: bpy.types.Object, index: int, camera: Camera, size: float, scene,
                created_objects: list, created_data: list) -> bpy.types.Object:
    """A new camera object ``camN`` of ``imu``'s rig, with its ``camN_axes``."""
    rig_id = imu.calibration.rig_id
    unit = 1.0 / metres_per_unit(scene)
    data = bpy.data.cameras.new(f"cam{index}")
    created_data.append(data)
    obj = _new_member(collection, f"cam{index}", data, ROLE_CAMERA, rig_id, created_objects)
    obj.calibration.index = index
    obj.calibration.data_json = json.dumps(camera.to_json())
    data.display_size = size
    data.clip_start = 0.01 * unit
    data.clip_end = 1000.0 * unit
    data.passepartout_alpha = 0.9
    apply_intrinsics(obj, camera)
    obj.parent = imu
    obj.matrix_parent_inverse = Matrix.Identity(4)
    obj.matrix_basis = to_blender(sensor_in_imu_units(camera.imu_to_camera_matrix, scene, flip=True))
    axes = _new_member(collection, f"cam{index}_axes", None, ROLE_AXES, rig_id, created_objects)
    axes.empty_display_type = "ARROWS"
    axes.empty_display_size = size * 0.5
    axes.parent = obj
    axes.matrix_basis = to_blender(OPENCV_TO_BLENDER_CAMERA)  # OpenCV X right, Y down, Z forward
    axes.hide_select = True
    return obj


def build_rig(
    context: bpy.types.Context,
    calibration: Calibration,
    name: str,
    source_path: str = "",
    location=None,
    source_text: str | None = None,
) -> bpy.types.Object:
    """Create the rig of ``calibration`` in the scene; returns its IMU empty. ``source_text``,
    the calibration.json's text, is kept for exports that keep its spelling (``export_text_of``).

    All or nothing: what a Blender rig cannot hold is refused before anything is made
    (``CalibrationError``), and if anything fails half way, what was created is removed again.
    """
    intrinsics.check_blender_rig(calibration)
    scene = context.scene
    created_objects: list[bpy.types.Object] = []
    created_data = []
    collection = bpy.data.collections.new(name)
    try:
        scene.collection.children.link(collection)
        rig_id = uuid.uuid4().hex
        size = _display_size(calibration) / metres_per_unit(scene)

        imu = _new_member(collection, "imu", None, ROLE_IMU, rig_id, created_objects)
        imu.empty_display_type = "ARROWS"
        imu.empty_display_size = size * 0.75
        imu.calibration.data_json = _header_json(calibration)
        imu.calibration.source_path = source_path
        imu.calibration.source_text = source_text or ""
        imu.matrix_world = Matrix.Translation(location if location is not None else (0.0, 0.0, 0.0))

        cameras = [_add_camera(collection, imu, index, camera, size, scene, created_objects, created_data)
                   for index, camera in enumerate(calibration.cameras)]
        sensors = list(cameras)
        if calibration.imu_to_output is not None:
            output = _new_member(collection, "output", None, ROLE_OUTPUT, rig_id, created_objects)
            _attach_output(output, imu, calibration.imu_to_output, size, scene)
            sensors.append(output)

        context.view_layer.update()
        for obj in sensors:
            _snapshot(imu, obj)
        _lock_calibrated_pair(imu, calibration)
        if cameras:
            look_through(scene, cameras[0])
        return imu
    except BaseException:
        for obj in created_objects:
            bpy.data.objects.remove(obj)
        for data in created_data:
            bpy.data.cameras.remove(data)
        bpy.data.collections.remove(collection)
        raise


# --------------------------------------------------------------------------------------------
# updating a rig in place (a re-import)


def rig_to_update(scene: bpy.types.Scene, name: str) -> bpy.types.Object | None:
    """The rig an import of a file named ``name`` (its stem) updates: the one in the collection
    of that name, if the scene has it; ``None`` when there is none."""
    collection = bpy.data.collections.get(name)
    if collection is None:
        return None
    found = rigs_in_collection(scene, collection)
    if len(found) > 1:
        names = ", ".join(o.name for o in found)
        raise CalibrationError(
            f"collection {name!r} holds {len(found)} rigs ({names}): keep one, or turn off Update Existing Rig"
        )
    if not found:
        return None
    _sensors_to_update(scene, found[0])  # a rig that cannot be updated is refused before anything changes
    return found[0]


def _sensors_to_update(scene: bpy.types.Scene, imu: bpy.types.Object):
    """The rig's cameras by index and its output frame (or None); refused when ambiguous."""
    members = rig_members(scene, imu)
    cameras: dict[int, bpy.types.Object] = {}
    for obj in _sorted_cameras(members):
        index = obj.calibration.index
        if index in cameras:
            raise CalibrationError(
                f"rig {imu.name!r} has two cameras with index {index} ({cameras[index].name}, {obj.name}): "
                "delete one, or turn off Update Existing Rig"
            )
        cameras[index] = obj
    outputs = [o for o in members if role(o) == ROLE_OUTPUT]
    if len(outputs) > 1:
        raise CalibrationError(f"rig {imu.name!r} has {len(outputs)} output frames: keep one, or turn off Update Existing Rig")
    return cameras, outputs[0] if outputs else None


def _place(imu: bpy.types.Object, obj: bpy.types.Object, sensor_in_imu: np.ndarray) -> None:
    """Put a sensor at its pose in the IMU frame (Blender units). One parented to the IMU gets it
    as its local matrix; one re-parented to a CAD part keeps that parent and is moved in the world."""
    if obj.parent == imu:
        obj.matrix_parent_inverse = Matrix.Identity(4)
        obj.matrix_basis = to_blender(sensor_in_imu)
    else:
        obj.matrix_world = to_blender(rigid_part(to_numpy(imu.matrix_world)) @ sensor_in_imu)


def _remove_sensor(obj: bpy.types.Object) -> None:
    """Remove a camera (with its axes) or an output frame; other objects hanging under it (a CAD
    part) stay where they are in the world, under its parent."""
    for child in list(obj.children):
        if role(child) == ROLE_AXES:
            bpy.data.objects.remove(child)
        else:
            world = child.matrix_world.copy()
            child.parent = obj.parent
            child.matrix_world = world
    data = obj.data
    bpy.data.objects.remove(obj)
    if data is not None and data.users == 0:
        bpy.data.cameras.remove(data)


def update_rig(context: bpy.types.Context, imu: bpy.types.Object, calibration: Calibration,
               source_path: str = "", source_text: str | None = None) -> bpy.types.Object:
    """Give ``imu``'s rig the values and poses of ``calibration``, in place, as a re-import.

    The IMU is not moved and keeps its parent (a CAD part); each camera gets its entry's
    intrinsics, coefficients and ``imuToCamera`` (its Blender camera follows), the output frame
    its ``imuToOutput``; sensors re-parented to CAD parts keep their parents. Cameras are matched
    by index: missing ones are added, those beyond the file's cameras removed (with their axes),
    and so is the output frame when the file has none. Other objects are left alone. What a
    Blender rig cannot hold is refused (``CalibrationError``) before anything changes.
    """
    intrinsics.check_blender_rig(calibration)
    scene = context.scene
    cameras, output = _sensors_to_update(scene, imu)
    _forget_pair(imu)  # the cameras move by the file here: neither follows the other
    context.view_layer.update()  # current world matrices for the sensors under CAD parts
    # new cameras go where the rig's cameras are (the file's collection), else with the IMU
    collection = next((c for o in cameras.values() for c in o.users_collection), None)
    collection = collection or next(iter(imu.users_collection), scene.collection)
    size = next((o.data.display_size for o in cameras.values()), _display_size(calibration) / metres_per_unit(scene))
    imu.calibration.data_json = _header_json(calibration)
    if source_path:
        imu.calibration.source_path = source_path
    imu.calibration.source_text = source_text or ""
    sensors = []
    for index, camera in enumerate(calibration.cameras):
        obj = cameras.pop(index, None)
        if obj is None:
            obj = _add_camera(collection, imu, index, camera, size, scene, [], [])
        else:
            obj.calibration.data_json = json.dumps(camera.to_json())
            _place(imu, obj, sensor_in_imu_units(camera.imu_to_camera_matrix, scene, flip=True))
        apply_intrinsics(obj, camera, scene if scene.camera == obj else None)
        sensors.append(obj)
    for obj in cameras.values():
        _remove_sensor(obj)
    if calibration.imu_to_output is not None:
        if output is not None:
            output.calibration.data_json = json.dumps([list(row) for row in calibration.imu_to_output])
            _place(imu, output, sensor_in_imu_units(calibration.imu_to_output_matrix, scene, flip=False))
        else:
            output = _new_member(collection, "output", None, ROLE_OUTPUT, imu.calibration.rig_id, [])
            _attach_output(output, imu, calibration.imu_to_output, size, scene)
        sensors.append(output)
    elif output is not None:
        _remove_sensor(output)

    context.view_layer.update()
    for obj in sensors:
        _snapshot(imu, obj)
    if imu.calibration.stereo_locked or len(calibration.cameras) < 2:
        _lock_calibrated_pair(imu, calibration)  # the new file's T_0->1 (an unlocked pair stays unlocked)
    if scene.camera is None:
        look_through(scene, sensors[0])
    return imu


def set_camera_entries(context: bpy.types.Context, imu: bpy.types.Object,
                       entries: dict[bpy.types.Object, Camera], unmoved: Iterable[bpy.types.Object] = ()) -> None:
    """Give cameras of ``imu``'s rig new entries (intrinsics and ``imuToCamera``), move them to
    match (except those ``unmoved``, whose entry is where they are already), and take their
    snapshots: each exports its entry bit-for-bit until it is moved again."""
    scene = context.scene
    unmoved = set(unmoved)
    context.view_layer.update()
    _forget_pair(imu)  # the cameras move by their entries here: neither follows the other
    for obj, camera in entries.items():
        obj.calibration.data_json = json.dumps(camera.to_json())
        if obj not in unmoved:
            _place(imu, obj, sensor_in_imu_units(camera.imu_to_camera_matrix, scene, flip=True))
        apply_intrinsics(obj, camera, scene if scene.camera == obj else None)
    context.view_layer.update()
    for obj in entries:
        _snapshot(imu, obj)
    if imu.calibration.stereo_locked:  # the pair is locked with its new T_0->1
        set_stereo_lock(scene, imu, True)


def make_rig(context: bpy.types.Context, imu: bpy.types.Object, cameras: list[bpy.types.Object],
             output: bpy.types.Object | None = None) -> bpy.types.Object:
    """Turn objects placed by hand (a CAD model's camera mounts) into a rig: ``imu`` (an empty)
    becomes the IMU, ``cameras`` (Blender cameras) cam0, cam1, ... with the pinhole their lens,
    shift and the scene resolution give, and their as-designed extrinsics from where they are.
    Nothing is re-parented. All or nothing: a camera that cannot be one changes nothing."""
    scene = context.scene
    if imu.type != "EMPTY" or role(imu) != "NONE":
        raise CalibrationError(f"{imu.name!r} cannot be the IMU: it must be an empty that is not in a rig")
    if not cameras:
        raise CalibrationError("select the cameras of the rig")
    context.view_layer.update()
    entries = []
    for index, obj in enumerate(cameras):
        path = f"cameras[{index}]"
        if obj.type != "CAMERA" or role(obj) != "NONE":
            raise CalibrationError(f"{obj.name!r} is not a camera outside a rig", path)
        if obj.data.type != "PERSP":
            raise CalibrationError(f"{obj.name!r} is a {obj.data.type.lower()} camera; only perspective cameras have a pinhole", path)
        pinhole = intrinsics.blender_to_pinhole(blender_camera_settings(obj, scene))
        entry = {
            "imageWidth": pinhole.width,
            "imageHeight": pinhole.height,
            "focalLengthX": pinhole.fx,
            "focalLengthY": pinhole.fy,
            "principalPointX": pinhole.cx,
            "principalPointY": pinhole.cy,
            "model": "pinhole",
            "distortionCoefficients": [],
            "imuToCamera": imu_to_sensor_from_scene(imu, obj, scene, flip=True).tolist(),
        }
        entries.append(document.parse_camera(entry, path))
    imu_to_output = None
    if output is not None:
        if output.type != "EMPTY" or role(output) != "NONE":
            raise CalibrationError(f"{output.name!r} cannot be the output frame: it must be an empty that is not in a rig")
        imu_to_output = document.parse_rigid_matrix(imu_to_sensor_from_scene(imu, output, scene, flip=False).tolist(), "imuToOutput")
    rig_id = uuid.uuid4().hex
    imu.calibration.role = ROLE_IMU
    imu.calibration.rig_id = rig_id
    imu.calibration.data_json = json.dumps({"cameras": len(entries)})
    for index, (obj, camera) in enumerate(zip(cameras, entries)):
        obj.calibration.role = ROLE_CAMERA
        obj.calibration.rig_id = rig_id
        obj.calibration.index = index
        set_camera_entry(obj, camera)
        _snapshot(imu, obj)
    if output is not None:
        output.calibration.role = ROLE_OUTPUT
        output.calibration.rig_id = rig_id
        output.calibration.data_json = json.dumps([list(r) for r in imu_to_output])
        _snapshot(imu, output)
    rig_objects_changed()
    return imu


def open_blend(path: str) -> bpy.types.Scene:
    """Open a .blend (headless: no UI); an unreadable one is a CalibrationError naming it."""
    name = os.path.basename(path)
    if not os.path.isfile(path):
        raise CalibrationError("no such file", file=name)
    try:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False)
    except RuntimeError as err:  # Blender could not read it
        raise CalibrationError(str(err).strip(), file=name) from None
    bpy.context.view_layer.update()
    return bpy.context.scene


def save_blend_copy(path: str) -> None:
    """Save the open file as ``path`` through ``files.writing`` (a temp name in the same folder,
    renamed when Blender is done: never half a .blend there, the mode as for every output); the
    open file keeps its own name. Blender's failure is a CalibrationError naming ``path``."""
    with files.writing(path, keep_extension=True) as temp:
        os.unlink(temp)  # else Blender keeps the empty temp file as a backup (NAME.blend1)
        try:
            done = bpy.ops.wm.save_as_mainfile(filepath=temp, check_existing=False, copy=True)
        except RuntimeError as err:  # "Error: Cannot open file ... for writing: ...\n"
            lines = str(err).strip().splitlines() or ["Blender failed"]
            reason = lines[0].removeprefix("Error: ").replace(temp + "@", path).replace(temp, path)
            raise files.cannot_write(path, reason) from None
        if done != {"FINISHED"} or not os.path.isfile(temp):
            raise files.cannot_write(path, "Blender did not save it")


def export_text_of(imu: bpy.types.Object) -> str | None:
    """The text of the calibration.json the rig was imported from, if any (for ``document.dump``'s
    ``keep_text``)."""
    return imu.calibration.source_text or None


def read_rig(imu: bpy.types.Object, scene: bpy.types.Scene) -> Calibration:
    """The calibration that the rig describes now (what export writes)."""
    members = rig_members(scene, imu)
    header = json.loads(imu.calibration.data_json) if imu.calibration.data_json else {}
    cameras_data = []
    cameras = _sorted_cameras(members)
    poses = [current_imu_to_camera(imu, obj, scene) for obj in cameras]
    _locked_pair_poses(imu, cameras, poses, scene)
    for obj, (matrix, untouched) in zip(cameras, poses):
        camera = camera_entry(obj)
        if not untouched:
            camera = camera.with_changes(imu_to_camera=matrix)
        cameras_data.append(camera.to_json())
    if not cameras_data:
        raise CalibrationError(f"rig {imu.name!r} has no cameras left")
    header["cameras"] = cameras_data
    outputs = [o for o in members if role(o) == ROLE_OUTPUT]
    if len(outputs) > 1:
        raise CalibrationError(f"rig {imu.name!r} has {len(outputs)} output frames; keep one")
    if outputs:
        matrix, untouched = current_imu_to_output(imu, outputs[0], scene)
        imported = header.get("imuToOutput")
        header["imuToOutput"] = json.loads(outputs[0].calibration.data_json) if untouched else matrix.tolist()
        if "imuForward" in header and header["imuToOutput"] != imported:
            # the SDK's calibrate-frd writes imuForward = imuToOutput's first row, and warns when
            # the two differ: a moved output frame (a preset, by hand) takes its forward along
            header["imuForward"] = [float(v) for v in np.asarray(header["imuToOutput"], dtype=np.float64)[0, :3]]
    else:
        header.pop("imuToOutput", None)
    try:
        return document.parse_calibration(header)
    except CalibrationError as err:
        raise CalibrationError(err.message, err.path, f"rig {imu.name!r}") from None


def rig_imported_from(scene: bpy.types.Scene, calibration_path: str, file: str, instead: str):
    """The scene's rig imported from the file ``calibration_path``; None when it has none (the
    caller then imports the file: a rig of another file never stands in for it). Several such
    rigs are refused, the error ending with ``instead`` (what to do: the operator to use)."""
    wanted = os.path.abspath(calibration_path)
    same = [i for i in rigs(scene) if i.calibration.source_path
            and os.path.abspath(bpy.path.abspath(i.calibration.source_path)) == wanted]
    if len(same) > 1:
        names = ", ".join(sorted(i.name for i in same))
        raise CalibrationError(f"the scene has {len(same)} rigs imported from {file} ({names}): {instead}", file=file)
    return same[0] if same else None
