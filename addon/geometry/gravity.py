"""Down from a recording at rest: the mean accelerometer over the first seconds of an SDK
``data.jsonl`` (no bpy).

At rest the accelerometer reads the specific force, gravity's reaction: ``+g`` along the IMU's
up, so down in IMU coordinates is minus the mean. A device that moves or turns during the
window gives a wrong down, so it is refused: the gyroscope's RMS must stay under
``MAX_GYRO_RMS``, the accelerometer's spread about its mean under ``MAX_ACCEL_SPREAD`` and its
mean's length within ``MAX_SCALE_ERROR`` of standard gravity.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from ..errors import CalibrationError

#: standard gravity [m/s^2]
GRAVITY = 9.80665
#: the rest window when none is given [s]
DEFAULT_REST_SECONDS = 1.0
#: rad/s: RMS of the gyroscope's samples over the window (3 degrees/s; a MEMS gyro's bias and
#: noise at rest are a few tenths of that)
MAX_GYRO_RMS = 0.05
#: m/s^2: RMS distance of the accelerometer's samples from their mean
MAX_ACCEL_SPREAD = 0.3
#: the mean's length may differ from GRAVITY by this fraction (scale errors, not motion)
MAX_SCALE_ERROR = 0.1
#: fewest samples of each sensor the window must hold
MIN_SAMPLES = 10


@dataclass(frozen=True)
class Rest:
    """The rest window's figures; ``down`` is a unit vector in IMU coordinates."""

    down: np.ndarray
    seconds: float  # from the first to the last sample of the window
    accelerometer_samples: int
    gyroscope_samples: int
    mean_accelerometer: np.ndarray  # m/s^2
    accel_spread: float  # m/s^2
    gyro_rms: float  # rad/s

    def to_json(self) -> dict:
        return {"down_imu": self.down.tolist(), "seconds": self.seconds,
                "accelerometer_samples": self.accelerometer_samples, "gyroscope_samples": self.gyroscope_samples,
                "mean_accelerometer": self.mean_accelerometer.tolist(), "accel_spread": self.accel_spread,
                "gyro_rms": self.gyro_rms}


def imu_start(path, seconds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(accel_times, accel, gyro_times, gyro)`` of the first ``seconds`` of a ``data.jsonl``
    (from its first IMU sample), read line by line and no further than needed: a recording's
    file can be large. Other lines (frames, ground truth) are skipped; a bad IMU line is refused
    with the file and its line number."""
    path = os.fspath(path)
    name = os.path.basename(path)
    if not os.path.isfile(path):
        raise CalibrationError("no such file (a recording folder holds data.jsonl)", file=path)
    samples = {"accelerometer": ([], []), "gyroscope": ([], [])}
    start = None
    try:
        handle = open(path, "rb")
    except OSError as err:
        raise CalibrationError(f"cannot be read: {err.strerror}", file=name) from None
    with handle:
        for number, raw in enumerate(handle, start=1):
            if b'"sensor"' not in raw:
                continue
            where = f"line {number}"
            try:
                record = json.loads(raw)
                sensor, time = record["sensor"], record["time"]
                kind, values = sensor["type"], sensor["values"]
            except (ValueError, UnicodeDecodeError) as err:
                raise CalibrationError(f"not valid JSON: {err}", where, name) from None
            except (KeyError, TypeError):
                raise CalibrationError('a sensor line needs "time" and "sensor": {"type", "values"}', where,
                                       name) from None
            if kind not in samples:
                continue
            if (isinstance(time, bool) or not isinstance(time, (int, float)) or not math.isfinite(time)
                    or not isinstance(values, list) or len(values) != 3
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                               for v in values)):
                raise CalibrationError(f"{kind}: needs a finite time and 3 finite values", where, name)
            if start is None:
                start = float(time)
            if time < start:
                raise CalibrationError(f"time {time!r} is before the first sample's ({start!r})", where, name)
            if time > start + seconds:
                if all(len(times) for times, _ in samples.values()):
                    break
                continue
            samples[kind][0].append(float(time))
            samples[kind][1].append([float(v) for v in values])
    (at, av), (gt, gv) = samples["accelerometer"], samples["gyroscope"]
    return (np.array(at), np.array(av, dtype=np.float64).reshape(-1, 3), np.array(gt),
            np.array(gv, dtype=np.float64).reshape(-1, 3))


def rest_down(path, seconds: float = DEFAULT_REST_SECONDS) -> Rest:
    """Down in IMU coordinates from the first ``seconds`` of ``data.jsonl`` at ``path``, the
    device at rest; refused (``CalibrationError`` naming the file and what moved) otherwise."""
    name = os.path.basename(os.fspath(path))
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not (math.isfinite(seconds)
                                                                                and seconds > 0):
        raise CalibrationError(f"must be a positive number of seconds, not {seconds!r}", "--rest")
    at, accel, _gt, gyro = imu_start(path, float(seconds))
    for kind, values in (("accelerometer", accel), ("gyroscope", gyro)):
        if len(values) < MIN_SAMPLES:
            raise CalibrationError(f"{len(values)} {kind} samples in the first {seconds:g} s (at least "
                                   f"{MIN_SAMPLES} needed: a longer --rest?)", "sensor", name)
    mean = accel.mean(axis=0)
    spread = float(np.sqrt(((accel - mean) ** 2).sum(axis=1).mean()))
    gyro_rms = float(np.sqrt((gyro ** 2).sum(axis=1).mean()))
    length = float(np.linalg.norm(mean))
    still = f"in the first {seconds:g} s: not at rest (keep the device still there, or give a shorter --rest)"
    if gyro_rms > MAX_GYRO_RMS:
        raise CalibrationError(f"the gyroscope's RMS is {gyro_rms:.3g} rad/s (at most {MAX_GYRO_RMS:g}) {still}",
                               "gyroscope", name)
    if spread > MAX_ACCEL_SPREAD:
        raise CalibrationError(f"the accelerometer varies by {spread:.3g} m/s^2 RMS (at most {MAX_ACCEL_SPREAD:g}) "
                               f"{still}", "accelerometer", name)
    if abs(length - GRAVITY) > MAX_SCALE_ERROR * GRAVITY:
        raise CalibrationError(f"the mean accelerometer is {length:.4g} m/s^2 long, not gravity's {GRAVITY:g} "
                               f"(within {MAX_SCALE_ERROR:.0%}) {still}", "accelerometer", name)
    return Rest(-mean / length, float(at[-1] - at[0]), len(accel), len(gyro), mean, spread, gyro_rms)
