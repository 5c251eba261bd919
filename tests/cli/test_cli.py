"""The command line, both ways in: the handler Blender calls for ``blender -b -c calibration``
(registered with ``bpy.utils.register_cli_command``) and the ``bin/calibration`` launcher."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from samples import EXAMPLE, MODELS, example, model_document, mutated, same_bits

ROOT = Path(__file__).resolve().parents[2]
LAUNCHER = ROOT / "bin" / "calibration"


def run_launcher(*args, cwd=None):
    env = dict(os.environ, PYTHON=sys.executable)
    env.pop("BLENDER_USER_RESOURCES", None)
    return subprocess.run([str(LAUNCHER), *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd, timeout=600)


KALIBR_MODELS = [("pinhole", 0), ("brown-conrady", 4), ("kannala-brandt4", 4), ("omnidir", 6)]


def _batch(tmp_path: Path, models=MODELS) -> Path:
    folder = tmp_path / "batch"
    folder.mkdir()
    for model, count in models:
        (folder / f"good_{model}_{count}.json").write_text(json.dumps(model_document(model, count)))
    (folder / "truncated.json").write_text(EXAMPLE.read_text()[:700])
    (folder / "typed.json").write_text(json.dumps(mutated(example(), ["cameras", 0, "imageWidth"], "1280")))
    (folder / "unknown_model.json").write_text(json.dumps(mutated(example(), ["cameras", 1, "model"], "fisheye624")))
    return folder


def test_launcher_batch_reports_each_bad_file_and_converts_the_good(tmp_path):
    folder = _batch(tmp_path, KALIBR_MODELS)
    (folder / "rational.json").write_text(json.dumps(model_document("brown-conrady", 8)))
    out = tmp_path / "kalibr"
    job = run_launcher("convert", str(folder), "-o", str(out), "--to", "kalibr")
    assert job.returncode == 1, job.stdout + job.stderr
    lines = [l for l in job.stdout.splitlines() if not l.startswith("WARN")]
    assert len(lines) == len(list(folder.iterdir()))
    # what Kalibr cannot hold of the good files, said: their output frame, the rig's and the cameras' labels
    assert sum("imuToOutput: Kalibr camchain cannot hold it; dropped" in l for l in job.stdout.splitlines()) == 4
    fails = sorted(l for l in lines if l.startswith("FAIL"))
    assert len(fails) == 4
    assert "rational.json: cameras[0].distortionCoefficients" in fails[0]  # no Kalibr equivalent: refused, not dropped
    assert "truncated.json: invalid JSON at line" in fails[1]
    assert "typed.json: cameras[0].imageWidth: must be a whole number" in fails[2]
    assert "unknown_model.json: cameras[1].model: unknown model 'fisheye624'" in fails[3]
    converted = sorted(p.name for p in out.iterdir())
    assert converted == sorted(f"good_{m}_{n}-camchain.yaml" for m, n in KALIBR_MODELS)
    assert job.stderr.strip().endswith("failed")


def test_launcher_json_report_and_validate(tmp_path):
    folder = _batch(tmp_path)
    job = run_launcher("validate", "--json", str(folder / "*.json"))
    assert job.returncode == 1
    report = json.loads(job.stdout)
    assert report["failed"] == 3 and not report["ok"]
    by_name = {Path(f["file"]).name: f for f in report["files"]}
    assert by_name["typed.json"]["error"] == {"file": "typed.json", "path": "cameras[0].imageWidth", "message": "must be a whole number of pixels, not the string '1280'"}
    assert by_name["good_omnidir_6.json"]["ok"] and by_name["good_omnidir_6.json"]["cameras"] == 2
    ok = run_launcher("validate", str(EXAMPLE))
    assert ok.returncode == 0 and ok.stdout.startswith("OK")


def test_launcher_json_kalibr_json_is_lossless(tmp_path):
    source = model_document("kannala-brandt4", 4)
    del source["deviceModel"]
    for camera in source["cameras"]:
        del camera["serialNumber"]
    del source["imuToOutput"]  # Kalibr has no output frame
    (tmp_path / "in.json").write_text(json.dumps(source))
    first = run_launcher("convert", tmp_path / "in.json", tmp_path / "rig-camchain.yaml")
    assert first.returncode == 0, first.stdout + first.stderr
    second = run_launcher("convert", tmp_path / "rig-camchain.yaml", tmp_path / "back.json")
    assert second.returncode == 0, second.stdout + second.stderr
    assert same_bits(json.loads((tmp_path / "back.json").read_text()), source)


def test_launcher_import_export_blend(tmp_path):
    blend = tmp_path / "rig.blend"
    job = run_launcher("import", EXAMPLE, "-o", blend)
    assert job.returncode == 0, job.stdout + job.stderr
    assert blend.exists()
    job = run_launcher("export", blend, "-o", tmp_path / "out.json")
    assert job.returncode == 0, job.stdout + job.stderr
    assert same_bits(json.loads((tmp_path / "out.json").read_text()), example())
    bad = run_launcher("export", tmp_path / "missing.blend", "-o", tmp_path / "x.json")
    assert bad.returncode == 1 and "missing.blend: no such file" in bad.stdout


def test_compose_stereo_with_as_designed_imu_extrinsics(tmp_path):
    device = model_document("kannala-brandt4", 4)
    designed = example()
    (tmp_path / "device.json").write_text(json.dumps(device))
    (tmp_path / "designed.json").write_text(json.dumps(designed))
    job = run_launcher("compose", tmp_path / "device.json", tmp_path / "designed.json", "-o", tmp_path / "out.json")
    assert job.returncode == 0, job.stdout + job.stderr
    out = json.loads((tmp_path / "out.json").read_text())
    d0, d1 = (np.array(c["imuToCamera"]) for c in device["cameras"])
    o0, o1 = (np.array(c["imuToCamera"]) for c in out["cameras"])
    assert same_bits(out["cameras"][0]["imuToCamera"], designed["cameras"][0]["imuToCamera"])
    # the stereo extrinsic T_0->1 is the device's, exactly as the manual composes it
    assert np.abs(o1 @ np.linalg.inv(o0) - d1 @ np.linalg.inv(d0)).max() < 1e-12
    assert np.abs(o1 - (d1 @ np.linalg.inv(d0)) @ np.array(designed["cameras"][0]["imuToCamera"])).max() < 1e-12
    assert same_bits(out["imuToOutput"], designed["imuToOutput"])
    assert out["cameras"][1]["serialNumber"] == "SN-0001"  # per-device fields kept


def test_check_against_the_manuals_limits(tmp_path):
    reference = example()
    close = example()
    close["cameras"][0]["imuToCamera"][0][3] += 0.002  # 2 mm
    far = example()
    far["cameras"][1]["imuToCamera"][1][3] += 0.01  # 1 cm at a 14 cm lever arm: over 5 %
    for name, doc in (("ref.json", reference), ("close.json", close), ("far.json", far)):
        (tmp_path / name).write_text(json.dumps(doc))
    job = run_launcher("check", tmp_path / "close.json", tmp_path / "far.json", "--reference", tmp_path / "ref.json", "--json")
    assert job.returncode == 1
    files = {Path(f["file"]).name: f for f in json.loads(job.stdout)["files"]}
    assert files["close.json"]["ok"] and not files["far.json"]["ok"]
    assert files["far.json"]["error"]["path"] == "cameras[1].imuToCamera"
    assert files["close.json"]["cameras"][0]["translationErrorM"] == pytest.approx(0.002, abs=1e-9)


def test_blender_cli_command_handler(extension, tmp_path, capsys):
    """The handler that `blender -b -c calibration` runs: registered under that name."""
    import bpy

    registered = {}
    original = bpy.utils.register_cli_command

    def record(name, handler):
        registered[name] = handler
        return original(name, handler)

    bpy.utils.register_cli_command = record
    try:
        bpy.ops.preferences.addon_disable(module=extension.__name__)
        bpy.ops.preferences.addon_enable(module=extension.__name__)
    finally:
        bpy.utils.register_cli_command = original
    handler = registered["calibration"]
    assert handler(["--help"]) == 0
    text = capsys.readouterr().out
    for sub in ("validate", "convert", "compose", "check", "import", "export"):
        assert sub in text
    folder = _batch(tmp_path)
    assert handler(["validate", str(folder)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert sum(l.startswith("OK") for l in lines) == len(MODELS) and sum(l.startswith("FAIL") for l in lines) == 3
    assert handler(["convert", str(EXAMPLE), str(tmp_path / "x.json")]) == 0
    assert same_bits(json.loads((tmp_path / "x.json").read_text()), example())


def test_target_from_a_measured_width(tmp_path):
    out = tmp_path / "aprilgrid.yaml"
    job = run_launcher("target", "aprilgrid", "--cols", 6, "--rows", 6, "--measured-width", 0.3051, "-o", out)
    assert job.returncode == 0, job.stdout + job.stderr
    import yaml

    data = yaml.safe_load(out.read_text())
    assert data["target_type"] == "aprilgrid" and data["tagCols"] == 6 and data["tagSpacing"] == 0.3
    assert data["tagSize"] == pytest.approx(0.3051 / 8.1, rel=1e-15)  # the manual: width = 8.1 x tagSize
    checker = run_launcher("target", "checkerboard", "--cols", 7, "--rows", 6, "--spacing", 0.04, "-o", tmp_path / "checker.yaml")
    assert checker.returncode == 0
    both = run_launcher("validate", out, tmp_path / "checker.yaml")
    assert both.returncode == 0 and "AprilGrid 6x6" in both.stdout and "checkerboard 7x6" in both.stdout
    bad = run_launcher("target", "aprilgrid", "--cols", 6, "--rows", 6, "-o", tmp_path / "bad.yaml")
    assert bad.returncode == 1 and "tagSize: give either --tag-size or --measured-width" in bad.stdout
    assert not (tmp_path / "bad.yaml").exists()


def test_rectify_subcommand(tmp_path):
    out = tmp_path / "rectified.json"
    job = run_launcher("rectify", EXAMPLE, out, "--alpha", 0.5)
    assert job.returncode == 0, job.stdout + job.stderr
    rectified = json.loads(out.read_text())
    cam0, cam1 = rectified["cameras"]
    assert cam0["model"] == cam1["model"] == "pinhole" and cam0["distortionCoefficients"] == []
    assert cam0["focalLengthX"] == cam1["focalLengthX"] == cam0["focalLengthY"]
    stereo = np.array(cam1["imuToCamera"]) @ np.linalg.inv(np.array(cam0["imuToCamera"]))
    assert np.abs(stereo[:3, :3] - np.eye(3)).max() < 1e-12 and np.abs(stereo[1:3, 3]).max() < 1e-12
    assert same_bits(rectified["imuToOutput"], example()["imuToOutput"])
    (tmp_path / "mono.json").write_text(json.dumps({**example(), "cameras": example()["cameras"][:1]}))
    bad = run_launcher("rectify", tmp_path / "mono.json", tmp_path / "x.json")
    assert bad.returncode == 1 and "mono.json: cameras:" in bad.stdout and not (tmp_path / "x.json").exists()
    # coefficients the models cannot evaluate in float64: refused naming the coefficient, not an
    # internal error (LinAlgError), and no numpy warning on stderr
    extreme = tmp_path / "extreme.json"
    extreme.write_text(json.dumps(mutated(example(), ["cameras", 0, "distortionCoefficients"], [1e308] * 4)))
    bad = run_launcher("rectify", extreme, tmp_path / "x.json")
    assert bad.returncode == 1 and not (tmp_path / "x.json").exists()
    assert bad.stdout == (f"FAIL {extreme}: cameras[0].distortionCoefficients[0]: kannala-brandt4 coefficient 0 cannot be "
                          "evaluated in float64 beyond 1e+150 in magnitude (the camera models multiply coefficients in "
                          "pairs), got 1e+308\n")
    assert bad.stderr == "0 ok, 1 failed\n"


def test_preview_subcommand(tmp_path):
    out = tmp_path / "cam1.png"
    job = run_launcher("preview", EXAMPLE, "--camera", 1, "--scale", 0.05, "--samples", 1, "-o", out)
    assert job.returncode == 0, job.stdout + job.stderr
    import cv2

    image = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert image.shape[:2] == (40, 64)
    bad = run_launcher("preview", EXAMPLE, "--camera", 5, "-o", tmp_path / "x.png")
    assert bad.returncode == 1 and "calibration.json: " in bad.stdout and not (tmp_path / "x.png").exists()


def test_a_folder_of_one_file_converts_into_a_folder(extension, tmp_path, capsys):
    """A folder (or glob) names a set of files, so -o is a folder even when the set holds one;
    an -o that is a file is a usage error, with nothing written and no traceback."""
    folder = tmp_path / "calib"
    folder.mkdir()
    (folder / "rig.json").write_text(EXAMPLE.read_text())
    out = tmp_path / "kalibr"
    handler = extension.blender.cli.cli_handler
    for inputs in ([str(folder)], [str(folder / "*.json")]):
        assert handler(["convert", *inputs, "-o", str(out), "--to", "kalibr"]) == 0
        assert sorted(p.name for p in out.iterdir()) == ["rig-camchain.yaml"]
    capsys.readouterr()
    taken = tmp_path / "taken"
    taken.write_text("mine")
    for command in (["convert", str(folder), "-o", str(taken), "--to", "kalibr"], ["rectify", str(folder), "-o", str(taken)]):
        assert handler(command) == 2
        assert f"-o {taken} is a file, but the outputs of a folder or glob go into a folder" in capsys.readouterr().err
        assert taken.read_text() == "mine"


def _json_run(handler, capfd, *args):
    code = handler([*map(str, args), "--json"])
    out, err = capfd.readouterr()
    report = json.loads(out)  # one JSON document, nothing else on stdout
    return code, report, err


def test_every_subcommand_prints_one_json_document(extension, tmp_path, capfd):
    """--json: stdout is exactly one JSON document for every subcommand, Blender's own log
    lines ("Read blend", "Saved", render progress) go to stderr; `passed` says how it went."""
    handler = extension.blender.cli.cli_handler
    rig_blend = tmp_path / "rig.blend"
    runs = [
        (0, ["validate", EXAMPLE]),
        (0, ["convert", EXAMPLE, tmp_path / "rig-camchain.yaml"]),
        (0, ["compose", ROOT / "examples" / "device.json", ROOT / "examples" / "as-designed.json", "-o", tmp_path / "merged.json"]),
        (0, ["check", ROOT / "examples" / "as-designed.json", "--reference", ROOT / "examples" / "device.json", "--indoor"]),
        (1, ["check", ROOT / "examples" / "as-designed.json", "--reference", ROOT / "examples" / "device.json"]),
        (0, ["rectify", EXAMPLE, tmp_path / "rectified.json"]),
        (0, ["target", "aprilgrid", "--cols", "6", "--rows", "6", "--tag-size", "0.088", "-o", tmp_path / "grid.yaml"]),
        (0, ["import", EXAMPLE, "-o", rig_blend]),
        (0, ["export", rig_blend, "-o", tmp_path / "exported.json"]),
        (0, ["preview", EXAMPLE, "--scene", rig_blend, "--scale", "0.04", "--samples", "1", "-o", tmp_path / "p.png"]),
        (0, ["report", EXAMPLE, "--base", ROOT / "examples" / "as-designed.json", "--indoor", "-o", tmp_path / "r.html",
             "--picture-size", "64x40"]),
        (1, ["report", EXAMPLE, "--base", ROOT / "examples" / "as-designed.json", "-o", tmp_path / "r.html"]),
        (2, ["convert", EXAMPLE]),  # usage: IN OUT
        (2, ["rectify", EXAMPLE, "--alpha", "lots", tmp_path / "r.json"]),
    ]
    for expected, args in runs:
        code, report, err = _json_run(handler, capfd, *args)
        assert code == expected, (args, report, err)
        assert report["passed"] is (code == 0), args
        if code == 2:
            assert report["usage_error"] and report["files"] == []
        else:
            assert report["files"], args
    # the imported file's own text, byte for byte; --reformat writes the add-on's layout
    assert (tmp_path / "exported.json").read_text() == EXAMPLE.read_text()
    code, _report, _err = _json_run(handler, capfd, "export", rig_blend, "-o", tmp_path / "reformatted.json", "--reformat")
    assert code == 0 and (tmp_path / "reformatted.json").read_text() != EXAMPLE.read_text()
    assert same_bits(json.loads((tmp_path / "reformatted.json").read_text()), example())


def test_usage_errors_exit_2_and_explain(extension, capfd):
    handler = extension.blender.cli.cli_handler
    assert handler(["convert", str(EXAMPLE)]) == 2
    out, err = capfd.readouterr()
    assert out == "" and "give IN OUT" in err
    assert handler(["frobnicate"]) == 2
    assert "invalid choice: 'frobnicate'" in capfd.readouterr().err


def test_a_batch_of_hostile_files_converts_the_good_ones(extension, tmp_path, capfd):
    """FIFOs, devices, huge and deeply nested files, names with a newline or bytes that are not
    UTF-8: each is one file's one-line error, the good files are converted, exit 1."""
    folder = tmp_path / "batch"
    folder.mkdir()
    (folder / "good.json").write_text(EXAMPLE.read_text())
    (folder / "also good-camchain.yaml").write_text((ROOT / "tests" / "data" / "formats" / "euroc_kalibr_imucam_chain_openvins.yaml").read_text())
    os.mkfifo(folder / "fifo.json")
    (folder / "zero.json").symlink_to("/dev/zero")
    (folder / "deep.json").write_text("[" * 100000 + "]" * 100000)
    (folder / "huge.json").write_text(EXAMPLE.read_text().replace("1280", "9" * 5000, 1))
    (folder / "new\nline.json").write_text("{")
    (folder / os.fsdecode(b"bad-\xff.json")).write_text("{")
    (folder / "big.yaml").write_bytes(b"#" * 3_000_000)
    out = tmp_path / "out"
    handler = extension.blender.cli.cli_handler
    assert handler(["convert", str(folder), "-o", str(out), "--to", "kalibr", "--max-size", "2"]) == 1
    stdout, _ = capfd.readouterr()
    lines = [line for line in stdout.splitlines() if not line.startswith("WARN")]  # good.json's imuToOutput
    assert len(lines) == 9, lines  # one line per file, the newline in a name escaped
    by_start = sorted(line.split(" ", 1)[0] for line in lines)
    assert by_start == ["FAIL"] * 7 + ["OK"] * 2
    assert sorted(p.name for p in out.iterdir()) == ["also good-camchain.yaml".replace(".yaml", "") + "-camchain.yaml", "good-camchain.yaml"]
    text = "\n".join(lines)
    assert "new\\nline.json" in text and "bad-\\udcff.json" in text
    assert "not a regular file (a FIFO)" in text and "not a regular file (a character device)" in text
    assert "nested more than 64 levels" in text and "5000 digits" in text and "over the input limit of 2097152 bytes" in text
    assert "Traceback" not in text
    code, report, _ = _json_run(handler, capfd, "validate", folder, "--max-size", "2")
    assert code == 1 and report["failed"] == 7 and not report["passed"]


