"""The real package, on the Blender of this venv: build the zip with Blender's extension tool,
install it with ``bpy.ops.extensions.package_install_files`` into a throwaway user folder, in a
venv that holds only bpy and numpy (what a Blender install has), and use it through the
installed copy. cv2 and yaml can only come from the wheels the zip bundles."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

from samples import EXAMPLE, example, same_bits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import build_extension  # noqa: E402

#: what a Blender install brings beside bpy: its own numpy (and numpy's shared libraries)
BLENDER_PACKAGES = ("bpy", "numpy", "numpy.libs")


def bpy_only_python(folder: Path) -> Path:
    """A venv whose site-packages holds links to bpy and numpy of this venv, and nothing else."""
    venv.create(folder, with_pip=False, symlinks=True)
    python = folder / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    ours = Path(sysconfig.get_paths()["purelib"])
    for entry in ours.iterdir():
        name = entry.name.split("-")[0]
        if name in BLENDER_PACKAGES or (entry.suffix == ".dist-info" and name in ("bpy", "numpy")):
            (site / entry.name).symlink_to(entry, target_is_directory=entry.is_dir())
    return python


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    built = build_extension.build(["linux-x64"], tmp_path_factory.mktemp("dist"))
    assert [p.name for p in built] == ["camera_imu_calibration-0.1.0-linux_x64.zip"]
    return built[0]


def test_zip_holds_the_extension_and_its_wheels_only(package):
    names = zipfile.ZipFile(package).namelist()
    assert {"blender_manifest.toml", "LICENSE", "__init__.py", "blender/binding/__init__.py", "addon/calibration/document.py"} <= set(names)
    wheels = sorted(n for n in names if n.startswith("wheels/"))
    # the linux wheels only: OpenCV's main modules (abi3, every Python) and PyYAML for 3.11 and 3.13
    assert [w.split("-")[0] for w in wheels] == ["wheels/opencv_python_headless", "wheels/pyyaml", "wheels/pyyaml"]
    assert all("manylinux" in w for w in wheels)
    assert {w.split("-")[2] for w in wheels} == {"cp37", "cp311", "cp313"}
    development = ("tests/", "sdk_tests/", "tools/", "benchmarks/", "requirements/", "docs/", "examples/", "bin/", ".venv", ".ci/", "Makefile", "README.md", ".gitignore")
    assert not [n for n in names if n.startswith(development) or n.endswith((".pyc", ".txt", ".zip"))]
    top = {n.split("/")[0] for n in names}
    assert top <= {"blender_manifest.toml", "LICENSE", "wheels", "addon", "blender", "operators", "panels"} | {p.name for p in ROOT.glob("*.py")}


def test_zip_file_list_is_the_tracked_extension_and_the_wheels(package):
    """The zip holds exactly the tracked files of build_extension.INCLUDE and the platform's
    wheels of the manifest: the pip package's files (pyproject.toml, MANIFEST.in, the version
    reader tools/manifest_version.py, a build's build/ and *.egg-info) never get into it."""
    assert build_extension.INCLUDE == ("blender_manifest.toml", "LICENSE", "__init__.py", "addon", "blender", "operators", "panels")
    tracked = subprocess.run(["git", "ls-files", "-z", *build_extension.INCLUDE], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode().split("\0")
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    wheels = [w[2:] for w in manifest["wheels"] if "linux-x64" in build_extension.wheel_platforms(Path(w).name)]
    names = zipfile.ZipFile(package).namelist()
    assert sorted(names) == sorted([n for n in tracked if n] + wheels)
    packaging = ("pyproject.toml", "MANIFEST.in", "manifest_version.py", "setup.py", "setup.cfg", ".egg-info", "build/")
    assert not [n for n in names if any(p in n for p in packaging)]


def test_every_bundled_wheel_is_named_in_the_manifest_for_each_python_and_platform():
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    wheels = [Path(w).name for w in manifest["wheels"]]
    assert len(wheels) == len(set(wheels))
    for platform in manifest["platforms"]:
        mine = [w for w in wheels if platform in build_extension.wheel_platforms(w)]
        assert sorted(w.split("-")[0] for w in mine) == ["opencv_python_headless", "pyyaml", "pyyaml"], platform
        assert {w.split("-")[2] for w in mine} == {"cp37", "cp311", "cp313"}, platform
    assert manifest["maintainer"].endswith(">") and "@" in manifest["maintainer"]
    assert manifest["website"].startswith("https://")
    assert manifest["blender_version_min"] == "4.2.0"


def test_install_enable_and_use_in_a_bpy_only_environment(package, tmp_path):
    python = bpy_only_python(tmp_path / "venv")
    user, work = tmp_path / "user", tmp_path / "work"
    user.mkdir()
    work.mkdir()
    job = subprocess.run(
        [str(python), str(ROOT / "tests" / "installed_extension_job.py"), str(package), str(EXAMPLE), str(work), str(user)],
        capture_output=True, text=True, timeout=600, env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
    )
    lines = [line for line in job.stdout.splitlines() if line.startswith("RESULT ")]
    assert job.returncode == 0 and lines, job.stdout + job.stderr
    result = json.loads(lines[-1][len("RESULT "):])
    assert result["python"] == "%d.%d" % sys.version_info[:2]
    assert not result["cv2_before"] and not result["yaml_before"], "the bpy-only venv sees cv2 or yaml of its own"
    assert result["install"] == ["FINISHED"] and result["enabled"]
    # the add-on ran from the installed copy, not from this working tree
    assert Path(result["installed_at"]).resolve().is_relative_to(user.resolve())
    assert result["import"] == ["FINISHED"] and result["export"] == ["FINISHED"]
    assert {"imu", "cam0", "cam1", "output"} <= set(result["objects"])
    assert same_bits(json.loads((work / "exported.json").read_text()), example())
    # the preview ran the bundled OpenCV (cv2.remap, cv2.imwrite), the conversion the bundled PyYAML
    assert result["preview"] == ["FINISHED"] and result["preview_written"] > 0
    assert result["convert_exit"] == 0 and "cam0:" in result["camchain"] and "cam1:" in result["camchain"]
    for module, version in (("cv2", "4.11.0"), ("yaml", "6.0.4")):
        assert result[module][0] == version
        assert Path(result[module][1]).resolve().is_relative_to(user.resolve()), f"{module} did not come from the extension"
    assert result["numpy"] == __import__("numpy").__version__
