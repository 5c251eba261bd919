"""The report end to end: ``bin/calibration report`` and the sidebar's ``calibration.write_report``
write one self-contained page, which headless Chromium (Debian's package) loads with no console
error and no request beyond the file, every image decoding, a screenshot that is not blank, and
the numbers the core computes."""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

import browser
from addon.calibration import document
from addon.review.report import numbers as report, rig_picture
from blender_helpers import data_snapshot, import_file
from samples import EXAMPLE, example
from test_cli import LAUNCHER, _json_run, run_launcher
from test_report import _target_frame, rotated_rig
from test_rig_picture import _colour_masks, rig_png

ROOT = Path(__file__).resolve().parents[2]


def _write(path: Path, doc: dict) -> Path:
    path.write_text(json.dumps(doc, indent=1))
    return path


def _displayed(value, digits: int) -> str:
    return f"{value:.{digits}f}"


def _check_page(page: browser.Page, numbers: dict, figures: int) -> None:
    """What every report page must do in the browser."""
    assert page.errors == [], page.errors
    assert page.console == [], page.console
    assert [u for u in page.requests if not u.startswith(("file:", "data:image/png;base64"))] == []
    assert len(page.images) == figures
    for image in page.images:  # each figure decoded, at its full size
        assert image["complete"] and image["width"] > 100 and image["height"] > 80, image
        assert image["src_kind"] == "data:image/png;base64"
    shot = cv2.imdecode(np.frombuffer(page.screenshot, np.uint8), cv2.IMREAD_COLOR)
    assert shot is not None and shot.shape[1] == 1200 and shot.shape[0] > 2000
    grey = cv2.cvtColor(shot, cv2.COLOR_BGR2GRAY)
    assert grey.std() > 20 and (grey < 100).mean() > 0.005  # text and figures, not a blank page
    assert len(np.unique(shot.reshape(-1, 3)[::97], axis=0)) > 200  # colour figures, not only text
    # every number shown is the report's, as its text and its full value
    shown = page.numbers
    rig = numbers["rig"]
    overlap = rig["overlap"]
    for key in ("volume_m3", "near_m", "distance_m", "rays"):
        assert json.loads(shown[f"rig.overlap.{key}"][1]) == overlap[key], key
    assert shown["rig.overlap.volume_m3"][0] == f"{_displayed(overlap['volume_m3'], 4)} m³"
    assert shown["rig.overlap.near_m"][0] == f"{_displayed(overlap['near_m'], 4)} m"
    assert shown["rig.baseline_mm"] == [f"{_displayed(rig['baseline_mm'], 3)} mm", json.dumps(rig["baseline_mm"])]
    assert shown["rig.vergence_degrees"] == [f"{_displayed(rig['vergence_degrees'], 4)} deg",
                                             json.dumps(rig["vergence_degrees"])]
    for i, camera in enumerate(numbers["cameras"]):
        for key in ("horizontal_degrees", "vertical_degrees", "diagonal_degrees", "valid_field_degrees"):
            text, value = shown[f"cameras[{i}].field_of_view.{key}"]
            assert float(value) == camera["field_of_view"][key]
            assert text == f"{_displayed(camera['field_of_view'][key], 2)} deg"
    assert shown["passed"][1] == json.dumps(numbers["passed"])
    # printable: the print stylesheet starts the rig and each camera on a page of its own
    assert page.pdf.startswith(b"%PDF-")
    pages = len(re.findall(rb"/Type\s*/Page[^s]", page.pdf))
    assert pages >= 1 + len(numbers["cameras"]) + (numbers.get("changes") is not None), pages


