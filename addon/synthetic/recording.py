"""Synthetic calibration recordings: what is known before anything is rendered (the plan) and
every file that is not a rendered frame.

One output folder holds two layouts of the same recording:

- the Spectacular AI SDK's (``SpectacularAI/docs``, ``other/DATA_FORMAT.md``): ``data.jsonl``
  (``sensor`` lines of the accelerometer and gyroscope, a ``frames`` line per synchronized frame,
  ``groundTruth`` lines of the IMU's pose in the world, Z up; ``time`` in seconds, ascending),
  ``data.mkv`` (camera 0), ``data2.mkv`` (camera 1), ... lossless FFV1 video, the truth
  ``calibration.json`` and ``vio_config.yaml``;
- EuRoC / ASL's, which Kalibr's ``kalibr_bagcreater`` and most calibration tools read:
  ``mav0/camN/data/<ns>.png``, ``mav0/camN/data.csv``, ``mav0/camN/sensor.yaml``,
  ``mav0/imu0/data.csv``, ``mav0/imu0/sensor.yaml``, with Kalibr's ``camchain.yaml``,
  ``imu.yaml`` and ``target.yaml`` beside, and ``trajectory.csv`` (the IMU's pose at every IMU
  sample).

``recording.json`` says how the recording was made (seed, rates, the target's pose). Frames are
rendered into the EuRoC folders first (each PNG written beside and renamed into place, so a
frame on disk is a whole frame); the videos are made from them once every frame is there. Every
other file is a function of the plan alone, so any shard of a sharded recording writes the same
bytes.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np

from ..calibration import document, json_text, files
from ..geometry import output_frame
from . import coverage, targets, trajectory
from ..errors import CalibrationError
from ..calibration.files import write_text_atomic
from ..calibration.formats import kalibr, kalibr_target, parse_yaml, yaml_float

VIDEO_FOURCC = "FFV1"  # lossless, in the ffmpeg of opencv-python(-headless)


@dataclass(frozen=True)
class Plan:
    calibration: document.Calibration
    target: object  # kalibr_target.AprilGrid | Checkerboard
    layout: targets.TargetLayout
    timing: trajectory.Timing
    trajectory: trajectory.Trajectory
    noise: trajectory.ImuNoise
    seed: int

    @property
    def camera_count(self) -> int:
        return len(self.calibration.cameras)

    def frame_stamps_ns(self) -> list[int]:
        return [seconds_to_ns(t) for t in self.timing.frame_stamps()]


def seconds_to_ns(t: float) -> int:
    return int(round(float(t) * 1e9))


def make_plan(calibration: document.Calibration, target, timing: trajectory.Timing, seed: int = 0,
              noise: trajectory.ImuNoise | None = None) -> Plan:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise CalibrationError(f"must be a whole number from 0, got {seed!r}", "--seed")
    layout = targets.layout(target)
    path = trajectory.make_trajectory(calibration.to_json(), layout, seed, timing.frame_times(), timing.length)
    return Plan(calibration, target, layout, timing, path, noise or trajectory.ImuNoise(), seed)


#: the image motion between frames (pixels) above which the Spectacular AI SDK's VIO was seen
#: to lose tracking: the manual's rig at 320 x 200 tracks at 10 fps; at 640 x 400 (twice the
#: motion in pixels) or 320 x 200 at 5 fps it loses tracking (README, recording section)
MAX_TRACKED_FLOW = 12.0
#: the frame rates ``--fps auto`` chooses from (the lowest that keeps the flow under the limit)
AUTO_FPS = (10.0, 15.0, 20.0, 30.0, 40.0, 60.0)


def choose_fps(calibration: document.Calibration, target, length: float, imu_rate: float, time_offset: float,
               seed: int = 0, noise: trajectory.ImuNoise | None = None) -> float:
    """``--fps auto``: the lowest of ``AUTO_FPS`` at which the target's image motion between
    frames stays under ``MAX_TRACKED_FLOW`` pixels in every camera (else the highest)."""
    for fps in AUTO_FPS:
        timing = trajectory.check_timing(length, fps, imu_rate, time_offset)
        flow = frame_flow(make_plan(calibration, target, timing, seed, noise))
        if not flow.size or flow.max() <= MAX_TRACKED_FLOW:
            return fps
    return AUTO_FPS[-1]


def frame_flow(plan: Plan, times=None) -> np.ndarray:
    """(frames - 1, cameras): the largest image motion of the target's corners from one frame
    to the next in each camera, in pixels (what a feature tracker must follow), of the corners
    inside the image in both frames (0 when none is)."""
    from ..lenses.camera_models import camera_model_from_json

    times = plan.timing.frame_times() if times is None else np.asarray(times, dtype=np.float64)
    entries = plan.calibration.to_json()["cameras"]
    models = [camera_model_from_json(entry) for entry in entries]
    imu_to_cams = [np.asarray(entry["imuToCamera"], dtype=np.float64) for entry in entries]
    out = np.zeros((max(len(times) - 1, 0), plan.camera_count))
    seen_by = trajectory.target_in_cameras(plan.trajectory, times, models, imu_to_cams, plan.layout)
    for index, (model, (local, pixels, _rotation)) in enumerate(zip(models, seen_by)):
        inside = (np.isfinite(pixels).all(-1) & (local[..., 2] > 0) & (pixels[..., 0] > -0.5)
                  & (pixels[..., 0] < model.width - 0.5) & (pixels[..., 1] > -0.5) & (pixels[..., 1] < model.height - 0.5))
        step = np.linalg.norm(np.diff(pixels, axis=0), axis=-1)
        seen = inside[1:] & inside[:-1]  # corners in the image in both frames (a tracker follows those)
        out[:, index] = np.where(seen, step, 0.0).max(axis=1) if len(step) else 0.0
    return out


def frame_folder(out_dir: str, camera: int) -> str:
    return os.path.join(out_dir, "mav0", f"cam{camera}", "data")


def frame_path(out_dir: str, camera: int, stamp_ns: int) -> str:
    return os.path.join(frame_folder(out_dir, camera), f"{stamp_ns}.png")


def video_name(camera: int) -> str:
    return "data.mkv" if camera == 0 else f"data{camera + 1}.mkv"


def frame_done(plan: Plan, out_dir: str, number: int) -> bool:
    stamp = plan.frame_stamps_ns()[number]
    return all(os.path.isfile(frame_path(out_dir, c, stamp)) for c in range(plan.camera_count))


def missing_frames(plan: Plan, out_dir: str) -> list[int]:
    return [k for k in range(plan.timing.frame_count) if not frame_done(plan, out_dir, k)]


# --------------------------------------------------------------------------------------------
# the IMU


@dataclass(frozen=True)
class ImuSamples:
    times: np.ndarray
    gyroscope: np.ndarray
    accelerometer: np.ndarray
    motion: trajectory.Motion


def imu_samples(plan: Plan) -> ImuSamples:
    times = plan.timing.imu_times()
    motion = plan.trajectory.motion(times)
    gyro, accel = motion.gyroscope(), motion.accelerometer()
    noise = plan.noise
    if any(getattr(noise, k) for k in trajectory.NOISE_FIELDS):
        gyro, accel, _gb, _ab = noise.apply(gyro, accel, plan.timing.imu_rate, plan.seed)
    return ImuSamples(times, gyro, accel, motion)


# --------------------------------------------------------------------------------------------
# writing


def write_metadata(plan: Plan, out_dir: str, target_name: str = "target.yaml", rendering: dict | None = None) -> list[str]:
    """Every file but the frames and videos (atomically); returns their paths. ``rendering``
    (how the frames are made: image formation, room) goes into ``recording.json``."""
    os.makedirs(out_dir, exist_ok=True)
    samples = imu_samples(plan)
    written = []

    def put(relative: str, text: str):
        path = os.path.join(out_dir, relative)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        write_text_atomic(path, text)
        written.append(path)

    put("data.jsonl", data_jsonl(plan, samples))
    put("calibration.json", json_text.dumps(truth_calibration(plan)))
    put("vio_config.yaml", output_frame.vio_config_text(None, output_frame.output_camera_pose_for(plan.calibration)))
    put("recording.json", json.dumps({**recording_info(plan, target_name), **(rendering or {})}, indent=2) + "\n")
    put("trajectory.csv", trajectory_csv(samples))
    put("target.yaml", kalibr_target.write_kalibr_target(plan.target))
    put("imu.yaml", trajectory.imu_yaml_text(plan.noise, plan.timing.imu_rate))
    put(os.path.join("mav0", "imu0", "data.csv"), imu_csv(samples))
    put(os.path.join("mav0", "imu0", "sensor.yaml"), imu_sensor_yaml(plan))
    camchain = camchain_text(plan)
    if camchain is not None:
        put("camchain.yaml", camchain)
    for camera in range(plan.camera_count):
        put(os.path.join("mav0", f"cam{camera}", "data.csv"), camera_csv(plan))
        put(os.path.join("mav0", f"cam{camera}", "sensor.yaml"), camera_sensor_yaml(plan, camera, camchain))
        os.makedirs(frame_folder(out_dir, camera), exist_ok=True)
    return written


def _number(value: float) -> float:
    value = float(value)
    return 0.0 if value == 0.0 else value  # no "-0.0"


def data_jsonl(plan: Plan, samples: ImuSamples) -> str:
    """The SDK's JSON lines, sorted by time (IMU lines before a frame of the same time)."""
    entries = []  # (time, order, line)
    quaternions = trajectory.quaternion_wxyz(samples.motion.rotation)
    for i, t in enumerate(samples.times.tolist()):
        t = _number(t)
        entries.append((t, 0, json.dumps({"sensor": {"type": "accelerometer",
                                                     "values": [_number(v) for v in samples.accelerometer[i]]},
                                          "time": t})))
        entries.append((t, 1, json.dumps({"sensor": {"type": "gyroscope",
                                                     "values": [_number(v) for v in samples.gyroscope[i]]},
                                          "time": t})))
        p, q = samples.motion.position[i], quaternions[i]
        entries.append((t, 2, json.dumps({"groundTruth": {
            "position": {"x": _number(p[0]), "y": _number(p[1]), "z": _number(p[2])},
            "orientation": {"w": _number(q[0]), "x": _number(q[1]), "y": _number(q[2]), "z": _number(q[3])}},
            "time": t})))
    for number, ns in enumerate(plan.frame_stamps_ns()):
        t = _number(ns / 1e9)  # the stamp of the EuRoC file name, in seconds
        frames = [{"cameraInd": c, "time": t} for c in range(plan.camera_count)]
        entries.append((t, 3, json.dumps({"frames": frames, "number": number, "time": t})))
    entries.sort(key=lambda e: (e[0], e[1]))
    return "".join(line + "\n" for _t, _o, line in entries)


