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


# --------------------------------------------------------------------------------------------
# coverage by design: the planner's trajectories, from the truth (no rendering)

import json  # noqa: E402

from samples import EXAMPLE  # noqa: E402

from addon.calibration import document  # noqa: E402
from addon.calibration.formats import kalibr_target  # noqa: E402
from addon.synthetic import recording, trajectory  # noqa: E402

KALIBR_APRILGRID = "target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\n"


def _brown_conrady_stereo() -> dict:
    """A EuRoC-like pair: 752 x 480, strong barrel distortion, 11 cm apart."""
    imu_to_cam0 = np.array([[0.0, -1.0, 0.0, 0.02], [0.0, 0.0, -1.0, -0.01], [1.0, 0.0, 0.0, 0.03], [0, 0, 0, 1.0]])
    cam0_to_cam1 = np.eye(4)
    cam0_to_cam1[:3, 3] = [-0.11, 0.0005, 0.001]

    def camera(fx, fy, cx, cy, k, imu_to_camera):
        return {"imageWidth": 752, "imageHeight": 480, "focalLengthX": fx, "focalLengthY": fy, "principalPointX": cx,
                "principalPointY": cy, "model": "brown-conrady", "distortionCoefficients": k,
                "imuToCamera": imu_to_camera.tolist()}

    return {"cameras": [camera(458.7, 457.3, 367.2, 248.4, [-0.28, 0.074, 2e-4, 2e-5, 0, 0, 0, 0], imu_to_cam0),
                        camera(457.6, 456.1, 379.9, 255.2, [-0.284, 0.074, -1e-4, -4e-5, 0, 0, 0, 0],
                               cam0_to_cam1 @ imu_to_cam0)]}


def _plan(calibration: dict, length=15.0, fps=10.0, seed=0, target=KALIBR_APRILGRID):
    return recording.make_plan(document.parse_calibration(calibration), kalibr_target.read_kalibr_target(target),
                               trajectory.check_timing(length, fps, 500.0), seed)


@pytest.mark.parametrize("rig", ["manual", "brown-conrady"])
def test_fifteen_seconds_cover_every_image_and_the_pair_as_the_sdk_report_asks(rig):
    calibration = json.loads(EXAMPLE.read_text()) if rig == "manual" else _brown_conrady_stereo()
    plan = _plan(calibration)
    info = recording.coverage_info(plan)
    figures = {tuple(f["cameraInds"]): f for f in info["figures"]}
    assert list(figures) == [(0,), (1,), (0, 1), (1, 0)]
    print(rig, {k: round(f["bucketsCoverage"], 3) for k, f in figures.items()})
    for cameras, figure in figures.items():
        assert figure["threshold"] == (0.8 if len(cameras) == 1 else 0.7)
        assert figure["bucketsCoverage"] >= figure["threshold"] and figure["passed"]
    assert info["passed"]
    # the truth behind it: corners in every image region, the target near and far, tilted
    views = trajectory.corner_views(plan.trajectory, calibration, plan.layout, plan.timing.frame_times())
    for camera, view in zip(calibration["cameras"], views):
        pixels = view.pixels[view.found]
        width, height = camera["imageWidth"], camera["imageHeight"]
        assert pixels[:, 0].min() < 0.03 * width and pixels[:, 0].max() > 0.97 * width
        assert pixels[:, 1].min() < 0.03 * height and pixels[:, 1].max() > 0.97 * height
        assert view.found.any(-1).mean() >= 0.95  # a target in (nearly) every frame
    ranges = plan.trajectory.ranges(plan.timing.frame_times())
    assert ranges.min() < 0.65 and ranges.max() > 1.3
    motion = plan.trajectory.motion(plan.timing.frame_times())
    normal = plan.trajectory.target_to_world[:3, 2]
    to_target = plan.trajectory.centre - motion.position
    tilt = np.degrees(np.arccos(-(to_target @ normal) / np.linalg.norm(to_target, axis=1)))
    assert tilt.max() > 40.0


def test_the_motion_is_hand_held_and_its_derivatives_exact():
    plan = _plan(_brown_conrady_stereo())
    path = plan.trajectory
    t = np.linspace(0.0, 15.0, 3001)
    h = 1e-4
    now, ahead, behind = path.motion(t), path.motion(t + h), path.motion(t - h)
    assert np.abs((ahead.position - behind.position) / (2 * h) - now.velocity).max() < 1e-6
    assert np.abs((ahead.position - 2 * now.position + behind.position) / h**2 - now.acceleration).max() < 1e-5
    skew = np.einsum("nij,nkj->nik", (ahead.rotation - behind.rotation) / (2 * h), now.rotation)
    omega = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=1)
    assert np.abs(omega - now.angular_velocity).max() < 1e-6
    alpha = (path.motion(t + h).angular_velocity - path.motion(t - h).angular_velocity) / (2 * h)
    rate = np.linalg.norm(now.angular_velocity, axis=1)
    assert rate.max() <= 1.001 * trajectory.MAX_RATE and rate.max() > 0.8  # (the limit is sampled at 100 Hz)
    assert np.linalg.norm(alpha, axis=1).max() < 5.0  # rad/s^2
    assert np.linalg.norm(now.acceleration, axis=1).max() < 4.0  # m/s^2


def test_the_seed_decides_the_trajectory():
    calibration = json.loads(EXAMPLE.read_text())
    t = np.linspace(0.0, 15.0, 301)
    first, again, other = (_plan(calibration, seed=s).trajectory.motion(t).imu_to_world for s in (4, 4, 5))
    assert np.array_equal(first, again)
    assert np.abs(first - other).max() > 0.05


def test_a_checkerboard_stays_whole_and_short_recordings_still_reach_the_edges():
    board = "target_type: 'checkerboard'\ntargetCols: 9\ntargetRows: 6\ncolSpacingMeters: 0.03\nrowSpacingMeters: 0.03\n"
    plan = _plan(_brown_conrady_stereo(), length=8.0, seed=2, target=board)
    views = trajectory.corner_views(plan.trajectory, plan.calibration.to_json(), plan.layout, plan.timing.frame_times())
    for view in views:
        assert (view.found.all(-1) | ~view.found.any(-1)).all()  # the whole board or nothing
        assert view.inside.all()  # the planner kept it whole in every image
        assert view.found.all(-1).mean() >= 0.75  # (far and tilted, squares get below 12 px)
        pixels = view.pixels[view.found]
        assert np.ptp(pixels[:, 0]) > 0.7 * 752 and np.ptp(pixels[:, 1]) > 0.6 * 480  # far out, in 8 s
    figures = recording.coverage_info(plan)["figures"]
    assert all(0.0 < f["bucketsCoverage"] < 1.0 for f in figures)
