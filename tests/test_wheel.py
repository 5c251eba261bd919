"""The pip package as built and installed (``make test-wheel``, in a venv that has only the wheel,
its dependencies and pytest): its version is the manifest's, it holds the core and nothing of
Blender's side nor of the tests, the command is installed, and ``addon`` in these tests is the
installed package. The rest of the core's tests run against it too (tests/conftest.py's wheel
mode); out of wheel mode these are deselected."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAME = "camera_imu_calibration"


def manifest_version() -> str:
    return tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"]


def test_the_wheels_version_is_the_manifests(wheel_file):
    version = manifest_version()
    assert wheel_file.name == f"{NAME}-{version}-py3-none-any.whl"
    with zipfile.ZipFile(wheel_file) as wheel:
        meta = wheel.read(f"{NAME}-{version}.dist-info/METADATA").decode()
    assert f"\nVersion: {version}\n" in meta and "\nRequires-Python: >=3.11\n" in meta
    assert sorted(line.split(":", 1)[1].strip() for line in meta.splitlines() if line.startswith("Requires-Dist:")) == [
        "PyYAML<7,>=6.0", "numpy<3,>=1.26", "opencv-python-headless<6,>=4.10"]
    assert metadata.version(NAME) == version


def test_the_wheel_holds_the_core_and_nothing_else(wheel_file):
    """Every module of addon/ (tracked by git) as camera_imu_calibration/..., the metadata and
    the licence; nothing of blender/, operators/, panels/, tests/ or tools/."""
    tracked = subprocess.run(["git", "ls-files", "addon"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    core = sorted(NAME + name[len("addon"):] for name in tracked.split() if name.endswith(".py"))
    with zipfile.ZipFile(wheel_file) as wheel:
        names = wheel.namelist()
    info = f"{NAME}-{manifest_version()}.dist-info/"
    assert sorted(n for n in names if not n.startswith(info)) == core
    assert sorted(n[len(info):] for n in names if n.startswith(info)) == [
        "METADATA", "RECORD", "WHEEL", "entry_points.txt", "licenses/LICENSE", "top_level.txt"]


def test_the_command_and_the_package_are_the_installed_ones(wheel_file):
    import addon

    site = Path(sysconfig.get_paths()["purelib"]).resolve()
    assert Path(addon.__file__).resolve() == site / NAME / "__init__.py"
    from addon.calibration import document

    assert Path(document.__file__).resolve().is_relative_to(site / NAME)
    scripts = [e for e in metadata.entry_points(group="console_scripts") if e.name == "camera-imu-calibration"]
    assert [e.value for e in scripts] == [f"{NAME}.cli:main"]
    script = Path(sys.executable).parent / "camera-imu-calibration"
    done = subprocess.run([str(script), "validate", str(ROOT / "examples" / "calibration.json")], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.startswith("OK   ") and done.stderr == ""


def test_the_report_names_the_packages_version(wheel_file):
    from addon.review.report import numbers

    assert numbers.extension_version() == manifest_version()


def test_the_guides_examples_that_need_no_scene_run_with_the_installed_command(wheel_file, tmp_path):
    """Every command line of the README's and the guide's sh blocks (``bin/calibration ...``,
    ``blender -b -c calibration ...``) whose subcommand needs no scene runs as written with the
    installed ``camera-imu-calibration`` instead, page by page in the pages' order, from a clean
    copy of the tracked files: what a user with only ``pip install`` does with the guide."""
    from addon import cli
    from test_readme import blocks, copy_of_the_repository

    copy = copy_of_the_repository(tmp_path / "copy")
    private = tmp_path / "tmp"
    private.mkdir()
    script = str(Path(sys.executable).parent / "camera-imu-calibration")
    needs_scene = {name for name, work in cli.WORK.items() if isinstance(work, str)}
    prefixes = ("bin/calibration ", "blender -b -c calibration ", "camera-imu-calibration ")
    ran, failed = [], []
    for page, line, language, code in blocks():
        if language != "sh":
            continue
        for command in code.replace("\\\n", " ").splitlines():
            command = command.strip()
            prefix = next((p for p in prefixes if command.startswith(p)), None)
            if prefix is None:
                continue
            rest = command[len(prefix):]
            if rest.split()[0] in needs_scene or rest.startswith("-"):
                continue
            command = script + " " + rest.replace("/tmp/", f"{private}/")
            done = subprocess.run(["bash", "-euo", "pipefail", "-c", command], cwd=copy, capture_output=True,
                                  text=True, timeout=300)
            ran.append(command)
            if done.returncode != 0:
                failed.append(f"{page}:{line}: {command}\nexit {done.returncode}\n{done.stderr[-2000:]}")
    assert len(ran) >= 20, ran  # the guide has that many such lines: none was lost to the parsing
    assert not failed, "\n\n".join(failed)
