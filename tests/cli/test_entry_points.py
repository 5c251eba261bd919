"""One command line, two ways in, compared byte for byte: the pip package's console script
``camera-imu-calibration`` (``addon/cli.py``'s ``main``, no Blender) and Blender's
(``bin/calibration``: the bpy module runs the extension, whose ``blender/cli.py`` hands the core
the work that needs a scene). For every subcommand that needs no scene, on the examples, both
print the same stdout and stderr (the command's name aside), exit with the same code and write
the same files. The subcommands that need Blender are refused by the console script (exit 2)
with the commands that run them.

In wheel mode (``make test-wheel``) the console script is the one pip installed from the wheel
and ``bin/calibration`` runs with a Blender venv of the repo (``CALIBRATION_TEST_BLENDER_PYTHON``,
by default ``.venv``), which must be there; else the console script's ``main`` runs from the
working tree with this venv's Python, and so does ``bin/calibration``.
"""

from __future__ import annotations

import html
import json
import os
import re
import resource
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from samples import EXAMPLE, example
from test_frd import _tilted_calibration, _with_rest

from addon import cli

ROOT = Path(__file__).resolve().parents[2]
WHEEL = os.environ.get("CALIBRATION_TEST_WHEEL", "") != ""
EXAMPLES = ROOT / "examples"
STEREO = EXAMPLES / "stereo"
SCRIPT = cli.CONSOLE_SCRIPT
BLENDER_WAY = ROOT / "bin" / "calibration"
#: bin/calibration's Python: this venv's, or in wheel mode a Blender venv's of the same Python
#: (make test-wheel names it: .venv-4.2 for 3.11, .venv for 3.13), so that argparse's --help and
#: numpy are the same on both sides; by default the repo's .venv
BLENDER_PYTHON = (Path(os.environ.get("CALIBRATION_TEST_BLENDER_PYTHON", ROOT / ".venv" / "bin" / "python")) if WHEEL
                  else Path(sys.executable))
#: wide enough that argparse wraps no line, so that names of different lengths wrap alike
COLUMNS = "10000"


def _environment() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("BLENDER_USER_RESOURCES", "PYTHONPATH")}
    env["COLUMNS"] = COLUMNS
    env["PYTHON"] = str(BLENDER_PYTHON)
    if WHEEL:  # the installed script by its bare name, found on the PATH as a user's shell finds it
        env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def console_command() -> list[str]:
    if WHEEL:
        script = Path(sys.executable).parent / SCRIPT
        assert script.is_file(), f"pip installed no {SCRIPT} in {script.parent}"
        return [SCRIPT]
    # the same main() from the working tree, named as the console script is
    return [sys.executable, "-c", f"import sys; sys.path.insert(0, {str(ROOT)!r}); sys.argv[0] = {SCRIPT!r}; "
            "from addon import cli; sys.exit(cli.main())"]


def blender_command() -> list[str]:
    assert BLENDER_PYTHON.exists(), (f"the Blender venv's Python {BLENDER_PYTHON} is missing (make venv): "
                                     "bin/calibration cannot run, so the entry points cannot be compared")
    return [str(BLENDER_WAY)]


def start(command: list[str], args, cwd: Path) -> subprocess.Popen:
    cwd.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([*command, *map(str, args)], cwd=cwd, env=_environment(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)


def finish(job: subprocess.Popen, name: str) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) with the command's name as typed replaced by ``PROG``."""
    out, err = job.communicate(timeout=600)
    text = [t.decode().replace(name, "PROG") for t in (out, err)]
    return job.returncode, text[0], text[1]


def tree(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative name -> bytes)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


#: what changes from run to run in a stereo check's output: its time
SECONDS = (re.compile(rb'"seconds": [0-9.e+-]+'), re.compile(rb"[0-9]+\.[0-9]{2} s\)"))


