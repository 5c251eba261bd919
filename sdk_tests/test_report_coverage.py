"""The report's coverage (``bin/calibration report CALIB --images ...``: its own corner detection,
bucketed by ``addon/synthetic/coverage.py``) of a recording's frames against the coverage
``sai-cli calibrate`` reported (``--output_json``) for the same recording: within 0.05 for each
camera and each pair.

The report runs in the main venv (Blender's bpy, through ``bin/calibration``) on the recording's
own calibration.json: the coverage needs only camera 0's image size (the SDK's brown-conrady fit
is one the report refuses, "the principal point has no ray"). The SDK's figures and the corners
its calibrator detected (``--report_path``) come from the ``calibration`` fixture's run; it uses
every frame of the recording, and so does this.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from recordings import RECORDINGS

ROOT = Path(__file__).resolve().parents[1]
TOLERANCE = 0.05


def frame_names(folder: Path) -> list[str]:
    """The stereo frames' file names (the same in mav0/cam0/data and mav0/cam1/data), in time order."""
    names = [sorted((folder / "mav0" / f"cam{c}" / "data").glob("*.png"), key=lambda p: int(p.stem)) for c in (0, 1)]
    assert [p.name for p in names[0]] == [p.name for p in names[1]], "cam0 and cam1 hold different frames"
    return [p.name for p in names[0]]


def sdk_corners(run) -> dict[int, tuple[int, int]]:
    """Per camera, what sai-cli's calibrator detected: (frames with corners, corners)."""
    data = json.loads((run.out / "report-data.json").read_text())["data"]
    out = {}
    for frame in data:
        frames, corners = out.get(frame["camera_ind"], (0, 0))
        out[frame["camera_ind"]] = (frames + bool(frame["corner_ids"]), corners + len(frame["corner_ids"]))
    return out


def report_command(folder: Path, out: Path) -> list[str]:
    """``bin/calibration report --json`` of every stereo frame of ``folder`` (cam0's and cam1's
    image of each, in turn: the files' names do not say the camera)."""
    images = [str(folder / "mav0" / f"cam{c}" / "data" / n) for n in frame_names(folder) for c in (0, 1)]
    return [str(ROOT / "bin" / "calibration"), "report", str(folder / "calibration.json"), "--images", *images,
            "--json", "-o", str(out)]


@pytest.fixture(scope="module")
def report_coverages(recordings_folder, tmp_path_factory) -> dict[str, dict]:
    """The report's coverage entries of each recording, by ``cameraInds``: the reports run at
    once (one core each; the corner detection is most of their time)."""
    out = tmp_path_factory.mktemp("report")
    runs = {r.name: subprocess.Popen(report_command(recordings_folder / r.name, out / f"{r.name}.html"),
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for r in RECORDINGS}
    found = {}
    for name, run in runs.items():
        stdout, stderr = run.communicate()
        assert run.returncode in (0, 1), f"{name}: report failed (exit {run.returncode}):\n{stderr[-3000:]}"
        report = json.loads(stdout)["files"][0]["report"]
        found[name] = {tuple(e["cameraInds"]): e for e in report["images"]["coverage"].values()}
    return found


def test_the_reports_coverage_is_the_sdk_calibrates(calibration, report_coverages):
    names = frame_names(calibration.folder)
    ours = report_coverages[calibration.folder.name]
    theirs = {tuple(e["cameraInds"]): e for e in calibration.report["coverage"]}
    detected = sdk_corners(calibration)
    print(f"\n{calibration.folder.name}: coverage, report --images of {len(names)} stereo frames against sai-cli calibrate's: "
          + ", ".join(f"{list(k)} {ours[k]['bucketsCoverage']:.3f}/{theirs[k]['bucketsCoverage']:.3f}"
                      for k in theirs if k in ours)
          + "; corners found " + ", ".join(
              f"cam{c} {ours[(c,)]['corners']} in {ours[(c,)]['frames_with_target']} frames (the SDK's "
              f"{detected.get(c, (0, 0))[1]} in {detected.get(c, (0, 0))[0]})" for c in (0, 1)))
    assert sorted(ours) == sorted(theirs)
    off = {k: ours[k]["bucketsCoverage"] - theirs[k]["bucketsCoverage"] for k in theirs}
    bad = {k: d for k, d in off.items() if not abs(d) <= TOLERANCE}
    assert not bad, f"the report's coverage is more than {TOLERANCE} from sai-cli's: " + ", ".join(
        f"{list(k)} {ours[k]['bucketsCoverage']:.3f} against {theirs[k]['bucketsCoverage']:.3f}" for k in bad)
