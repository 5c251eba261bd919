"""Replay a recording folder with the Spectacular AI SDK's VIO and compare it with the truth.

Runs in the SDK's own Python (it imports nothing of the extension; it reads the folder's files):

    /work/sdk-venv/bin/python benchmarks/sdk_replay.py /tmp/recording [--json]

The folder is what ``bin/calibration record`` writes: ``data.jsonl``, ``data.mkv``/``data2.mkv``,
``calibration.json``, ``vio_config.yaml`` (read by the SDK) and ``trajectory.csv`` (the IMU's
pose in the world at every IMU sample, read here). The SDK outputs the pose of its output frame:
camera 0 when ``vio_config.yaml`` says ``outputCameraPose: true``, else the calibration's
``imuToOutput`` (the IMU when there is none); the IMU's position is that pose applied to the
IMU's origin in the output frame. The SDK's world has its own origin and heading, so the IMU's
positions are aligned to the truth's at the same times by a rigid motion (Kabsch) before the
RMSE; the scale of the similarity (Umeyama) that would fit best is reported beside it (1 when
the VIO's scale is right).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def _imu_in_output(folder: str) -> np.ndarray:
    """The IMU's origin in the SDK's output frame (homogeneous, 4)."""
    with open(os.path.join(folder, "calibration.json"), encoding="utf-8") as handle:
        calibration = json.load(handle)
    camera_pose = True  # the SDK wrappers' default
    config = os.path.join(folder, "vio_config.yaml")
    if os.path.isfile(config):
        with open(config, encoding="utf-8") as handle:
            for line in handle:
                key, _, value = line.partition(":")
                if key.strip() == "outputCameraPose":
                    camera_pose = value.split("#")[0].strip().lower() == "true"
    if camera_pose:
        imu_to_output = calibration["cameras"][0]["imuToCamera"]
    else:
        imu_to_output = calibration.get("imuToOutput", np.eye(4).tolist())
    return np.asarray(imu_to_output, dtype=np.float64) @ np.array([0.0, 0.0, 0.0, 1.0])


def _truth(folder: str) -> tuple[np.ndarray, np.ndarray]:
    data = np.loadtxt(os.path.join(folder, "trajectory.csv"), delimiter=",", comments="#", ndmin=2)
    return data[:, 0] * 1e-9, data[:, 1:4]


def _frame_count(folder: str) -> int:
    count = 0
    with open(os.path.join(folder, "data.jsonl"), encoding="utf-8") as handle:
        for line in handle:
            if '"frames"' in line:
                count += 1
    return count


def align(estimate: np.ndarray, truth: np.ndarray, with_scale: bool) -> tuple[np.ndarray, float]:
    """Umeyama: the similarity (or rigid motion) taking ``estimate`` onto ``truth`` (N x 3);
    returns the aligned estimate and the scale."""
    mu_e, mu_t = estimate.mean(0), truth.mean(0)
    e, t = estimate - mu_e, truth - mu_t
    u, s, vt = np.linalg.svd(t.T @ e / len(e))
    d = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[2, 2] = -1.0
    rotation = u @ d @ vt
    variance = (e ** 2).sum() / len(e)
    scale = float(np.trace(np.diag(s) @ d) / variance) if with_scale and variance > 0 else 1.0
    return (scale * (rotation @ e.T)).T + mu_t, scale


def replay(folder: str, speed: float = -1.0) -> dict:
    import spectacularAI

    outputs = []  # (time, status, position of the output frame, rotation)

    def on_output(output):
        pose = output.pose
        p, q = pose.position, pose.orientation
        outputs.append((pose.time, str(output.status).split(".")[-1], (p.x, p.y, p.z), (q.w, q.x, q.y, q.z)))

    started = time.perf_counter()
    session = spectacularAI.Replay(folder)
    session.setOutputCallback(on_output)
    if speed:
        session.setPlaybackSpeed(speed)
    session.runReplay()
    session.close()
    seconds = time.perf_counter() - started
    return summarize(folder, outputs, seconds)


def _rotation(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def summarize(folder: str, outputs: list, seconds: float) -> dict:
    frames = _frame_count(folder)
    counts: dict[str, int] = {}
    for _t, status, _p, _q in outputs:
        counts[status] = counts.get(status, 0) + 1
    tracking = [o for o in outputs if o[1] == "TRACKING"]
    summary = {"folder": folder, "frames": frames, "outputs": len(outputs), "statusCounts": counts,
               "firstTracking": tracking[0][0] if tracking else None,
               "lastTracking": tracking[-1][0] if tracking else None,
               "lastTime": outputs[-1][0] if outputs else None,
               "lostTrackingAt": next((o[0] for o in outputs[1:] if o[1] == "LOST_TRACKING"), None),
               "rmseMm": None, "scale": None, "maxErrorMm": None, "pathLengthM": None, "replaySeconds": seconds}
    if len(tracking) >= 3:
        imu_in_output = _imu_in_output(folder)
        times = np.array([o[0] for o in tracking])
        estimate = np.array([_rotation(o[3]) @ imu_in_output[:3] + np.array(o[2]) for o in tracking])
        truth_t, truth_p = _truth(folder)
        inside = (times >= truth_t[0]) & (times <= truth_t[-1])
        times, estimate = times[inside], estimate[inside]
        truth = np.stack([np.interp(times, truth_t, truth_p[:, k]) for k in range(3)], axis=1)
        aligned, _ = align(estimate, truth, with_scale=False)
        _similar, scale = align(estimate, truth, with_scale=True)
        errors = np.linalg.norm(aligned - truth, axis=1)
        summary.update(rmseMm=float(np.sqrt((errors ** 2).mean()) * 1e3), maxErrorMm=float(errors.max() * 1e3),
                       scale=scale, pathLengthM=float(np.linalg.norm(np.diff(truth, axis=0), axis=1).sum()))
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", help="a recording folder (data.jsonl, data.mkv, ..., trajectory.csv)")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    parser.add_argument("--speed", type=float, default=-1.0,
                        help="playback speed (1 = real time; default -1, as fast as it goes)")
    args = parser.parse_args()
    summary = replay(os.path.abspath(args.folder), args.speed)
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            print(f"{key:>14}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