def same_but_maker(page: bytes, prog: str) -> bytes:
    """A report page with the command's name as typed and the minute it was made masked."""
    page = page.replace(html.escape(prog).encode(), b"PROG").replace(prog.encode(), b"PROG")
    return re.sub(rb"(made by <code>[^<]*</code>, )[^<]*", rb"\1TIME", page)


def same_but_time(data: bytes) -> bytes:
    return SECONDS[1].sub(b"0.00 s)", SECONDS[0].sub(b'"seconds": 0.0', data))


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """Inputs both ways read (one absolute path each, so that both print the same names): bad
    files, a one-camera rig, a recording with a rest period and one without."""
    folder = tmp_path_factory.mktemp("inputs")
    (folder / "truncated.json").write_text(EXAMPLE.read_text()[:700])
    typed = example()
    typed["cameras"][0]["imageWidth"] = "1280"
    (folder / "typed.json").write_text(json.dumps(typed))
    (folder / "mono.json").write_text(json.dumps({**example(), "cameras": example()["cameras"][:1]}))
    from addon.calibration import document
    from addon.calibration.formats import kalibr_target
    from addon.synthetic import recording, trajectory

    aprilgrid = "target_type: 'aprilgrid'\ntagCols: 4\ntagRows: 3\ntagSize: 0.05\ntagSpacing: 0.3\n"
    plan = recording.make_plan(document.parse_calibration(_tilted_calibration()),
                               kalibr_target.read_kalibr_target(aprilgrid),
                               trajectory.check_timing(3.0, 4.0, 200.0), seed=2)
    recording.write_metadata(plan, str(folder / "moving"))
    _with_rest(folder / "moving", folder / "rest")
    return folder


def cases(inputs: Path) -> list[tuple[str, int, list]]:
    """(name, exit code, arguments) of every subcommand that needs no scene, passing, failing and refused;
    outputs are relative, under each run's own folder."""
    rest = inputs / "rest"
    return [
        ("validate", 0, ["validate", EXAMPLE]),
        ("validate-many-json", 1, ["validate", EXAMPLES, ROOT / "tests" / "data" / "formats", inputs / "*.json", "--json"]),
        ("validate-max-size", 2, ["validate", EXAMPLE, "--max-size", "nan", "--json"]),
        ("convert", 0, ["convert", EXAMPLE, "rig-camchain.yaml"]),
        ("convert-folder", 0, ["convert", EXAMPLES, "-o", "kalibr", "--to", "kalibr", "--json"]),
        ("convert-usage", 2, ["convert", EXAMPLE]),
        ("compose", 0, ["compose", EXAMPLES / "device.json", EXAMPLES / "as-designed.json", "-o", "merged.json"]),
        ("check", 1, ["check", EXAMPLES / "as-designed.json", "--reference", EXAMPLES / "device.json", "--json"]),
        ("rectify", 0, ["rectify", STEREO / "calibration.json", "rectified.json", "--alpha", "0.5"]),
        ("rectify-mono", 1, ["rectify", inputs / "mono.json", "x.json", "--json"]),
        ("rectify-usage", 2, ["rectify", EXAMPLE, "--alpha", "lots", "r.json"]),
        ("undistort", 0, ["undistort", STEREO / "calibration.json", "--camera", "0", STEREO / "left.png", "-o", "undistorted"]),
        ("stereo-check", 0, ["stereo-check", STEREO / "calibration.json", "--left", STEREO / "left.png", "--right",
                          STEREO / "right.png", "-o", "check", "--json"]),
        ("target", 0, ["target", "aprilgrid", "--cols", "6", "--rows", "6", "--measured-width", "0.3051", "-o", "grid.yaml"]),
        ("target-bad", 1, ["target", "aprilgrid", "--cols", "6", "--rows", "6", "-o", "bad.yaml"]),
        ("poses", 0, ["poses", EXAMPLES / "poses-enu.jsonl", "-o", "ned.jsonl", "--json"]),
        ("frd", 0, ["frd", rest, "--camera", "0", "--pixel", "80", "50", "-o", "frd.json", "--json"]),
        ("frd-moving", 1, ["frd", inputs / "moving", "--pixel", "80", "50", "-o", "no.json"]),
        ("report", 0, ["report", EXAMPLE, "--base", EXAMPLES / "as-designed.json", "--indoor", "-o", "r.html",
                    "--picture-size", "64x40"]),
        ("help", 0, ["--help"]),
        ("help-preview", 0, ["preview", "--help"]),
    ]


