"""Helpers for tests that drive the installed extension through its operators."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

FLIP = np.diag([1.0, -1.0, -1.0, 1.0])


def write(tmp_path: Path, doc: dict, name: str = "calib.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc, indent=1))
    return path


def matrix(m) -> np.ndarray:
    return np.array([list(r) for r in m], dtype=np.float64)


def import_file(bpy, path) -> None:
    assert bpy.ops.import_scene.calibration_json(filepath=str(path)) == {"FINISHED"}


def export_file(bpy, path, **kwargs) -> dict:
    assert bpy.ops.export_scene.calibration_json(filepath=str(path), **kwargs) == {"FINISHED"}
    return json.loads(Path(path).read_text())


def data_snapshot(bpy) -> dict:
    """Every data-block name of every kind, to see that nothing was added or removed."""
    # bpy.data.all_ids (Blender 5.2 and later) lists again the data-blocks of every other kind
    kinds = [k for k in dir(bpy.data) if k != "all_ids" and isinstance(getattr(bpy.data, k, None), bpy.types.bpy_prop_collection)]
    out = {}
    for kind in kinds:
        try:
            out[kind] = sorted(i.name for i in getattr(bpy.data, kind))
        except (AttributeError, TypeError):
            continue
    out["scene_objects"] = sorted(o.name for o in bpy.context.scene.objects)
    return out


def pixel_errors(bpy, camera_obj, imu_obj, calibration_camera, metres_per_unit=1.0, n=300, seed=0, pinhole=None):
    """|world_to_camera_view - pinhole projection| in pixels for random points the camera sees."""
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    scene = bpy.context.scene
    width, height = calibration_camera["imageWidth"], calibration_camera["imageHeight"]
    fx, fy, cx, cy = pinhole or (
        calibration_camera["focalLengthX"],
        calibration_camera["focalLengthY"],
        calibration_camera["principalPointX"],
        calibration_camera["principalPointY"],
    )
    rng = np.random.default_rng(seed)
    # pixels all over the image (and a little beyond), at depths of 0.3 to 5 m
    u = rng.uniform(-0.1 * width, 1.1 * width, n)
    v = rng.uniform(-0.1 * height, 1.1 * height, n)
    z = rng.uniform(0.3, 5.0, n)
    points_camera = np.column_stack([(u - cx) / fx * z, (v - cy) / fy * z, z, np.ones(n)])
    imu_to_camera = np.array(calibration_camera["imuToCamera"], dtype=np.float64)
    camera_to_imu = np.linalg.inv(imu_to_camera)
    points_imu = (camera_to_imu @ points_camera.T).T
    points_imu[:, :3] /= metres_per_unit
    imu_world = matrix(imu_obj.matrix_world)
    points_world = (imu_world @ points_imu.T).T
    errors = []
    for (pu, pv), p in zip(np.column_stack([u, v]), points_world):
        view = world_to_camera_view(scene, camera_obj, Vector(p[:3].tolist()))
        errors.append(max(abs(view.x * width - 0.5 - pu), abs((1.0 - view.y) * height - 0.5 - pv)))
    return np.array(errors)
