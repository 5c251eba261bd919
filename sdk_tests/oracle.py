"""The Spectacular AI SDK as an oracle of a synthetic recording: its VIO (``spectacularAI.Replay``)
and its calibration (``sai-cli calibrate``) run on the folder from outside, and what they find is
compared with the truth the folder holds (``calibration.json``, ``trajectory.csv``,
``recording.json``).

Runs in the SDK's venv only (``make test-sdk``); the extension never imports the SDK. The
comparisons use the extension's bpy-free camera models (``addon.lenses.camera_models``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from addon.lenses.camera_models import camera_model_from_json

from recordings import PATTERN, Recording, tag_size


# --------------------------------------------------------------------------------------------
# the truth


def truth_calibration(folder: Path) -> dict:
    return json.loads((folder / "calibration.json").read_text())


def recording_options(folder: Path) -> dict:
    return json.loads((folder / "recording.json").read_text())


def frame_times(folder: Path) -> np.ndarray:
    """The stamps of the ``frames`` lines of data.jsonl (s, the IMU's clock)."""
    times = []
    with open(folder / "data.jsonl", encoding="utf-8") as handle:
        for line in handle:
            if '"frames"' in line:
                times.append(json.loads(line)["time"])
    return np.array(times)


def imu_positions(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """trajectory.csv: times (s) and the IMU's position in the world (N x 3, m)."""
    table = np.loadtxt(folder / "trajectory.csv", delimiter=",", comments="#", ndmin=2)
    return table[:, 0] * 1e-9, table[:, 1:4]


# --------------------------------------------------------------------------------------------
# the VIO


def rigid_alignment(estimate: np.ndarray, truth: np.ndarray, with_scale: bool = False):
    """The similarity s R x + t that takes ``estimate`` (N x 3) closest to ``truth`` in the least
    squares (Umeyama 1991; s = 1 without ``with_scale``): returns (aligned estimate, s)."""
    mean_e, mean_t = estimate.mean(axis=0), truth.mean(axis=0)
    e, t = estimate - mean_e, truth - mean_t
    u, sigma, vt = np.linalg.svd(t.T @ e / len(e))
    flip = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rotation = u @ flip @ vt
    scale = float(np.trace(np.diag(sigma) @ flip) / (e ** 2).sum(axis=1).mean()) if with_scale else 1.0
    return scale * e @ rotation.T + mean_t, scale


@dataclass(repr=False)
class ReplayRun:
    folder: Path
    frame_times: np.ndarray  # every frame of data.jsonl
    times: np.ndarray  # every output of the VIO
    statuses: list[str]  # INIT, TRACKING, LOST_TRACKING
    positions: np.ndarray  # the IMU's position in the VIO's world at each output
    seconds: float

    def __repr__(self) -> str:
        return f"ReplayRun({self.folder.name}: {len(self.times)} outputs, {len(self.frame_times)} frames)"

    def truth_at(self, times: np.ndarray) -> np.ndarray:
        truth_times, truth = imu_positions(self.folder)
        return np.stack([np.interp(times, truth_times, truth[:, k]) for k in range(3)], axis=1)


def replay(folder: Path) -> ReplayRun:
    """Runs the SDK's VIO over ``folder`` (its own calibration.json and vio_config.yaml), as fast
    as it goes."""
    import spectacularAI

    calibration = truth_calibration(folder)
    # the SDK's pose is of its output frame (imuToOutput; the recording's vio_config.yaml says
    # outputCameraPose: false): the IMU's origin in that frame, carried into the world
    imu_in_output = np.asarray(calibration.get("imuToOutput", np.eye(4)), dtype=float)[:, 3]
    times, statuses, positions = [], [], []

    def on_output(output):
        times.append(output.pose.time)
        statuses.append(output.status.name)
        positions.append((np.asarray(output.pose.asMatrix()) @ imu_in_output)[:3])

    started = time.perf_counter()
    session = spectacularAI.Replay(str(folder))
    session.setOutputCallback(on_output)
    session.runReplay()
    session.close()
    return ReplayRun(folder, frame_times(folder), np.array(times), statuses,
                     np.array(positions).reshape(-1, 3), time.perf_counter() - started)


# --------------------------------------------------------------------------------------------
# short copies of a recording


def _video_name(camera: int) -> str:
    return "data.mkv" if camera == 0 else f"data{camera + 1}.mkv"


def _cut_data(folder: Path, seconds: float, out: Path) -> int:
    """``folder``'s ``data.jsonl`` lines up to ``seconds`` into ``out`` (and its vio_config.yaml);
    how many ``frames`` lines it kept."""
    frames = 0
    with open(folder / "data.jsonl", encoding="utf-8") as source, open(out / "data.jsonl", "w", encoding="utf-8") as cut:
        for line in source:
            entry = json.loads(line)
            if entry["time"] > seconds:
                break
            frames += "frames" in entry
            cut.write(line)
    if (folder / "vio_config.yaml").exists():
        (out / "vio_config.yaml").write_bytes((folder / "vio_config.yaml").read_bytes())
    return frames


def _rewrite_video(source: Path, target: Path, frames: int, size: tuple[int, int], change) -> None:
    """The first ``frames`` frames of the video ``source``, each through ``change``, as an FFV1
    video ``target`` of ``size`` (w, h)."""
    import cv2

    reader = cv2.VideoCapture(str(source))
    writer = cv2.VideoWriter(str(target), cv2.VideoWriter_fourcc(*"FFV1"), reader.get(cv2.CAP_PROP_FPS), size, True)
    try:
        for _ in range(frames):
            ok, image = reader.read()
            assert ok, f"{source}: fewer than {frames} frames"
            writer.write(change(image))
    finally:
        reader.release()
        writer.release()


def shortened(folder: Path, seconds: float, pinhole: bool = False) -> Path:
    """A copy of recording ``folder`` cut to its first ``seconds``, in ``folder/first-<s>s/``:
    the ``data.jsonl`` lines up to that time and as many frames of each video (``sai-cli
    calibrate`` and ``Replay`` pair the n-th ``frames`` line with the n-th video frame). The
    videos are FFV1, every frame a key frame: ffmpeg copies them (``-c copy``), not re-encoded.

    ``pinhole``: ``folder/first-<s>s-pinhole/``, every frame remapped through the truth's lens to
    an undistorted pinhole of the same fx, fy, cx, cy (bilinear), its ``calibration.json`` that
    pinhole: a recording of a pinhole rig, for ``--cam_model pinhole``. Made once; kept while
    the source files and these options are the same."""
    import cv2

    from addon.lenses.camera_models import pinhole as pinhole_model
    from addon.lenses.maps import remap_table

    out = folder / (f"first-{seconds:g}s" + ("-pinhole" if pinhole else ""))
    truth = truth_calibration(folder)
    videos = [_video_name(i) for i in range(len(truth["cameras"]))]
    sources = ["data.jsonl", "calibration.json", *videos]
    made = {"seconds": seconds, "pinhole": pinhole,
            "sources": {name: [(folder / name).stat().st_size, (folder / name).stat().st_mtime_ns] for name in sources}}
    stamp = out / "shortened.json"
    if stamp.exists() and json.loads(stamp.read_text()) == made:
        return out
    out.mkdir(exist_ok=True)
    stamp.unlink(missing_ok=True)
    lenses = [camera_model_from_json(entry) for entry in truth["cameras"]]  # the truth's, before a pinhole replaces them
    frames = _cut_data(folder, seconds, out)
    if pinhole:
        for entry in truth["cameras"]:
            entry["model"] = "pinhole"
            entry.pop("distortionCoefficients", None)
    (out / "calibration.json").write_text(json.dumps(truth, indent=4) + "\n")
    for camera, name in enumerate(videos):
        if not pinhole:
            subprocess.run(["ffmpeg", "-v", "error", "-y", "-i", str(folder / name), "-frames:v", str(frames),
                            "-c", "copy", str(out / name)], check=True)
            continue
        lens = lenses[camera]
        table = remap_table(lens, pinhole_model(lens.width, lens.height, lens.fx, lens.fy, lens.cx, lens.cy))
        inside = (table[..., 0] >= 0) & (table[..., 0] <= lens.width - 1) & (table[..., 1] >= 0) & (table[..., 1] <= lens.height - 1)
        assert inside.all(), f"{folder.name} cameras[{camera}]: the pinhole sees beyond the lens's image"
        _rewrite_video(folder / name, out / name, frames, (lens.width, lens.height),
                       lambda image, table=table: cv2.remap(image, table, None, cv2.INTER_LINEAR,
                                                            borderMode=cv2.BORDER_REPLICATE))
    stamp.write_text(json.dumps(made))
    return out


def resized(folder: Path, seconds: float, size: tuple[int, int], out: Path, cameras: int = 2) -> Path:
    """A copy of recording ``folder`` in ``out``, cut to its first ``seconds`` (as
    :func:`shortened`) and every frame of its first ``cameras`` videos resized to ``size`` (w, h),
    bilinear: frames of a calibration's image size, for asking the SDK's own camera about a file
    made for another rig (``sdk_camera_mapping``; the SDK scales a calibration of another size
    to the frames it is given, 640 / 752 for a 752 x 480 file on 640 x 400 frames, measured).
    What the frames show does not matter there: only the camera of the first output is read."""
    import cv2

    out.mkdir(parents=True, exist_ok=True)
    frames = _cut_data(folder, seconds, out)
    for name in (_video_name(i) for i in range(cameras)):
        _rewrite_video(folder / name, out / name, frames, size,
                       lambda image: cv2.resize(image, size, interpolation=cv2.INTER_LINEAR))
    return out


# --------------------------------------------------------------------------------------------
# the calibration


#: How many times :func:`calibrate` runs ``sai-cli calibrate`` when its IMU phase diverges.
#: SDK 1.54.0 starts that phase from a random initialization (theia's RANSAC samplers, seeded
#: by the SDK, not settable). Measured on the two recordings of make test-sdk: 15 runs started
#: from a mean reprojection error of 20 to 171 px and converged to one calibration (to 1e-7 px);
#: one run of the Brown-Conrady recording started from 1.7e14 px and ended at 1.5e9 px, with a
#: time shift of -5.8 ms against the truth's 7 ms (a CI run saw another end at 18.6 px and
#: -13.3 ms). A calibration engineer runs it again; so does the oracle, and says so.
IMU_PHASE_ATTEMPTS = 4


@dataclass(repr=False)
class CalibrationRun:
    folder: Path  # the recording
    cam_model: str  # sai-cli calibrate --cam_model
    out: Path  # where sai-cli wrote: calibration.json, report.json, report-data.json, sai-cli.log
    output: dict  # the calibration.json sai-cli wrote
    report: dict  # its report's checks (--output_json): coverage, reprojection, passed
    seconds: float
    attempts: list  # per run of sai-cli: its reprojection with the IMU per pair (px), the last one kept

    def __repr__(self) -> str:
        return f"CalibrationRun({self.folder.name} --cam_model {self.cam_model}: report passed {self.report.get('passed')})"

    @property
    def path(self) -> Path:
        """The calibration.json sai-cli wrote (its bytes, for the round trips)."""
        return self.out / "calibration.json"

    def detected_pixels(self, camera: int) -> np.ndarray:
        """The target corners sai-cli's calibrator detected in ``camera``'s frames (N x 2 px),
        from its report data (``--report_path``): the image region the target covered."""
        data = json.loads((self.out / "report-data.json").read_text())["data"]
        pixels = [np.column_stack([f["detected_px"], f["detected_py"]]) for f in data if f["camera_ind"] == camera]
        return np.concatenate(pixels).reshape(-1, 2) if pixels else np.zeros((0, 2))


def imu_phase_diverged(report: dict) -> bool:
    """Whether a report's cameras passed on their own and failed only with the IMU: the IMU
    phase diverged (a camera-only failure is the recording's, and is never run again)."""
    entries = report.get("reprojection", [])
    return bool(entries) and all(e["errorCam"] <= e["thresholdCam"] for e in entries) and any(
        e["errorCamImu"] is not None and not e["errorCamImu"] <= e["thresholdCamImu"] for e in entries)


def calibrate(folder: Path, recording: Recording, cam_model: str | None = None, visual_only: bool = False) -> CalibrationRun:
    """``sai-cli calibrate`` of ``folder`` with ``cam_model`` (default: the recording's own) into
    ``folder/sdk-calibration/`` (another model: ``folder/sdk-calibration-<model>/``; with
    ``visual_only``, ``--visual_only``: the cameras only, ``...-visual/``); a run already there
    for the same command is kept: the checks of one recording share it. A run whose IMU phase
    diverged (:func:`imu_phase_diverged`) is made again, up to :data:`IMU_PHASE_ATTEMPTS` runs in
    all; ``attempts.json`` keeps each run's figures and ``sai-cli-<n>.log`` its log."""
    cam_model = cam_model or recording.cam_model
    name = "sdk-calibration" if cam_model == recording.cam_model else f"sdk-calibration-{cam_model}"
    out = folder / (name + ("-visual" if visual_only else ""))
    out.mkdir(exist_ok=True)
    command = [str(Path(sys.executable).parent / "sai-cli"), "calibrate", str(folder),
               "--cam_model", cam_model, "--pattern_type", PATTERN, "--tag_size", f"{tag_size():g}",
               *(["--visual_only"] if visual_only else ["--opt_cam_time_offset"]),
               "--report_path", str(out / "report-data.json"),
               "--output_json", str(out / "report.json"), "--output", str(out / "calibration.json")]
    stamp = out / "command.json"
    done = out / "seconds.txt"
    tried = out / "attempts.json"
    if not (stamp.exists() and json.loads(stamp.read_text()) == command and done.exists() and tried.exists()):
        for stale in (stamp, done, tried, out / "calibration.json", out / "report.json", *out.glob("sai-cli*.log")):
            stale.unlink(missing_ok=True)
        started = time.perf_counter()
        attempts = []
        for attempt in range(1, IMU_PHASE_ATTEMPTS + 1):
            log_path = out / ("sai-cli.log" if attempt == 1 else f"sai-cli-{attempt}.log")
            with open(log_path, "w", encoding="utf-8") as log:
                run = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT)
            assert run.returncode == 0, f"sai-cli calibrate failed (exit {run.returncode}): see {log_path}"
            report = json.loads((out / "report.json").read_text())
            attempts.append({"log": log_path.name, "with_imu_px": [e["errorCamImu"] for e in report.get("reprojection", [])]})
            if not imu_phase_diverged(report):
                break
            print(f"\n{folder.name} --cam_model {cam_model}: sai-cli's IMU phase diverged in run {attempt} "
                  f"(with IMU {attempts[-1]['with_imu_px']} px); running it again", flush=True)
        tried.write_text(json.dumps(attempts))
        stamp.write_text(json.dumps(command))
        done.write_text(f"{time.perf_counter() - started:.1f}\n")
    return CalibrationRun(folder, cam_model, out, json.loads((out / "calibration.json").read_text()),
                          json.loads((out / "report.json").read_text()), float(done.read_text()),
                          json.loads(tried.read_text()))


def sdk_camera_mapping(folder: Path, calibration: Path, rays: list[np.ndarray], pixels: list[np.ndarray],
                       seconds: float = 1.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """How the SDK itself reads ``calibration``: its VIO (``Replay``) over the first ``seconds``
    of recording ``folder`` with that file as the folder's calibration.json; at its first output,
    camera i's ``rayToPixel`` of ``rays[i]`` (N x 2, float32 precision; NaN where it gives none)
    and ``pixelToRay`` of ``pixels[i]`` (unit rays, N x 3; NaN where it gives none). The SDK's
    refusal of the file is its RuntimeError."""
    import os
    import tempfile

    import spectacularAI

    found: list[tuple[np.ndarray, np.ndarray]] = []

    def on_output(output):
        if found:
            return
        for i, (camera_rays, camera_pixels) in enumerate(zip(rays, pixels)):
            camera = output.getCameraPose(i).camera
            projected = [camera.rayToPixel(spectacularAI.Vector3d(*map(float, r))) for r in camera_rays]
            back = [camera.pixelToRay(spectacularAI.PixelCoordinates(*map(float, p))) for p in camera_pixels]
            found.append((np.array([(p.x, p.y) if p is not None else (np.nan, np.nan) for p in projected]).reshape(-1, 2),
                          np.array([(r.x, r.y, r.z) if r is not None else (np.nan,) * 3 for r in back]).reshape(-1, 3)))

    with tempfile.TemporaryDirectory() as temporary:
        replay_folder = Path(temporary)
        names = ["data.jsonl", "vio_config.yaml"] + [_video_name(i) for i in range(len(rays))]
        for name in names:
            if (folder / name).exists():
                os.symlink(folder / name, replay_folder / name)
        (replay_folder / "calibration.json").write_bytes(calibration.read_bytes())
        session = spectacularAI.Replay(str(replay_folder), stopTime=seconds)
        session.setOutputCallback(on_output)
        session.runReplay()
        session.close()
    assert found, f"the SDK's Replay gave no output in the first {seconds:g} s of {folder}"
    return [(projected, back / np.linalg.norm(back, axis=1, keepdims=True)) for projected, back in found]


# --------------------------------------------------------------------------------------------
# comparisons


def rotation_degrees(a: np.ndarray, b: np.ndarray) -> float:
    """The angle of the rotation between the 3x3 parts of ``a`` and ``b``."""
    r = np.asarray(a)[:3, :3] @ np.asarray(b)[:3, :3].T
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


def cam0_to_cam1(calibration: dict) -> np.ndarray:
    """T_0->1 = imuToCamera_1 . imuToCamera_0^-1 (the manual's identity)."""
    imu_to_cam0, imu_to_cam1 = (np.asarray(c["imuToCamera"], dtype=float) for c in calibration["cameras"][:2])
    return imu_to_cam1 @ np.linalg.inv(imu_to_cam0)


def lens_error_px(truth: dict, calibrated: dict, step: float = 4.0) -> tuple[float, tuple[float, float], float]:
    """The largest distance (px) between a pixel and where the calibrated model projects the
    truth's ray through it, over a grid covering the whole image (every ``step`` px, the edge
    pixel centres included): (that distance, the pixel where it is, the fraction of the grid
    within 1 px). A ray the calibrated model cannot
    project counts as infinitely far."""
    true_model, model = camera_model_from_json(truth), camera_model_from_json(calibrated)
    width, height = int(truth["imageWidth"]), int(truth["imageHeight"])
    u = np.unique(np.append(np.arange(0.0, width, step), width - 1.0))
    v = np.unique(np.append(np.arange(0.0, height, step), height - 1.0))
    pixels = np.stack(np.meshgrid(u, v), axis=-1).reshape(-1, 2)
    rays = true_model.unproject(pixels)
    assert np.isfinite(rays).all(), "the truth's lens has no ray for some pixel of its image"
    error = np.linalg.norm(model.project(rays) - pixels, axis=1)
    error[~np.isfinite(error)] = np.inf
    worst = int(np.argmax(error))
    return float(error[worst]), (float(pixels[worst, 0]), float(pixels[worst, 1])), float((error < 1.0).mean())