def test_glob_does_not_follow_symlink_loops_and_bad_output_folders_are_refused(extension, tmp_path, capfd):
    folder = tmp_path / "calib"
    (folder / "a" / "b").mkdir(parents=True)
    (folder / "a" / "b" / "rig.json").write_text(EXAMPLE.read_text())
    (folder / "a" / "b" / "loop").symlink_to(folder, target_is_directory=True)
    handler = extension.blender.cli.cli_handler
    assert handler(["validate", str(folder / "**" / "*.json")]) == 0
    assert capfd.readouterr().out.count("OK") == 1
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert handler(["convert", str(folder), "-o", str(blocker / "sub"), "--to", "kalibr"]) == 1
    out = capfd.readouterr().out
    assert f"cannot write {blocker / 'sub'}: {blocker} is not a folder" in out and "Traceback" not in out


def test_an_internal_error_is_one_files_error_and_the_batch_goes_on(extension, tmp_path, capfd, monkeypatch):
    """A bug of ours in one file (here a reader made to fail) is that file's one-line error,
    the others go on; --debug adds the traceback on stderr."""
    import importlib

    batch = importlib.import_module(extension.__name__ + ".addon.batch")
    real = batch.load_any

    def flaky(path, fmt=None, warnings=None):
        if "bad" in os.path.basename(path):
            raise TypeError("simulated bug")
        return real(path, fmt, warnings)

    monkeypatch.setattr(batch, "load_any", flaky)
    for name in ("a.json", "bad.json", "c.json"):
        (tmp_path / name).write_text(EXAMPLE.read_text())
    handler = extension.blender.cli.cli_handler
    assert handler(["convert", str(tmp_path / "*.json"), "-o", str(tmp_path / "out"), "--to", "json"]) == 1
    out, err = capfd.readouterr()
    assert "FAIL" in out and "internal error, please report it: TypeError: simulated bug" in out
    assert out.count("OK") == 2 and "Traceback" not in out + err
    assert handler(["validate", str(tmp_path / "bad.json"), "--debug"]) == 1
    assert "Traceback" in capfd.readouterr().err