def test_every_subcommand_is_the_cores_or_blenders():
    """The one parser's subcommands are those of the core's table; each that needs Blender has
    its work in blender/cli.py (read from its source: no bpy here), and blender/cli.py defines
    no argument of its own."""
    parser = cli.make_parser("x")
    subcommands = next(a for a in parser._actions if a.dest == "command").choices
    assert list(subcommands) and set(subcommands) == set(cli.WORK)
    source = (ROOT / "blender" / "cli.py").read_text()
    scene_work = re.search(r"(?ms)^SCENE_WORK = \{\n(.*?)^\}", source).group(1)
    handled = set(re.findall(r'^\s+"([\w-]+)":', scene_work, re.M))
    needs_blender = {name for name, work in cli.WORK.items() if isinstance(work, str)}
    assert needs_blender <= handled
    assert {"import", "export", "preview", "occlusion", "record"} <= needs_blender
    assert {"validate", "convert", "compose", "check", "rectify", "undistort", "stereo-check", "target", "poses",
            "frd"} <= set(cli.WORK) - needs_blender
    assert "add_argument" not in source and "argparse" not in source


def test_both_entry_points_print_exit_and_write_the_same(inputs, tmp_path):
    """Every case, both ways, two processes at a time; stdout, stderr, the exit code and every
    file written compared byte for byte (a stereo check's time and a report page's maker masked)."""
    console, blender = console_command(), blender_command()
    differences = []
    for name, code, args in cases(inputs):
        needs_blender = isinstance(cli.WORK.get(args[0]), str)
        if needs_blender and "--help" not in args:
            continue  # the console script refuses it: test_a_subcommand_that_needs_blender_is_refused
        ways = {"console": (console, tmp_path / name / "console", SCRIPT),
                "blender": (blender, tmp_path / name / "blender", str(BLENDER_WAY))}
        jobs = {way: start(command, args, cwd) for way, (command, cwd, _prog) in ways.items()}
        runs = {way: finish(job, ways[way][2]) for way, job in jobs.items()}
        written = {way: tree(ways[way][1]) for way in ways}
        if name == "stereo-check":
            runs = {way: (code, same_but_time(out.encode()).decode(), err) for way, (code, out, err) in runs.items()}
            written = {way: {k: same_but_time(v) if k.endswith(".json") else v for k, v in files.items()}
                       for way, files in written.items()}
        if name == "report":  # the page names the command that made it, and when
            written = {way: {k: same_but_maker(v, ways[way][2]) for k, v in files.items()} for way, files in written.items()}
        if runs["console"] != runs["blender"]:
            differences.append(f"{name}: {' '.join(map(str, args))}\n  console {runs['console']}\n  blender {runs['blender']}")
        elif written["console"] != written["blender"]:
            differences.append(f"{name}: the files differ: {sorted(written['console'])} {sorted(written['blender'])}")
        assert runs["console"][0] == code, (name, runs["console"])
        if "--json" in args:
            json.loads(runs["console"][1])  # one JSON document
        if code == 0 and "--help" not in args and name not in ("validate", "validate-many-json"):
            assert written["console"], (name, "wrote nothing")
    assert differences == []


