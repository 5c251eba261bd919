"""The report's Spectacular AI SDK checks (``sdk_report``): its extrinsics checks against a
computation written here from the SDK report's definitions (camera centres from ``-R^T t``,
angles from OpenCV's Rodrigues vector), hand-made rigs at each limit, how the verdicts combine,
the command line's JSON and exit codes, and the SDK's coverage of ``--images``. The SDK's own
functions check the same numbers in ``sdk_tests/test_report_checks.py``."""

from __future__ import annotations

import json
import math
import re

import cv2
import numpy as np
import pytest

from addon.calibration import document
from addon.errors import CalibrationError
from addon.review.report import numbers as report, page as report_page
from samples import ROOT, example, model_document, rotation

EXAMPLES = {name: ROOT / "examples" / f"{name}.json" for name in ("calibration", "device", "as-designed")}


def _load(doc) -> document.Calibration:
    return document.parse_calibration(doc) if isinstance(doc, dict) else document.load(doc)


def _angle_degrees(rotation_matrix) -> float:
    vector, _ = cv2.Rodrigues(np.asarray(rotation_matrix, dtype=np.float64))
    return math.degrees(float(np.linalg.norm(vector)))


def sdk_by_hand(now, before, camera_rel=0.05, imu_rel=0.2, degrees=1.0) -> list[tuple]:
    """The SDK report's extrinsics entries, in its order: (cameras, kind, value, threshold)."""
    rotations = [np.asarray(m, float)[:3, :3] for m in now], [np.asarray(m, float)[:3, :3] for m in before]
    centres = ([-r.T @ np.asarray(m, float)[:3, 3] for r, m in zip(rotations[0], now)],
               [-r.T @ np.asarray(m, float)[:3, 3] for r, m in zip(rotations[1], before)])
    out = []
    for i in range(len(now)):
        out.append(([i], "distance", 1000 * np.linalg.norm(centres[0][i] - centres[1][i]),
                    1000 * imu_rel * np.linalg.norm(centres[1][i])))
        out.append(([i], "angle", _angle_degrees(rotations[0][i] @ rotations[1][i].T), degrees))
    for j in range(len(now)):
        for i in range(j):
            # camera j's centre in camera i's frame, and camera j's rotation relative to camera i's
            seen = [r[i] @ (c[j] - c[i]) for r, c in zip(rotations, centres)]
            turn = [r[i] @ r[j].T for r in rotations]
            out.append(([i, j], "distance", 1000 * np.linalg.norm(seen[0] - seen[1]),
                        1000 * camera_rel * np.linalg.norm(seen[1])))
            out.append(([i, j], "angle", _angle_degrees(turn[0] @ turn[1].T), degrees))
    return out


def _compare(checks: dict, expected: list[tuple]) -> None:
    assert [e["cameraInds"] for e in checks["pairs"]] == [cams for cams, *_ in expected]
    for entry, (_cams, kind, value, threshold) in zip(checks["pairs"], expected):
        if kind == "distance":
            assert entry["distance_mm"] == pytest.approx(value, abs=1e-9)
            assert entry["threshold_mm"] == pytest.approx(threshold, abs=1e-9)
            assert entry["passed"] is bool(value < threshold)
        else:  # arccos near 0 degrees is good to about 1e-6 degrees; Rodrigues is not
            assert entry["angle_degrees"] == pytest.approx(value, abs=1e-6)
            assert entry["threshold_degrees"] == threshold and entry["passed"] is bool(value < threshold)
    assert checks["passed"] is all(e["passed"] for e in checks["pairs"])


def _three_cameras() -> dict:
    doc = model_document("kannala-brandt4", 4)
    third = json.loads(json.dumps(doc["cameras"][0]))
    matrix = np.eye(4)
    matrix[:3, :3] = rotation(0.02, 0.3, -0.01)
    matrix[:3, 3] = [0.04, -0.03, 0.01]
    third["imuToCamera"] = (matrix @ np.array(third["imuToCamera"])).tolist()
    doc["cameras"].append(third)
    return doc