def test_a_warning_is_a_line_of_its_own_and_in_the_json():
    from addon import batch

    result = batch.FileResult("a.json", True, "json", outputs=["b.yaml"], warnings=["x dropped", "y\nz"])
    assert result.line().splitlines() == ["OK   a.json -> b.yaml", "WARN a.json: x dropped", "WARN a.json: y\\nz"]
    assert result.to_json()["warnings"] == ["x dropped", "y\nz"]
    assert batch.FileResult("c.json", True).to_json()["warnings"] == []


# --------------------------------------------------------------------------------------------
# the batch contract: distinct outputs, usage errors, a closed pipe, the command's name


def _one_json_usage_error(handler, capfd, *args) -> str:
    """Run with --json, expect exit 2 and one JSON document with the usage error; returns it."""
    code, report, _err = _json_run(handler, capfd, *args)
    assert code == 2, (args, report)
    assert report["passed"] is False and report["files"] == [], args
    return report["usage_error"]


def test_max_size_is_mib_and_a_bad_value_is_a_usage_error(extension, tmp_path, capfd):
    """nan, inf, 1e400 (inf as a float), negative, zero, a limit under one byte, over the ceiling:
    exit 2 with the usage error, no traceback; the value is MiB (2^20 bytes) and lasts one run."""
    handler = extension.blender.cli.cli_handler
    for value in ("nan", "inf", "1e400", "-1", "0", "1e-9", "2000", "lots"):
        message = _one_json_usage_error(handler, capfd, "validate", EXAMPLE, "--max-size", value)
        assert message.startswith(f"argument --max-size: '{value}'"), message
        assert handler(["validate", str(EXAMPLE), "--max-size", value]) == 2
        out, err = capfd.readouterr()
        assert out == "" and "--max-size" in err and "Traceback" not in err
    size = EXAMPLE.stat().st_size
    assert handler(["validate", str(EXAMPLE), "--max-size", "0.001"]) == 1  # 1048 bytes
    assert f"{size} bytes, over the input limit of 1048 bytes" in capfd.readouterr().out
    assert handler(["validate", str(EXAMPLE)]) == 0  # the default again: 16 MiB
    assert handler(["validate", "--help"]) == 0
    assert "default 16 MiB" in " ".join(capfd.readouterr().out.split())


