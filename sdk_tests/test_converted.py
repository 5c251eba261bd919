"""What ``bin/calibration convert`` writes from another format's file, read by the Spectacular
AI SDK itself: EuRoC's OpenCV stereo YAML (D with 4 coefficients) and its ROS camera_info
(plumb_bob, 5) become calibration.json's brown-conrady in the manual's form (8), which the SDK's
VIO loads, and its camera is the core's model (``oracle.sdk_camera_mapping``, as
test_models.py asks it of the files sai-cli wrote); the same files with the counts OpenCV and
ROS wrote are refused ("must be 8 or 14").

The SDK needs a recording to run its VIO on: the Brown-Conrady recording's first 1.5 s, its
frames resized to EuRoC's 752 x 480 (``oracle.resized``), for the SDK scales a calibration of
another image size to the frames it is given. Only the camera of its first output is read.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import oracle
from addon.calibration import document
from addon.lenses.camera_models import camera_model_from_json

ROOT = Path(__file__).resolve().parents[1]
MAIN_PYTHON = ROOT / ".venv" / "bin" / "python"  # bin/calibration's Python
FORMATS = ROOT / "tests" / "data" / "formats"
SDK_CAMERA_TOLERANCE_PX = 1e-3  # the SDK's pixels are float32 (test_models.py)

#: the converted files: the input, its cameras, what the reader warns of
INPUTS = {
    "euroc_stereo_opencv.yaml": (2, []),
    "euroc_cam0_camera_info.yaml": (1, ["camera_name: calibration.json cannot hold it; dropped"]),
}


@pytest.fixture(scope="module")
def frames_of_euroc_size(recordings_folder, tmp_path_factory) -> Path:
    folder = recordings_folder / "brown-conrady"
    assert (folder / "data.jsonl").is_file(), f"{folder} holds no recording: render it first (sdk_tests/recordings.py)"
    return oracle.resized(folder, 1.5, (752, 480), tmp_path_factory.mktemp("euroc-frames"))


@pytest.mark.parametrize("name", sorted(INPUTS))
def test_the_sdk_reads_what_convert_writes_as_the_core_does(name, frames_of_euroc_size, tmp_path):
    cameras, reader_warnings = INPUTS[name]
    out = tmp_path / "calibration.json"
    job = subprocess.run([str(ROOT / "bin" / "calibration"), "convert", "--json", str(FORMATS / name), str(out)],
                         capture_output=True, text=True, env=dict(os.environ, PYTHON=str(MAIN_PYTHON)))
    assert job.returncode == 0, job.stdout + job.stderr
    assert json.loads(job.stdout)["files"][0]["warnings"] == reader_warnings
    calibration = document.load(out)
    assert [(c.model, len(c.distortion_coefficients)) for c in calibration.cameras] == [("brown-conrady", 8)] * cameras
    models = [camera_model_from_json(c.to_json()) for c in calibration.cameras]
    grid = [np.stack(np.meshgrid(np.linspace(0, m.width - 1, 33), np.linspace(0, m.height - 1, 21)), -1).reshape(-1, 2)
            for m in models]
    rays = [m.unproject(g) for m, g in zip(models, grid)]
    assert all(np.isfinite(r).all() for r in rays)  # EuRoC's lens has a ray for every pixel
    mapped = oracle.sdk_camera_mapping(frames_of_euroc_size, out, rays, grid)
    figures = []
    for i, (m, g, r, (projected, back)) in enumerate(zip(models, grid, rays, mapped)):
        off = np.linalg.norm(projected - g, axis=1)
        given = np.isfinite(back).all(axis=1)
        angle = np.arccos(np.clip((back[given] * r[given]).sum(axis=1), -1.0, 1.0))
        figures.append((i, float(np.max(off)), int((~np.isfinite(off)).sum()), float(np.max(angle) * m.fx),
                        int((~given).sum())))
    print(f"\n{name} -> calibration.json: the SDK's camera against the core's, {len(grid[0])} pixels: " + "; ".join(
        f"cameras[{i}] rayToPixel max {off:.2g} px ({none} none), pixelToRay max {back:.2g} px ({missing} none)"
        for i, off, none, back, missing in figures))
    for i, off, none, back, missing in figures:
        assert none == 0 and off < SDK_CAMERA_TOLERANCE_PX, f"cameras[{i}]: the SDK projects {off:.3g} px from the core"
        assert missing == 0 and back < 1e-2, f"cameras[{i}]: the SDK's ray is {back:.3g} px from the core's ({missing} none)"
    # what convert wrote before: the file's own counts (OpenCV's D: 4, ROS plumb_bob: 5), which the SDK refuses
    counts = [4] * 2 if "opencv" in name else [5]
    short = calibration.to_json()
    for camera, count in zip(short["cameras"], counts):
        camera["distortionCoefficients"] = camera["distortionCoefficients"][:count]
    (tmp_path / "short.json").write_text(json.dumps(short))
    with pytest.raises(RuntimeError, match=rf"distortion coefficients \({counts[0]}\) in the Brown-Conrady camera model "
                                           "must be 8 or 14"):
        oracle.sdk_camera_mapping(frames_of_euroc_size, tmp_path / "short.json", rays, grid)
    print(f"{name}: with the file's own {counts[0]} coefficients the SDK refuses it (must be 8 or 14)")
