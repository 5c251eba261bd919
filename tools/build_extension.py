"""Build the extension zips (one per platform) with Blender's own extension tool, and validate them.

    python tools/build_extension.py                      # every platform of the manifest
    python tools/build_extension.py --platform linux-x64 # just one

The wheels the manifest lists are downloaded from PyPI into ./wheels when missing
(they are never committed). A build for fewer platforms than the manifest lists runs on a
staged copy whose manifest names only those platforms and their wheels, so that it needs no
other platform's wheel.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: what the zip holds: the packages and files of the extension (the build adds the wheels)
INCLUDE = ("blender_manifest.toml", "LICENSE", "__init__.py", "addon", "blender", "operators", "panels")

#: manifest platform -> the wheel platform tags that serve it
PLATFORM_TAGS = {
    "linux-x64": ("manylinux", "x86_64"),
    "windows-x64": ("win_amd64",),
    "macos-arm64": ("macosx", "arm64"),
    "macos-x64": ("macosx", "x86_64"),
}


def blender_ext_tool() -> Path:
    import importlib.util

    spec = importlib.util.find_spec("bpy")  # the bpy wheel carries Blender's extension tool
    if spec is None or not spec.origin:
        raise SystemExit("the bpy module is not installed (see README: make venv)")
    base = Path(spec.origin).resolve().parent
    found = sorted(base.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise SystemExit(f"blender_ext.py not found under {base}")
    return found[-1]


def wheel_platforms(name: str) -> list[str]:
    tags = name[:-4].split("-")[-1]
    return [p for p, needed in PLATFORM_TAGS.items() if all(part in tags for part in needed)]


def download_wheel(path: Path) -> None:
    """Fetch one wheel named in the manifest from PyPI, by its exact file name."""
    name = path.name
    match = re.match(r"(?P<dist>[^-]+)-(?P<version>[^-]+)-(?P<py>[^-]+)-(?P<abi>[^-]+)-(?P<plat>[^-]+)\.whl$", name)
    if not match:
        raise SystemExit(f"blender_manifest.toml: wheels: cannot read the wheel name {name!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    # cp313 -> 3.13; an abi3 wheel (cp37-abi3) serves every later Python, so ask as the oldest Blender's
    python = "3.11" if match["abi"] == "abi3" else f"{match['py'][2]}.{match['py'][3:]}"
    command = [
        sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:",
        "--python-version", python, "--implementation", "cp", "--abi", match["abi"], "-d", str(path.parent),
        f"{match['dist'].replace('_', '-').lower()}=={match['version']}",
    ]
    for platform in match["plat"].split("."):
        command += ["--platform", platform]
    print("downloading", name, flush=True)
    subprocess.run(command, check=True)
    if not path.exists():
        raise SystemExit(f"pip did not bring {name}")


def stage(platforms: list[str], manifest: dict, wheels: list[str], folder: Path) -> Path:
    """A copy of the extension whose manifest lists only ``platforms``."""
    source = folder / "camera_imu_calibration"
    ignore = shutil.ignore_patterns(".git", ".venv", ".venv-*", "dist", "out", "wheels", "__pycache__", ".pytest_cache", "*.zip")
    source.mkdir()
    for name in INCLUDE:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, source / name, ignore=ignore, symlinks=False)
        else:
            shutil.copy2(ROOT / name, source / name)
    (source / "wheels").mkdir()
    for wheel in wheels:
        shutil.copy2(ROOT / wheel, source / wheel)
    text = (ROOT / "blender_manifest.toml").read_text()
    text = re.sub(r"(?m)^platforms = \[.*\]$", "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]", text)
    text = re.sub(r"(?ms)^wheels = \[.*?^\]", "wheels = [\n" + "".join(f'  "{w}",\n' for w in wheels) + "]", text)
    (source / "blender_manifest.toml").write_text(text)
    return source


def build(platforms: list[str] | None = None, output_dir: Path | None = None) -> list[Path]:
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    every = manifest["platforms"]
    platforms = platforms or every
    unknown = [p for p in platforms if p not in every]
    if unknown:
        raise SystemExit(f"platforms {unknown} are not in blender_manifest.toml (it has {every})")
    wheels = [w for w in manifest.get("wheels", []) if set(wheel_platforms(Path(w).name)) & set(platforms)]
    for wheel in wheels:
        if not (ROOT / wheel).exists():
            download_wheel(ROOT / wheel)
    output_dir = Path(output_dir or ROOT / "dist").resolve()
    output_dir.mkdir(parents=True, exist_ok=True)
    tool = blender_ext_tool()
    with tempfile.TemporaryDirectory() as temp:
        source = stage(platforms, manifest, wheels, Path(temp))
        subprocess.run([sys.executable, str(tool), "validate", str(source)], check=True)
        subprocess.run(
            [sys.executable, str(tool), "build", "--source-dir", str(source), "--output-dir", str(output_dir), "--split-platforms"],
            check=True,
        )
    zips = sorted(p for p in output_dir.glob(f"{manifest['id']}-{manifest['version']}-*.zip"))
    built = [z for z in zips if any(z.stem.endswith(p.replace("-", "_")) for p in platforms)]
    for package in built:
        subprocess.run([sys.executable, str(tool), "validate", str(package)], check=True)
    return built


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--platform", action="append", help="a platform of the manifest (repeat for more); default: all")
    parser.add_argument("--output-dir", type=Path, default=ROOT / "dist")
    args = parser.parse_args(argv)
    for package in build(args.platform, args.output_dir):
        print(f"built {package.relative_to(ROOT) if package.is_relative_to(ROOT) else package} ({package.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