def test_an_output_naming_one_file_with_several_inputs_is_a_usage_error(extension, tmp_path, capfd):
    """rectify examples/ -o OUT/r.json once made r.json a folder and wrote two inputs into one
    file; a file name as -o with several inputs (or a folder or glob) is a usage error, and
    nothing is written or made."""
    handler = extension.blender.cli.cli_handler
    blocker = tmp_path / "taken.txt"
    blocker.write_text("mine")
    cases = [
        (["rectify", ROOT / "examples", "-o", tmp_path / "OUT" / "r.json"], "names a file, but the outputs of 5 inputs"),
        (["convert", EXAMPLE, ROOT / "examples" / "device.json", "-o", tmp_path / "one-camchain.yaml", "--to", "kalibr"],
         "names a file, but the outputs of 2 inputs"),
        (["convert", ROOT / "examples" / "stereo", "-o", tmp_path / "one.json", "--to", "json"],
         "names a file, but the outputs of a folder or glob"),
        (["convert", EXAMPLE, ROOT / "examples" / "device.json", "-o", blocker, "--to", "json"], "is a file"),
        (["export", tmp_path / "a.blend", tmp_path / "b.blend", "-o", tmp_path / "rigs.json"], "names a file"),
        (["undistort", ROOT / "examples" / "stereo" / "calibration.json", "--camera", "0",
          ROOT / "examples" / "stereo" / "left.png", "-o", tmp_path / "left.png"], "names a file"),
    ]
    for args, says in cases:
        message = _one_json_usage_error(handler, capfd, *args)
        assert says in message and "give a folder" in message, message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.txt"] and blocker.read_text() == "mine"


