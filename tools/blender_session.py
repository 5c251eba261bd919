"""Run the working tree as an installed extension in the bpy module, without a Blender install.

``start()`` points Blender's user folder at a throwaway directory (``BLENDER_USER_RESOURCES``,
which must be set before bpy is first imported), links this repo into its ``user_default``
extension repository and enables the add-on, exactly as Blender would load an installed copy.
"""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "bl_ext.user_default.camera_imu_calibration"
_folders: list[str] = []


def prepare_user_folder() -> str:
    """A throwaway Blender user folder, set as ``BLENDER_USER_RESOURCES`` (before bpy is imported)."""
    if "bpy" in sys.modules:
        raise RuntimeError("the user folder must be set before bpy is imported")
    user = tempfile.mkdtemp(prefix="calibration-blender-user-")
    _folders.append(user)
    atexit.register(cleanup)
    os.environ["BLENDER_USER_RESOURCES"] = user
    return user


def cleanup() -> None:
    """Remove the user folders made here (also at exit; call it before ``os._exit``)."""
    while _folders:
        shutil.rmtree(_folders.pop(), ignore_errors=True)


def enable(user: str):
    """Link this repo into ``user``'s ``user_default`` extension repository and enable it;
    returns ``(bpy, package module)``."""
    import bpy

    if PACKAGE in bpy.context.preferences.addons:
        return bpy, sys.modules[PACKAGE]
    repo = Path(user) / "extensions" / "user_default"
    repo.mkdir(parents=True, exist_ok=True)
    (Path(user) / "extensions" / "blender_org").mkdir(exist_ok=True)  # the online repo's folder: no warning
    link = repo / "camera_imu_calibration"
    if not link.exists():
        link.symlink_to(ROOT, target_is_directory=True)
    bpy.ops.extensions.repo_refresh_all()
    if bpy.ops.preferences.addon_enable(module=PACKAGE) != {"FINISHED"}:
        raise RuntimeError(f"could not enable {PACKAGE}")
    return bpy, sys.modules[PACKAGE]


def start():
    """Enable the add-on in a throwaway user folder; returns ``(bpy, package module)``."""
    if "bpy" in sys.modules and PACKAGE in sys.modules:
        return sys.modules["bpy"], sys.modules[PACKAGE]
    return enable(prepare_user_folder())
