"""Every model ``sai-cli calibrate --cam_model`` offers, from our recordings, through the project
(conftest.MODELS: what SDK 1.54.0 writes for each, and on what input): the core reads it
(``addon.calibration.document``) as the SDK itself does (its VIO's camera projects and
unprojects as the core's model), writes it again byte for byte (``json_text.dump`` with the
imported text, as export does), converts it to Kalibr and back to the same values or refuses
what Kalibr cannot hold (``formats/kalibr.py``), rectifies it (``review/rectification.py`` and
``bin/calibration rectify``), the report reads it (``bin/calibration report``), and the
extension's Blender preview of it puts scene points where the model does (``preview_points.py``,
in the main venv). The calibration's quality is the SDK's business (``test_calibrate.py``); here
each lens is only held to a sane bound over the region the target covered.
"""

from __future__ import annotations

import json
import os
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
MAIN_PYTHON = ROOT / ".venv" / "bin" / "python"  # Blender 5.2's bpy: the preview, bin/calibration
PREVIEW_TOLERANCE_PX = 0.2
SDK_CAMERA_TOLERANCE_PX = 1e-3  # the SDK's pixels are float32: 1.2e-5 px apart from the core's measured
LENS_MEDIAN_PX = 1.0  # the lens against the truth at the detected corners, median
#: kb18's 18 terms are degenerate with one another: its fit of the whole recording differs from
#: run to run in the l, m, i, j terms (fx the same to 0.01 px), medians of 0.07-0.72 px (cameras[0])
#: and 0.86-0.91 px (cameras[1]) in 4 runs: a looser sane bound for it, well below a failed fit's
#: 50-73 px. What its coefficients mean is witnessed by test_the_sdks_own_camera_is_the_cores_model
#: (1.2e-5 px), not by this fit.
LENS_MEDIAN_PX_OF = {"kb18": 1.5}


def _name(run, model) -> str:
    return f"{run.folder.relative_to(run.folder.parents[1]) if model.seconds else run.folder.name} --cam_model {model.cam_model}"


def _main_venv(*arguments: str, **options) -> subprocess.CompletedProcess:
    """``bin/calibration ...`` in the main venv (its Python, whatever this one is)."""
    return subprocess.run([str(ROOT / "bin" / "calibration"), *arguments], capture_output=True, text=True,
                          env=dict(os.environ, PYTHON=str(MAIN_PYTHON)), **options)


def test_the_project_reads_it(written):
    """The model and the coefficients as conftest.MODELS says 1.54.0 writes them (the slots the
    model leaves out written as 0), every camera."""
    run, model = written
    calibration = document.load(run.path)
    cameras = run.output["cameras"]
    print(f"\n{_name(run, model)}: {len(cameras)} cameras {[c.model for c in calibration.cameras]}, "
          f"{[len(c.get('distortionCoefficients', [])) if 'distortionCoefficients' in c else None for c in cameras]} "
          f"coefficients, fields {sorted(cameras[0])}")
    assert [c.model for c in calibration.cameras] == [model.json_model] * len(oracle.truth_calibration(run.folder)["cameras"])
    for i, entry in enumerate(cameras):
        if model.coefficients is None:
            assert "distortionCoefficients" not in entry, f"cameras[{i}]"
            continue
        coefficients = entry["distortionCoefficients"]
        assert len(coefficients) == model.coefficients, f"cameras[{i}]: {coefficients}"
        assert all(coefficients[k] == 0.0 for k in model.zeros), f"cameras[{i}]: {coefficients}"
        assert all(coefficients[k] != 0.0 for k in range(len(coefficients)) if k not in model.zeros), (
            f"cameras[{i}]: a coefficient the model fits is exactly 0: {coefficients}")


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