@pytest.mark.parametrize("args", [
    ["import", EXAMPLE, "-o", "rig.blend"],
    ["export", "rig.blend", "-o", "out dir/rig.json", "--rig", "imu"],
    ["preview", EXAMPLE, "--camera", "1", "--quick", "-o", "cam1.png"],
    ["occlusion", "rig.blend", "--camera", "0"],
    ["record", EXAMPLE, "--target", "grid.yaml", "-o", "recording", "--quick"],
], ids=lambda args: args[0])
def test_a_subcommand_that_needs_blender_is_refused_with_the_way_to_run_it(args, tmp_path):
    """From the console script, exit 2 and the two commands that run it, with the user's
    arguments (quoted for a shell); with --json, one JSON document that says the same."""
    if not isinstance(cli.WORK[args[0]], str):
        pytest.fail(f"{args[0]} is the core's now: move its case into the comparison (cases())")
    arguments = " ".join(shlex.quote(str(a)) for a in args)
    code, out, err = finish(start(console_command(), args, tmp_path), SCRIPT)
    assert (code, out) == (2, "")
    assert err.startswith(f"PROG {args[0]}: error: {args[0]} needs Blender (")
    assert f"\n    blender -b -c calibration {arguments}\n" in err and err.endswith(f"\n    bin/calibration {arguments}\n")
    code, out, err = finish(start(console_command(), [*args, "--json"], tmp_path), SCRIPT)
    report = json.loads(out)
    assert code == 2 and report["passed"] is False and report["files"] == [] and err == ""
    assert report["run_with"] == [f"blender -b -c calibration {arguments} --json", f"bin/calibration {arguments} --json"]
    assert report["usage_error"].startswith(f"{args[0]} needs Blender (") and report["run_with"][1] in report["usage_error"]
    assert list(tmp_path.iterdir()) == []  # nothing written
    # a usage error of such a subcommand is one first, as in Blender
    code, out, err = finish(start(console_command(), [args[0]], tmp_path), SCRIPT)
    assert code == 2 and out == "" and "the following arguments are required" in err


def test_usage_lines_name_the_console_script_as_typed(tmp_path):
    assert cli.prog_as_typed("bin/tool") == "bin/tool"
    assert cli.prog_as_typed(str(tmp_path / "nowhere" / SCRIPT)) == str(tmp_path / "nowhere" / SCRIPT)
    code, out, err = finish(start(console_command(), ["convert", EXAMPLE], tmp_path), "\0")
    assert (code, out, err) == (2, "", f"{SCRIPT} convert: error: give IN OUT, or IN... -o OUT\n")


def test_a_closed_stdout_ends_the_console_script_quietly(tmp_path):
    """validate --json ... with stdout a pipe whose reader has gone (as ``| head -c 0``): exit 141,
    nothing on stderr, as bin/calibration (tests/cli/test_cli.py)."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        job = subprocess.run([*console_command(), "validate", "--json", str(EXAMPLES)], stdout=write_end,
                             stderr=subprocess.PIPE, text=True, env=_environment(), cwd=tmp_path, timeout=120)
    finally:
        os.close(write_end)
    assert (job.returncode, job.stderr) == (141, "")


def test_validate_starts_light(tmp_path):
    """``validate`` through the console script's ``main`` loads neither OpenCV nor PyYAML for a
    calibration.json, and the console script takes less than 0.5 s of CPU (the best of three)."""
    package, path = ("camera_imu_calibration", "") if WHEEL else ("addon", f"sys.path.insert(0, {str(ROOT)!r}); ")
    probe = (f"import sys; {path}from {package}.cli import main; code = main(['validate', sys.argv[1]], 'x'); "
             "print(sorted({m.split('.')[0] for m in sys.modules} & {'cv2', 'yaml', 'matplotlib'}), code)")
    job = subprocess.run([sys.executable, "-c", probe, str(EXAMPLE)], capture_output=True, text=True,
                         env=_environment(), cwd=tmp_path, timeout=120)
    assert job.returncode == 0 and job.stdout.splitlines()[-1] == "[] 0", job.stdout + job.stderr
    times = []
    for _ in range(3):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        done = subprocess.run([*console_command(), "validate", str(EXAMPLE)], capture_output=True, env=_environment(),
                              cwd=tmp_path, timeout=120)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        assert done.returncode == 0
        times.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    assert min(times) < 0.5, times
