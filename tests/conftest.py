"""Test set-up: the repo root on sys.path for the bpy-free core, and for Blender tests the
working tree installed as a real extension in a throwaway Blender user folder.

BLENDER_USER_RESOURCES must be set before bpy is first imported, so it is set here, when
pytest loads this file.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

_USER = tempfile.mkdtemp(prefix="calibration-blender-user-")
os.environ["BLENDER_USER_RESOURCES"] = _USER
PACKAGE = "bl_ext.user_default.camera_imu_calibration"


@pytest.fixture(scope="session")
def extension():
    """The add-on, enabled from the working tree (linked into the user extensions repo)."""
    import bpy

    repo = Path(_USER) / "extensions" / "user_default"
    repo.mkdir(parents=True, exist_ok=True)
    link = repo / "camera_imu_calibration"
    if not link.exists():
        link.symlink_to(ROOT, target_is_directory=True)
    bpy.ops.extensions.repo_refresh_all()
    result = bpy.ops.preferences.addon_enable(module=PACKAGE)
    assert result == {"FINISHED"}, result
    return sys.modules[PACKAGE]


@pytest.fixture()
def bpy_scene(extension):
    """A fresh, empty scene with the add-on enabled; yields ``bpy``."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    assert extension.__name__ in bpy.context.preferences.addons
    yield bpy


def pytest_sessionfinish(session, exitstatus):
    import shutil

    shutil.rmtree(_USER, ignore_errors=True)
