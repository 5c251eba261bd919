"""``kill -9`` of ``bin/calibration`` at random (seeded) moments: every output is the old file or
the complete new one (byte-equal to what a full run writes), never part of one; the next run
leaves no temp file behind (``.NAME.calibration-PID-XXXX.tmp`` in the output folder, the killed
runs' ``calibration-blender-user-*`` folders and whatever was in them, Blender's own temp folder
included).

Each command runs once in full (its new output and its time), then is killed twice somewhere in
that time over an old output, then runs once more. Tiny inputs: a 64x40 camera, two frames.
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from samples import EXAMPLE

from addon.calibration import files

ROOT = Path(__file__).resolve().parents[2]
LAUNCHER = ROOT / "bin" / "calibration"
KILLS = 2


def _tiny_calibration(scale: float = 0.05) -> str:
    """The example's first camera at 64x40: a render of it takes milliseconds."""
    doc = json.loads(EXAMPLE.read_text())
    camera = doc["cameras"][0]
    camera.update(imageWidth=round(camera["imageWidth"] * scale), imageHeight=round(camera["imageHeight"] * scale),
                  **{k: camera[k] * scale for k in ("focalLengthX", "focalLengthY", "principalPointX", "principalPointY")})
    doc["cameras"] = [camera]
    return json.dumps(doc, indent=2) + "\n"


class _Runs:
    """``bin/calibration`` in ``folder`` with its own temp folder (``TMPDIR``), to see what a run
    leaves there."""

    def __init__(self, folder: Path, temp: Path):
        self.folder, self.temp = folder, temp
        folder.mkdir()
        temp.mkdir()
        self.env = dict(os.environ, PYTHON=sys.executable, TMPDIR=str(self.temp))
        self.env.pop("BLENDER_USER_RESOURCES", None)

    def start(self, args) -> subprocess.Popen:
        return subprocess.Popen([str(LAUNCHER), *map(str, args)], cwd=self.folder, env=self.env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)

    def run(self, args) -> float:
        started = time.perf_counter()
        process = self.start(args)
        out, err = process.communicate(timeout=300)
        assert process.returncode == 0, (out + err).decode(errors="replace")[-2000:]
        return time.perf_counter() - started

    def kill_at(self, args, delay: float) -> None:
        process = self.start(args)  # bash execs Python: the same process
        time.sleep(delay)
        process.send_signal(signal.SIGKILL)
        process.communicate(timeout=60)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _frames_of(video: bytes, where: Path) -> list[np.ndarray]:
    """The decoded frames of a video (its container holds a muxing id: compared by its pictures)."""
    where.write_bytes(video)
    capture = cv2.VideoCapture(str(where))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    where.unlink()
    return frames


_MADE_AT = re.compile(rb"\d{4}-\d\d-\d\d \d\d:\d\d UTC")
#: a page's numbers, to 12 digits: two runs' pages differed in the last bit of one
#: (widest_field_degrees 135.35220491626882 against 135.3522049162688, Blender 4.5's numpy 1.26 at
#: load 3; numpy's SIMD and scalar loops of a transcendental function can round apart by an ulp,
#: and which elements take which loop follows the array's alignment). This test is about whole
#: files after a kill, not about the last bit of a figure.
_PAGE_NUMBER = re.compile(rb'data-value="(-?\d[\d.eE+-]*)"')


def _page_numbers_to_12_digits(page: bytes) -> bytes:
    return _PAGE_NUMBER.sub(lambda m: b'data-value="%s"' % format(float(m.group(1)), ".12g").encode(), page)


def _same_file(name: str, got: bytes, want: bytes, scratch: Path) -> bool:
    if got == want:
        return True
    if name.endswith(".html"):  # a page says when it was made: runs a minute apart differ there alone
        return _page_numbers_to_12_digits(_MADE_AT.sub(b"", got)) == _page_numbers_to_12_digits(_MADE_AT.sub(b"", want))
    if name.endswith(".mkv"):
        a, b = _frames_of(got, scratch / "a.mkv"), _frames_of(want, scratch / "b.mkv")
        return bool(a) and len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    return False


def _where_they_differ(names, got: dict, want: dict) -> str:
    """For a failure's message: each file's size and the bytes about its first difference."""
    lines = []
    for name in names:
        a, b = got[name], want[name]
        at = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
        lines.append(f"{name}: {len(a)} bytes against {len(b)}, first difference at {at}: "
                     f"{a[max(0, at - 60):at + 60]!r} against {b[max(0, at - 60):at + 60]!r}")
    return "the run after the kills wrote other files than the first: " + "; ".join(lines)


def _temp_files(folder: Path) -> list[str]:
    return sorted(str(p) for p in folder.rglob("*") if files._TEMP_NAME.fullmatch(p.name))


def _setup_convert(runs: _Runs):
    (runs.folder / "in.json").write_text(_tiny_calibration())
    old = {"rig.json": (ROOT / "examples" / "device.json").read_bytes()}
    return ["convert", "in.json", "out/rig.json"], runs.folder / "out", old