def test_the_sdks_own_camera_is_the_cores_model(written):
    """The SDK's reading of the file it wrote (its VIO's camera, ``oracle.sdk_camera_mapping``)
    against the core's: ``rayToPixel`` of the core's ray through each pixel of a grid over the
    image lands on that pixel (1e-3 px; the SDK's pixels are float32), and its ``pixelToRay``,
    where it gives a ray, is the core's (the pixel's equivalent under 1e-2 px). This is what
    says the order of kannala-brandt18's coefficients. 1.54.0's VIO reads no doublesphere (nor
    eucm): that refusal is pinned as it is."""
    run, model = written
    calibration = document.load(run.path)
    models = [camera_model_from_json(c.to_json()) for c in calibration.cameras]
    grid = [np.stack(np.meshgrid(np.linspace(0, m.width - 1, 33), np.linspace(0, m.height - 1, 21)), -1).reshape(-1, 2)
            for m in models]
    rays = [m.unproject(g) for m, g in zip(models, grid)]
    valid = [np.isfinite(r).all(axis=1) for r in rays]
    if model.json_model == "doublesphere":
        with pytest.raises(RuntimeError, match="Unknown camera model `doublesphere`"):
            oracle.sdk_camera_mapping(run.folder, run.path, [r[v] for r, v in zip(rays, valid)], grid)
        print(f"\n{_name(run, model)}: the SDK's VIO refuses the file its calibrator wrote (unknown camera model)")
        return
    mapped = oracle.sdk_camera_mapping(run.folder, run.path, [r[v] for r, v in zip(rays, valid)], grid)
    figures = []
    for i, (m, g, r, v, (projected, back)) in enumerate(zip(models, grid, rays, valid, mapped)):
        off = np.linalg.norm(projected - g[v], axis=1)
        given = np.isfinite(back).all(axis=1)
        angle = np.arccos(np.clip((back[given & v] * r[given & v]).sum(axis=1), -1.0, 1.0))
        figures.append((i, v.mean(), float(np.max(off)), int((~np.isfinite(off)).sum()),
                        float(np.max(angle) * m.fx) if len(angle) else 0.0, int((~given).sum()), int((given & ~v).sum())))
    print(f"\n{_name(run, model)}: the SDK's camera against the core's, {len(grid[0])} pixels: " + "; ".join(
        f"cameras[{i}] core rays for {share:.1%}, rayToPixel max {off:.2g} px ({none} none), pixelToRay max "
        f"{back:.2g} px ({missing} none, {extra} where the core has none)" for i, share, off, none, back, missing, extra in figures))
    for i, share, off, none, back, missing, extra in figures:
        assert none == 0 and off < SDK_CAMERA_TOLERANCE_PX, f"cameras[{i}]: the SDK projects {off:.3g} px from the core ({none} none)"
        assert back < 1e-2, f"cameras[{i}]: the SDK's ray is {back:.3g} px from the core's"


def _kalibr_values(camera: dict) -> dict:
    """What a Kalibr camchain-imucam.yaml holds of a calibration.json camera (no coefficients
    and none listed are the same pinhole: Kalibr's ``none`` reads back as ``[]``, which the SDK
    reads as it reads no field)."""
    keys = ("imageWidth", "imageHeight", "focalLengthX", "focalLengthY", "principalPointX", "principalPointY",
            "model", "distortionCoefficients", "imuToCamera", "imuToCameraShiftSeconds")
    return {k: camera.get(k, [] if k == "distortionCoefficients" else None) for k in keys}


def test_kalibr_and_back_to_the_same_values_or_refused(written):
    run, model = written
    calibration = document.load(run.path)
    warnings: list[str] = []
    try:
        text = kalibr.write_kalibr(calibration.to_json(), warnings=warnings)
    except CalibrationError as err:
        print(f"\n{_name(run, model)}: Kalibr refused: {err}")
        assert model.kalibr.startswith("refused"), f"Kalibr refused it: {err}"
        assert err.path == f"cameras[0].distortionCoefficients{model.kalibr.split()[1]}", err.path
        return
    lines = [line.strip() for line in text.splitlines()]
    written_models = [f"{a.split(':', 1)[1].strip()}/{b.split(':', 1)[1].strip()}" for a, b in zip(
        [x for x in lines if x.startswith("camera_model:")], [x for x in lines if x.startswith("distortion_model:")])]
    print(f"\n{_name(run, model)}: Kalibr {written_models}; not held: {warnings or 'nothing'}")
    assert written_models == [model.kalibr] * len(calibration.cameras)
    back = document.parse_calibration(kalibr.read_kalibr(text))
    for i, (before, after) in enumerate(zip(calibration.to_json()["cameras"], back.to_json()["cameras"])):
        before, after = _kalibr_values(before), _kalibr_values(after)
        changed = [k for k in before if not document.same_values(before[k], after[k])]
        assert not changed, f"cameras[{i}]: Kalibr and back changed " + ", ".join(
            f"{k} {before[k]!r} -> {after[k]!r}" for k in changed)
    assert len(back.cameras) == len(calibration.cameras)