def _perturbed(doc: dict, seed: int) -> dict:
    """Each camera turned by up to ~1.5 degrees and moved by up to ~15 mm."""
    rng = np.random.default_rng(seed)
    out = json.loads(json.dumps(doc))
    for camera in out["cameras"]:
        change = np.eye(4)
        change[:3, :3] = cv2.Rodrigues(rng.normal(scale=0.015, size=3))[0]
        change[:3, 3] = rng.normal(scale=0.008, size=3)
        camera["imuToCamera"] = (change @ np.array(camera["imuToCamera"])).tolist()
    return out


PAIRS = ([(a, b) for a in EXAMPLES for b in EXAMPLES if a != b]
         + [("three", "three-perturbed-1"), ("three", "three-perturbed-2"), ("calibration", "calibration-perturbed-3")])


def _doc(name: str):
    if name in EXAMPLES:
        return EXAMPLES[name]
    source, _, seed = name.partition("-perturbed-")
    doc = _three_cameras() if source == "three" else example()
    return _perturbed(doc, int(seed)) if seed else doc


@pytest.mark.parametrize("now, before", PAIRS, ids=[f"{a}-against-{b}" for a, b in PAIRS])
def test_sdk_checks_against_the_reports_definitions(now, before):
    calibration, base = _load(_doc(now)), _load(_doc(before))
    checks = report.sdk_change_checks(calibration, base)
    _compare(checks, sdk_by_hand([c.imu_to_camera_matrix for c in calibration.cameras],
                                 [c.imu_to_camera_matrix for c in base.cameras]))
    # other limits: the same changes against them
    limits = report.SdkThresholds(camera_max_rel_position_change=0.01, imu_max_rel_position_change=0.03,
                                  camera_max_angle_change_degrees=0.5)
    _compare(report.sdk_change_checks(calibration, base, limits),
             sdk_by_hand([c.imu_to_camera_matrix for c in calibration.cameras],
                         [c.imu_to_camera_matrix for c in base.cameras], 0.01, 0.03, 0.5))
    if len(calibration.cameras) == 2:  # baseline and vergence: the rig's, as the SDK gives them
        assert checks["baseline_mm"] == report.rig_numbers(calibration)["baseline_mm"]
        assert checks["base_calibration_vergence_degrees"] == report.rig_numbers(base)["vergence_degrees"]
    else:
        assert "baseline_mm" not in checks


def test_the_manuals_example_against_as_designed_gives_both_conventions():
    """The numbers of issue 20's table: the pair's translation change is T_0->1's for the manual's
    checks, cam1ToCam0's for the SDK's; the camera position limit 5 % or 3 mm against 20 %."""
    numbers = report.compute(_load(EXAMPLES["calibration"]), base=_load(EXAMPLES["as-designed"]))
    pair = numbers["changes"]["pairs"][0]
    sdk = numbers["sdk_report"]["extrinsics"]["pairs"]
    assert round(pair["translation_mm"]["value"], 4) == 1.2510 and round(sdk[4]["distance_mm"], 4) == 1.2818
    assert round(numbers["changes"]["cameras"][0]["translation_mm"]["limits"][0]["limit"], 3) == 3.158
    assert round(sdk[0]["threshold_mm"], 2) == 12.63
    assert sdk[4]["threshold_mm"] == pytest.approx(0.05 * numbers["sdk_report"]["extrinsics"]["base_calibration_baseline_mm"])
    # cam0 turned 1.67 degrees: both fail it
    assert numbers["verdicts"] == {"manual": False, "sdk_report": False, "passed_requires": "manual"}


# --------------------------------------------------------------------------------------------
# hand-made rigs at the limits


BASE_CENTRES = [np.array([0.0, 0.1, 0.0]), np.array([0.12, 0.1, 0.0])]  # 100 mm and 156.2 mm from the IMU, 120 mm apart


def _rig(centres, rotations=(np.eye(3), np.eye(3))) -> dict:
    doc = example()
    for camera, centre, turn in zip(doc["cameras"], centres, rotations):
        matrix = np.eye(4)
        matrix[:3, :3] = turn
        matrix[:3, 3] = -turn @ centre
        camera["imuToCamera"] = matrix.tolist()
    return doc


def _turned(degrees: float) -> np.ndarray:
    return cv2.Rodrigues(np.array([0.0, 1.0, 0.0]) * math.radians(degrees))[0]


def _checks(doc: dict, thresholds=report.Thresholds()) -> dict:
    return report.compute(_load(doc), base=_load(_rig(BASE_CENTRES)), thresholds=thresholds, base_name="base.json")


