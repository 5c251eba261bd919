"""Every code block of the README and of the user guide (``docs/*.md``, ``docs/**/*.md``) runs, as
a new user would run it, from a clean copy of the repository (its tracked files), on the Blender of
this venv. A block's test id is its page and line (``docs/preview.md:line52``).

- ``sh`` blocks run in bash with ``-euo pipefail``: every command must succeed. ``blender -b -c
  calibration ...`` runs the same CLI handler through the bpy module (no Blender binary here);
  ``camera-imu-calibration ...`` (the pip package's command) runs the core's console script from
  the copy (``make test-wheel`` tests the installed wheel).
- ``python`` blocks run with this venv's Python, from the copy's root, with the copy's core
  importable as the pip package's name too (``import camera_imu_calibration as cic``): a folder
  beside the copy holds a symbolic link ``camera_imu_calibration -> <copy>/addon`` and is the
  blocks' only ``PYTHONPATH`` entry (``site_folder``), so that they run as a user's script runs
  after ``pip install .``.
- ``json`` blocks are the output of the command that the page says prints them (there is one, in
  docs/command-line.md).
- ``make`` blocks are CI's: each target must exist and be run by ``.ci/run`` (``make test``
  is the command running this very file).

Paths under ``/tmp/`` in the blocks are run in a private folder of the run's instead, so that runs
in parallel (two releases, two work trees) never meet in one file.

The "Supported Blender versions" table is checked against the requirements files and the
Makefile.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def pages() -> list[Path]:
    """The README and every page of the guide and the reference."""
    return [README, *sorted((ROOT / "docs").rglob("*.md"))]


def blocks() -> list[tuple[str, int, str, str]]:
    """(page, line, language, code) of every fenced block of every page."""
    out = []
    for page in pages():
        text = page.read_text()
        name = page.relative_to(ROOT).as_posix()
        out += [(name, text[: m.start()].count("\n") + 1, m.group(1), m.group(2))
                for m in re.finditer(r"(?ms)^```(\w*)\n(.*?)^```", text)]
    return out


def by_language(*languages):
    return [pytest.param(code, id=f"{page}:line{line}") for page, line, language, code in blocks()
            if language in languages and not (language == "sh" and code.lstrip().startswith("make "))]


def tracked_files() -> list[str]:
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    return [name for name in listed.decode().split("\0") if name]


def copy_of_the_repository(folder: Path) -> Path:
    """``folder`` (returned) with a copy of every tracked file of the repository: a clean clone."""
    for name in tracked_files():
        if (ROOT / name).is_file():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, folder / name)
    return folder


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    """A clean copy of the repository's tracked files, with this venv as its ``.venv`` and the
    ``blender`` and ``camera-imu-calibration`` commands on the PATH."""
    folder = copy_of_the_repository(tmp_path_factory.mktemp("clone"))
    (folder / ".venv").symlink_to(Path(sys.prefix), target_is_directory=True)
    shims = folder.parent / f"{folder.name}-bin"
    shims.mkdir()
    blender = shims / "blender"
    blender.write_text(
        "#!/usr/bin/env bash\n"
        "# blender -b -c calibration ARGS: the extension's command line, through the bpy module\n"
        '[ "$1 $2 $3" = "-b -c calibration" ] || { echo "blender stand-in: only -b -c calibration" >&2; exit 2; }\n'
        f'exec "{sys.executable}" "{folder}/tools/calibration_cli.py" "--prog=blender -b -c calibration" "${{@:4}}"\n'
    )
    blender.chmod(0o755)
    console = shims / "camera-imu-calibration"
    console.write_text(
        "#!/usr/bin/env bash\n"
        "# what `pip install .` installs: the core's console script, here from the copy (make test-wheel\n"
        "# builds and installs the real wheel and runs the tests there)\n"
        f'exec "{sys.executable}" -c "import sys; sys.path.insert(0, \'{folder}\'); sys.argv[0] = \'camera-imu-calibration\'; '
        'from addon.cli import main; sys.exit(main())" "$@"\n'
    )
    console.chmod(0o755)
    return folder


def site_folder(clone: Path) -> Path:
    """A folder beside ``clone`` where ``camera_imu_calibration`` is the copy's ``addon/`` (a
    symbolic link): the package name ``pip install .`` installs the core under."""
    folder = clone.parent / f"{clone.name}-site"
    if not folder.is_dir():
        folder.mkdir()
        (folder / "camera_imu_calibration").symlink_to(clone / "addon", target_is_directory=True)
    return folder


def private_tmp(clone: Path, code: str) -> str:
    """``code`` with ``/tmp/`` replaced by this run's own temporary folder."""
    folder = clone.parent / f"{clone.name}-tmp"
    folder.mkdir(exist_ok=True)
    return code.replace("/tmp/", f"{folder}/")