@pytest.mark.parametrize("degrees", [0.5, 1.5])
def test_command_writes_a_page_chromium_loads_with_the_cores_numbers(tmp_path, degrees):
    doc = example()
    base = _write(tmp_path / "base.json", rotated_rig(doc, degrees))
    frame = tmp_path / "cam0_frame.png"
    cv2.imwrite(str(frame), _target_frame())
    output = tmp_path / "report.html"
    job = run_launcher("report", EXAMPLE, "--base", base, "--images", frame, "-o", output, "--json",
                       "--picture-size", "200x125")
    passed = degrees < 1.0
    assert job.returncode == (0 if passed else 1), job.stdout + job.stderr
    out = json.loads(job.stdout)  # stdout is the one JSON document
    assert out["passed"] is passed and out["files"][0]["passed"] is passed
    if not passed:
        assert out["files"][0]["error"]["path"] == "cameras[0].imuToCamera"
        assert out["files"][0]["error"]["message"].startswith("verdict FAIL: FAIL against base.json: cam0 imuToCamera rotation 1.5000 deg")
    numbers = out["files"][0]["report"]
    # the JSON's numbers are the core's
    calibration = document.load(EXAMPLE)
    core = report.json_ready(report.compute(calibration, base=document.load(base), source="calibration.json",
                                            base_name="base.json"))
    assert numbers["rig"].pop("no_picture") is None  # the page has its rig picture
    assert numbers["rig"] == core["rig"] and numbers["changes"] == core["changes"]
    assert [c["field_of_view"] for c in numbers["cameras"]] == [c["field_of_view"] for c in core["cameras"]]
    assert numbers["rig"]["baseline_mm"] == pytest.approx(132.66, abs=0.01)
    overlap = numbers["rig"]["overlap"]  # the core's, as the scene's panel shows it
    assert (overlap["distance_m"], overlap["rays"]) == (1.0, 64) and 0.02 < overlap["near_m"] < 0.05
    assert [c["rotation_degrees"]["value"] for c in numbers["changes"]["cameras"]] == pytest.approx([degrees] * 2, abs=1e-9)
    assert numbers["images"]["coverage"]["cam0"]["corners"] == 144
    # the rig's picture is the core's, drawn with OpenCV (no Workbench render): the same array
    assert np.array_equal(rig_png(output.read_text()), rig_picture.rig_picture(calibration, 200, 125))
    page = browser.load(output)
    # 1 rig picture, 3 figures per camera, the frame with its corners and its coverage
    _check_page(page, numbers, figures=1 + 3 * 2 + 2)
    shown = page.numbers
    for i, camera in enumerate(numbers["changes"]["cameras"]):
        text, value = shown[f"changes.cameras[{i}].rotation_degrees.value"]
        assert (text, float(value)) == (f"{degrees:.4f} deg", camera["rotation_degrees"]["value"])
        assert shown[f"changes.cameras[{i}].rotation_degrees.passed"] == ["pass" if passed else "FAIL", json.dumps(passed)]
        assert shown[f"changes.cameras[{i}].passed"] == ["pass" if passed else "FAIL", json.dumps(passed)]
    assert shown["changes.pairs[0].rotation_degrees.passed"][0] == shown["changes.pairs[0].passed"][0] == "not checked"
    verdict = page.text.split("\n")[1]
    assert verdict.startswith("PASS against base.json" if passed else "FAIL against base.json")
    if not passed:
        assert "cam0 imuToCamera rotation 1.5000 deg, not < 1 (manual)" in page.text
    # the page and each of its 9 figures name the command as typed and the versions that made them
    # (no Blender: it made nothing of the page)
    made_by = (f"made by {LAUNCHER} report {EXAMPLE} --base {base} --images {frame} -o {output} --json "
               f"--picture-size 200x125 (Camera-IMU Calibration 0.1.0, OpenCV {cv2.__version__})")
    assert page.text.count(made_by) == 1 + 9
    assert "output frame; drawn with OpenCV." in page.text


