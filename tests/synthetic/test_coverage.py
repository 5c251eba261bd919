"""The SDK calibration report's coverage measure (``addon/synthetic/coverage.py``) on inputs made
by hand, where every bucket's count is known."""

from __future__ import annotations

import numpy as np
import pytest

from addon.synthetic import coverage
from addon.errors import CalibrationError


def _bucket_centres(width, height, rows, columns):
    x = (np.arange(columns) + 0.5) * width / columns
    y = (np.arange(rows) + 0.5) * height / rows
    xx, yy = np.meshgrid(x, y)
    return np.column_stack([xx.ravel(), yy.ravel()])


def test_grid_is_ten_rows_and_the_aspect_in_columns():
    assert coverage.grid_shape(1280, 800) == (10, 16)
    assert coverage.grid_shape(640, 480) == (10, 13)  # 13.33 -> 13
    assert coverage.grid_shape(752, 480) == (10, 16)  # 15.67 -> 16
    assert coverage.grid_shape(1000, 1000, rows=7) == (7, 7)
    assert coverage.grid_shape(1250, 1000, rows=2) == (2, 2)  # 2.5: Python's round, halves to even
    with pytest.raises(CalibrationError, match="^rows: "):
        coverage.grid_shape(640, 480, rows=0)


def test_a_bucket_is_full_at_its_count_and_the_figure_is_the_fraction_of_full_buckets():
    width, height = 1280, 800
    centres = _bucket_centres(width, height, 10, 16)
    # 30 in each of the first 128 buckets (row by row), 29 in the others: exactly 0.8
    pixels = np.concatenate([np.repeat(centres[:128], 30, axis=0), np.repeat(centres[128:], 29, axis=0)])
    got = coverage.coverage(pixels, width, height)
    assert got.counts.shape == (10, 16) and got.counts[:8].min() == 30 and got.counts[8:].max() == 29
    assert got.fraction == 0.8 and got.passed
    assert got.fill[9, 0] == 29 / 30 and got.fill[0, 0] == 1.0
    less = coverage.coverage(pixels[1:], width, height)  # one short in bucket 0
    assert less.fraction == 127 / 160 and not less.passed
    pair = coverage.coverage(np.repeat(centres[:112], 20, axis=0), width, height, coverage.FULL_COUNT_PAIR,
                             coverage.THRESHOLD_PAIR)
    assert pair.fraction == 0.7 and pair.passed
    assert pair.to_json()["fullBuckets"] == 112 and pair.to_json()["buckets"] == 160


def test_bucket_edges_and_pixels_outside_the_image():
    width, height = 160, 100  # 16 x 10 buckets of 10 x 10 px
    pixels = [[0.0, 0.0], [9.999, 9.999], [10.0, 0.0], [-3.0, -0.2], [159.9, 99.9], [160.0, 100.0], [500.0, 40.0]]
    counts = coverage.bucket_counts(pixels, width, height)
    assert counts[0, 0] == 3  # two inside, one left of and above the image, clamped in
    assert counts[0, 1] == 1  # x = 10 starts the second column
    assert counts[9, 15] == 2  # the last pixel and the far corner of the image
    assert counts[4, 15] == 1 and counts.sum() == len(pixels)


def test_pairs_count_the_corners_both_saw_in_the_same_frame_in_each_image():
    width, height = 160, 100
    a = coverage.Observations.of([0, 0, 1, 2], [5, 6, 5, 7], [[5, 5], [15, 5], [25, 5], [35, 5]])
    b = coverage.Observations.of([0, 1, 1, 3], [5, 5, 6, 7], [[5, 95], [15, 95], [25, 95], [35, 95]])
    first, second = coverage.shared(a, b)
    assert first.tolist() == [0, 2] and second.tolist() == [0, 1]  # (0, 5) and (1, 5)
    entries = coverage.report_coverage([a, b], width, height, full_count_pair=1, threshold_pair=0.0)
    assert [e.cameras for e in entries] == [(0,), (1,), (0, 1), (1, 0)]
    in_b, in_a = entries[2].coverage.counts, entries[3].coverage.counts
    assert in_b[9, 0] == 1 and in_b[9, 1] == 1 and in_b.sum() == 2  # where camera 1 saw them
    assert in_a[0, 0] == 1 and in_a[0, 2] == 1 and in_a.sum() == 2  # where camera 0 saw them
    assert entries[2].to_json()["cameraInds"] == [0, 1] and entries[2].coverage.fraction == 2 / 160
    three = coverage.report_coverage([a, b, b], width, height)
    assert [e.cameras for e in three] == [(0,), (1,), (0, 1), (1, 0), (2,), (0, 2), (2, 0), (1, 2), (2, 1)]
    assert three[7].coverage.counts.sum() == 4  # camera 2 saw everything camera 1 did


def test_bad_observations_are_refused_by_name():
    with pytest.raises(CalibrationError, match=r"^cam0\.pixels: must be finite"):
        coverage.Observations.of([0], [1], [[np.nan, 2.0]], "cam0")
    with pytest.raises(CalibrationError, match=r"^cam1: 2 frames, 1 corners"):
        coverage.Observations.of([0, 1], [1], [[1.0, 2.0]], "cam1")
