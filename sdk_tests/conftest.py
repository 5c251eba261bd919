"""The SDK checks' set-up: the repo root on sys.path (the bpy-free core, ``addon/``, for the
camera models) and the recordings' folder, rendered before by ``sdk_tests/recordings.py``.

``SDK_RECORDINGS`` names that folder (``make test-sdk`` sets it); default ``out/sdk``.
"""

from __future__ import annotations

import os
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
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


@dataclass(frozen=True)
class Model:
    """What ``sai-cli calibrate --cam_model <cam_model>`` (SDK 1.54.0) writes, and on what input."""

    cam_model: str
    recording: str  # the recording (RECORDINGS' name) it calibrates
    json_model: str | None  # the calibration.json "model" it writes (None: no "model" at all)
    coefficients: int | None  # how many distortionCoefficients (None: no such field)
    zeros: tuple[int, ...] = ()  # the coefficients it writes as 0 whatever the lens (what the model leaves out)
    seconds: float | None = None  # only the first seconds of the recording (oracle.shortened), the cameras
    # only (--visual_only: on 3 s the IMU phase diverged in one run of two, kb18's to a 546 mm baseline,
    # radtan8's to 4.4 m); None: all of it, the IMU too
    pinhole: bool = False  # that cut undistorted to a pinhole (oracle.shortened(pinhole=True))
    kalibr: str = ""  # what Kalibr's camchain gets: "camera_model/distortion_model", or "refused [i]"
    cameras_only: bool = False  # the whole recording with --visual_only (a cut always is)

    @property
    def visual_only(self) -> bool:
        return self.seconds is not None or self.cameras_only


#: every --cam_model sai-cli calibrate offers, what 1.54.0 writes for it, and the input it runs on:
#: the recordings' own models (the ``calibration`` fixture's runs), ds and eucm on the whole
#: recordings, the others on their first 2 s (60 frames; each 5-15 s instead of 60-120 s), kb18 on
#: the whole recording with the cameras only: its 18 terms are degenerate with the focal lengths on
#: a cut (fitted to 2 s 15-33 px from the truth at the corners; to 3 s, medians of 0.6-1.5 px in four
#: runs and 50-73 px in a fifth, fx 249 and 223 for 345), on 15 s fx 345.0-345.1 in each of 3 runs
MODELS = (
    Model("kb4", "kb4", "kannala-brandt4", 4, kalibr="pinhole/equidistant"),
    Model("pinhole-radtan6", "brown-conrady", "brown-conrady", 8, (6, 7), kalibr="refused [4]"),
    Model("ds", "kb4", "doublesphere", 2, kalibr="ds/none"),
    Model("kb2", "kb4", "kannala-brandt4", 4, (2, 3), 2.0, kalibr="pinhole/equidistant"),
    Model("kb3", "kb4", "kannala-brandt4", 4, (3,), 2.0, kalibr="pinhole/equidistant"),
    Model("kb18", "kb4", "kannala-brandt18", 18, (), kalibr="refused [4]", cameras_only=True),
    # the Brown-Conrady lens is no pinhole (sai-cli's pinhole fit of the whole recording: 496 px
    # reprojection error, its cameras 134 degrees apart): its frames undistorted to the pinhole
    # of the same intrinsics
    Model("pinhole", "brown-conrady", "pinhole", None, (), 2.0, pinhole=True, kalibr="pinhole/none"),
    Model("pinhole-radtan4", "brown-conrady", "brown-conrady", 8, (4, 5, 6, 7), 2.0, kalibr="pinhole/radtan"),
    Model("pinhole-radtan8", "brown-conrady", "brown-conrady", 8, (), 2.0, kalibr="refused [4]"),
    Model("eucm", "kb4", None, None),  # the SDK's defect: no "model", no coefficients (test_models.py)
)
READ = tuple(m for m in MODELS if m.json_model)  # the models the project reads

#: how many ``sai-cli calibrate`` at once (each keeps about one core busy); ``SDK_JOBS`` sets it
JOBS = int(os.environ.get("SDK_JOBS", "2"))


def model_input(recordings_folder: Path, model: Model) -> tuple[Path, object]:
    """The folder ``model`` is calibrated on (made by ``oracle.shortened`` when a cut), and its recording."""
    recording = next(r for r in RECORDINGS if r.name == model.recording)
    folder = _folder(recordings_folder, recording)
    return (oracle.shortened(folder, model.seconds, pinhole=model.pinhole) if model.seconds else folder), recording


@pytest.fixture(scope="session")
def model_runs(recordings_folder) -> dict[str, oracle.CalibrationRun]:
    """``sai-cli calibrate`` with every model of MODELS, ``JOBS`` at a time, the longest first
    (each kept on disk by ``oracle.calibrate``; the recordings' own are the ``calibration``
    fixture's). The cuts are made first, one after the other."""
    inputs = {m.cam_model: model_input(recordings_folder, m) for m in MODELS}
    order = sorted(MODELS, key=lambda m: m.seconds is not None)
    with ThreadPoolExecutor(JOBS) as pool:
        runs = {m.cam_model: pool.submit(oracle.calibrate, *inputs[m.cam_model], m.cam_model, m.visual_only) for m in order}
        return {m: run.result() for m, run in runs.items()}


@pytest.fixture(scope="session", params=READ, ids=lambda m: m.cam_model)
def written(request, model_runs) -> tuple[oracle.CalibrationRun, Model]:
    """A calibration.json sai-cli calibrate wrote, and what it should hold."""
    return model_runs[request.param.cam_model], request.param
