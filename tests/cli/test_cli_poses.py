"""``calibration poses``: output poses from ENU to NED on the command line (in Blender's CLI
handler and through the ``bin/calibration`` launcher)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from test_cli import run_launcher

ROOT = Path(__file__).resolve().parents[2]
POSES = ROOT / "examples" / "poses-enu.jsonl"
ENU_TO_NED = np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]], dtype=np.float64)


def _json_run(handler, capfd, *args):
    code = handler([*map(str, args), "--json"])
    out, err = capfd.readouterr()
    return code, json.loads(out), err  # one JSON document, nothing else on stdout


def _matrix(record) -> np.ndarray:
    if "pose" in record:
        return np.array(record["pose"], dtype=np.float64)
    q = record["orientation"]
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    pose = np.eye(4)
    pose[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    pose[:3, 3] = record["position"]
    return pose


def test_poses_example_converts_in_the_handler(extension, tmp_path, capfd):
    handler = extension.blender.cli.cli_handler
    sources = [json.loads(line) for line in POSES.read_text().splitlines()]
    code, report, _err = _json_run(handler, capfd, "poses", POSES, "-o", tmp_path / "ned.jsonl")
    assert code == 0 and report["passed"] and report["files"][0]["poses"] == len(sources)
    full = [json.loads(line) for line in (tmp_path / "ned.jsonl").read_text().splitlines()]
    code, report, _err = _json_run(handler, capfd, "poses", POSES, "-o", tmp_path / "ori.jsonl", "--orientation-only")
    assert code == 0 and report["files"][0]["outputs"] == [str(tmp_path / "ori.jsonl")]
    only = [json.loads(line) for line in (tmp_path / "ori.jsonl").read_text().splitlines()]
    for source, converted, oriented in zip(sources, full, only):
        assert converted["time"] == source["time"] and set(converted) == set(source)
        enu = _matrix(source)
        assert np.abs(_matrix(converted) - ENU_TO_NED @ enu).max() < 1e-12
        expected = enu.copy()
        expected[:3, :3] = ENU_TO_NED[:3, :3] @ enu[:3, :3]
        assert np.abs(_matrix(oriented) - expected).max() < 1e-12
        if "orientation" in converted:
            assert abs(np.linalg.norm(list(converted["orientation"].values())) - 1.0) < 1e-15


def test_a_bad_pose_line_fails_with_its_line_number(extension, tmp_path, capfd):
    handler = extension.blender.cli.cli_handler
    bad = tmp_path / "bad.jsonl"
    lines = POSES.read_text().splitlines()
    lines.insert(2, '{"time": 0.15, "position": [1, 2, 3], "orientation": {"w": 1, "x": 0, "y": "0", "z": 0}}')
    bad.write_text("\n".join(lines) + "\n")
    code, report, _err = _json_run(handler, capfd, "poses", bad, "-o", tmp_path / "ned.jsonl")
    assert code == 1 and report["passed"] is False
    error = report["files"][0]["error"]
    assert error == {"file": "bad.jsonl", "path": "line 3: orientation.y", "message": "must be a number, not str"}
    assert not (tmp_path / "ned.jsonl").exists()
    assert handler(["poses", str(POSES)]) == 2  # -o is required
    assert "required: -o/--output" in capfd.readouterr().err


def test_poses_through_the_launcher(tmp_path):
    job = run_launcher("poses", POSES, "-o", tmp_path / "ned.jsonl")
    assert job.returncode == 0, job.stdout + job.stderr
    assert job.stdout.startswith("OK   ") and "3 poses ENU to NED" in job.stdout
    first = json.loads((tmp_path / "ned.jsonl").read_text().splitlines()[1])
    assert np.abs(np.array(first["pose"]) - ENU_TO_NED @ np.array(json.loads(POSES.read_text().splitlines()[1])["pose"])).max() < 1e-12