@pytest.mark.parametrize("move_mm, passed", [(19.999, True), (20.001, False)])
def test_a_camera_may_move_20_percent_of_its_distance_from_the_imu(move_mm, passed):
    """The whole rig moved (the pair unchanged): cam0's 100 mm lever arm gives 20 mm; the
    manual's 5 mm (5 % of 100 mm, over 3 mm) fails either way."""
    shift = np.array([0.0, 0.0, move_mm / 1000.0])
    numbers = _checks(_rig([c + shift for c in BASE_CENTRES]))
    cam0, pair = numbers["sdk_report"]["extrinsics"]["pairs"][0], numbers["sdk_report"]["extrinsics"]["pairs"][4]
    assert cam0["threshold_mm"] == pytest.approx(20.0, abs=1e-12) and cam0["passed"] is passed
    assert pair["distance_mm"] < 1e-9
    assert numbers["sdk_report"]["passed"] is passed
    assert numbers["changes"]["cameras"][0]["translation_mm"]["limits"][0]["limit"] == pytest.approx(5.0)
    assert numbers["verdicts"]["manual"] is False and numbers["passed"] is False


@pytest.mark.parametrize("move_mm, passed", [(5.999, True), (6.001, False)])
def test_a_pair_may_move_5_percent_of_its_baseline(move_mm, passed):
    """cam1 alone moved: 5 % of the 120 mm baseline is 6 mm. The manual checks the pair against
    no number and cam1 against 7.8 mm, so its verdict passes; ``passed`` is the manual's unless
    the SDK report is required."""
    moved = [BASE_CENTRES[0], BASE_CENTRES[1] + np.array([0.0, move_mm / 1000.0, 0.0])]
    numbers = _checks(_rig(moved))
    pair = numbers["sdk_report"]["extrinsics"]["pairs"][4]
    assert pair["cameraInds"] == [0, 1] and pair["threshold_mm"] == pytest.approx(6.0, abs=1e-12)
    assert pair["distance_mm"] == pytest.approx(move_mm, abs=1e-9) and pair["passed"] is passed
    assert numbers["verdicts"]["manual"] is True and numbers["passed"] is True
    assert numbers["sdk_report"]["passed"] is passed
    required = _checks(_rig(moved), report.Thresholds(require_sdk_report=True))
    assert required["passed"] is passed and required["verdicts"]["passed_requires"] == "manual and sdk_report"
    if not passed:
        assert required["sdk_report"]["extrinsics"]["failed"] == [
            f"cam1ToCam0 (camera 1 in camera 0 coordinates) moved {move_mm:.3f} mm, not < 6.000 mm"]
    # a looser limit of the SDK's own option passes it
    loose = report.Thresholds(require_sdk_report=True, sdk=report.SdkThresholds(camera_max_rel_position_change=0.06))
    assert _checks(_rig(moved), loose)["passed"] is True


@pytest.mark.parametrize("degrees, passed", [(0.999, True), (1.001, False)])
def test_a_camera_and_the_pair_may_turn_under_1_degree(degrees, passed):
    """cam0 turned about its own centre: its angle in the IMU frame and the pair's change by the
    same; indoors the manual allows 3 degrees, the SDK report still 1."""
    doc = _rig(BASE_CENTRES, (_turned(degrees), np.eye(3)))
    numbers = _checks(doc, report.Thresholds(indoor=True))
    entries = numbers["sdk_report"]["extrinsics"]["pairs"]
    for entry in (entries[1], entries[5]):
        assert entry["angle_degrees"] == pytest.approx(degrees, abs=1e-9) and entry["passed"] is passed
    assert [e["passed"] for e in entries if e not in (entries[1], entries[5])] == [True] * 4
    assert numbers["verdicts"]["manual"] is True and numbers["sdk_report"]["passed"] is passed
    wider = report.Thresholds(sdk=report.SdkThresholds(camera_max_angle_change_degrees=1.002), require_sdk_report=True)
    assert _checks(doc, wider)["sdk_report"]["passed"] is True


def test_the_angle_is_the_reports_clamped_arccos():
    assert report.sdk_angle_degrees(np.eye(3) * (1 + 1e-15)) == 0.0  # trace past 3: clamped, not NaN
    assert report.sdk_angle_degrees(np.diag([1.0, -1.0, -1.0])) == 180.0
    assert report.sdk_angle_degrees(_turned(37.0)) == pytest.approx(37.0, abs=1e-12)