def test_it_rectifies(written, tmp_path):
    """The core's Bouguet rectification of cameras 0 and 1: a scene point both see lands on one
    row of the two rectified images, every rectified pixel has a source pixel (alpha 0), and the
    rectified calibration reads; ``bin/calibration rectify`` (the main venv) writes the same."""
    run, model = written
    calibration = document.load(run.path)
    result = rectification.stereo_rectify(calibration, 0, 1)
    print(f"\n{_name(run, model)}: rectified {result.summary()}")
    assert not result.vertical and result.translation[0] < 0
    assert np.abs(result.translation[1:]).max() < 1e-9 * result.baseline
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
    for k in (0, 1):
        table = result.table(k)
        width, height = calibration.cameras[k].image_width, calibration.cameras[k].image_height
        assert np.isfinite(table).all() and table[..., 0].min() >= -0.5 and table[..., 0].max() <= width - 0.5
        assert table[..., 1].min() >= -0.5 and table[..., 1].max() <= height - 0.5
    document.loads(json_text.dumps(result.rectified))
    out = tmp_path / "rectified.json"
    done = _main_venv("rectify", str(run.path), str(out), "--json")
    assert done.returncode == 0, f"bin/calibration rectify failed (exit {done.returncode}):\n{done.stdout[-2000:]}{done.stderr[-2000:]}"
    entry = json.loads(done.stdout)["files"][0]
    assert entry["ok"] and entry["epipolarLines"] == "rows"
    assert document.same_values(document.load(out).to_json(), result.rectified.to_json()), "the CLI's rectification is not the core's"


def test_the_report_reads_it(written, tmp_path):
    """``bin/calibration report`` (the main venv: its rig picture is Blender's) of the file: each
    camera's model and coefficients as written, bit for bit, and its field of view."""
    run, model = written
    done = _main_venv("report", str(run.path), "-o", str(tmp_path / "report.html"), "--json")
    assert done.returncode in (0, 1), f"bin/calibration report failed (exit {done.returncode}):\n{done.stderr[-3000:]}"
    entry = json.loads(done.stdout)["files"][0]
    assert entry["ok"], entry
    cameras = entry["report"]["cameras"]
    print(f"\n{_name(run, model)}: the report's cameras " + "; ".join(
        f"{c['name']} {c['model']} {len(c['coefficients'])} coefficients, field of view {c['field_of_view']}" for c in cameras)[:600])
    assert (tmp_path / "report.html").stat().st_size > 0
    for entry_in, camera in zip(run.output["cameras"], cameras):
        assert camera["model"] == model.json_model
        assert document.same_values(camera["coefficients"], entry_in.get("distortionCoefficients", []))
        assert [camera[k] for k in ("fx", "fy", "cx", "cy")] == [entry_in[k] for k in (
            "focalLengthX", "focalLengthY", "principalPointX", "principalPointY")]


