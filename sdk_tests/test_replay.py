"""The SDK's VIO (``spectacularAI.Replay``) over each synthetic recording, against its
trajectory.csv: it tracks from start-up to the end, within 10 mm and 1 % of scale."""

from __future__ import annotations

import numpy as np

from oracle import rigid_alignment

START_UP = 2.0  # s after the first frame, by which the VIO must be tracking


def test_an_output_for_every_frame_after_start_up(replay):
    assert len(replay.times), f"{replay.folder.name}: the VIO gave no output for {len(replay.frame_times)} frames"
    # Start-up ends at the first output. The last frame is left out: the SDK's Replay may end
    # before it flushes it (1.54.0: one recording's last frame had an output in one run, none in the next).
    after = replay.frame_times[(replay.frame_times >= replay.times[0]) & (replay.frame_times < replay.frame_times[-1])]
    matched = np.abs(after[:, None] - replay.times[None, :]).min(axis=1) < 5e-4
    last = bool(np.abs(replay.times - replay.frame_times[-1]).min() < 5e-4)
    print(f"\n{replay.folder.name}: {len(replay.times)} outputs for {len(replay.frame_times)} frames "
          f"(first at {replay.times[0]:.3f} s; the last frame's {'given' if last else 'not given'}), "
          f"replay {replay.seconds:.1f} s")
    missing = after[~matched]
    assert not len(missing), f"{len(missing)} of {len(after)} frames after start-up have no output, first at {missing[0]:.3f} s"


def test_tracking_after_start_up(replay):
    late = replay.times >= replay.frame_times[0] + START_UP
    statuses = np.array(replay.statuses)[late]
    not_tracking = replay.times[late][statuses != "TRACKING"]
    counts = {s: int((statuses == s).sum()) for s in sorted(set(statuses))}
    print(f"\n{replay.folder.name}: after {START_UP:g} s {counts}")
    assert late.any(), "no output after start-up"
    assert not len(not_tracking), (f"{len(not_tracking)} of {late.sum()} outputs after {START_UP:g} s are not TRACKING "
                                   f"(first at {not_tracking[0]:.3f} s): {counts}")


def _tracked(replay):
    tracking = np.array(replay.statuses) == "TRACKING"
    assert tracking.sum() >= 10, f"only {tracking.sum()} outputs are TRACKING: nothing to compare"
    return replay.positions[tracking], replay.truth_at(replay.times[tracking])


def test_position_within_10_mm_after_a_rigid_alignment(replay):
    estimate, truth = _tracked(replay)
    aligned, _ = rigid_alignment(estimate, truth)
    errors = np.linalg.norm(aligned - truth, axis=1)
    rmse_mm = float(np.sqrt((errors ** 2).mean()) * 1e3)
    path_m = float(np.linalg.norm(np.diff(truth, axis=0), axis=1).sum())
    print(f"\n{replay.folder.name}: position RMSE {rmse_mm:.2f} mm (max {errors.max() * 1e3:.2f} mm) "
          f"over {len(truth)} TRACKING outputs, {path_m:.2f} m of path")
    assert rmse_mm < 10.0, f"the VIO's position RMSE is {rmse_mm:.2f} mm after a rigid alignment (limit 10 mm)"


def test_scale_within_1_percent(replay):
    estimate, truth = _tracked(replay)
    _, scale = rigid_alignment(estimate, truth, with_scale=True)
    print(f"\n{replay.folder.name}: scale {scale:.4f}")
    assert abs(scale - 1.0) < 0.01, f"the VIO's scale is {scale:.4f} (limit 1 +- 0.01)"