def test_bad_limits_and_rigs_are_refused_by_name():
    with pytest.raises(CalibrationError, match="^--sdk-imu-max-rel-position-change: must be a positive number"):
        report.SdkThresholds(imu_max_rel_position_change=0.0)
    with pytest.raises(CalibrationError, match="^--sdk-camera-max-angle-change-degrees: must be a positive number"):
        report.SdkThresholds(camera_max_angle_change_degrees=float("nan"))
    with pytest.raises(CalibrationError, match="^--sdk-coverage-threshold-stereo: must be a fraction"):
        report.SdkThresholds(coverage_threshold_stereo=1.5)
    one = dict(example(), cameras=example()["cameras"][:1])
    with pytest.raises(CalibrationError, match="^one.json: cameras: has 2 cameras, the calibration 1"):
        report.sdk_change_checks(_load(example()), _load(one), base_name="one.json")


def test_the_page_shows_both_sets_of_checks():
    moved = [BASE_CENTRES[0], BASE_CENTRES[1] + np.array([0.0, 0.007, 0.0])]
    numbers, page = report_page.make(_load(_rig(moved)), source="rig.json", command="calibration report rig.json",
                                     base=_load(_rig(BASE_CENTRES)), base_name="base.json")
    assert numbers["passed"] is True and numbers["sdk_report"]["passed"] is False
    verdict = re.search(r'<div class="verdict [^"]+" data-key="passed" data-value="true">(.*?)</div>', page).group(1)
    assert verdict.startswith("PASS against base.json; SDK report checks FAIL (shown beside, not the verdict)")
    # amber, not green: the verdict passes, a check beside it did not
    assert '<div class="verdict pass warn" data-key="passed"' in page and ".verdict.pass.warn { background:" in page
    assert "cam1ToCam0 (camera 1 in camera 0 coordinates) moved 7.000 mm, not &lt; 6.000 mm" in verdict
    assert 'id="changes"' in page and 'id="sdk-report"' in page
    entry = numbers["sdk_report"]["extrinsics"]["pairs"][4]
    assert (f'data-key="sdk_report.extrinsics.pairs[4].distance_mm" data-value="{json.dumps(entry["distance_mm"])}">'
            "7.000 mm<") in page
    assert 'data-key="sdk_report.extrinsics.pairs[4].passed" data-value="false">FAIL<' in page
    assert 'data-key="sdk_report.passed" data-value="false"' in page
    assert "SDK report checks FAIL: cam1ToCam0" in report_page.verdict_text(numbers)
    # both pass: green
    numbers, page = report_page.make(_load(_rig(BASE_CENTRES)), source="rig.json", command="calibration report rig.json",
                                     base=_load(_rig(BASE_CENTRES)), base_name="base.json")
    assert numbers["passed"] is True and numbers["sdk_report"]["passed"] is True
    assert '<div class="verdict pass" data-key="passed"' in page
    # no base, no images: no SDK checks either
    numbers, page = report_page.make(_load(example()), source="c.json", command="calibration report c.json")
    assert numbers["sdk_report"]["passed"] is None and 'id="sdk-report"' not in page


# --------------------------------------------------------------------------------------------
# the command line


def _write(path, doc):
    path.write_text(json.dumps(doc))
    return path


