"""Run the working tree as an installed extension in the bpy module, without a Blender install.

``start()`` points Blender's user folder at a throwaway directory (``BLENDER_USER_RESOURCES``,
which must be set before bpy is first imported), links this repo into its ``user_default``
extension repository and enables the add-on, exactly as Blender would load an installed copy.
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "bl_ext.user_default.camera_imu_calibration"
_folders: list[str] = []


#: the user folders' names in the temp folder; a lock file in each is held while it is in use
USER_FOLDER_PREFIX = "calibration-blender-user-"
LOCK_NAME = ".in-use.lock"
#: a folder is made under a dot name, locked, then renamed: one seen under its own name is locked
#: already, or its run is gone. A dot folder older than this is one whose run died while making it.
STAGING_SECONDS = 60.0
_locks: list[int] = []


def prepare_user_folder(private_temp: bool = False) -> str:
    """A throwaway Blender user folder, set as ``BLENDER_USER_RESOURCES`` (before bpy is imported).

    It holds an flock on its lock file while this process lives (the kernel drops it when the
    process ends, ``kill -9`` included), so that the next start removes the folders of killed
    runs (``remove_stale_user_folders``) and never one in use. ``private_temp``: the process's
    temp files (Python's ``tempfile``, Blender's own ``blender_*`` folder) go into a ``tmp``
    folder inside it, so that they go with it."""
    if "bpy" in sys.modules:
        raise RuntimeError("the user folder must be set before bpy is imported")
    parent = tempfile.gettempdir()
    remove_stale_user_folders(parent)
    staging = tempfile.mkdtemp(prefix="." + USER_FOLDER_PREFIX, dir=parent)
    lock = os.open(os.path.join(staging, LOCK_NAME), os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    fcntl.flock(lock, fcntl.LOCK_EX)
    _locks.append(lock)
    user = os.path.join(parent, os.path.basename(staging)[1:])
    os.rename(staging, user)  # an existing folder of that name is not empty: refused
    _folders.append(user)
    atexit.register(cleanup)
    os.environ["BLENDER_USER_RESOURCES"] = user
    if private_temp:
        temp = os.path.join(user, "tmp")
        os.mkdir(temp)
        os.environ["TMPDIR"] = tempfile.tempdir = temp
    return user


def remove_stale_user_folders(parent: str | None = None) -> list[str]:
    """Remove the user folders in ``parent`` (default: the temp folder) whose lock no process
    holds (their run was killed); returns them. A folder without a lock file (made by an older
    version of this module) is left alone: nothing tells whether it is in use."""
    parent = parent or tempfile.gettempdir()
    removed = []
    try:
        names = [n for n in os.listdir(parent) if n.lstrip(".").startswith(USER_FOLDER_PREFIX)]
    except OSError:
        return removed
    for name in names:
        folder = os.path.join(parent, name)
        try:
            if name.startswith(".") and time.time() - os.lstat(folder).st_mtime < STAGING_SECONDS:
                continue  # being made now
            lock = os.open(os.path.join(folder, LOCK_NAME), os.O_RDWR | os.O_CLOEXEC)
        except FileNotFoundError:
            if name.startswith("."):  # its run died before it was locked
                shutil.rmtree(folder, ignore_errors=True)
                removed.append(folder)
            else:  # its run died while removing it, after the lock file (an empty folder holds nothing)
                with contextlib.suppress(OSError):
                    os.rmdir(folder)
                    removed.append(folder)
            continue
        except OSError:  # not a folder, or another user's
            continue
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # in use
            os.close(lock)
            continue
        try:
            _remove_locked_last(folder)
            removed.append(folder)
        finally:
            os.close(lock)
    return removed


def cleanup() -> None:
    """Remove the user folders made here (also at exit; call it before ``os._exit``), the lock
    file last: a run killed meanwhile leaves a folder the next start can take for stale."""
    while _folders:
        _remove_locked_last(_folders.pop())
    while _locks:
        os.close(_locks.pop())


def _remove_locked_last(folder: str) -> None:
    try:
        names = os.listdir(folder)
    except OSError:
        return
    for name in names:
        if name != LOCK_NAME:
            path = os.path.join(folder, name)
            if os.path.isdir(path) and not os.path.islink(path):
                shutil.rmtree(path, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    os.unlink(path)
    with contextlib.suppress(OSError):
        os.unlink(os.path.join(folder, LOCK_NAME))
    with contextlib.suppress(OSError):
        os.rmdir(folder)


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
