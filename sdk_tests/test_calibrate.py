"""``sai-cli calibrate`` of each synthetic recording against the rig it was rendered from: its
report passes, and the intrinsics, lens, extrinsics and time shift it finds are the truth's."""

from __future__ import annotations

import numpy as np
import pytest

import oracle


def test_the_report_passes_coverage(calibration):
    entries = calibration.report["coverage"]
    runs = len(calibration.attempts)
    print(f"\n{calibration.folder.name}: sai-cli calibrate {calibration.seconds:.0f} s"
          + (f" ({runs} runs: the IMU phase diverged in {runs - 1})" if runs > 1 else "") + "; coverage "
          + ", ".join(f"{e['cameraInds']} {e['bucketsCoverage']:.3f}/{e['threshold']:g}" for e in entries))
    failed = [e for e in entries if not e["passed"]]
    if failed:  # the entries hold the report's figures as base64 PNGs: say the numbers only
        pytest.fail("coverage under the SDK's threshold: " + ", ".join(
            f"cameras {e['cameraInds']} {e['bucketsCoverage']:.3f} < {e['threshold']:g}" for e in failed))


def test_the_report_passes_reprojection(calibration):
    entries = calibration.report["reprojection"]
    def text(e):
        imu = "-" if e["errorCamImu"] is None else f"{e['errorCamImu']:.3f}"
        return f"cameras {e['cameraInds']} {e['errorCam']:.3f}/{e['thresholdCam']:g} px, with IMU {imu}/{e['thresholdCamImu']:g} px"
    print(f"\n{calibration.folder.name}: reprojection " + "; ".join(text(e) for e in entries))
    failed = [e for e in entries if not e["passed"]]
    if failed:
        pytest.fail("reprojection over the SDK's threshold: " + "; ".join(text(e) for e in failed))


def test_the_model_is_the_one_asked_for(calibration, recording):
    models = [c["model"] for c in calibration.output["cameras"]]
    truth = [c["model"] for c in oracle.truth_calibration(calibration.folder)["cameras"]]
    assert models == [recording.json_model] * len(truth) == truth, (
        f"--cam_model {recording.cam_model} wrote {models}; the truth is {truth}")


def _pairs(calibration):
    truth = oracle.truth_calibration(calibration.folder)["cameras"]
    found = calibration.output["cameras"]
    assert len(found) == len(truth), f"{len(found)} cameras calibrated, the rig has {len(truth)}"
    return list(enumerate(zip(truth, found)))


def test_focal_lengths_within_0_2_percent(calibration):
    worst = []
    for i, (truth, found) in _pairs(calibration):
        for key in ("focalLengthX", "focalLengthY"):
            worst.append((abs(found[key] / truth[key] - 1.0) * 100, f"cameras[{i}].{key} {found[key]:.3f} (truth {truth[key]:.3f})"))
    print(f"\n{calibration.folder.name}: focal lengths " + ", ".join(f"{w[1]} {w[0]:.3f} %" for w in worst))
    bad = [w for w in worst if w[0] >= 0.2]
    assert not bad, "focal length off by 0.2 % or more: " + ", ".join(f"{w[1]}: {w[0]:.3f} %" for w in bad)


def test_principal_points_within_1_px(calibration):
    errors = []
    for i, (truth, found) in _pairs(calibration):
        d = float(np.hypot(found["principalPointX"] - truth["principalPointX"], found["principalPointY"] - truth["principalPointY"]))
        errors.append((d, i, (found["principalPointX"], found["principalPointY"]), (truth["principalPointX"], truth["principalPointY"])))
    print(f"\n{calibration.folder.name}: principal points " + ", ".join(f"cameras[{i}] {d:.3f} px" for d, i, _, _ in errors))
    bad = [e for e in errors if e[0] >= 1.0]
    assert not bad, "principal point 1 px or more from the truth: " + ", ".join(
        f"cameras[{i}] ({f[0]:.2f}, {f[1]:.2f}) against ({t[0]:.2f}, {t[1]:.2f}): {d:.2f} px" for d, i, f, t in bad)


def test_the_lens_within_1_px_everywhere_in_the_image(calibration):
    errors = [(i, *oracle.lens_error_px(truth, found)) for i, (truth, found) in _pairs(calibration)]
    print(f"\n{calibration.folder.name}: lens, largest error over the image "
          + ", ".join(f"cameras[{i}] {e:.3f} px at ({at[0]:g}, {at[1]:g}), {within:.1%} of it within 1 px"
                    for i, e, at, within in errors))
    bad = [e for e in errors if not e[1] < 1.0]
    assert not bad, "the calibrated lens is 1 px or more from the truth's: " + ", ".join(
        f"cameras[{i}] {e:.2f} px at pixel ({at[0]:g}, {at[1]:g})" for i, e, at, _ in bad)


def test_stereo_extrinsics_within_0_05_degrees_and_0_5_mm(calibration):
    truth = oracle.cam0_to_cam1(oracle.truth_calibration(calibration.folder))
    found = oracle.cam0_to_cam1(calibration.output)
    angle = oracle.rotation_degrees(found, truth)
    shift_mm = float(np.linalg.norm(found[:3, 3] - truth[:3, 3]) * 1e3)
    print(f"\n{calibration.folder.name}: T_0->1 {angle:.4f} degrees, {shift_mm:.3f} mm from the truth "
          f"(baseline {np.linalg.norm(found[:3, 3]) * 1e3:.2f} mm, truth {np.linalg.norm(truth[:3, 3]) * 1e3:.2f} mm)")
    assert angle < 0.05, f"T_0->1 is {angle:.4f} degrees from the truth (limit 0.05)"
    assert shift_mm < 0.5, f"T_0->1's translation is {shift_mm:.3f} mm from the truth (limit 0.5 mm)"


def test_imu_to_camera_within_0_1_degrees(calibration):
    found = []
    for i, (truth, calibrated) in _pairs(calibration):
        t, c = np.asarray(truth["imuToCamera"]), np.asarray(calibrated["imuToCamera"])
        found.append((i, oracle.rotation_degrees(c, t), float(np.linalg.norm(c[:3, 3] - t[:3, 3]) * 1e3)))
    print(f"\n{calibration.folder.name}: imuToCamera " + ", ".join(f"cameras[{i}] {a:.4f} degrees ({d:.2f} mm)" for i, a, d in found))
    bad = [f for f in found if f[1] >= 0.1]
    assert not bad, "imuToCamera rotated 0.1 degrees or more from the truth: " + ", ".join(f"cameras[{i}] {a:.4f} degrees" for i, a, _ in bad)


def test_the_time_shift_within_1_ms(calibration):
    offset = oracle.recording_options(calibration.folder)["timeOffset"]
    shifts = [c.get("imuToCameraShiftSeconds") for c in calibration.output["cameras"]]
    print(f"\n{calibration.folder.name}: imuToCameraShiftSeconds {shifts} (recorded --time-offset {offset:g} s)")
    assert all(s is not None for s in shifts), "sai-cli --opt_cam_time_offset wrote no imuToCameraShiftSeconds"
    bad = [s for s in shifts if abs(s - offset) >= 1e-3]
    assert not bad, f"imuToCameraShiftSeconds {bad} is 1 ms or more from the recording's time offset {offset:g} s"
