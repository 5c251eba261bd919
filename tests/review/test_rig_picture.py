"""The report's picture of a rig drawn by the core with OpenCV (``addon/review/report/rig_picture.py``)
and the report command without Blender (``addon/review/report/command.py``): each sensor drawn
where it is, with its axes' colours and its label, every camera model's cone, the same bytes
each time, and a whole report from plain Python with no bpy imported. The Workbench picture of
the same layout: ``test_report_page.py``."""

from __future__ import annotations

import base64
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from addon.calibration import document
from addon.errors import CalibrationError
from addon.geometry.transforms import invert_rigid
from addon.lenses import field_of_view
from addon.lenses.camera_models import camera_model_from_json
from addon.review.report import numbers as report, page as report_page, rig_picture
from samples import EXAMPLE, MODELS, example, model_document
from test_report import WIDE

ROOT = Path(__file__).resolve().parents[2]
SIZE = (640, 400)
#: a folder to write each model's picture to, to look at them (RIG_PICTURES=/tmp/rigs pytest ...)
SHOW = os.environ.get("RIG_PICTURES")


def _calibration(doc: dict) -> document.Calibration:
    return document.parse_calibration(doc)


def _colour_masks(image: np.ndarray) -> dict[str, np.ndarray]:
    """Where the picture shows each axis's colour (X red, Y green, Z blue) and the labels' ink."""
    b, g, r = (image[:, :, i].astype(int) for i in range(3))
    return {"x": (r > 150) & (r - np.maximum(g, b) > 80),
            "y": (g > 100) & (g - np.maximum(r, b) > 45),
            "z": (b > 170) & (b - r > 120) & (b - g > 100),  # the cones' steel blue has b - g = 65
            "ink": (image.max(axis=2) < 90)}


def _near(mask: np.ndarray, pixel, radius: float) -> bool:
    u, v = np.nonzero(mask.T)
    return bool(len(u)) and float(np.hypot(u - pixel[0], v - pixel[1]).min()) <= radius


def test_each_sensor_is_drawn_where_it_is_with_its_axes_and_label():
    calibration = _calibration(example())
    image = rig_picture.rig_picture(calibration, *SIZE)
    assert image.shape == (SIZE[1], SIZE[0], 3) and image.dtype == np.uint8  # BGR, as cv2.imread gives
    drawing = rig_picture.calibration_layout(calibration)
    masks = _colour_masks(image)
    _middle, per_pixel = drawing.frame(*SIZE)
    size = drawing.extent * 0.5
    frames = [("cam0", invert_rigid(calibration.cameras[0].imu_to_camera_matrix), 0.6),
              ("cam1", invert_rigid(calibration.cameras[1].imu_to_camera_matrix), 0.6),
              ("imu", np.eye(4), 0.8), ("output", invert_rigid(calibration.imu_to_output_matrix), 1.0)]
    for name, pose, scale in frames:
        # the middle of each axis (the frame's own, from the calibration) carries that axis's colour
        for column, axis in enumerate(rig_picture.AXES):
            middle = pose[:3, 3] + pose[:3, column] * size * scale * 0.5
            pixel = drawing.project(middle, *SIZE)[0][0]
            assert 0 <= pixel[0] < SIZE[0] and 0 <= pixel[1] < SIZE[1], (name, axis)
            assert _near(masks[axis], pixel, 3.0), (name, axis, pixel)
        # its label's ink just above its baseline
        label = next(lab for lab in drawing.labels if lab.text == name)
        at = drawing.project(label.position, *SIZE)[0][0]
        em = label.size / per_pixel
        box = masks["ink"][int(at[1] - em):int(at[1] + 2), int(at[0] - 2 * em):int(at[0] + 2 * em)]
        assert box.mean() > 0.05, name
    # a camera's Y axis (OpenCV: down) points down the picture, its up up: the three-quarter view
    cam0 = frames[0][1]
    origin, down = drawing.project([cam0[:3, 3], cam0[:3, 3] + cam0[:3, 1] * size], *SIZE)[0]
    assert down[1] - origin[1] > 0.5 * abs(down[0] - origin[0])
    # the corners show nothing: the background
    assert (image[:4, :4] == rig_picture.BACKGROUND).all() and (image[-4:, -4:] == rig_picture.BACKGROUND).all()


