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


# --------------------------------------------------------------------------------------------
# scene points: small emissive spheres on the rays of pixels, found again in a render
# (tests/synthetic/test_preview.py, and sdk_tests/preview_points.py in the main venv)


def emissive_material(bpy, name: str = "blob", color=(1.0, 1.0, 1.0, 1.0)):
    """A material that only emits ``color`` (strength 1): its pixels do not depend on lights or samples."""
    material = bpy.data.materials.new(name)
    if material.node_tree is None:
        material.use_nodes = True
    nodes = material.node_tree.nodes
    for node in list(nodes):
        if node.type != "OUTPUT_MATERIAL":
            nodes.remove(node)
    emission = nodes.new("ShaderNodeEmission")
    emission.inputs["Color"].default_value = color
    emission.inputs["Strength"].default_value = 1.0
    material.node_tree.links.new(emission.outputs[0], nodes["Material Output"].inputs["Surface"])
    return material


def black_world(bpy, scene) -> None:
    """A black background and the Standard view transform: only the spheres light up."""
    scene.view_settings.view_transform = "Standard"
    world = bpy.data.worlds.new("black")
    if world.node_tree is None:
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0, 0, 0, 1)
    scene.world = world


def add_blobs(bpy, scene, camera_obj, rays, depth: float, radius: float) -> np.ndarray:
    """A sphere of ``radius`` (m) ``depth`` metres along each unit ray (OpenCV camera frame) of
    ``camera_obj``; returns their centres where Blender put them (float32), back in the camera
    frame."""
    camera_to_world = np.array(camera_obj.matrix_world) @ FLIP
    material = emissive_material(bpy)
    for ray in rays:
        location = camera_to_world @ np.append(ray * depth, 1.0)
        bpy.ops.mesh.primitive_uv_sphere_add(radius=radius, location=tuple(location[:3]), segments=24, ring_count=12)
        bpy.context.active_object.data.materials.append(material)
    bpy.context.view_layer.update()
    world_to_camera = FLIP @ np.linalg.inv(np.array(camera_obj.matrix_world))
    spheres = [o for o in scene.objects if o.type == "MESH"]
    return np.array([(world_to_camera @ np.append(np.array(o.location), 1.0))[:3] for o in spheres]).reshape(-1, 3)


def blob_centroids(image: np.ndarray, threshold: float = 0.03) -> np.ndarray:
    """(N, 2) brightness-weighted centroids of the lit blobs of an RGBA render, OpenCV pixels."""
    import cv2

    weight = image[:, :, :3].mean(axis=2)
    count, labels = cv2.connectedComponents((weight > threshold).astype(np.uint8))
    out = []
    for label in range(1, count):
        ys, xs = np.nonzero(labels == label)
        w = weight[ys, xs]
        out.append((float((xs * w).sum() / w.sum()), float((ys * w).sum() / w.sum())))
    return np.array(out).reshape(-1, 2)
