"""Synthetic calibration recordings in the scene: the rig moved along the recording's trajectory
in front of a stationary target, every camera's frame rendered through its exact lens model
(``blender.preview.render_preview``), the files written (``addon/synthetic/recording.py``).

The target is a temporary plane with an emission shader (its texture drawn with nearest-texel
lookup, so its edges are exact) placed where the trajectory wants it, relative to where camera
0 is now. The scene's other objects stay: CAD parts under the rig move with it and occlude as
they would on the device. Afterwards the scene is as it was: the rig's pose, the view transform,
and no target, material, image or preview image left behind.
"""

from __future__ import annotations

import os
import time
from typing import Callable

import bpy
import numpy as np

from . import binding, compat, preview as preview_render
from ..addon import batch
from ..addon.calibration import files
from ..addon.synthetic import targets, trajectory
from ..addon.synthetic import recording as core
from ..addon.errors import CalibrationError

Progress = Callable[[float, str], None]

DEFAULT_SAMPLES = 4
DEFAULT_SUPERSAMPLE = 1.0  # the preview's default: about one ideal pixel per frame pixel, bicubic remap
TARGET_NAME = "calibration target (recording)"


def _world_to_scene(scene: bpy.types.Scene, imu: bpy.types.Object) -> np.ndarray:
    """The recording's world in the scene: a translation, so that its Z stays the scene's up;
    the world origin (camera 0's base position) is where camera 0 is now. In scene units."""
    cameras = binding.rig_cameras(scene, imu)
    unit = binding.metres_per_unit(scene)
    anchor = binding.to_numpy(cameras[0].matrix_world)[:3, 3] * unit  # metres
    out = np.eye(4)
    out[:3, 3] = anchor
    return out


def _scene_matrix(world_to_scene: np.ndarray, pose_m: np.ndarray, unit: float) -> np.ndarray:
    matrix = world_to_scene @ pose_m
    matrix = matrix.copy()
    matrix[:3, 3] /= unit
    return matrix


class _TargetInScene:
    """The target plane, its material and texture; ``remove()`` takes them away again."""

    def __init__(self, scene: bpy.types.Scene, layout: targets.TargetLayout, target_to_scene: np.ndarray, unit: float):
        self.objects, self.meshes, self.materials, self.images = [], [], [], []
        try:
            self._make(scene, layout, target_to_scene, unit)
        except BaseException:
            self.remove()
            raise

    def _make(self, scene, layout, target_to_scene, unit):
        texture = layout.texture
        height, width = texture.shape
        image = bpy.data.images.new(TARGET_NAME, width, height, alpha=False)
        self.images.append(image)
        pixels = np.repeat((texture[::-1].astype(np.float32) / 255.0)[..., None], 4, axis=2)
        pixels[..., 3] = 1.0
        image.pixels.foreach_set(pixels.ravel())
        image.pack()
        material = bpy.data.materials.new(TARGET_NAME)
        self.materials.append(material)
        tree = compat.shader_node_tree(material)
        nodes = tree.nodes
        nodes.clear()
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = image
        tex.interpolation = "Closest"  # exact edges: the corners are where the layout says
        tex.extension = "CLIP"
        emission = nodes.new("ShaderNodeEmission")
        out = nodes.new("ShaderNodeOutputMaterial")
        links = tree.links
        links.new(tex.outputs["Color"], emission.inputs["Color"])
        links.new(emission.outputs["Emission"], out.inputs["Surface"])
        x0, y0, x1, y1 = layout.extent
        mesh = bpy.data.meshes.new(TARGET_NAME)
        self.meshes.append(mesh)
        mesh.from_pydata([(x0, y0, 0.0), (x1, y0, 0.0), (x1, y1, 0.0), (x0, y1, 0.0)], [], [(0, 1, 2, 3)])
        uv = mesh.uv_layers.new(name="UVMap")
        for loop, coords in zip(uv.data, ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))):
            loop.uv = coords
        mesh.materials.append(material)
        obj = bpy.data.objects.new(TARGET_NAME, mesh)
        self.objects.append(obj)
        scene.collection.objects.link(obj)
        matrix = target_to_scene.copy()
        matrix[:3, :] = matrix[:3, :] / unit  # the plane and its pose are in metres
        obj.matrix_world = binding.to_blender(matrix)

    def remove(self):
        for collection, items in ((bpy.data.objects, self.objects), (bpy.data.meshes, self.meshes),
                                  (bpy.data.materials, self.materials), (bpy.data.images, self.images)):
            for item in items:
                try:
                    collection.remove(item)
                except (ReferenceError, RuntimeError):
                    pass
            items.clear()