def test_command_errors_name_the_file_and_keep_an_old_page(extension, tmp_path, capfd):
    """In this process, through the handler ``blender -b -c calibration`` calls."""
    handler = extension.blender.cli.cli_handler
    output = tmp_path / "report.html"
    output.write_text("the old report")
    one_camera = _write(tmp_path / "one.json", dict(example(), cameras=example()["cameras"][:1]))
    code, out, _err = _json_run(handler, capfd, "report", EXAMPLE, "--base", one_camera, "-o", output)
    assert code == 1
    assert out["files"][0]["error"] == {"file": "one.json", "path": "cameras", "message": "has 2 cameras, the calibration 1"}
    assert output.read_text() == "the old report"
    code, out, _err = _json_run(handler, capfd, "report", EXAMPLE, "-o", output, "--picture-size", "10x10")
    assert code == 2 and "--picture-size" in out["usage_error"]
    # what a Blender rig cannot hold (an output frame 2000 km away) is pictured all the same: the
    # command line's picture is drawn by the core, with no Blender scene (a picture that cannot be
    # made leaves a note instead: test_rig_picture.py)
    far = example()
    far["imuToOutput"][0][3] = 2.0e6
    code, out, err = _json_run(handler, capfd, "report", _write(tmp_path / "far.json", far), "-o", output,
                               "--picture-size", "200x125")
    assert code == 0, (out, err)
    assert out["files"][0]["report"]["rig"]["no_picture"] is None
    page = browser.load(output)
    assert page.errors == [] and len(page.images) == 1 + 3 * 2
    assert "No picture of the rig" not in page.text


def test_sidebar_operator_writes_the_report_of_the_active_rig(bpy_scene, tmp_path):
    bpy = bpy_scene
    import_file(bpy, EXAMPLE)
    cam1 = bpy.data.objects["cam1"]
    bpy.context.view_layer.objects.active = cam1
    before = data_snapshot(bpy)
    operator = bpy.ops.calibration.write_report
    assert operator.poll()
    output = tmp_path / "rig-report.html"
    assert operator(filepath=str(output), base=str(ROOT / "examples" / "as-designed.json")) == {"FINISHED"}
    assert data_snapshot(bpy) == before  # the picture's stand-ins and scene are gone again
    page = browser.load(output)
    calibration = document.load(EXAMPLE)
    numbers = report.json_ready(report.compute(calibration, base=document.load(ROOT / "examples" / "as-designed.json")))
    assert numbers["passed"] is False  # the as-designed cam0 is 1.67 degrees off
    numbers["made_by"] = {}
    _check_page(page, numbers, figures=1 + 3 * 2)
    assert "made by Blender: Sidebar > Calibration > Report > Write Report (calibration.write_report)" in page.text
    assert "output frame; rendered with Blender's Workbench." in page.text
    assert page.text.split("\n")[1].startswith("FAIL against as-designed.json")
    # Sidebar > Calibration > Report: its two buttons, for any object of the rig
    from types import SimpleNamespace

    from test_scene import _Layout

    panel = bpy.types.Panel.bl_rna_get_subclass_py("CALIBRATION_PT_report")
    for name in ("imu", "cam0", "output"):
        context = SimpleNamespace(scene=bpy.context.scene, active_object=bpy.data.objects[name])
        assert panel.bl_parent_id == "CALIBRATION_PT_sidebar" and panel.poll(context)
        log = []
        panel.draw(SimpleNamespace(layout=_Layout(log)), context)
        assert [entry for entry in log if entry[0] == "operator"] == [("operator", "calibration.write_report")] * 2
    bpy.context.view_layer.objects.active = None
    with pytest.raises(RuntimeError, match="the active object is not part of a calibration rig"):
        operator(filepath=str(output))
    bpy.ops.wm.read_homefile(use_empty=True)
    with pytest.raises(RuntimeError, match="no calibration rig in the scene"):
        operator(filepath=str(output))