def test_the_lens_near_the_truth_where_the_target_was(written):
    """The fitted lens against the recording's true one at the corners the calibrator detected
    (the region the target covered; outside it the fit is free): the median under 1 px. A sane
    bound, not the calibration's quality (test_calibrate.py) — and a second witness of the
    coefficients' meaning: read in another order, kb18's fit of cameras[1] is 2.4 px off."""
    run, model = written
    truth = oracle.truth_calibration(run.folder)["cameras"]
    figures = []
    for i, (true_entry, entry) in enumerate(zip(truth, run.output["cameras"])):
        pixels = run.detected_pixels(i)
        assert len(pixels) > 1000, f"cameras[{i}]: only {len(pixels)} corners detected"
        error = np.linalg.norm(camera_model_from_json(entry).project(camera_model_from_json(true_entry).unproject(pixels))
                               - pixels, axis=1)
        error[~np.isfinite(error)] = np.inf
        whole = oracle.lens_error_px(true_entry, entry)
        figures.append((i, len(pixels), float(np.median(error)), float(np.percentile(error, 95)), float(error.max()), whole))
    print(f"\n{_name(run, model)}: lens against the truth ({truth[0]['model']}) at the detected corners "
          + "; ".join(f"cameras[{i}] {n} corners median {m:.3f} px, 95 % {p:.3f} px, max {x:.3f} px "
                      f"(whole image: max {w[0]:.2f} px at ({w[1][0]:g}, {w[1][1]:g}), {w[2]:.1%} within 1 px)"
                      for i, n, m, p, x, w in figures))
    bound = LENS_MEDIAN_PX_OF.get(run.cam_model, LENS_MEDIAN_PX)
    bad = [f for f in figures if not f[2] < bound]
    assert not bad, f"the lens is {bound:g} px or more from the truth at half the corners: " + ", ".join(
        f"cameras[{i}] median {m:.2f} px" for i, _, m, _, _, _ in bad)


def test_the_preview_within_0_2_px_of_scene_points(written, tmp_path):
    """32 Cycles samples: at 16 the blob centroids' own noise reaches 0.21 px (kb3's cameras[1]:
    0.213 px at 16 samples, 0.079 at 32, 0.076 at 64)."""
    run, model = written
    out = tmp_path / "preview.json"
    done = subprocess.run([str(MAIN_PYTHON), str(ROOT / "sdk_tests" / "preview_points.py"), str(run.path),
                           "--camera", "0", "1", "--samples", "32", "-o", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, f"preview_points.py failed (exit {done.returncode}):\n{done.stderr[-3000:]}"
    results = json.loads(out.read_text())
    print(f"\n{_name(run, model)}: Blender preview against scene points "
          + "; ".join(f"cameras[{r['camera']}] max {r['max_px']:.3f} px, median {r['median_px']:.3f} px "
                      f"({r['spheres']} spheres, {r['ideal']}, {r['seconds']:.1f} s)" for r in results))
    for r in results:
        assert r["model"] == model.json_model and r["matched"], f"cameras[{r['camera']}]: {r['blobs']} blobs for {r['spheres']} spheres"
        assert r["max_px"] < PREVIEW_TOLERANCE_PX, (
            f"cameras[{r['camera']}]: a scene point {r['max_px']:.3f} px from where the model puts it")


def test_eucm_as_the_sdk_writes_it_is_refused_naming_the_model(model_runs):
    """``--cam_model eucm``: SDK 1.54.0 writes its cameras without ``model`` and without
    ``distortionCoefficients`` (nothing says the lens is EUCM, nor its alpha and beta), so the
    file cannot be read as the calibration it is; the project refuses it, naming the field."""
    run = model_runs["eucm"]
    cameras = run.output["cameras"]
    print(f"\nkb4 --cam_model eucm: cameras[0] has {sorted(cameras[0])}")
    try:
        calibration = document.load(run.path)
    except CalibrationError as err:
        message = str(err)
    else:
        pytest.fail(f"the SDK's eucm output now reads as {[c.model for c in calibration.cameras]} "
                    f"{[c.distortion_coefficients for c in calibration.cameras]}: the SDK's defect is gone; check it as "
                    "conftest.MODELS' others are (and update docs/reference/camera-models.md's table)")
    print(f"kb4 --cam_model eucm: refused: {message}")
    assert "cameras[0].model" in message and "missing" in message, message