def test_command_json_and_exit_codes(extension, tmp_path, capfd):
    from test_cli import _json_run

    handler = extension.blender.cli.cli_handler
    base = _write(tmp_path / "base.json", _rig(BASE_CENTRES))
    pair_moved = _write(tmp_path / "pair.json", _rig([BASE_CENTRES[0], BASE_CENTRES[1] + [0.0, 0.007, 0.0]]))
    rig_moved = _write(tmp_path / "rig.json", _rig([c + [0.0, 0.0, 0.01] for c in BASE_CENTRES]))
    page = tmp_path / "report.html"
    common = ("--base", base, "-o", page, "--picture-size", "64x40")
    # the manual passes, the SDK report fails: exit 0, both verdicts in the JSON
    code, out, _ = _json_run(handler, capfd, "report", pair_moved, *common)
    numbers = out["files"][0]["report"]
    assert code == 0 and out["passed"] is True and numbers["passed"] is True
    assert numbers["verdicts"] == {"manual": True, "sdk_report": False, "passed_requires": "manual"}
    assert numbers["changes"]["passed"] is True and numbers["sdk_report"]["extrinsics"]["passed"] is False
    assert numbers["sdk_report"]["thresholds"]["camera_max_rel_position_change"] == 0.05
    # the SDK report required: exit 1, the pair's second camera named
    code, out, _ = _json_run(handler, capfd, "report", pair_moved, *common, "--require-sdk-report")
    assert code == 1 and out["passed"] is False
    assert out["files"][0]["error"]["path"] == "cameras[1].imuToCamera"
    assert "SDK report checks FAIL: cam1ToCam0" in out["files"][0]["error"]["message"]
    # ... unless its own option allows the move
    code, out, _ = _json_run(handler, capfd, "report", pair_moved, *common, "--require-sdk-report",
                             "--sdk-camera-max-rel-position-change", "0.06")
    assert code == 0 and out["files"][0]["report"]["sdk_report"]["thresholds"]["camera_max_rel_position_change"] == 0.06
    # the manual fails (10 mm against 5), the SDK passes (against 20): exit 1 either way
    code, out, _ = _json_run(handler, capfd, "report", rig_moved, *common)
    numbers = out["files"][0]["report"]
    assert code == 1 and numbers["verdicts"] == {"manual": False, "sdk_report": True, "passed_requires": "manual"}
    assert out["files"][0]["error"]["path"] == "cameras[0].imuToCamera"
    # usage errors: exit 2, one JSON document
    for bad in (("--sdk-camera-max-angle-change-degrees", "0"), ("--sdk-coverage-threshold-stereo", "1.2"),
                ("--sdk-imu-max-rel-position-change", "a lot"), ("--max-rotation-deg", "-1"),
                ("--max-translation-mm", "nan"), ("--max-pair-translation-mm", "0")):
        code, out, _ = _json_run(handler, capfd, "report", pair_moved, *common, *bad)
        assert code == 2 and out["passed"] is False and bad[0] in out["usage_error"]


def test_the_commands_defaults_are_the_sdks(extension):
    options = extension.addon.cli.SDK_REPORT_OPTIONS  # the help's defaults, written there to keep imports light
    assert {name: default for name, (default, _what) in options.items()} == report.SdkThresholds().to_json()


def test_the_sidebar_operator_takes_the_sdk_limits(bpy_scene, tmp_path):
    """The operator's SDK limits reach the page as typed (Blender keeps float32: 0.05 would read
    0.0500000007), and requiring the SDK report makes its verdict the page's."""
    from blender_helpers import import_file
    from samples import EXAMPLE

    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    bpy.context.view_layer.objects.active = bpy.data.objects["cam0"]
    output = tmp_path / "rig-report.html"
    base = ROOT / "examples" / "as-designed.json"
    assert bpy.ops.calibration.write_report(filepath=str(output), base=str(base), sdk_camera_max_angle_change_degrees=1.7,
                                            sdk_camera_max_rel_position_change=0.05, indoor=True,
                                            require_sdk_report=True) == {"FINISHED"}
    page = output.read_text()
    shown = dict(re.findall(r'data-key="(sdk_report[^"]*)" data-value="([^"]*)"', page))
    core = report.compute(_load(EXAMPLE), base=_load(base), thresholds=report.Thresholds(
        indoor=True, sdk=report.SdkThresholds(camera_max_angle_change_degrees=1.7)))
    assert json.loads(shown["sdk_report.extrinsics.pairs[1].threshold_degrees"]) == 1.7
    assert json.loads(shown["sdk_report.extrinsics.pairs[4].threshold_mm"]) == \
        core["sdk_report"]["extrinsics"]["pairs"][4]["threshold_mm"]
    # cam0's 1.67 degrees pass indoors and under 1.7: both verdicts pass
    assert shown["sdk_report.passed"] == "true" and 'data-key="passed" data-value="true"' in page
    assert bpy.ops.calibration.write_report(filepath=str(output), base=str(base), indoor=True,
                                            require_sdk_report=True) == {"FINISHED"}
    assert 'data-key="passed" data-value="false"' in output.read_text()  # the SDK's 1 degree: required, failed
