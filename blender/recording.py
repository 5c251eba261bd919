"""Synthetic calibration recordings in the scene: the rig moved along the recording's trajectory
in front of a stationary target, every camera's frame rendered through its exact lens model
(``blender.preview.render_preview``), the files written (``addon/synthetic/recording.py``).

Each frame is composed from renders at sub-frame times over its exposure and rolling-shutter
readout (``render_formed``, the maths in ``addon/synthetic/imaging.py``), with sensor noise
added after; without ``--scene`` a room (``blender/room.py``) stands around the target and the
path while the frames render.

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

from . import binding, compat, preview as preview_render, room as room_render
from ..addon import batch
from ..addon.calibration import files
from ..addon.synthetic import imaging, room as room_core, targets, trajectory
from ..addon.synthetic import recording as core
from ..addon.errors import CalibrationError

Progress = Callable[[float, str], None]

DEFAULT_SAMPLES = 4
#: a real camera's defaults (what the SDK's VIO tracks in the README's measurements)
DEFAULT_FORMATION = {"exposure": 0.005, "readout": 0.0, "read_noise": 1.0, "gain": 0.1}
#: ``--quick``: for tries, one sample, no blur, no noise
QUICK = {"samples": 1, "exposure": 0.0, "readout": 0.0, "read_noise": 0.0, "gain": 0.0}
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


class _TargetInScene(room_render.TemporaryBlocks):
    """The target plane, its material and texture: ``_TargetInScene(scene, layout,
    target_to_scene, unit)``; ``remove()`` takes them away again."""

    def _make(self, scene: bpy.types.Scene, layout: targets.TargetLayout, target_to_scene: np.ndarray, unit: float):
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
           progress: Progress | None = None, formation: imaging.ImageFormation | None = None,
           room: bool = False) -> dict:
    """Record the rig of ``imu`` in ``scene`` into ``out_dir``; renders frames ``frames`` (``A:B``,
    default all) that are not on disk yet, writes everything else, and the videos once every
    frame is there. ``formation`` is the camera's image formation (exposure, readout, noise;
    default: an instant global shutter without noise); ``room`` builds a room around the target
    and the path for the time of the renders (``blender/room.py``). Returns a report (dict).
    Raises CalibrationError for bad options."""
    report = progress or (lambda fraction, text: None)
    started = time.perf_counter()
    calibration = binding.read_rig(imu, scene)
    plan = core.make_plan(calibration, target, timing, seed, noise)
    wanted = trajectory.parse_frames(frames, timing.frame_count)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise CalibrationError(f"must be a whole number from 1, got {samples!r}", "--samples")
    if not (isinstance(supersample, (int, float)) and 0.1 <= supersample <= 8.0):
        raise CalibrationError(f"must be a number from 0.1 to 8, got {supersample!r}", "--supersample")
    formation = formation or imaging.ImageFormation()
    imaging.check(formation.exposure, formation.readout, formation.read_noise, formation.gain, formation.subframes,
                  timing.fps)
    out_dir = os.path.abspath(out_dir)
    core.write_metadata(plan, out_dir, target_name, {
        "imageFormation": {"exposure": formation.exposure, "readout": formation.readout,
                           "readNoise": formation.read_noise, "gain": formation.gain},
        "room": bool(room), "samples": samples, "supersample": supersample})
    todo = [k for k in wanted if not core.frame_done(plan, out_dir, k)]
    skipped = len(wanted) - len(todo)
    flow = core.frame_flow(plan)
    flow = float(flow.max()) if flow.size else 0.0
    if flow > core.MAX_TRACKED_FLOW:
        report(0.0, f"warning: the target moves up to {flow:.0f} px between frames (over "
                    f"{core.MAX_TRACKED_FLOW:g}): a VIO may lose tracking; raise --fps (or --fps auto)")
    report(0.0, f"{len(todo)} of {len(wanted)} frames to render ({skipped} already written), "
                f"{plan.camera_count} camera(s)")
    cameras = binding.rig_cameras(scene, imu)
    if len(cameras) != plan.camera_count:
        raise CalibrationError(f"rig {imu.name!r} has {len(cameras)} camera objects for {plan.camera_count} cameras")
    render_seconds = []
    if todo:
        render_seconds = _render_frames(scene, imu, cameras, plan, out_dir, todo, samples, supersample, report,
                                        formation, room_core.make_room(plan) if room else None,
                                        formation.subframe_count(timing.fps, flow))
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
        "subframes": formation.subframe_count(timing.fps, flow),
        "samplesPerSubframe": _per_subframe(samples, formation.subframe_count(timing.fps, flow)), "room": bool(room), "fps": timing.fps,
        "maxFlowPx": flow,
        "coverage": figures,
    }


def _coverage_text(figures: dict) -> str:
    """``cam0 0.91/0.8, cam0-1 0.89/0.7 ...`` and whether every figure passes."""
    parts = []
    for entry in figures["figures"]:
        name = "cam" + "-".join(str(c) for c in entry["cameraInds"])
        parts.append(f"{name} {entry['bucketsCoverage']:.2f}/{entry['threshold']:g}")
    return ", ".join(parts) + (" (passes)" if figures["passed"] else " (below the SDK report's thresholds)")


def _per_subframe(samples: int, count: int) -> int:
    """A frame's samples split over its sub-frames (their average gathers them all): the cost of
    a frame stays that of one render at ``samples``."""
    return max(1, -(-samples // count))


def render_formed(scene, imu, cameras, place: Callable[[np.ndarray], list], formation: imaging.ImageFormation,
                  stamp: float, count: int, samples: int, supersample: float) -> list[np.ndarray]:
    """One frame of every camera, 8-bit grey, before the noise: the rig placed by ``place(times)``
    (the IMU's matrix in the scene at each sub-frame time) and rendered at each of the ``count``
    sub-frame times of ``formation`` around ``stamp``, the rows composed (``imaging.compose``)."""
    times = imaging.subframe_times(formation, stamp, count)
    renders = [[] for _ in cameras]
    for matrix in place(times):
        imu.matrix_world = binding.to_blender(matrix)
        bpy.context.view_layer.update()
        for camera_index, camera_obj in enumerate(cameras):
            result = preview_render.render_preview(scene, camera_obj, None, samples=samples,
                                                   supersample=supersample, fill=(0.0, 0.0, 0.0, 1.0))
            renders[camera_index].append(result.pixels)
    out = []
    for subframes in renders:
        weights = imaging.row_weights(formation, times, stamp, subframes[0].shape[0])
        out.append(core.to_gray8(imaging.compose(subframes, weights)))
    return out


def _render_frames(scene, imu, cameras, plan: core.Plan, out_dir: str, todo: list[int], samples: int,
                   supersample: float, report: Progress, formation: imaging.ImageFormation,
                   room: room_core.Room | None, count: int) -> list[float]:
    unit = binding.metres_per_unit(scene)
    world_to_scene = _world_to_scene(scene, imu)
    had_previews = {preview_render.preview_image_name(c) for c in cameras
                    if preview_render.preview_image_name(c) in bpy.data.images}
    pose_state = _pose_state(imu)
    view_state = _view_state(scene)
    scale = np.diag(list(np.asarray(imu.matrix_world.to_scale())) + [1.0])  # the rig root's own scale stays
    stamps = plan.frame_stamps_ns()
    frame_times = plan.timing.frame_times()  # the exposure midpoints (the stamps less the time offset)
    seconds = []
    target_obj = _TargetInScene(scene, plan.layout, world_to_scene @ plan.trajectory.target_to_world, unit)
    room_obj = None
    try:
        if room is not None:
            room_obj = room_render.RoomInScene(scene, room, world_to_scene, unit)
        _set_linear_view(scene)
        for done, number in enumerate(todo):
            frame_started = time.perf_counter()

            def place(times):
                return [_scene_matrix(world_to_scene, pose, unit) @ scale
                        for pose in plan.trajectory.motion(times).imu_to_world]

            images = render_formed(scene, imu, cameras, place, formation, float(frame_times[number]), count,
                                   _per_subframe(samples, count), supersample)
            for camera_index, gray in enumerate(images):
                gray = imaging.add_noise(gray, formation, plan.seed, number, camera_index)
                core.write_frame(core.frame_path(out_dir, camera_index, stamps[number]), gray)
            seconds.append(time.perf_counter() - frame_started)
            report((done + 1) / len(todo), f"frame {number} ({done + 1} of {len(todo)}) in {seconds[-1]:.1f} s")
    finally:
        target_obj.remove()
        if room_obj is not None:
            room_obj.remove()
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


def formation_options(exposure=None, readout=None, read_noise=None, gain=None, subframes=0,
                      quick: bool = False) -> imaging.ImageFormation:
    """The image formation from the options given (None: the default, or the quick preset's);
    checked, CalibrationError naming the option."""
    preset = QUICK if quick else DEFAULT_FORMATION
    given = {"exposure": exposure, "readout": readout, "read_noise": read_noise, "gain": gain}
    values = {k: (preset[k] if v is None else v) for k, v in given.items()}
    return imaging.check(subframes=subframes, **values)


def load_options(target_path: str, imu_noise_path: str | None):
    """The target and the IMU noise (or none): CalibrationError naming the file and field."""
    target = targets.load(target_path)
    noise = trajectory.load_imu_noise(imu_noise_path) if imu_noise_path else trajectory.ImuNoise()
    return target, noise


def record_file(calibration_path: str, target_path: str, out_dir: str, scene_blend: str | None = None,
                length: float = 10.0, fps: float | None = None, imu_rate: float = 500.0, seed: int = 0,
                imu_noise: str | None = None, time_offset: float = 0.0, frames: str | None = None,
                samples: int | None = None, supersample: float = DEFAULT_SUPERSAMPLE,
                progress: Progress | None = None, formation: imaging.ImageFormation | None = None,
                room: bool = True, quick: bool = False) -> batch.FileResult:
    """``record CALIB --target TARGET.yaml -o DIR``: open SCENE.blend (or an empty scene with a
    grey world and, unless ``room`` is false, a room around the target and the path), use its
    rig imported from CALIB or import CALIB, and record. ``formation`` defaults to
    ``DEFAULT_FORMATION`` (``QUICK``'s with ``quick``), ``samples`` to ``DEFAULT_SAMPLES``
    (``QUICK``'s). Bad options fail before any scene is opened. Nothing is saved into the .blend."""
    name = os.path.basename(calibration_path)
    try:
        files.check_output_folder(out_dir)
        calibration, _found = batch.load_any(calibration_path)
        target, noise = load_options(target_path, imu_noise)
        if fps is None:  # auto: the lowest rate whose image motion a VIO follows
            trajectory.check_timing(length, 10.0, imu_rate, time_offset)
            fps = core.choose_fps(calibration, target, length, imu_rate, time_offset, seed, noise)
        timing = trajectory.check_timing(length, fps, imu_rate, time_offset)
        trajectory.parse_frames(frames, timing.frame_count)
        if samples is None:
            samples = QUICK["samples"] if quick else DEFAULT_SAMPLES
        if formation is None:
            formation = formation_options(quick=quick)
        imaging.check(formation.exposure, formation.readout, formation.read_noise, formation.gain,
                      formation.subframes, timing.fps)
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
                         os.path.basename(target_path), progress, formation, room=room and not scene_blend)
        return batch.FileResult(calibration_path, True, "recording", outputs=[out_dir], details=details)
    except CalibrationError as err:
        return batch.FileResult(calibration_path, False, error=err if err.file else err.with_file(name))
    except OSError as err:
        return batch.FileResult(calibration_path, False,
                                error=CalibrationError(f"cannot write: {err.strerror or err}", file=os.path.basename(out_dir)))
