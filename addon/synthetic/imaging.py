"""A real camera's image formation for synthetic recordings: motion blur over the exposure,
rolling shutter over the readout, and sensor noise.

Times (the manual's rule): a frame's stamp is the midpoint of its exposure, readout included.
Row ``r`` of an ``H``-row image is exposed over ``[t_r - e/2, t_r + e/2]`` with
``t_r = stamp + (r + 0.5) / H * readout - readout / 2`` (``e`` the exposure, the readout from the
first row's midpoint to the last's, give or take half a row). The renderer renders whole frames
at sub-frame times spread evenly over ``[stamp - readout/2 - e/2, stamp + readout/2 + e/2]``, and
``compose`` makes each output row from them (rows are the final image's, after the lens remap):
the sub-frames, linearly interpolated in time, averaged over the row's exposure window, in
linear light.

Noise, in 8-bit levels of the stored image: shot noise of variance ``gain * level`` (``gain``
levels per electron) and read noise of standard deviation ``read_noise``, drawn from the seed,
the frame number and the camera, so a frame is the same on every run and every shard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import CalibrationError

MAX_SUBFRAMES = 64
SUBFRAME_STEP = 2.0  # pixels of image motion between two sub-frames (they are blended linearly)
_WINDOW_STEPS = 32  # points per row's exposure window in the average


@dataclass(frozen=True)
class ImageFormation:
    exposure: float = 0.0  # s
    readout: float = 0.0  # s, rolling shutter (0: global shutter)
    read_noise: float = 0.0  # 8-bit levels (standard deviation)
    gain: float = 0.0  # 8-bit levels per electron (0: no shot noise)
    subframes: int = 0  # renders per frame (0: chosen from the exposure and readout)

    @property
    def span(self) -> float:
        """Seconds from the first row's exposure start to the last row's end."""
        return self.exposure + self.readout

    def subframe_count(self, fps: float, flow: float | None = None) -> int:
        """Renders per frame: 1 without exposure or readout, else ``subframes``, else enough that
        the image moves at most ``SUBFRAME_STEP`` pixels between two (``flow``: the most the
        target moves from one frame to the next, pixels), else one per 4 ms of the span."""
        if self.span == 0.0:
            return 1
        if self.subframes:
            return self.subframes
        if flow is not None:
            steps = flow * self.span * fps / SUBFRAME_STEP
        else:
            steps = self.span / 0.004
        return int(min(MAX_SUBFRAMES, max(2, math.ceil(steps) + 1)))

    @property
    def noisy(self) -> bool:
        return self.read_noise > 0.0 or self.gain > 0.0


def _number(value, option: str, low: float, high: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not (low <= value <= high):
        raise CalibrationError(f"must be a number {unit}from {low:g} to {high:g}, got {value!r}", option)
    return float(value)


def check(exposure=0.0, readout=0.0, read_noise=0.0, gain=0.0, subframes=0, fps: float | None = None) -> ImageFormation:
    """The options checked (CalibrationError naming the option); the exposure and readout must
    fit in the frame period ``1 / fps``."""
    exposure = _number(exposure, "--exposure", 0.0, 1.0, "of seconds ")
    readout = _number(readout, "--readout", 0.0, 1.0, "of seconds ")
    read_noise = _number(read_noise, "--read-noise", 0.0, 64.0, "of 8-bit levels ")
    gain = _number(gain, "--gain", 0.0, 16.0, "of levels per electron ")
    if isinstance(subframes, bool) or not isinstance(subframes, int) or not (0 <= subframes <= MAX_SUBFRAMES):
        raise CalibrationError(f"must be a whole number from 0 (automatic) to {MAX_SUBFRAMES}, got {subframes!r}",
                               "--subframes")
    if subframes == 1 and exposure + readout > 0.0:
        raise CalibrationError("must be 0 (automatic) or at least 2 with an exposure or readout", "--subframes")
    if fps is not None and exposure + readout > 1.0 / fps:
        option = "--exposure" if exposure >= readout else "--readout"
        raise CalibrationError(f"exposure {exposure:g} s + readout {readout:g} s is longer than the frame period "
                               f"{1.0 / fps:g} s", option)
    return ImageFormation(exposure, readout, read_noise, gain, subframes)


def subframe_times(formation: ImageFormation, stamp: float, count: int) -> np.ndarray:
    """The sub-frames' times for a frame stamped ``stamp`` (its exposure midpoint)."""
    if count == 1:
        return np.array([float(stamp)])
    half = formation.span / 2.0
    return np.linspace(stamp - half, stamp + half, count)


def row_weights(formation: ImageFormation, times: np.ndarray, stamp: float, rows: int) -> np.ndarray:
    """(rows, sub-frames): how much of each sub-frame makes each output row; rows sum to 1."""
    count = len(times)
    if count == 1:
        return np.ones((rows, 1))
    centres = stamp + (np.arange(rows) + 0.5) / rows * formation.readout - formation.readout / 2.0
    if formation.exposure > 0.0:
        steps = (np.arange(_WINDOW_STEPS) + 0.5) / _WINDOW_STEPS - 0.5  # the window's midpoints
        instants = centres[:, None] + steps[None, :] * formation.exposure
    else:
        instants = centres[:, None]
    # linear interpolation between neighbouring sub-frames: hat weights
    position = np.clip((instants - times[0]) / (times[-1] - times[0]) * (count - 1), 0.0, count - 1)
    lower = np.minimum(np.floor(position).astype(int), count - 2)
    fraction = position - lower
    weights = np.zeros((rows, count))
    row_index = np.repeat(np.arange(rows)[:, None], instants.shape[1], axis=1)
    np.add.at(weights, (row_index, lower), 1.0 - fraction)
    np.add.at(weights, (row_index, lower + 1), fraction)
    return weights / instants.shape[1]


def srgb_to_linear(value: np.ndarray) -> np.ndarray:
    value = np.asarray(value, dtype=np.float64)
    return np.where(value <= 0.04045, value / 12.92, ((value + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(value: np.ndarray) -> np.ndarray:
    value = np.clip(np.asarray(value, dtype=np.float64), 0.0, 1.0)
    return np.where(value <= 0.0031308, value * 12.92, 1.055 * value ** (1.0 / 2.4) - 0.055)


def compose(subframes: list[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """Display-referred (sRGB) sub-frames (each rows x cols x channels, row 0 at the top) ->
    the frame: each row the weighted sum of the sub-frames' rows, in linear light."""
    if len(subframes) == 1:
        return np.asarray(subframes[0], dtype=np.float64)
    out = np.zeros(np.shape(subframes[0]), dtype=np.float64)
    for k, frame in enumerate(subframes):
        column = weights[:, k]
        if not column.any():
            continue
        out += srgb_to_linear(frame) * column[:, None, None]
    return linear_to_srgb(out)


def add_noise(gray8: np.ndarray, formation: ImageFormation, seed: int, frame: int, camera: int) -> np.ndarray:
    """8-bit frame with shot and read noise (deterministic for seed, frame and camera)."""
    if not formation.noisy:
        return gray8
    rng = np.random.default_rng([seed, frame, camera, 0x4E4F4953])  # "NOIS"
    level = gray8.astype(np.float64)
    if formation.gain > 0.0:
        electrons = rng.poisson(level / formation.gain)
        level = electrons * formation.gain
    if formation.read_noise > 0.0:
        level = level + rng.normal(0.0, formation.read_noise, level.shape)
    return np.clip(np.rint(level), 0, 255).astype(np.uint8)