def _two_rigs_of_one_name(tmp_path: Path) -> tuple[Path, dict, dict]:
    """``tmp_path/in/a/calibration.json`` and ``tmp_path/in/b/calibration.json``, different rigs."""
    first, second = example(), json.loads((ROOT / "examples" / "stereo" / "calibration.json").read_text())
    for folder, doc in (("a", first), ("b", second)):
        (tmp_path / "in" / folder).mkdir(parents=True)
        (tmp_path / "in" / folder / "calibration.json").write_text(json.dumps(doc))
    return tmp_path / "in", first, second


def test_inputs_of_one_name_in_different_folders_get_their_own_outputs(extension, tmp_path, capfd):
    """The input tree is mirrored under -o, relative to the inputs' common folder, for convert,
    rectify, undistort and export: no output is lost to another of the same name."""
    handler = extension.blender.cli.cli_handler
    inputs, first, second = _two_rigs_of_one_name(tmp_path)
    code, report, _ = _json_run(handler, capfd, "convert", inputs, "-o", tmp_path / "kalibr", "--to", "kalibr")
    assert code == 0 and [f["outputs"] for f in report["files"]] == [
        [str(tmp_path / "kalibr" / "a" / "calibration-camchain.yaml")], [str(tmp_path / "kalibr" / "b" / "calibration-camchain.yaml")]]
    for folder, doc in (("a", first), ("b", second)):
        assert handler(["convert", str(tmp_path / "kalibr" / folder / "calibration-camchain.yaml"), str(tmp_path / f"{folder}.json")]) == 0
        back = json.loads((tmp_path / f"{folder}.json").read_text())
        assert same_bits(back["cameras"][1]["imuToCamera"], doc["cameras"][1]["imuToCamera"])
    capfd.readouterr()
    code, report, _ = _json_run(handler, capfd, "rectify", inputs / "a" / "calibration.json", inputs / "b" / "calibration.json",
                                "-o", tmp_path / "rectified")
    assert code == 0
    rectified = [json.loads((tmp_path / "rectified" / f / "calibration-rectified.json").read_text()) for f in "ab"]
    assert rectified[0]["cameras"][0]["focalLengthX"] != rectified[1]["cameras"][0]["focalLengthX"]
    stereo = ROOT / "examples" / "stereo"
    for folder in ("l", "r"):
        (tmp_path / "photos" / folder).mkdir(parents=True)
    (tmp_path / "photos" / "l" / "frame.png").write_bytes((stereo / "left.png").read_bytes())
    (tmp_path / "photos" / "r" / "frame.png").write_bytes((stereo / "right.png").read_bytes())
    code, report, _ = _json_run(handler, capfd, "undistort", stereo / "calibration.json", "--camera", "0",
                                tmp_path / "photos" / "l" / "frame.png", tmp_path / "photos" / "r" / "frame.png",
                                "-o", tmp_path / "undistorted")
    assert code == 0
    written = [(tmp_path / "undistorted" / f / "frame.png").read_bytes() for f in "lr"]
    assert written[0] != written[1]
    for folder in "ab":
        assert handler(["import", str(inputs / folder / "calibration.json"), "-o", str(inputs / folder / "rig.blend")]) == 0
    capfd.readouterr()
    code, report, _ = _json_run(handler, capfd, "export", inputs / "*" / "rig.blend", "-o", tmp_path / "exported")
    assert code == 0
    for folder, doc in (("a", first), ("b", second)):
        assert same_bits(json.loads((tmp_path / "exported" / folder / "rig.json").read_text()), doc)