def test_the_view_is_orthographic_from_behind_beside_and_above_the_first_camera():
    calibration = _calibration(example())
    drawing = rig_picture.calibration_layout(calibration)
    cam0 = invert_rigid(calibration.cameras[0].imu_to_camera_matrix)
    forward, up = cam0[:3, 2], -cam0[:3, 1]
    view = drawing.view
    assert np.allclose(view.T @ view, np.eye(3), atol=1e-12) and np.linalg.det(view) == pytest.approx(1.0)
    towards_viewer = view[:, 2]
    assert towards_viewer @ forward < -0.4 and towards_viewer @ up > 0.4  # behind and above
    assert abs(towards_viewer @ np.cross(forward, up)) > 0.3  # and beside
    assert view[:, 1] @ up > 0.5
    # orthographic: a step in the world moves the pixel by the step's right and up parts, scaled
    _middle, per_pixel = drawing.frame(*SIZE)
    step = np.array([0.01, -0.02, 0.03])
    a, b = drawing.project([cam0[:3, 3], cam0[:3, 3] + step], *SIZE)[0]
    assert b - a == pytest.approx([step @ view[:, 0] / per_pixel, -(step @ view[:, 1]) / per_pixel], abs=1e-9)
    # framed: every point drawn inside the picture, with the margin on the fuller side
    pixels = drawing.project(drawing.drawn, *SIZE)[0]
    assert (pixels >= 0).all() and (pixels[:, 0] <= SIZE[0] - 1).all() and (pixels[:, 1] <= SIZE[1] - 1).all()
    span = pixels.max(axis=0) - pixels.min(axis=0)
    assert max(span[0] / SIZE[0], span[1] / SIZE[1]) == pytest.approx(1 / rig_picture.MARGIN, rel=1e-9)


WIDE_MODELS = {
    "equidistant 318.9 deg": dict(WIDE),
    "equidistant image circle": dict(WIDE, focalLengthX=160.0, focalLengthY=160.0),  # the corners past 180 deg
    "omnidir xi 2": dict(model="omnidir", imageWidth=1280, imageHeight=800, focalLengthX=900.0, focalLengthY=900.0,
                         principalPointX=640.0, principalPointY=400.0,
                         distortionCoefficients=[0.0, 0.0, 0.0, 2.0, 0.0, 0.0]),
}


def _documents():
    for model, count in MODELS:
        yield f"{model} {count}", model_document(model, count)
    for name, lens in WIDE_MODELS.items():
        doc = example()
        doc["cameras"][0] = dict(lens, imuToCamera=doc["cameras"][0]["imuToCamera"])
        yield name, doc


def _widest_field(camera) -> float:
    """The report's ``widest_field_degrees``: twice the widest ray of 256 around the outline."""
    return 2.0 * field_of_view.widest_angle_deg(field_of_view.outline(camera_model_from_json(camera.to_json()), 256)[1])


def test_every_camera_models_cone_is_its_field_of_view():
    pictures, widest = {}, {}
    for name, doc in _documents():
        calibration = _calibration(doc)
        drawing = rig_picture.calibration_layout(calibration)
        fields = [_widest_field(camera) for camera in calibration.cameras]
        for index, cone in enumerate(drawing.cones):
            # the cone's rays leave the camera at the angles of its model's outline (the report's
            # widest field, from 256 rays where the picture takes 96)
            axis = invert_rigid(calibration.cameras[index].imu_to_camera_matrix)[:3, 2]
            rays = cone.rim - cone.apex
            angles = np.degrees(np.arccos(np.clip(rays @ axis / np.linalg.norm(rays, axis=1), -1, 1)))
            assert 2 * angles.max() == pytest.approx(fields[index], abs=0.5), (name, index)
        widest[name] = round(fields[0], 3)
        image = rig_picture.draw(drawing, 160, 100)
        assert image.shape == (100, 160, 3) and image.dtype == np.uint8
        pictures[name] = image.tobytes()
        if SHOW:
            cv2.imwrite(str(Path(SHOW) / f"{name.replace(' ', '_')}.png"), rig_picture.draw(drawing, 320, 200))
    assert widest["equidistant 318.9 deg"] > 300 and widest["omnidir xi 2"] > 180
    # a field of its own, a picture of its own
    for a in pictures:
        for b in pictures:
            if a < b and widest[a] != widest[b]:
                assert pictures[a] != pictures[b], (a, b)