def _setup_export(runs: _Runs):
    (runs.folder / "in.json").write_text(_tiny_calibration())
    runs.run(["import", "in.json", "-o", "rig.blend"])
    return ["export", "rig.blend", "-o", "out/rig.json"], runs.folder / "out", {"rig.json": EXAMPLE.read_bytes()}


def _setup_report(runs: _Runs):
    (runs.folder / "in.json").write_text(_tiny_calibration())
    return ["report", "in.json", "-o", "out/page.html"], runs.folder / "out", {"page.html": b"<p>an old page</p>\n"}


def _setup_undistort(runs: _Runs):
    (runs.folder / "in.json").write_text(_tiny_calibration())
    photo = np.random.default_rng(7).integers(0, 255, (40, 64, 3), dtype=np.uint8)
    assert cv2.imwrite(str(runs.folder / "photo.png"), photo)
    ok, old = cv2.imencode(".png", np.zeros((40, 64, 3), np.uint8))
    return (["undistort", "in.json", "photo.png", "--camera", "0", "-o", "out"], runs.folder / "out",
            {"photo.png": old.tobytes()})


def _setup_record(runs: _Runs):
    (runs.folder / "in.json").write_text(_tiny_calibration())
    runs.run(["target", "aprilgrid", "--cols", "4", "--rows", "3", "--tag-size", "0.05", "-o", "target.yaml"])
    return (["record", "in.json", "--target", "target.yaml", "-o", "rec", "--length", "0.5", "--fps", "4",
             "--imu-rate", "50", "--samples", "1"], runs.folder / "rec", {})


SETUPS = {"convert": _setup_convert, "export": _setup_export, "report": _setup_report,
          "undistort": _setup_undistort, "record": _setup_record}


@pytest.mark.parametrize("command", sorted(SETUPS))
def test_kill_leaves_the_old_or_the_new_output_and_the_next_run_no_temp_file(command, tmp_path):
    runs = _Runs(tmp_path / "work", tmp_path / "tmp")
    args, out_folder, old = SETUPS[command](runs)
    out_folder.mkdir(exist_ok=True)
    seconds = runs.run(args)
    new = _snapshot(out_folder)
    assert set(old) <= set(new)
    rng = random.Random(f"kill {command}")
    for trial in range(KILLS):
        if out_folder.exists():  # the old output back (a recording starts from nothing)
            for name in list(_snapshot(out_folder)):
                if name not in old:
                    (out_folder / name).unlink()
        out_folder.mkdir(exist_ok=True)
        for name, data in old.items():
            (out_folder / name).write_bytes(data)
        delay = rng.uniform(0.3, 1.0) * seconds
        runs.kill_at(args, delay)
        after = _snapshot(out_folder)
        for name, data in after.items():
            if files._TEMP_NAME.fullmatch(Path(name).name):
                continue  # the killed run's temp file: the next run's to remove
            assert name in new, (trial, delay, name)
            assert _same_file(name, data, new[name], runs.temp) or data == old.get(name), (trial, delay, name)
    runs.run(args)
    final = _snapshot(out_folder)
    assert set(final) == set(new)
    differ = [name for name in new if not _same_file(name, final[name], new[name], runs.temp)]
    assert not differ, _where_they_differ(differ, final, new)
    assert _temp_files(tmp_path) == []
    assert list(runs.temp.iterdir()) == []  # no user folder, no Blender temp folder, no rig picture


def test_a_user_folder_in_use_is_kept_and_a_dead_runs_removed(tmp_path):
    """The lock of ``tools/blender_session``: a live run's folder (its lock held by another
    process) stays, a killed run's goes at the next start; a folder without a lock file (an
    older version's) is left alone."""
    sys.path.insert(0, str(ROOT / "tools"))
    import blender_session

    script = ("import sys, time; sys.path.insert(0, sys.argv[1]); import blender_session, tempfile;"
              "tempfile.tempdir = sys.argv[2]; print(blender_session.prepare_user_folder(), flush=True); time.sleep(60)")
    live = subprocess.Popen([sys.executable, "-c", script, str(ROOT / "tools"), str(tmp_path)], stdout=subprocess.PIPE,
                            text=True)
    dead = subprocess.Popen([sys.executable, "-c", script, str(ROOT / "tools"), str(tmp_path)], stdout=subprocess.PIPE,
                            text=True)
    try:
        live_folder, dead_folder = Path(live.stdout.readline().strip()), Path(dead.stdout.readline().strip())
        dead.kill()
        dead.wait()
        old_version = tmp_path / (blender_session.USER_FOLDER_PREFIX + "old")
        (old_version / "config").mkdir(parents=True)
        assert live_folder.is_dir() and dead_folder.is_dir()
        removed = blender_session.remove_stale_user_folders(str(tmp_path))
        assert removed == [str(dead_folder)]
        assert live_folder.is_dir() and not dead_folder.exists() and old_version.is_dir()
    finally:
        live.kill()
        live.wait()
    assert blender_session.remove_stale_user_folders(str(tmp_path)) == [str(live_folder)]