def trajectory_csv(samples: ImuSamples) -> str:
    q = trajectory.quaternion_wxyz(samples.motion.rotation)
    lines = ["#timestamp [ns],p_x [m],p_y [m],p_z [m],q_w [],q_x [],q_y [],q_z [],"
             "v_x [m s^-1],v_y [m s^-1],v_z [m s^-1]  (the IMU's pose in the world, Z up)"]
    for i, t in enumerate(samples.times):
        values = list(samples.motion.position[i]) + list(q[i]) + list(samples.motion.velocity[i])
        lines.append(",".join([str(seconds_to_ns(t))] + [repr(_number(v)) for v in values]))
    return "\n".join(lines) + "\n"


def imu_csv(samples: ImuSamples) -> str:
    lines = ["#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
             "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"]
    for i, t in enumerate(samples.times):
        values = list(samples.gyroscope[i]) + list(samples.accelerometer[i])
        lines.append(",".join([str(seconds_to_ns(t))] + [repr(_number(v)) for v in values]))
    return "\n".join(lines) + "\n"


def camera_csv(plan: Plan) -> str:
    lines = ["#timestamp [ns],filename"]
    lines += [f"{ns},{ns}.png" for ns in plan.frame_stamps_ns()]
    return "\n".join(lines) + "\n"


