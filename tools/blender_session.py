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


def start():
    """Enable the add-on; returns ``(bpy, package module)``."""
    if "bpy" in sys.modules and PACKAGE in sys.modules:
        return sys.modules["bpy"], sys.modules[PACKAGE]
    if "bpy" in sys.modules:
        raise RuntimeError("start() must run before bpy is imported")
    user = tempfile.mkdtemp(prefix="calibration-blender-user-")
    atexit.register(shutil.rmtree, user, True)
    os.environ["BLENDER_USER_RESOURCES"] = user
    import bpy

    repo = Path(user) / "extensions" / "user_default"
    repo.mkdir(parents=True, exist_ok=True)
    (Path(user) / "extensions" / "blender_org").mkdir()  # the online repo's folder: no warning
    (repo / "camera_imu_calibration").symlink_to(ROOT, target_is_directory=True)
    bpy.ops.extensions.repo_refresh_all()
    if bpy.ops.preferences.addon_enable(module=PACKAGE) != {"FINISHED"}:
        raise RuntimeError(f"could not enable {PACKAGE}")
    return bpy, sys.modules[PACKAGE]