def test_the_picture_is_the_same_bytes_each_time_and_quick():
    calibration = _calibration(example())
    started = time.perf_counter()
    first = rig_picture.rig_picture(calibration, *SIZE)
    seconds = time.perf_counter() - started
    second = rig_picture.rig_picture(_calibration(example()), *SIZE)
    assert first.tobytes() == second.tobytes()
    assert cv2.imencode(".png", first)[1].tobytes() == cv2.imencode(".png", second)[1].tobytes()
    assert seconds < 1.0, seconds


def test_a_rig_without_cameras_or_with_a_far_output_frame_is_pictured():
    # an output frame 2000 km away, more than a Blender scene holds: the rig is pictured all the same
    far = example()
    far["imuToOutput"][0][3] = 2.0e6
    image = rig_picture.rig_picture(_calibration(far), 200, 125)
    assert (image != rig_picture.BACKGROUND).any(axis=2).mean() > 0.01
    # no camera: the view looks along the IMU's -Z, its Y up
    drawing = rig_picture.layout(np.eye(4), [], [invert_rigid(np.array(example()["imuToOutput"]))])
    assert [label.text for label in drawing.labels] == ["imu", "output"] and drawing.cones == ()
    assert drawing.view[:, 2] @ [0.0, 0.0, 1.0] > 0.4 and drawing.view[:, 1] @ [0.0, 1.0, 0.0] > 0.5
    assert (rig_picture.draw(drawing, 200, 125) != rig_picture.BACKGROUND).any()


def rig_png(page: str) -> np.ndarray:
    """The rig's picture embedded in a report page, decoded."""
    match = re.search(r'<figure id="fig-rig"><img alt="[^"]*" src="data:image/png;base64,([^"]+)"', page)
    assert match, "the page has no rig picture"
    return cv2.imdecode(np.frombuffer(base64.b64decode(match.group(1)), np.uint8), cv2.IMREAD_COLOR)


REPORT_WITHOUT_BPY = """
import sys
sys.path.insert(0, sys.argv[1])
from addon import cli
code = cli.run(["report", sys.argv[2], "-o", sys.argv[3], "--base", sys.argv[4], "--indoor", "--picture-size", "320x200",
                "--json"], "calibration")
assert "bpy" not in sys.modules and "mathutils" not in sys.modules, "Blender was imported"
sys.exit(code)
"""


def test_the_report_command_runs_without_blender(tmp_path):
    """The core's command line's report in plain Python (the repo root on sys.path, no bpy): the page
    holds the picture the core draws, byte for byte, and no Blender version."""
    output = tmp_path / "report.html"
    job = subprocess.run([sys.executable, "-c", REPORT_WITHOUT_BPY, str(ROOT), str(EXAMPLE), str(output),
                          str(ROOT / "examples" / "as-designed.json")], capture_output=True, text=True, timeout=300)
    assert job.returncode == 0, job.stdout + job.stderr
    result, = json.loads(job.stdout)["files"]
    assert result["passed"] is True and result["outputs"] == [str(output)]
    page = output.read_text()
    picture = rig_png(page)
    assert np.array_equal(picture, rig_picture.rig_picture(document.load(EXAMPLE), 320, 200))
    assert "drawn with OpenCV" in page and "Blender " not in result["report"]["made_by"]["text"]


def test_a_picture_that_cannot_be_made_leaves_a_note(tmp_path):
    def refuse(_calibration, _name):
        raise CalibrationError("no ray at the principal point", "cameras[1]")

    output = tmp_path / "report.html"
    result = report_page.report_file(str(EXAMPLE), str(output), command="test", picture=refuse)
    assert result.ok and result.details["report"]["rig"]["no_picture"] == "cameras[1]: no ray at the principal point"
    page = output.read_text()
    assert "No picture of the rig: cameras[1]: no ray at the principal point." in page and 'id="fig-rig"' not in page
    assert math.isfinite(result.details["report"]["rig"]["baseline_mm"])
