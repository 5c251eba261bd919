"""The SDK checks' set-up: the repo root on sys.path (the bpy-free core, ``addon/``, for the
camera models) and the recordings' folder, rendered before by ``sdk_tests/recordings.py``.

``SDK_RECORDINGS`` names that folder (``make test-sdk`` sets it); default ``out/sdk``.
"""

from __future__ import annotations

import os
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import oracle  # noqa: E402
from recordings import RECORDINGS  # noqa: E402


@pytest.fixture(scope="session")
def recordings_folder() -> Path:
    return Path(os.environ.get("SDK_RECORDINGS", ROOT / "out" / "sdk")).resolve()


def _folder(recordings_folder: Path, recording) -> Path:
    folder = recordings_folder / recording.name
    assert (folder / "data.jsonl").is_file() and (folder / "data.mkv").is_file(), (
        f"{folder} holds no recording: render it first (.venv/bin/python sdk_tests/recordings.py {recordings_folder})")
    return folder


@pytest.fixture(scope="session", params=RECORDINGS, ids=lambda r: r.name)
def recording(request):
    return request.param


@pytest.fixture(scope="session")
def replay(recording, recordings_folder) -> oracle.ReplayRun:
    """The SDK's VIO over the recording, run once per recording."""
    return oracle.replay(_folder(recordings_folder, recording))


@pytest.fixture(scope="session")
def calibration(recording, recordings_folder) -> oracle.CalibrationRun:
    """``sai-cli calibrate`` of the recording, run once per recording."""
    return oracle.calibrate(_folder(recordings_folder, recording), recording)


def calibrate(recordings_folder: Path, name: str, cam_model: str | None = None) -> oracle.CalibrationRun:
    """``sai-cli calibrate`` of recording ``name`` with ``cam_model`` (default: its own; the same
    run as the ``calibration`` fixture's then, kept on disk by ``oracle.calibrate``)."""
    recording = next(r for r in RECORDINGS if r.name == name)
    return oracle.calibrate(_folder(recordings_folder, recording), recording, cam_model)


#: every model sai-cli calibrate writes that the project reads: (recording, --cam_model, the
#: calibration.json model); the recordings' own models are the ``calibration`` fixture's runs
WRITTEN = tuple((r.name, r.cam_model, r.json_model) for r in RECORDINGS) + (("kb4", "ds", "doublesphere"),)


#: the models sai-cli calibrate is asked for beside the recordings' own, on the kb4 recording
OTHER_MODELS = ("ds", "eucm")


@pytest.fixture(scope="session")
def other_models(recordings_folder) -> dict[str, oracle.CalibrationRun]:
    """``sai-cli calibrate --cam_model ds`` and ``eucm`` of the kb4 recording, the two at once
    (each keeps about one core busy: on 2 cores the pair takes the time of one)."""
    with ThreadPoolExecutor(len(OTHER_MODELS)) as pool:
        runs = {m: pool.submit(calibrate, recordings_folder, "kb4", m) for m in OTHER_MODELS}
        return {m: run.result() for m, run in runs.items()}


@pytest.fixture(scope="session", params=WRITTEN, ids=lambda w: f"{w[0]}-{w[1]}")
def written(request, recordings_folder) -> tuple[oracle.CalibrationRun, str]:
    """A calibration.json sai-cli calibrate wrote, and the model it should say."""
    name, cam_model, json_model = request.param
    if cam_model in OTHER_MODELS:
        return request.getfixturevalue("other_models")[cam_model], json_model
    return calibrate(recordings_folder, name, cam_model), json_model


@pytest.fixture(scope="session")
def double_sphere(other_models) -> oracle.CalibrationRun:
    """``sai-cli calibrate --cam_model ds`` of the kb4 recording."""
    return other_models["ds"]
