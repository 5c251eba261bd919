"""The real package: build the linux zip with Blender's extension tool, install it with
``bpy.ops.extensions.package_install_files`` into a throwaway user folder, run import and
export through the installed copy."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

from samples import EXAMPLE, example, same_bits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import build_extension  # noqa: E402


def test_build_install_import_export(tmp_path):
    built = build_extension.build(["linux-x64"], tmp_path / "dist")
    assert [p.name for p in built] == ["camera_imu_calibration-0.1.0-linux_x64.zip"]
    names = zipfile.ZipFile(built[0]).namelist()
    assert "blender_manifest.toml" in names and "binding.py" in names and "addon/document.py" in names
    assert any(n.startswith("wheels/opencv_contrib_python_headless-4.11.0.86") and "manylinux" in n for n in names)
    assert any(n.startswith("wheels/PyYAML-6.0.2-cp311") and "manylinux" in n for n in names)
    assert not any(n.startswith(("tests/", ".venv/", ".git/", "wheels/opencv_contrib_python_headless-4.11.0.86-cp37-abi3-win")) for n in names)
    user = tmp_path / "user"
    user.mkdir()
    out = tmp_path / "out.json"
    job = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "installed_extension_job.py"), str(built[0]), str(EXAMPLE), str(out), str(user)],
        capture_output=True, text=True, timeout=600,
    )
    lines = [l for l in job.stdout.splitlines() if l.startswith("RESULT ")]
    assert job.returncode == 0 and lines, job.stdout + job.stderr
    result = json.loads(lines[-1][len("RESULT "):])
    assert result["install"] == ["FINISHED"] and result["enabled"]
    # the add-on ran from the installed copy, not from this working tree
    assert Path(result["installed_at"]).resolve().is_relative_to(user.resolve())
    assert result["import"] == ["FINISHED"] and result["export"] == ["FINISHED"]
    assert {"imu", "cam0", "cam1", "output"} <= set(result["objects"])
    assert result["bundled_cv2"], "the OpenCV wheel was not installed with the extension"
    assert result["bundled_yaml"], "the PyYAML wheel was not installed with the extension"
    assert same_bits(json.loads(out.read_text()), example())