_POSE_ATTRIBUTES = ("location", "rotation_mode", "rotation_euler", "rotation_quaternion", "rotation_axis_angle", "scale")


def _pose_state(obj):
    return [(name, tuple(getattr(obj, name)) if name != "rotation_mode" else obj.rotation_mode)
            for name in _POSE_ATTRIBUTES]


def _restore_pose(obj, state):
    for name, value in state:
        setattr(obj, name, value)


def _view_state(scene):
    view = scene.view_settings
    return [(a, getattr(view, a)) for a in ("view_transform", "look", "exposure", "gamma")]


def _set_linear_view(scene):
    """Standard: the target's black and white come out as 0 and 255 (no filmic tone curve)."""
    view = scene.view_settings
    view.view_transform = "Standard"
    view.look = "None"
    view.exposure = 0.0
    view.gamma = 1.0


def record(scene: bpy.types.Scene, imu: bpy.types.Object, target, out_dir: str, timing: trajectory.Timing,
           seed: int = 0, noise: trajectory.ImuNoise | None = None, frames: str | None = None,
           samples: int = DEFAULT_SAMPLES, supersample: float = DEFAULT_SUPERSAMPLE, target_name: str = "target.yaml",
           progress: Progress | None = None) -> dict:
    """Record the rig of ``imu`` in ``scene`` into ``out_dir``; renders frames ``frames`` (``A:B``,
    default all) that are not on disk yet, writes everything else, and the videos once every
    frame is there. Returns a report (dict). Raises CalibrationError for bad options."""
    report = progress or (lambda fraction, text: None)
    started = time.perf_counter()
    calibration = binding.read_rig(imu, scene)
    plan = core.make_plan(calibration, target, timing, seed, noise)
    wanted = trajectory.parse_frames(frames, timing.frame_count)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise CalibrationError(f"must be a whole number from 1, got {samples!r}", "--samples")
    if not (isinstance(supersample, (int, float)) and 0.1 <= supersample <= 8.0):
        raise CalibrationError(f"must be a number from 0.1 to 8, got {supersample!r}", "--supersample")
    out_dir = os.path.abspath(out_dir)
    core.write_metadata(plan, out_dir, target_name)
    todo = [k for k in wanted if not core.frame_done(plan, out_dir, k)]
    skipped = len(wanted) - len(todo)
    report(0.0, f"{len(todo)} of {len(wanted)} frames to render ({skipped} already written), "
                f"{plan.camera_count} camera(s)")
    cameras = binding.rig_cameras(scene, imu)
    if len(cameras) != plan.camera_count:
        raise CalibrationError(f"rig {imu.name!r} has {len(cameras)} camera objects for {plan.camera_count} cameras")
    render_seconds = []
    if todo:
        render_seconds = _render_frames(scene, imu, cameras, plan, out_dir, todo, samples, supersample, report)
    videos = []
    missing = core.missing_frames(plan, out_dir)
    if not missing:
        report(1.0, "writing the videos")
        videos = core.write_videos(plan, out_dir)
    per_frame = float(np.mean(render_seconds)) if render_seconds else None
    figures = core.coverage_info(plan)
    return {
        "summary": (f"{len(todo)} frame(s) rendered, {skipped} already there, {len(missing)} of "
                    f"{timing.frame_count} still missing" + ("" if missing else "; videos written")
                    + "; coverage from the truth " + _coverage_text(figures)),
        "folder": out_dir, "frames": timing.frame_count, "rendered": len(todo), "skipped": skipped,
        "missing": len(missing), "cameras": plan.camera_count, "videos": [os.path.basename(v) for v in videos],
        "imuSamples": int(len(timing.imu_times())), "secondsPerFrame": per_frame,
        "secondsPerImage": per_frame / plan.camera_count if per_frame else None,
        "seconds": time.perf_counter() - started, "trajectoryScale": plan.trajectory.scale,
        "coverage": figures,
    }


def _coverage_text(figures: dict) -> str:
    """``cam0 0.91/0.8, cam0-1 0.89/0.7 ...`` and whether every figure passes."""
    parts = []
    for entry in figures["figures"]:
        name = "cam" + "-".join(str(c) for c in entry["cameraInds"])
        parts.append(f"{name} {entry['bucketsCoverage']:.2f}/{entry['threshold']:g}")
    return ", ".join(parts) + (" (passes)" if figures["passed"] else " (below the SDK report's thresholds)")