def test_two_inputs_that_would_write_one_output_both_fail_and_nothing_is_written(extension, tmp_path, capfd):
    """rig.json and rig.yaml convert to one rig-camchain.yaml; a two-camera rig.json to ROS
    writes rig_cam0.yaml, as rig_cam0.json does: each such input fails naming the other, before
    anything is written, and the other inputs go on. An output that is another input of the run
    (it would be replaced) fails too."""
    handler = extension.blender.cli.cli_handler
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "rig.json").write_text(EXAMPLE.read_text())
    kalibr_text = (ROOT / "tests" / "data" / "formats" / "euroc_kalibr_imucam_chain_openvins.yaml").read_text()
    (folder / "rig.yaml").write_text(kalibr_text)
    (folder / "other.json").write_text(EXAMPLE.read_text())
    out = tmp_path / "out"
    code, report, _ = _json_run(handler, capfd, "convert", folder, "-o", out, "--to", "kalibr")
    assert code == 1 and report["failed"] == 2
    files = {Path(f["file"]).name: f for f in report["files"]}
    target = out / "rig-camchain.yaml"
    for name, other in (("rig.json", "rig.yaml"), ("rig.yaml", "rig.json")):
        error = files[name]["error"]
        assert error["file"] == name and error["path"] == "-o"
        assert error["message"].startswith(f"{target} would also be the output of {folder / other}: refused"), error
    assert sorted(p.name for p in out.iterdir()) == ["other-camchain.yaml"]
    code, report, _ = _json_run(handler, capfd, "rectify", folder / "rig.json", folder / "rig.yaml", "-o", tmp_path / "rect")
    assert code == 1 and report["failed"] == 2 and not (tmp_path / "rect").exists()

    ros = tmp_path / "ros"
    ros.mkdir()
    (ros / "rig.json").write_text(EXAMPLE.read_text())  # two cameras: rig_cam0.yaml, rig_cam1.yaml
    (ros / "rig_cam0.json").write_text(json.dumps({**example(), "cameras": example()["cameras"][:1]}))
    assert handler(["convert", str(ros), "-o", str(tmp_path / "ros-out"), "--to", "ros"]) == 1
    lines = capfd.readouterr().out.splitlines()
    assert len(lines) == 2 and all(line.startswith("FAIL") for line in lines), lines
    assert f"would also be the output of {ros / 'rig_cam0.json'}" in lines[0]
    assert not (tmp_path / "ros-out").exists()  # not even rig_cam1.yaml, nor the folder

    same = tmp_path / "same"
    same.mkdir()
    (same / "a.json").write_text(EXAMPLE.read_text())
    (same / "a-camchain.yaml").write_text(kalibr_text)
    code, report, _ = _json_run(handler, capfd, "convert", same, "-o", same, "--to", "kalibr")
    files = {Path(f["file"]).name: f for f in report["files"]}
    assert code == 1 and "is another input of this run" in files["a.json"]["error"]["message"]
    assert (same / "a-camchain.yaml").read_text() == kalibr_text and files["a-camchain.yaml"]["ok"]