def _t_bs(matrix) -> list[str]:
    flat = ", ".join(yaml_float(v) for v in np.asarray(matrix, dtype=np.float64).ravel())
    return ["T_BS:", "  cols: 4", "  rows: 4", f"  data: [{flat}]"]


def camera_sensor_yaml(plan: Plan, camera: int, camchain: str | None) -> str:
    """EuRoC's camera sensor.yaml: T_BS is the camera's pose in the body (IMU) frame."""
    entry = plan.calibration.cameras[camera]
    camera_to_imu = np.linalg.inv(np.array(entry.imu_to_camera, dtype=np.float64))
    lines = ["sensor_type: camera", f"comment: cam{camera} of a synthetic calibration recording"]
    lines += _t_bs(camera_to_imu)
    lines += [f"rate_hz: {yaml_float(plan.timing.fps)}", f"resolution: [{entry.image_width}, {entry.image_height}]"]
    if camchain is not None:
        node = parse_yaml(camchain)[f"cam{camera}"]
        names = {"radtan": "radial-tangential", "equidistant": "equidistant", "none": "none"}
        lines += [f"camera_model: {node['camera_model']}",
                  "intrinsics: [" + ", ".join(yaml_float(v) for v in node["intrinsics"]) + "]",
                  f"distortion_model: {names.get(node['distortion_model'], node['distortion_model'])}",
                  "distortion_coefficients: [" + ", ".join(yaml_float(v) for v in node["distortion_coeffs"]) + "]"]
    else:
        lines.append(f"# model {entry.model} has no Kalibr equivalent: see calibration.json")
    return "\n".join(lines) + "\n"


