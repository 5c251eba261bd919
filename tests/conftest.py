"""Test set-up: the repo root on sys.path for the bpy-free core, and for Blender tests the
working tree installed as a real extension in a throwaway Blender user folder.

BLENDER_USER_RESOURCES must be set before bpy is first imported, so it is set here, when
pytest loads this file.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
# the tests mirror the layout (tests/calibration/, tests/lenses/, ...) and import each other's
# helpers by module name (``from test_cli import run_launcher``), whichever file runs alone
for _folder in sorted((ROOT / "tests").iterdir()):
    if _folder.is_dir() and any(_folder.glob("test_*.py")):
        sys.path.insert(0, str(_folder))

sys.path.insert(0, str(ROOT / "tools"))
import blender_session  # noqa: E402

_USER = blender_session.prepare_user_folder()  # removed again when the tests end
PACKAGE = blender_session.PACKAGE


@pytest.fixture(scope="session")
def extension():
    """The add-on, enabled from the working tree (linked into the user extensions repo)."""
    _bpy, package = blender_session.enable(_USER)
    return package


@pytest.fixture()
def bpy_scene(extension):
    """A fresh, empty scene with the add-on enabled; yields ``bpy``."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    assert extension.__name__ in bpy.context.preferences.addons
    yield bpy
