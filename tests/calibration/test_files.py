"""``addon/calibration/files.py``: the one atomic writer's modes (never a symlink target's, never setuid),
stale temp files of killed runs removed and live ones kept, and outputs that cannot be written
refused before the work, naming the output."""

from __future__ import annotations

import contextlib
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from samples import EXAMPLE

from addon.calibration import files
from addon.synthetic import recording
from addon.errors import CalibrationError


@contextlib.contextmanager
def _umask(mask: int):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


@pytest.fixture()
def unwritable(tmp_path):
    """A folder nobody can make a file in: immutable for root (who ignores modes), 0o555 else."""
    folder = tmp_path / "read-only"
    folder.mkdir()
    if os.geteuid() == 0:
        subprocess.run(["chattr", "+i", str(folder)], check=True)
    else:
        folder.chmod(0o555)
    yield folder
    if os.geteuid() == 0:
        subprocess.run(["chattr", "-i", str(folder)], check=True)
    else:
        folder.chmod(0o755)


def _mode(path) -> int:
    return stat.S_IMODE(os.lstat(path).st_mode)


def test_a_symlink_to_a_setuid_file_is_replaced_by_a_file_of_the_umask_default(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("the victim\n")
    victim.chmod(0o4777)
    out = tmp_path / "out.json"
    out.symlink_to(victim)
    with _umask(0o022):
        files.write_text_atomic(out, "{}\n")
    assert not out.is_symlink() and stat.S_ISREG(os.lstat(out).st_mode)
    assert _mode(out) == 0o644 and out.read_text() == "{}\n"
    assert victim.read_text() == "the victim\n" and _mode(victim) == 0o4777


def test_a_replaced_file_keeps_its_permission_bits_only(tmp_path):
    out = tmp_path / "out.yaml"
    out.write_text("old\n")
    out.chmod(0o640)
    files.write_text_atomic(out, "new\n")
    assert _mode(out) == 0o640 and out.read_text() == "new\n"
    out.chmod(0o6755)  # setuid and setgid on a regular file are not carried over
    files.write_text_atomic(out, "newer\n")
    assert _mode(out) == 0o755


def test_new_files_frames_and_images_follow_the_umask(tmp_path):
    for mask in (0o022, 0o027):
        with _umask(mask):
            assert files.current_umask() == mask and os.umask(mask) == mask  # read without changing it
            frame = tmp_path / f"{mask:o}" / "cam0" / "data" / "1000.png"
            recording.write_frame(str(frame), np.full((4, 6), 128, np.uint8))
            files.write_bytes_atomic(tmp_path / f"{mask:o}.bin", b"x")
        assert _mode(frame) == 0o666 & ~mask  # readable by the group (and others with 022)
        assert _mode(tmp_path / f"{mask:o}.bin") == 0o666 & ~mask


def test_a_failed_write_leaves_the_old_file_and_no_temp_file_and_names_the_output(tmp_path):
    out = tmp_path / "out.mkv"
    out.write_bytes(b"old")
    with pytest.raises(CalibrationError) as caught:
        with files.writing(out, keep_extension=True) as temp:
            assert temp.endswith(".tmp.mkv") and os.path.dirname(temp) == str(tmp_path)
            Path(temp).write_bytes(b"half")
            raise OSError(28, "No space left on device")
    assert caught.value.file == "out.mkv" and f"cannot write {out}: no space left on device" in str(caught.value)
    assert out.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["out.mkv"]


def _dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_stale_temp_files_are_removed_and_live_ones_kept(tmp_path):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        time.sleep(0.1)
        names = {
            "dead": f".out.json.calibration-{_dead_pid()}-abcd1234.tmp",
            "dead blend": f".rig.blend.calibration-{_dead_pid()}-abcd1234.tmp.blend@",
            "live": f".out.json.calibration-{sleeper.pid}-abcd1234.tmp",
            "ours": f".out.json.calibration-{os.getpid()}-abcd1234.tmp",
            "reused": f".old.json.calibration-{sleeper.pid}-abcd1234.tmp",  # older than the process of that number
            "not ours": ".out.json.abcd1234.tmp",
        }
        for name in names.values():
            (tmp_path / name).write_text("partial")
        before_sleeper = time.time() - 3600
        os.utime(tmp_path / names["reused"], (before_sleeper, before_sleeper))
        files.write_text_atomic(tmp_path / "other.json", "{}\n")  # the first write into the folder cleans it
        left = sorted(p.name for p in tmp_path.iterdir())
        assert left == sorted([names["live"], names["ours"], names["not ours"], "other.json"])
    finally:
        sleeper.kill()
        sleeper.wait()


def test_outputs_that_cannot_be_written_are_refused_naming_the_output(tmp_path, unwritable):
    target = unwritable / "out.json"
    err = pytest.raises(CalibrationError, files.check_output, target).value
    assert err.file == "out.json" and str(target) in err.message and "cannot be written into" in err.message
    assert list(unwritable.iterdir()) == []
    (tmp_path / "a-folder.json").mkdir()
    assert "is a folder" in pytest.raises(CalibrationError, files.check_output, tmp_path / "a-folder.json").value.message
    (tmp_path / "a-file").write_text("x")
    assert "is not a folder" in pytest.raises(CalibrationError, files.check_output_folder, tmp_path / "a-file" / "sub").value.message
    assert "no folder" in pytest.raises(CalibrationError, files.check_output, tmp_path / "none" / "x.json").value.message
    files.check_output(tmp_path / "none" / "x.png", makes_folder=True)
    err = pytest.raises(CalibrationError, files.check_image_output, tmp_path / "p.xyz", "the preview").value
    assert err.file == "p.xyz" and "the preview" in err.message
    assert "must end in .png" in pytest.raises(CalibrationError, files.check_output, tmp_path / "m.jpg", (".png",),
                                               "the mask").value.message


def _cli(extension, capfd, *args) -> tuple[int, str, float]:
    started = time.perf_counter()
    code = extension.blender.cli.cli_handler([*map(str, args)])
    seconds = time.perf_counter() - started
    out, err = capfd.readouterr()
    return code, out + err, seconds


def test_commands_refuse_an_unwritable_output_before_the_work(extension, tmp_path, unwritable, capfd):
    """convert and report named the input; preview rendered first and then failed on the
    extension; import -o said "internal error ... rig.blend@ ...\\n". Each now fails at once,
    naming the output, with nothing written."""
    import bpy

    calibration = tmp_path / "calibration.json"
    calibration.write_text(EXAMPLE.read_text())
    cases = [("convert", calibration, unwritable / "out.json"),
             ("report", calibration, "-o", unwritable / "page.html"),
             ("preview", calibration, "-o", unwritable / "view.png"),  # a full-size Cycles render otherwise
             ("preview", calibration, "-o", tmp_path / "view.xyz"),
             ("import", calibration, "-o", unwritable / "rig.blend"),
             ("export", tmp_path / "rig.blend", "-o", unwritable / "rig.json"),
             ("undistort", calibration, calibration, "--camera", "0", "-o", unwritable / "sub")]
    assert _cli(extension, capfd, "import", calibration, "-o", tmp_path / "rig.blend")[0] == 0
    for args in cases:
        images_before = len(bpy.data.images)
        code, text, seconds = _cli(extension, capfd, *args)
        output = Path(args[-1])
        assert code == 1, (args, text)
        assert f"cannot write {output}" in text, (args, text)
        assert "internal error" not in text and "\\n" not in text, (args, text)
        assert seconds < 3.0, (args, seconds)  # nothing rendered or converted first
        assert len(bpy.data.images) == images_before, args
    assert list(unwritable.iterdir()) == [] and not (tmp_path / "view.xyz").exists()


def test_import_saves_a_blend_atomically_with_the_output_mode(extension, tmp_path, capfd):
    calibration = tmp_path / "calibration.json"
    calibration.write_text(EXAMPLE.read_text())
    out = tmp_path / "rig.blend"
    out.write_bytes(b"an old scene")
    out.chmod(0o640)
    assert _cli(extension, capfd, "import", calibration, "-o", out)[0] == 0
    assert _mode(out) == 0o640 and extension.blender.binding.rigs(extension.blender.binding.open_blend(str(out)))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calibration.json", "rig.blend"]  # no rig.blend1, no temp