def imu_sensor_yaml(plan: Plan) -> str:
    lines = ["sensor_type: imu", "comment: the IMU of a synthetic calibration recording (the body frame)"]
    lines += _t_bs(np.eye(4))
    lines.append(f"rate_hz: {yaml_float(plan.timing.imu_rate)}")
    lines += [f"{key}: {yaml_float(getattr(plan.noise, key))}" for key in trajectory.NOISE_FIELDS]
    return "\n".join(lines) + "\n"


def truth_calibration(plan: Plan, always: bool = False) -> document.Calibration:
    """The recording's calibration: the input's, with every camera's ``imuToCameraShiftSeconds``
    the recording's time offset (frames are stamped late by it: t_imu = t_cam - shift). Set only
    when the offset is not zero or the input has the field (or ``always``), so that a zero-offset
    recording of a file without one has the input's calibration."""
    offset = _number(plan.timing.time_offset)
    cameras = plan.calibration.cameras
    if not (always or offset != 0.0 or any(c.imu_to_camera_shift_seconds is not None for c in cameras)):
        return plan.calibration
    return plan.calibration.with_changes(cameras=[c.with_changes(imu_to_camera_shift_seconds=offset) for c in cameras])


def camchain_text(plan: Plan) -> str | None:
    """Kalibr's camchain-imucam, ``timeshift_cam_imu`` included (``t_imu = t_cam + timeshift``,
    zero too, as Kalibr writes it); None when a camera's model has no Kalibr equivalent."""
    try:
        return kalibr.write_kalibr(truth_calibration(plan, always=True).to_json())
    except CalibrationError:
        return None