def test_workbench_renders_the_layout_the_core_draws(extension):
    """The sidebar's Workbench picture and the command line's OpenCV one are of one layout, framed
    alike: each sensor's axes where the other picture has them, and most of what one draws the
    other draws too."""
    size = (320, 200)
    calibration = document.load(EXAMPLE)
    workbench = extension.blender.report.rig_picture_of(calibration, "example", *size)
    opencv = rig_picture.rig_picture(calibration, *size)
    assert workbench.shape == opencv.shape and workbench.dtype == opencv.dtype == np.uint8
    drawing = rig_picture.calibration_layout(calibration)
    origins = [np.linalg.inv(c.imu_to_camera_matrix)[:3, 3] for c in calibration.cameras] + [np.zeros(3)]
    for picture in (workbench, opencv):
        masks = _colour_masks(picture)
        axes = masks["x"] | masks["y"] | masks["z"]
        for pixel in drawing.project(origins, *size)[0]:
            window = axes[int(pixel[1]) - 4:int(pixel[1]) + 5, int(pixel[0]) - 4:int(pixel[0]) + 5]
            assert window.any(), pixel
    drawn = [cv2.dilate((np.abs(p.astype(int) - p[0, 0]).max(axis=2) > 30).astype(np.uint8), np.ones((5, 5)))
             for p in (workbench, opencv)]
    both = (drawn[0] & drawn[1]).sum()
    assert both > 0.6 * drawn[0].sum() and both > 0.6 * drawn[1].sum()


def test_command_with_a_stereo_pair_shows_its_check_and_fails_a_turned_calibration(tmp_path):
    """``--left``/``--right``: the page holds the stereo check of the pair (its numbers are the
    check's own; the rectified pair, the matches and the histogram as figures), and a calibration
    whose cam1 is turned 0.2 degrees about the baseline fails the verdict on it."""
    from addon.review import stereo_check

    stereo = ROOT / "examples" / "stereo"
    calibration_path = stereo / "calibration.json"
    lefts, rights = [stereo / "left.png"], [stereo / "right.png"]
    output = tmp_path / "report.html"
    job = run_launcher("report", calibration_path, "--left", *lefts, "--right", *rights, "-o", output, "--json",
                       "--picture-size", "200x125")
    assert job.returncode == 0, job.stdout + job.stderr
    numbers = json.loads(job.stdout)["files"][0]["report"]
    direct = stereo_check.stereo_check(document.load(calibration_path), lefts, rights)
    assert numbers["stereo_check"]["passed"] is True
    assert numbers["stereo_check"]["numbers"] == {**json.loads(json.dumps(direct["numbers"])), "passed": True}
    assert numbers["stereo_check"]["numbers"]["vertical_disparity_rms_px"] < 0.1
    page = browser.load(output)
    _check_page(page, numbers, figures=1 + 3 * 2 + 3)
    assert page.text.split("\n")[1].startswith("PASS")
    shown = page.numbers["stereo_check.numbers.vertical_disparity_rms_px"]
    assert float(shown[1]) == direct["numbers"]["vertical_disparity_rms_px"]

    doc = json.loads(calibration_path.read_text())
    centres = [np.linalg.inv(np.array(c["imuToCamera"], float))[:3, 3] for c in doc["cameras"]]
    turned = _write(tmp_path / "turned.json", rotated_rig(doc, 0.2, axis=centres[1] - centres[0], cameras=[1]))
    job = run_launcher("report", turned, "--left", *lefts, "--right", *rights, "-o", output, "--json",
                       "--picture-size", "200x125")
    assert job.returncode == 1, job.stdout + job.stderr
    out = json.loads(job.stdout)
    check = out["files"][0]["report"]["stereo_check"]
    assert out["passed"] is False and check["passed"] is False
    assert check["numbers"]["vertical_disparity_rms_px"] > 1.0
    assert out["files"][0]["error"]["path"] == "stereo_check"
    assert "stereo check FAILED" in browser.load(output).text
    job = run_launcher("report", calibration_path, "--left", *lefts, "--right", *rights, *rights, "-o", output, "--json")
    assert job.returncode == 1 and json.loads(job.stdout)["files"][0]["error"]["path"] == "--right"