def _render_frames(scene, imu, cameras, plan: core.Plan, out_dir: str, todo: list[int], samples: int,
                   supersample: float, report: Progress) -> list[float]:
    unit = binding.metres_per_unit(scene)
    world_to_scene = _world_to_scene(scene, imu)
    had_previews = {preview_render.preview_image_name(c) for c in cameras
                    if preview_render.preview_image_name(c) in bpy.data.images}
    pose_state = _pose_state(imu)
    view_state = _view_state(scene)
    scale = np.diag(list(np.asarray(imu.matrix_world.to_scale())) + [1.0])  # the rig root's own scale stays
    stamps = plan.frame_stamps_ns()
    poses = plan.trajectory.motion(plan.timing.frame_times()[todo]).imu_to_world
    seconds = []
    target_obj = _TargetInScene(scene, plan.layout, world_to_scene @ plan.trajectory.target_to_world, unit)
    try:
        _set_linear_view(scene)
        for done, (number, pose) in enumerate(zip(todo, poses)):
            frame_started = time.perf_counter()
            imu.matrix_world = binding.to_blender(_scene_matrix(world_to_scene, pose, unit) @ scale)
            bpy.context.view_layer.update()
            for camera_index, camera_obj in enumerate(cameras):
                result = preview_render.render_preview(scene, camera_obj, None, samples=samples,
                                                       supersample=supersample, fill=(0.0, 0.0, 0.0, 1.0))
                core.write_frame(core.frame_path(out_dir, camera_index, stamps[number]), core.to_gray8(result.pixels))
            seconds.append(time.perf_counter() - frame_started)
            report((done + 1) / len(todo), f"frame {number} ({done + 1} of {len(todo)}) in {seconds[-1]:.1f} s")
    finally:
        target_obj.remove()
        _restore_pose(imu, pose_state)
        for name, value in view_state:
            setattr(scene.view_settings, name, value)
        for camera_obj in cameras:
            name = preview_render.preview_image_name(camera_obj)
            if name not in had_previews and name in bpy.data.images:
                bpy.data.images.remove(bpy.data.images[name])
        bpy.context.view_layer.update()
    return seconds


# --------------------------------------------------------------------------------------------
# the command line


def load_options(target_path: str, imu_noise_path: str | None):
    """The target and the IMU noise (or none): CalibrationError naming the file and field."""
    target = targets.load(target_path)
    noise = trajectory.load_imu_noise(imu_noise_path) if imu_noise_path else trajectory.ImuNoise()
    return target, noise


def record_file(calibration_path: str, target_path: str, out_dir: str, scene_blend: str | None = None,
                length: float = 10.0, fps: float = 10.0, imu_rate: float = 500.0, seed: int = 0,
                imu_noise: str | None = None, time_offset: float = 0.0, frames: str | None = None,
                samples: int = DEFAULT_SAMPLES, supersample: float = DEFAULT_SUPERSAMPLE,
                progress: Progress | None = None) -> batch.FileResult:
    """``record CALIB --target TARGET.yaml -o DIR``: open SCENE.blend (or an empty scene with a
    grey world), use its rig imported from CALIB or import CALIB, and record. Bad options fail
    before any scene is opened. Nothing is saved into the .blend."""
    name = os.path.basename(calibration_path)
    try:
        files.check_output_folder(out_dir)
        calibration, _found = batch.load_any(calibration_path)
        timing = trajectory.check_timing(length, fps, imu_rate, time_offset)
        trajectory.parse_frames(frames, timing.frame_count)
        target, noise = load_options(target_path, imu_noise)
        core.make_plan(calibration, target, timing, seed, noise)  # the trajectory can be made
        if scene_blend:
            scene = binding.open_blend(scene_blend)
        else:
            bpy.ops.wm.read_homefile(use_empty=True)
            scene = bpy.context.scene
            world = bpy.data.worlds.new("recording background")
            background = compat.shader_node_tree(world).nodes.get("Background")
            if background is not None:
                background.inputs["Color"].default_value = (0.5, 0.5, 0.5, 1.0)
            scene.world = world
        imu = (binding.rig_imported_from(scene, calibration_path, name, "record one with the operator calibration.record")
               if scene_blend else None)
        if imu is None:
            imu = binding.build_rig(bpy.context, calibration, os.path.splitext(name)[0],
                                    os.path.abspath(calibration_path))
        bpy.context.view_layer.update()
        details = record(scene, imu, target, out_dir, timing, seed, noise, frames, samples, supersample,
                         os.path.basename(target_path), progress)
        return batch.FileResult(calibration_path, True, "recording", outputs=[out_dir], details=details)
    except CalibrationError as err:
        return batch.FileResult(calibration_path, False, error=err if err.file else err.with_file(name))
    except OSError as err:
        return batch.FileResult(calibration_path, False,
                                error=CalibrationError(f"cannot write: {err.strerror or err}", file=os.path.basename(out_dir)))
