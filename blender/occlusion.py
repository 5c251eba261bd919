"""Occlusion checks in the scene: how much of a calibrated camera's view the device's own parts
(the scene's geometry within a short distance) cover.

The rays of every ``step``-th pixel come from the camera's exact lens model
(``addon/synthetic/occlusion.py``); here they are turned into the world by the camera object's pose (the
OpenCV -> Blender flip and the unit scale are the binding's) and cast through the evaluated
scene with ``scene.ray_cast``, one ray at a time (Blender has no batched ray cast in Python).
The rig's own objects are cameras and empties: they have no geometry, so nothing is excluded.
Nothing in the scene changes.
"""

from __future__ import annotations

import os
import time

import bpy
import numpy as np
from mathutils import Vector

from . import binding
from ..addon import batch
from ..addon.calibration import files
from ..addon.synthetic import occlusion as core
from ..addon.lenses.camera_models import camera_model_from_json
from ..addon.errors import CalibrationError
from ..addon.geometry.transforms import rigid_part


def camera_to_world(camera_obj: bpy.types.Object) -> np.ndarray:
    """The rigid pose of ``camera_obj``'s OpenCV camera frame in the world (scene units)."""
    return rigid_part(binding.to_numpy(camera_obj.matrix_world)) @ binding.OPENCV_TO_BLENDER_CAMERA


def check_occlusion(scene: bpy.types.Scene, camera_obj: bpy.types.Object, step: int = core.DEFAULT_STEP,
                    max_distance: float = core.DEFAULT_MAX_DISTANCE, depsgraph=None) -> core.Occlusion:
    """Cast the ray of every ``step``-th pixel of calibration camera ``camera_obj`` through the
    scene's evaluated geometry; a ray is occluded when it hits within ``max_distance`` metres.
    Raises CalibrationError for an object that is not a camera of a rig, or a bad option."""
    step, max_distance = core.check_options(step, max_distance)
    if camera_obj is None or binding.role(camera_obj) != binding.ROLE_CAMERA or camera_obj.type != "CAMERA":
        name = camera_obj.name if camera_obj is not None else "nothing"
        raise CalibrationError(f"{name!r} is not a camera of a calibration rig")
    index = camera_obj.calibration.index
    model = camera_model_from_json(binding.camera_entry(camera_obj).to_json(), f"cameras[{index}]")
    rays = core.sample_rays(model, step)
    valid = np.isfinite(rays).all(axis=-1)
    pose = camera_to_world(camera_obj)
    directions = core.rays_to_world(rays, pose)
    if depsgraph is None:
        depsgraph = bpy.context.evaluated_depsgraph_get()
    distance = max_distance / binding.metres_per_unit(scene)
    origin = Vector(pose[:3, 3].tolist())
    hit = np.zeros(valid.shape, dtype=bool)
    flat_hit = hit.reshape(-1)
    for i, direction in zip(np.flatnonzero(valid.ravel()), directions.reshape(-1, 3)[valid.ravel()].tolist()):
        flat_hit[i] = _hits_geometry(scene, depsgraph, origin, Vector(direction), distance)
    return core.Occlusion(valid, hit, step, max_distance)


def _hits_geometry(scene, depsgraph, origin: Vector, direction: Vector, distance: float) -> bool:
    """Whether the ray hits scene geometry within ``distance``; the field-of-view cones this
    add-on draws (``calibration.show_field_of_view``) are guides, not parts: rays pass them."""
    for _ in range(64):  # a ray crosses a cone's surface a few times at most
        found, location, _normal, _index, obj, _matrix = scene.ray_cast(depsgraph, origin, direction, distance=distance)
        if not found:
            return False
        if obj is None or "calibration_fov" not in obj.original.keys():
            return True
        travelled = (location - origin).length + 1e-6 * max(1.0, distance)
        origin, distance = origin + direction * travelled, distance - travelled
        if distance <= 0:
            return False
    return True


#: the mask is a PNG (8 bits, three levels)
MASK_EXTENSIONS = (".png",)


def write_mask(path: str, mask: np.ndarray) -> None:
    """An 8-bit PNG, written beside and then moved over ``path`` (``files.write_image``: never
    half a file there)."""
    files.check_output(path, MASK_EXTENSIONS, "the mask", makes_folder=True)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    files.write_image(path, np.ascontiguousarray(mask, dtype=np.uint8), "the mask")


def summary(camera_name: str, result: core.Occlusion, seconds: float) -> str:
    return (f"{camera_name}: {100.0 * result.fraction:.2f} % occluded within {result.max_distance:g} m "
            f"({result.occluded} of {result.pixels} rays, every {result.step}th pixel, {seconds:.1f} s)")


def _rig_camera(scene: bpy.types.Scene, imu: bpy.types.Object, index: int, file: str) -> bpy.types.Object:
    cameras = [o for o in binding.rig_members(scene, imu)
               if binding.role(o) == binding.ROLE_CAMERA and o.type == "CAMERA" and o.calibration.index == index]
    if not cameras:
        raise CalibrationError(f"rig {imu.name!r} has no camera {index}", f"cameras[{index}]", file)
    return cameras[0]


def occlusion_file(blend: str, camera_index: int = 0, step: int = core.DEFAULT_STEP,
                   max_distance: float = core.DEFAULT_MAX_DISTANCE, output_png: str | None = None,
                   max_fraction: float | None = None, rig: str = "") -> batch.FileResult:
    """``occlusion SCENE.blend --camera N``: the occluded fraction of camera N of the scene's rig
    (``rig``: an object of the one to use when there are several), the mask written to
    ``output_png``. Fails when the fraction is above ``max_fraction`` (when given). Nothing is
    saved into the .blend."""
    name = os.path.basename(blend)
    try:
        step, max_distance = core.check_options(step, max_distance, max_fraction)
        if output_png:
            files.check_output(output_png, MASK_EXTENSIONS, "the mask", makes_folder=True)
        started = time.perf_counter()
        scene = binding.open_blend(blend)
        if rig:
            imu = binding.find_rig(scene, None, rig)
        else:
            imus = binding.rigs(scene)
            if not imus:
                raise CalibrationError(f"scene {scene.name!r} has no calibration rig", file=name)
            if len(imus) > 1:
                names = ", ".join(sorted(i.name for i in imus))
                raise CalibrationError(f"scene {scene.name!r} has {len(imus)} rigs ({names}): give --rig", file=name)
            imu = imus[0]
        camera_obj = _rig_camera(scene, imu, camera_index, name)
        result = check_occlusion(scene, camera_obj, step, max_distance)
        outputs = []
        if output_png:
            write_mask(output_png, result.mask())
            outputs.append(output_png)
        seconds = time.perf_counter() - started
        details = {"summary": summary(camera_obj.name, result, seconds), "camera": camera_obj.name,
                   "camera_index": camera_index, "rig": imu.name, **result.report(), "seconds": round(seconds, 3),
                   "max_fraction": max_fraction}
        error = None
        if max_fraction is not None and result.fraction > max_fraction:
            error = CalibrationError(f"{100.0 * result.fraction:.2f} % occluded, above --max-fraction "
                                     f"{100.0 * max_fraction:g} %", file=name)
        return batch.FileResult(blend, error is None, "blend", error=error, outputs=outputs, details=details)
    except CalibrationError as err:
        return batch.FileResult(blend, False, error=err if err.file else err.with_file(name))
    except OSError as err:
        where = os.path.basename(output_png or blend)
        return batch.FileResult(blend, False, error=CalibrationError(f"cannot write: {err.strerror or err}", file=where))