def recording_info(plan: Plan, target_name: str) -> dict:
    t = plan.timing
    return {
        "generator": "Camera-IMU Calibration for Blender: calibration record",
        "seed": plan.seed, "length": t.length, "fps": t.fps, "imuRate": t.imu_rate, "timeOffset": t.time_offset,
        "frames": t.frame_count, "imuSamples": int(len(t.imu_times())), "cameras": plan.camera_count,
        "target": target_name, "targetToWorld": plan.trajectory.target_to_world.tolist(),
        "gravity": [0.0, 0.0, -trajectory.GRAVITY], "groundTruth": "the IMU's pose in the world (IMU to world), Z up",
        "frameTimes": "exposure midpoints + timeOffset (the IMU's clock is the true one)",
        "imuNoise": {k: getattr(plan.noise, k) for k in trajectory.NOISE_FIELDS},
        "trajectoryScale": plan.trajectory.scale, "distance": plan.trajectory.distance,
        "coverage": coverage_info(plan),
    }


def truth_coverage(plan: Plan) -> list[coverage.Entry]:
    """The SDK report's coverage figures from the truth: every corner a detector would find
    (``trajectory.corner_views``) at every frame, where the lens puts it."""
    views = trajectory.corner_views(plan.trajectory, plan.calibration.to_json(), plan.layout, plan.timing.frame_times())
    observations = []
    for camera, view in enumerate(views):
        frames, corners = np.nonzero(view.found)
        observations.append(coverage.Observations.of(frames, corners, view.pixels[frames, corners], f"cam{camera}"))
    first = plan.calibration.cameras[0]
    return coverage.report_coverage(observations, first.image_width, first.image_height)


def coverage_info(plan: Plan) -> dict:
    """recording.json's ``coverage``: each figure of the SDK report (``cameraInds`` ``[i]`` for a
    camera, ``[i, j]`` for a pair's corners in camera j's image), its threshold and whether it
    passes, from the truth."""
    entries = truth_coverage(plan)
    return {"source": "the truth: the corners a detector would find in each frame (whole tags, a whole "
                      "checkerboard, big enough, inside the image)",
            "bucketsVertical": coverage.ROWS, "passed": all(e.coverage.passed for e in entries),
            "figures": [e.to_json() for e in entries]}


def write_frame(path: str, gray: np.ndarray) -> None:
    """An 8-bit PNG written beside and renamed into place (``files.write_image``): never half a
    frame at ``path``."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    files.write_image(path, np.ascontiguousarray(gray), "a frame")


def to_gray8(rgba: np.ndarray) -> np.ndarray:
    """Display-referred RGBA float in [0, 1] -> 8-bit luma (Rec. 601 weights, as OpenCV's)."""
    rgb = np.asarray(rgba, dtype=np.float64)[..., :3]
    luma = rgb @ np.array([0.299, 0.587, 0.114])
    return np.clip(np.rint(luma * 255.0), 0, 255).astype(np.uint8)


def write_videos(plan: Plan, out_dir: str) -> list[str]:
    """``data.mkv``, ``data2.mkv``, ... from the frames on disk (all must be there), lossless;
    each written beside and renamed into place."""
    import cv2

    stamps = plan.frame_stamps_ns()
    written = []
    for camera in range(plan.camera_count):
        entry = plan.calibration.cameras[camera]
        size = (entry.image_width, entry.image_height)
        path = os.path.join(out_dir, video_name(camera))
        with files.writing(path, keep_extension=True) as partial:  # OpenCV picks the container by the extension
            writer = cv2.VideoWriter(partial, cv2.VideoWriter_fourcc(*VIDEO_FOURCC), plan.timing.fps, size, True)
            if not writer.isOpened():
                raise CalibrationError(f"OpenCV cannot write {VIDEO_FOURCC} video", file=video_name(camera))
            try:
                for ns in stamps:
                    gray = cv2.imread(frame_path(out_dir, camera, ns), cv2.IMREAD_GRAYSCALE)
                    if gray is None or gray.shape[::-1] != size:
                        raise CalibrationError(f"frame {ns}.png is missing or not {size[0]}x{size[1]}",
                                               file=f"cam{camera}")
                    writer.write(cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR))
            finally:
                writer.release()
        written.append(path)
    return written

