"""Every model ``sai-cli calibrate`` writes, from our recordings, through the project: the core
reads it (``addon.calibration.document``), writes it again byte for byte (``json_text.dump``
with the imported text, as export does), converts it to Kalibr and back to the same values
(``formats/kalibr.py``), rectifies it (``review/rectification.py``), and the extension's Blender
preview of it puts scene points where the model does (``preview_points.py``, in the main venv).
The calibration's quality is the SDK's business (``test_calibrate.py``); here the Double Sphere
lens is only held to a sane bound over the region the target covered.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

import oracle
from addon.calibration import document, json_text
from addon.calibration.formats import kalibr
from addon.errors import CalibrationError
from addon.lenses.camera_models import camera_model_from_json
from addon.review import rectification

ROOT = Path(__file__).resolve().parents[1]
MAIN_PYTHON = ROOT / ".venv" / "bin" / "python"  # Blender 5.2's bpy: the preview
PREVIEW_TOLERANCE_PX = 0.2


def test_the_project_reads_it(written):
    run, model = written
    calibration = document.load(run.path)
    models = [c.model for c in calibration.cameras]
    print(f"\n{run.folder.name} --cam_model {run.cam_model}: {len(models)} cameras {models}, "
          f"fields {sorted(run.output['cameras'][0])}")
    assert models == [model] * len(oracle.truth_calibration(run.folder)["cameras"])


def test_it_round_trips_byte_for_byte(written, tmp_path):
    """Import then export (``json_text.dump`` with the file's text, as the export operator and
    ``calibration export`` write) gives the file sai-cli wrote, every byte; the project's own
    layout (``keep_text`` off) holds the same values."""
    run, _ = written
    data = run.path.read_bytes()
    calibration = document.loads(data, file=run.path.name)
    out = tmp_path / "calibration.json"
    json_text.dump(calibration, out, keep_text=data.decode("utf-8-sig"))
    assert out.read_bytes() == data, "the export of the unchanged import is not the file sai-cli wrote"
    json_text.dump(calibration, out)
    again = document.load(out)
    assert document.same_values(again.to_json(), json.loads(data, parse_int=document.parse_json_int))
    assert json_text.dumps(again) == out.read_text()


def _kalibr_values(camera: dict) -> dict:
    """What a Kalibr camchain-imucam.yaml holds of a calibration.json camera."""
    keys = ("imageWidth", "imageHeight", "focalLengthX", "focalLengthY", "principalPointX", "principalPointY",
            "model", "distortionCoefficients", "imuToCamera", "imuToCameraShiftSeconds")
    return {k: camera.get(k) for k in keys}


@pytest.mark.parametrize("name, cam_model, kalibr_model", [("kb4", "ds", "ds"), ("kb4", "kb4", "pinhole")])
def test_kalibr_and_back_to_the_same_values(recordings_folder, other_models, name, cam_model, kalibr_model):
    from conftest import calibrate

    run = other_models[cam_model] if cam_model in other_models else calibrate(recordings_folder, name, cam_model)
    calibration = document.load(run.path)
    warnings: list[str] = []
    text = kalibr.write_kalibr(calibration.to_json(), warnings=warnings)
    written_models = [line.split(":", 1)[1].strip() for line in text.splitlines() if line.strip().startswith("camera_model:")]
    print(f"\n{name} --cam_model {cam_model}: Kalibr camera_model {written_models}; not held: {warnings or 'nothing'}")
    assert written_models == [kalibr_model] * len(calibration.cameras)
    back = document.parse_calibration(kalibr.read_kalibr(text))
    for i, (before, after) in enumerate(zip(calibration.to_json()["cameras"], back.to_json()["cameras"])):
        before, after = _kalibr_values(before), _kalibr_values(after)
        changed = [k for k in before if not document.same_values(before[k], after[k])]
        assert not changed, f"cameras[{i}]: Kalibr and back changed " + ", ".join(
            f"{k} {before[k]!r} -> {after[k]!r}" for k in changed)
    assert len(back.cameras) == len(calibration.cameras)


def test_double_sphere_rectifies(double_sphere):
    calibration = document.load(double_sphere.path)
    result = rectification.stereo_rectify(calibration, 0, 1)
    print(f"\nkb4 --cam_model ds: rectified {result.summary()}")
    assert not result.vertical and result.translation[0] < 0
    assert np.abs(result.translation[1:]).max() < 1e-9 * result.baseline
    # a scene point seen by both cameras lands on one row of the two rectified images
    models = [camera_model_from_json(c.to_json()) for c in calibration.cameras[:2]]
    imu_to = [c.imu_to_camera_matrix for c in calibration.cameras[:2]]
    grid = np.stack(np.meshgrid(np.linspace(80, 560, 9), np.linspace(60, 340, 7)), axis=-1).reshape(-1, 2)
    points_cam0 = models[0].unproject(grid) * 1.5  # 1.5 m along each ray
    points_imu = (np.linalg.inv(imu_to[0]) @ np.column_stack([points_cam0, np.ones(len(grid))]).T).T
    points_cam1 = (imu_to[1] @ points_imu.T).T[:, :3]
    left = result.source_to_rectified(0, grid)
    right = result.source_to_rectified(1, models[1].project(points_cam1))
    rows = np.abs(left[:, 1] - right[:, 1])
    assert np.isfinite(rows).all() and rows.max() < 1e-6, f"rectified rows differ by up to {rows.max():.3g} px"
    # alpha 0: every rectified pixel has a source pixel in both cameras
    for k in (0, 1):
        table = result.table(k)
        width, height = calibration.cameras[k].image_width, calibration.cameras[k].image_height
        assert np.isfinite(table).all() and table[..., 0].min() >= -0.5 and table[..., 0].max() <= width - 0.5
        assert table[..., 1].min() >= -0.5 and table[..., 1].max() <= height - 0.5
    document.loads(json_text.dumps(result.rectified))


def test_double_sphere_lens_near_the_truth_where_the_target_was(double_sphere):
    """The Double Sphere fitted to the kannala-brandt4 recording, against the truth's lens at the
    corners the calibrator detected (the region the target covered; outside it the fit is free)."""
    truth = oracle.truth_calibration(double_sphere.folder)["cameras"]
    figures = []
    for i, (true_entry, entry) in enumerate(zip(truth, double_sphere.output["cameras"])):
        pixels = double_sphere.detected_pixels(i)
        assert len(pixels) > 1000, f"cameras[{i}]: only {len(pixels)} corners detected"
        error = np.linalg.norm(camera_model_from_json(entry).project(camera_model_from_json(true_entry).unproject(pixels))
                               - pixels, axis=1)
        error[~np.isfinite(error)] = np.inf
        whole = oracle.lens_error_px(true_entry, entry)
        figures.append((i, len(pixels), float(np.median(error)), float(np.percentile(error, 95)), float(error.max()), whole))
    print("\nkb4 --cam_model ds: lens against the truth at the detected corners "
          + "; ".join(f"cameras[{i}] {n} corners median {m:.3f} px, 95 % {p:.3f} px, max {x:.3f} px "
                      f"(whole image: max {w[0]:.2f} px at ({w[1][0]:g}, {w[1][1]:g}), {w[2]:.1%} within 1 px)"
                      for i, n, m, p, x, w in figures))
    bad = [f for f in figures if not f[2] < 1.0]
    assert not bad, "the Double Sphere lens is a pixel or more from the truth at half the corners: " + ", ".join(
        f"cameras[{i}] median {m:.2f} px" for i, _, m, _, _, _ in bad)


def test_double_sphere_preview_within_0_2_px_of_scene_points(double_sphere, tmp_path):
    out = tmp_path / "preview.json"
    run = subprocess.run([str(MAIN_PYTHON), str(ROOT / "sdk_tests" / "preview_points.py"), str(double_sphere.path),
                          "--camera", "0", "1", "-o", str(out)], capture_output=True, text=True)
    assert run.returncode == 0, f"preview_points.py failed (exit {run.returncode}):\n{run.stderr[-3000:]}"
    results = json.loads(out.read_text())
    print("\nkb4 --cam_model ds: Blender preview against scene points "
          + "; ".join(f"cameras[{r['camera']}] max {r['max_px']:.3f} px, median {r['median_px']:.3f} px "
                      f"({r['spheres']} spheres, {r['ideal']}, {r['seconds']:.1f} s)" for r in results))
    for r in results:
        assert r["model"] == "doublesphere" and r["matched"], f"cameras[{r['camera']}]: {r['blobs']} blobs for {r['spheres']} spheres"
        assert r["max_px"] < PREVIEW_TOLERANCE_PX, (
            f"cameras[{r['camera']}]: a scene point {r['max_px']:.3f} px from where the model puts it")


def test_eucm_as_the_sdk_writes_it_is_refused_naming_the_model(other_models):
    """``--cam_model eucm``: SDK 1.54.0 writes its cameras without ``model`` and without
    ``distortionCoefficients`` (nothing says the lens is EUCM, nor its alpha and beta), so the
    file cannot be read as the calibration it is; the project refuses it, naming the field."""
    run = other_models["eucm"]
    cameras = run.output["cameras"]
    print(f"\nkb4 --cam_model eucm: cameras[0] has {sorted(cameras[0])}")
    try:
        calibration = document.load(run.path)
    except CalibrationError as err:
        message = str(err)
    else:
        pytest.fail(f"the SDK's eucm output now reads as {[c.model for c in calibration.cameras]} "
                    f"{[c.distortion_coefficients for c in calibration.cameras]}: the SDK's defect is gone; check it as "
                    "conftest.WRITTEN's models are (and update the README's camera-model notes)")
    print(f"kb4 --cam_model eucm: refused: {message}")
    assert "cameras[0].model" in message and "missing" in message, message