def run_in(clone: Path, command: list[str], pythonpath: Path | None = None) -> subprocess.CompletedProcess:
    shims = clone.parent / f"{clone.name}-bin"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "BLENDER_USER_RESOURCES")}
    env["PATH"] = f"{shims}{os.pathsep}{env.get('PATH', '')}"
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    return subprocess.run(command, cwd=clone, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("code", by_language("sh"))
def test_shell_block_runs(clone, code):
    done = run_in(clone, ["bash", "-euo", "pipefail", "-c", private_tmp(clone, code)])
    assert done.returncode == 0, f"{code}\nexit {done.returncode}\n{done.stdout}\n{done.stderr}"


@pytest.mark.parametrize("code", by_language("python"))
def test_python_block_runs(clone, code):
    done = run_in(clone, [sys.executable, "-c", private_tmp(clone, code)], pythonpath=site_folder(clone))
    assert done.returncode == 0, f"{code}\nexit {done.returncode}\n{done.stdout}\n{done.stderr}"


def test_json_block_is_what_validate_prints(clone):
    shown = [json.loads(code) for _page, _line, language, code in blocks() if language == "json"]
    assert len(shown) == 1
    error = shown[0]["files"][0]
    bad = json.loads((ROOT / "examples" / "calibration.json").read_text())
    bad["cameras"][0]["imageWidth"] = "1280"
    (clone / error["file"]).parent.mkdir(parents=True, exist_ok=True)
    (clone / error["file"]).write_text(json.dumps(bad))
    done = run_in(clone, ["bin/calibration", "validate", error["file"], "--json"])
    assert done.returncode == 1
    assert json.loads(done.stdout) == shown[0]


def test_make_blocks_are_run_by_ci():
    ci = (ROOT / ".ci" / "run").read_text()
    makefile = (ROOT / "Makefile").read_text()
    targets = [word for _page, _line, language, code in blocks() if language == "sh" and code.lstrip().startswith("make ")
               for line in code.splitlines() if line.startswith("make ") for word in [line.split()[1]]]
    assert {"demo", "test", "build"} <= set(targets)
    run_by_ci = set(re.findall(r"(?m)^make ([\w -]+)", ci)[0].split()) if re.search(r"(?m)^make ", ci) else set()
    assert "test-all" in run_by_ci and "test-all:" in makefile and "$(MAKE) --no-print-directory test " in makefile
    for target in targets:
        assert re.search(rf"(?m)^{target}:", makefile), target
        assert target == "test" or target in run_by_ci, f"make {target} is not run by .ci/run"


def test_supported_versions_table_is_what_is_tested():
    text = README.read_text()
    section = text.split("## Supported Blender versions", 1)[1].split("\n## ", 1)[0]
    rows = [[cell.strip(" `") for cell in line.strip("|").split("|")] for line in section.splitlines()
            if line.startswith("| ") and not line.startswith("| Blender") and "---" not in line]
    makefile = (ROOT / "Makefile").read_text()
    releases = re.search(r"(?m)^BLENDERS := (.*)$", makefile).group(1).split()
    assert [row[0].split()[0] for row in rows] == releases
    default = re.search(r"(?m)^BLENDER \?= (.*)$", makefile).group(1)
    for blender, python, numpy, bpy, venv, _status in rows:
        release = blender.split()[0]
        pins = dict(re.findall(r"(?m)^([\w-]+)==(\S+)", (ROOT / "requirements" / f"blender-{release}.txt").read_text()))
        assert pins["bpy"] == bpy and pins["numpy"] == numpy, release
        assert bpy.startswith(release + ".")
        assert python == ("3.11" if release.startswith("4.") else "3.13")
        assert venv == (".venv" if release == default else f".venv-{release}")
    this = ".".join(__import__("bpy").app.version_string.split()[0].split(".")[:2])
    assert this in releases
