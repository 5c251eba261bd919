"""How well corner observations cover the images: the Spectacular AI SDK calibration report's
coverage measure (``sai-cli calibrate``'s report), computed here from any corner observations
(a synthetic recording's truth, or detections).

The measure: the image is cut into ``rows`` buckets vertically (10 by default) and
``round(width / height * rows)`` horizontally; a bucket is full once ``full_count``
observations fall into it (30 for one camera, 20 for a pair); the coverage is the fraction of
full buckets, and passes at 0.8 (one camera) or 0.7 (a pair). A pixel ``(x, y)`` falls into
column ``int(x / width * columns)`` and row ``int(y / height * rows)``, clamped to the grid
(a pixel outside the image counts in the border bucket).

For a pair ``(i, j)``, ``i < j``, only the corners that both cameras observed in the same frame
count, and the report gives two figures: ``[i, j]`` buckets them where camera ``j`` saw them,
``[j, i]`` where camera ``i`` saw them. The report buckets every camera on camera 0's image size
(``calibration["cameras"][0]``); so does ``report_coverage``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CalibrationError

ROWS = 10  # the report's --bucket_count_vertical
FULL_COUNT_CAMERA = 30  # --bucket_full_count_monocular
FULL_COUNT_PAIR = 20  # --bucket_full_count_stereo
THRESHOLD_CAMERA = 0.8  # --coverage_threshold_monocular
THRESHOLD_PAIR = 0.7  # --coverage_threshold_stereo


@dataclass(frozen=True)
class Observations:
    """One camera's corner observations: frame number, corner id and pixel of each (M of them);
    a (frame, corner) pair at most once."""

    frames: np.ndarray  # (M,) int
    corners: np.ndarray  # (M,) int
    pixels: np.ndarray  # (M, 2) float64, OpenCV pixels (the centre of the top left pixel is 0, 0)

    @classmethod
    def of(cls, frames, corners, pixels, what: str = "observations") -> "Observations":
        frames = np.asarray(frames, dtype=np.int64).reshape(-1)
        corners = np.asarray(corners, dtype=np.int64).reshape(-1)
        pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        if not len(frames) == len(corners) == len(pixels):
            raise CalibrationError(f"{len(frames)} frames, {len(corners)} corners and {len(pixels)} pixels", what)
        if not np.isfinite(pixels).all():
            raise CalibrationError("must be finite", f"{what}.pixels")
        return cls(frames, corners, pixels)

    def keys(self) -> np.ndarray:
        return np.column_stack([self.frames, self.corners])


@dataclass(frozen=True)
class Coverage:
    """The bucket grid of one figure and what it takes to pass."""

    counts: np.ndarray  # (rows, columns) observations per bucket
    full_count: int
    threshold: float

    @property
    def fill(self) -> np.ndarray:
        """Each bucket's fill in [0, 1], the report's grey picture (row 0 at the top)."""
        return np.minimum(self.counts, self.full_count) / self.full_count

    @property
    def fraction(self) -> float:
        """The report's ``bucketsCoverage``: full buckets over all buckets."""
        return float(np.count_nonzero(self.counts >= self.full_count)) / float(self.counts.size)

    @property
    def passed(self) -> bool:
        return self.fraction >= self.threshold

    def to_json(self) -> dict:
        return {"bucketsCoverage": self.fraction, "threshold": self.threshold, "passed": self.passed,
                "fullBuckets": int(np.count_nonzero(self.counts >= self.full_count)), "buckets": int(self.counts.size),
                "bucketFullCount": self.full_count, "observations": int(self.counts.sum())}


def grid_shape(width: int, height: int, rows: int = ROWS) -> tuple[int, int]:
    """(rows, columns) of the bucket grid for an image of ``width`` x ``height`` pixels."""
    if not (isinstance(rows, (int, np.integer)) and rows >= 1):
        raise CalibrationError(f"must be a whole number from 1, got {rows!r}", "rows")
    if not (width > 0 and height > 0):
        raise CalibrationError(f"an image of {width!r} x {height!r} pixels has no buckets", "imageWidth")
    columns = round(width / height * rows)  # Python's round, as the report's (halves to even)
    if columns < 1:
        raise CalibrationError(f"{width!r} x {height!r} pixels make no bucket column at {rows} rows", "imageWidth")
    return int(rows), int(columns)


def bucket_counts(pixels, width: int, height: int, rows: int = ROWS) -> np.ndarray:
    """Observations per bucket, (rows, columns)."""
    rows, columns = grid_shape(width, height, rows)
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    # the report's int(): towards zero, then clamped (the same bucket as a floor, once clamped)
    x = np.clip(np.trunc(pixels[:, 0] / width * columns), 0, columns - 1).astype(np.int64)
    y = np.clip(np.trunc(pixels[:, 1] / height * rows), 0, rows - 1).astype(np.int64)
    return np.bincount(y * columns + x, minlength=rows * columns).reshape(rows, columns)


def coverage(pixels, width: int, height: int, full_count: int = FULL_COUNT_CAMERA,
             threshold: float = THRESHOLD_CAMERA, rows: int = ROWS) -> Coverage:
    return Coverage(bucket_counts(pixels, width, height, rows), int(full_count), float(threshold))


def shared(first: Observations, second: Observations) -> tuple[np.ndarray, np.ndarray]:
    """Indices into ``first`` and ``second`` of the corners both observed in the same frame
    (in ``second``'s order)."""
    index = {(int(f), int(c)): k for k, (f, c) in enumerate(first.keys())}
    pairs = [(index[(int(f), int(c))], k) for k, (f, c) in enumerate(second.keys()) if (int(f), int(c)) in index]
    if not pairs:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a, b = np.array(pairs, dtype=np.int64).T
    return a, b


@dataclass(frozen=True)
class Entry:
    """One figure of the report: ``cameras`` is ``[i]`` for camera i alone, ``[i, j]`` for the
    corners of pair (i, j) where camera j saw them."""

    cameras: tuple[int, ...]
    coverage: Coverage

    def to_json(self) -> dict:
        return {"cameraInds": list(self.cameras), **self.coverage.to_json()}


def report_coverage(observations: list[Observations], width: int, height: int, rows: int = ROWS,
                    full_count_camera: int = FULL_COUNT_CAMERA, full_count_pair: int = FULL_COUNT_PAIR,
                    threshold_camera: float = THRESHOLD_CAMERA, threshold_pair: float = THRESHOLD_PAIR) -> list[Entry]:
    """Every figure of the report's coverage, in its order: camera j alone, then for each i < j
    the pair ``[i, j]`` (in camera j's image) and ``[j, i]`` (in camera i's). ``width`` x
    ``height`` is camera 0's image (the report's grid for every camera)."""
    entries = []
    for j, seen in enumerate(observations):
        entries.append(Entry((j,), coverage(seen.pixels, width, height, full_count_camera, threshold_camera, rows)))
        for i in range(j):
            in_i, in_j = shared(observations[i], seen)
            entries.append(Entry((i, j), coverage(seen.pixels[in_j], width, height, full_count_pair, threshold_pair,
                                                  rows)))
            entries.append(Entry((j, i), coverage(observations[i].pixels[in_i], width, height, full_count_pair,
                                                  threshold_pair, rows)))
    return entries