def _run_into_closed_pipe(*args):
    """bin/calibration with stdout a pipe whose reader has already gone (as ``| head -c 0``)."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    env = dict(os.environ, PYTHON=sys.executable)
    env.pop("BLENDER_USER_RESOURCES", None)
    try:
        return subprocess.run([str(LAUNCHER), *map(str, args)], stdout=write_end, stderr=subprocess.PIPE,
                              text=True, env=env, timeout=600)
    finally:
        os.close(write_end)


def test_a_closed_stdout_ends_quietly(tmp_path):
    """validate --json ... | head: no BrokenPipeError traceback, nothing on stderr, exit 141
    (128 + SIGPIPE, as a shell reports for cat), text and JSON; the work itself is done."""
    folder, _first, _second = _two_rigs_of_one_name(tmp_path)
    for args in (["validate", "--json", folder], ["convert", folder, "-o", tmp_path / "out", "--to", "json"]):
        job = _run_into_closed_pipe(*args)
        assert (job.returncode, job.stderr) == (141, ""), (args, job.stderr)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a", "b"]
    # a real `| head -c 10`, with far more output (about 1 MB) than the pipe holds
    text = EXAMPLE.read_text()
    for index in range(1500):
        (folder / f"copy{index:04d}-{'x' * 200}.json").write_text(text)
    env = dict(os.environ, PYTHON=sys.executable)
    env.pop("BLENDER_USER_RESOURCES", None)
    job = subprocess.run(["bash", "-c", f'"{LAUNCHER}" validate --json "{folder}" | head -c 10; exit "${{PIPESTATUS[0]}}"'],
                         capture_output=True, text=True, env=env, timeout=600)
    assert (job.returncode, job.stdout, job.stderr) == (141, '{\n  "passe', "")


def test_usage_lines_name_the_command_as_it_was_typed(extension, capfd):
    env = dict(os.environ, PYTHON=sys.executable)
    env.pop("BLENDER_USER_RESOURCES", None)
    job = subprocess.run(["bin/calibration", "convert", str(EXAMPLE)], capture_output=True, text=True, env=env, cwd=ROOT,
                         timeout=600)
    assert job.returncode == 2 and job.stderr == "bin/calibration convert: error: give IN OUT, or IN... -o OUT\n"
    job = subprocess.run(["bin/calibration", "validate", "--max-size", "nan", "x.json"], capture_output=True, text=True,
                         env=env, cwd=ROOT, timeout=600)
    assert job.returncode == 2 and job.stderr.startswith("usage: bin/calibration validate [-h]")
    assert "bin/calibration validate: error: argument --max-size" in job.stderr and "blender" not in job.stderr
    handler = extension.blender.cli.cli_handler  # what Blender runs keeps its own name
    assert handler(["--help"]) == 0
    assert capfd.readouterr().out.startswith("usage: blender -b -c calibration [-h]")
    assert handler(["convert", "--help"]) == 0
    text = " ".join(capfd.readouterr().out.split())
    assert "the inputs' tree is mirrored under it" in text and "141 stdout closed early" in text


def test_convert_warns_of_every_value_the_target_cannot_hold(extension, tmp_path, capfd):
    """No silent drop: each value a conversion cannot carry is a WARN line (a ``warnings`` entry
    with --json) naming the field; the conversion passes (exit 0). The time shift goes through
    Kalibr and back exactly."""
    handler = extension.blender.cli.cli_handler
    source = example()
    source["cameras"][0]["imuToCameraShiftSeconds"] = 0.0099912345678912
    source["cameras"][1]["imuToCameraShiftSeconds"] = -0.0
    (tmp_path / "in.json").write_text(json.dumps(source))
    assert handler(["convert", str(tmp_path / "in.json"), str(tmp_path / "rig-stereo.yaml")]) == 0
    lines = capfd.readouterr()[0].splitlines()
    assert lines[0].startswith("OK   ") and lines[1:] == [f"WARN {tmp_path / 'in.json'}: {w}" for w in (
        "imuToOutput: OpenCV stereo YAML cannot hold it; dropped",
        "cameras[0].imuToCameraShiftSeconds: OpenCV stereo YAML cannot hold it; dropped",
        "cameras[1].imuToCameraShiftSeconds: OpenCV stereo YAML cannot hold it; dropped",
        "cameras[0].imuToCamera: OpenCV stereo YAML cannot hold it (it holds cam0 -> cam1 alone, R and T); dropped")]
    code, report, _err = _json_run(handler, capfd, "convert", tmp_path / "in.json", tmp_path / "rig_camera_info.yaml")
    assert code == 0 and report["passed"] is True
    assert report["files"][0]["warnings"] == [  # one file per camera, imuToOutput said once
        "imuToOutput: ROS camera_info cannot hold it; dropped",
        "cameras[0].imuToCameraShiftSeconds: ROS camera_info cannot hold it; dropped",
        "cameras[0].imuToCamera: ROS camera_info cannot hold it (it has no IMU); dropped",
        "cameras[1].imuToCameraShiftSeconds: ROS camera_info cannot hold it; dropped",
        "cameras[1].imuToCamera: ROS camera_info cannot hold it (it has no IMU); dropped"]
    code, report, _err = _json_run(handler, capfd, "convert", tmp_path / "in.json", tmp_path / "one_camera_info.yaml",
                                   "--camera", "1")
    assert code == 0 and report["files"][0]["warnings"][0] == (
        "cameras[0]: ROS camera_info holds one camera (--camera 1 written); dropped")
    code, report, _err = _json_run(handler, capfd, "convert", tmp_path / "in.json", tmp_path / "rig-camchain.yaml")
    assert code == 0 and report["files"][0]["warnings"] == ["imuToOutput: Kalibr camchain cannot hold it; dropped"]
    code, report, _err = _json_run(handler, capfd, "convert", tmp_path / "rig-camchain.yaml", tmp_path / "back.json")
    assert code == 0 and report["files"][0]["warnings"] == []
    del source["imuToOutput"]
    assert same_bits(json.loads((tmp_path / "back.json").read_text()), source)  # the shifts' bits, -0.0 too
    # the other way: what a Kalibr file has that calibration.json cannot hold
    msckf = ROOT / "tests" / "data" / "formats" / "euroc_camchain-imucam_msckf_vio.yaml"
    assert handler(["convert", str(msckf), str(tmp_path / "euroc.json")]) == 0
    assert capfd.readouterr()[0].splitlines()[1:] == [f"WARN {msckf}: T_imu_body: calibration.json cannot hold it; dropped"]
    code, report, _err = _json_run(handler, capfd, "convert", msckf, tmp_path / "euroc2.json")
    assert code == 0 and report["files"][0]["warnings"] == ["T_imu_body: calibration.json cannot hold it; dropped"]
    # calibration.json to calibration.json holds everything
    code, report, _err = _json_run(handler, capfd, "convert", tmp_path / "in.json", tmp_path / "copy.json")
    assert code == 0 and report["files"][0]["warnings"] == []


FORMATS_DATA = ROOT / "tests" / "data" / "formats"


def test_brown_conrady_for_the_sdk_in_the_manuals_form(tmp_path):
    """A calibration.json of OpenCV's 4, 5 or 12 brown-conrady coefficients: validate passes with
    a warning per camera (exit 0; ``warnings`` with --json), ``convert`` to a .json writes the
    manual's 8 or 14 (zeros added) and says so; another format's file converts to the manual's
    form with no such warning (EuRoC's OpenCV stereo YAML, 4, and camera_info, plumb_bob 5)."""
    for count, manual in ((4, 8), (5, 8), (12, 14)):
        source = tmp_path / f"rig{count}.json"
        source.write_text(json.dumps(model_document("brown-conrady", count), indent=2))
        job = run_launcher("validate", "--json", source)
        assert job.returncode == 0, job.stdout + job.stderr
        (result,) = json.loads(job.stdout)["files"]
        assert result["ok"] and len(result["warnings"]) == 2
        assert result["warnings"][1].startswith(f"cameras[1].distortionCoefficients: brown-conrady with {count} "
                                                "coefficients: the Spectacular AI SDK reads 8 or 14")
        assert f"convert {source} OUT.json writes the same lens with {manual}" in result["warnings"][1]
        job = run_launcher("convert", "--json", source, tmp_path / f"sdk{count}.json")
        assert job.returncode == 0, job.stdout + job.stderr
        (result,) = json.loads(job.stdout)["files"]
        assert [w.split(":")[0] for w in result["warnings"]] == [f"cameras[{i}].distortionCoefficients" for i in (0, 1)]
        assert f"written with {manual}" in result["warnings"][0]
        padded = model_document("brown-conrady", count)
        for camera in padded["cameras"]:
            camera["distortionCoefficients"] += [0.0] * (manual - count)
        assert same_bits(json.loads((tmp_path / f"sdk{count}.json").read_text()), padded)
        assert source.read_text() == json.dumps(model_document("brown-conrady", count), indent=2)  # the input untouched
    job = run_launcher("validate", "--json", *(tmp_path / f"sdk{count}.json" for count in (4, 5, 12)))
    assert job.returncode == 0 and [f["warnings"] for f in json.loads(job.stdout)["files"]] == [[], [], []]
    for name, warnings in (("euroc_stereo_opencv.yaml", []),
                           ("euroc_cam0_camera_info.yaml", ["camera_name: calibration.json cannot hold it; dropped"])):
        job = run_launcher("convert", "--json", FORMATS_DATA / name, tmp_path / "euroc.json", "--to", "json")
        assert job.returncode == 0 and json.loads(job.stdout)["files"][0]["warnings"] == warnings, job.stdout
        written = json.loads((tmp_path / "euroc.json").read_text())
        assert [c["distortionCoefficients"][4:] for c in written["cameras"]] == [[0.0] * 4] * len(written["cameras"])
