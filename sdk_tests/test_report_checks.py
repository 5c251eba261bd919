"""The report's SDK checks (``addon/review/report/numbers.py``: ``sdk_change_checks``, the
coverage of ``--images``) against the Spectacular AI SDK's own report functions
(``spectacularAI.cli.calibrate.report``: ``computeExtrinsicsChecks``, ``computeCamera``), run
here on the same calibrations and corner observations, the numbers to 1e-9.

Runs in the SDK's venv (``make test-sdk``, or ``.venv-sdk/bin/python -m pytest sdk_tests/test_report_checks.py``);
needs no recording. The SDK's arguments are made as ``sai-cli calibrate`` makes them: its
report's ``define_args``, then ``addDefaultsForAdvanced`` for the options it leaves out; the
report data as ``sai-cli calibrate`` gives it (``base_calibration``, ``data``: one entry per
camera and frame).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the bpy-free core

from addon.calibration import document  # noqa: E402
from addon.review.report import numbers as report  # noqa: E402
from addon.synthetic import coverage  # noqa: E402

from spectacularAI.cli.calibrate import report as sdk_report  # noqa: E402  (the SDK's venv runs this file)

EXAMPLES = ROOT / "examples"


def sdk_args(**limits) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    sdk_report.define_args(parser)
    args = parser.parse_args([])
    for name, value in limits.items():  # as --camera_max_rel_position_change X ... would set them
        setattr(args, name, value)
    sdk_report.addDefaultsForAdvanced(args)
    return args


def _rotation(vector) -> np.ndarray:
    vector = np.asarray(vector, float)
    angle = np.linalg.norm(vector)
    if angle == 0:
        return np.eye(3)
    k = vector / angle
    skew = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew


def _perturbed(doc: dict, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    out = json.loads(json.dumps(doc))
    for camera in out["cameras"]:
        change = np.eye(4)
        change[:3, :3] = _rotation(rng.normal(scale=0.015, size=3))
        change[:3, 3] = rng.normal(scale=0.008, size=3)
        camera["imuToCamera"] = (change @ np.array(camera["imuToCamera"])).tolist()
    return out


def _three_cameras() -> dict:
    doc = json.loads((EXAMPLES / "calibration.json").read_text())
    third = json.loads(json.dumps(doc["cameras"][0]))
    matrix = np.eye(4)
    matrix[:3, :3] = _rotation([0.02, 0.3, -0.01])
    matrix[:3, 3] = [0.04, -0.03, 0.01]
    third["imuToCamera"] = (matrix @ np.array(third["imuToCamera"])).tolist()
    doc["cameras"].append(third)
    return doc


def _document(name: str) -> dict:
    if (EXAMPLES / f"{name}.json").is_file():
        return json.loads((EXAMPLES / f"{name}.json").read_text())
    source, _, seed = name.partition("~")
    doc = _three_cameras() if source == "three" else json.loads((EXAMPLES / f"{source}.json").read_text())
    return _perturbed(doc, int(seed)) if seed else doc


FILES = ("calibration", "device", "as-designed")
PAIRS = ([(a, b) for a in FILES for b in FILES if a != b]
         + [("three", "three~1"), ("three~2", "three"), ("calibration", "calibration~3"), ("device~4", "as-designed")])
LIMITS = [{}, {"camera_max_rel_position_change": 0.004, "imu_max_rel_position_change": 0.03,
               "camera_max_angle_change_degrees": 0.9}]


@pytest.mark.parametrize("limits", LIMITS, ids=["defaults", "tight"])
@pytest.mark.parametrize("now, before", PAIRS, ids=[f"{a}-against-{b}" for a, b in PAIRS])
def test_extrinsics_checks_are_the_sdk_reports(now, before, limits):
    calibration, base = _document(now), _document(before)
    output = {"passed": True}
    sdk_report.computeExtrinsicsChecks(sdk_args(**limits), {"base_calibration": base}, calibration, output)
    ours = report.sdk_change_checks(document.parse_calibration(calibration), document.parse_calibration(base),
                                    report.SdkThresholds(**limits))
    theirs = output["extrinsics"]["pairs"]
    assert [e["cameraInds"] for e in ours["pairs"]] == [e["cameraInds"] for e in theirs]
    for mine, sdk in zip(ours["pairs"], theirs):
        assert set(sdk) <= set(mine)
        for key in sdk:
            if key in ("cameraInds", "passed"):
                assert mine[key] == sdk[key], (key, mine, sdk)
            else:
                assert abs(mine[key] - float(sdk[key])) <= 1e-9, (key, mine[key], sdk[key])
    assert ours["passed"] is bool(output["extrinsics"]["passed"]) is bool(output["passed"])
    for key in ("baseline_mm", "vergence_degrees", "base_calibration_baseline_mm", "base_calibration_vergence_degrees"):
        assert (key in ours) is (key in output)
        if key in output:
            assert abs(ours[key] - float(output[key])) <= 1e-9, (key, ours[key], output[key])


def test_the_cases_pass_and_fail_both():
    """The cases above compare verdicts of both kinds, not all passes."""
    verdicts = set()
    for limits in LIMITS:
        for now, before in PAIRS:
            output = {"passed": True}
            sdk_report.computeExtrinsicsChecks(sdk_args(**limits), {"base_calibration": _document(before)},
                                               _document(now), output)
            verdicts.add(tuple(bool(e["passed"]) for e in output["extrinsics"]["pairs"]))
    assert any(all(v) for v in verdicts) and any(not all(v) for v in verdicts) and len(verdicts) >= 3


def _observations(rng, width, height, frames, cameras):
    """Corner observations as a detector gives them: per camera and frame, some corners of a
    36-tag grid (ids 4 * tag + corner), at pixels spread over (and a little past) the image."""
    out = []
    for _camera in range(cameras):
        frame_list, corner_list, pixel_list = [], [], []
        for frame in range(frames):
            ids = np.flatnonzero(rng.random(144) < rng.uniform(0.2, 0.95))
            centre = rng.uniform([0, 0], [width, height])
            pixels = centre + rng.normal(scale=[width / 4, height / 4], size=(len(ids), 2))
            frame_list += [frame] * len(ids)
            corner_list += ids.tolist()
            pixel_list.append(pixels)
        out.append(coverage.Observations.of(frame_list, corner_list, np.concatenate(pixel_list)))
    return out


def _sdk_data(observations) -> list[dict]:
    data = []
    for camera, seen in enumerate(observations):
        for frame in np.unique(seen.frames):
            keep = seen.frames == frame
            data.append({"camera_ind": camera, "frame_ind": int(frame), "corner_ids": seen.corners[keep].tolist(),
                         "detected_px": seen.pixels[keep, 0].tolist(), "detected_py": seen.pixels[keep, 1].tolist(),
                         "error_cam": [0.1] * int(keep.sum())})
    return data


@pytest.mark.parametrize("seed, cameras, frames, size", [(0, 2, 40, (1280, 800)), (1, 2, 90, (640, 480)),
                                                         (2, 3, 60, (752, 480)), (3, 1, 120, (1280, 800))])
def test_coverage_is_the_sdk_reports(seed, cameras, frames, size):
    """The report's coverage (its names, camera order and pair direction around
    ``addon/synthetic/coverage.py``) against ``computeCamera`` of the same observations."""
    rng = np.random.default_rng(seed)
    width, height = size
    doc = json.loads((EXAMPLES / "calibration.json").read_text())
    doc["cameras"] = [dict(doc["cameras"][i % 2], imageWidth=width, imageHeight=height,
                           principalPointX=width / 2 - 0.5, principalPointY=height / 2 - 0.5) for i in range(cameras)]
    observations = _observations(rng, width, height, frames, cameras)
    calibration = document.parse_calibration(doc)
    figures = [e["bucketsCoverage"] for e in report.coverage(calibration, dict(enumerate(observations))).values()]
    # thresholds on the figures themselves: camera 0's passes at its own (>=), the first pair's fails a hair above
    mono, stereo = figures[0], (figures[2] + 1e-9 if cameras > 1 else 0.7)
    limits = report.SdkThresholds(coverage_threshold_monocular=mono, coverage_threshold_stereo=stereo)
    ours = report.coverage(calibration, dict(enumerate(observations)), limits)
    data = _sdk_data(observations)
    detected = {(f["camera_ind"], f["frame_ind"], c): {"xy": [f["detected_px"][i], f["detected_py"][i]],
                                                       "error_cam": f["error_cam"][i]}
                for f in data for i, c in enumerate(f["corner_ids"])}
    args = sdk_args(coverage_threshold_monocular=repr(mono), coverage_threshold_stereo=repr(stereo))
    output = {"passed": True}
    import matplotlib

    matplotlib.use("Agg")
    for camera in range(cameras):
        sdk_report.computeCamera(args, data, detected, width, height, camera, output)
    theirs = output["coverage"]
    assert [e["cameraInds"] for e in ours.values()] == [e["cameraInds"] for e in theirs]
    for mine, sdk in zip(ours.values(), theirs):
        assert abs(mine["bucketsCoverage"] - float(sdk["bucketsCoverage"])) <= 1e-12
        assert mine["threshold"] == sdk["threshold"] and mine["passed"] is sdk["passed"]
    assert theirs[0]["passed"] and (cameras == 1 or not theirs[2]["passed"])
