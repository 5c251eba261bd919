"""Test set-up: the repo root on sys.path for the bpy-free core, and for Blender tests the
working tree installed as a real extension in a throwaway Blender user folder.

BLENDER_USER_RESOURCES must be set before bpy is first imported, so it is set here, when
pytest loads this file.

Wheel mode (``CALIBRATION_TEST_WHEEL=path/to/the.whl``, what ``make test-wheel`` runs in a venv that
holds only that wheel, installed, its dependencies and pytest): ``addon`` is the installed package
``camera_imu_calibration`` (a link named ``addon`` to it, first on sys.path; the repo root is
not on sys.path), no Blender user folder is made, and the tests that need bpy, the repo's
Blender venv through a helper of theirs, or OpenCV's contrib modules are deselected, and so are
the checks of the repository itself (the top-level test files but test_wheel.py), each counted
by its reason at the end of the run. Out of wheel mode, the tests of the wheel itself
(those that use the ``wheel_file`` fixture) are deselected instead.
"""

from __future__ import annotations

import ast
import atexit
import inspect
import os
import re
import shutil
import sys
import sysconfig
import tempfile
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the built wheel, installed in this venv: wheel mode
WHEEL_FILE = os.environ.get("CALIBRATION_TEST_WHEEL", "")
WHEEL = WHEEL_FILE != ""


def _installed_package_as_addon() -> Path:
    """Make ``import addon`` the installed ``camera_imu_calibration``; returns its folder."""
    sys.path[:] = [p for p in sys.path if Path(p or os.curdir).resolve() != ROOT]
    import camera_imu_calibration

    installed = Path(camera_imu_calibration.__file__).resolve().parent
    site = Path(sysconfig.get_paths()["purelib"]).resolve()
    if not installed.is_relative_to(site):
        raise RuntimeError(f"wheel mode: camera_imu_calibration is {installed}, not installed in {site}")
    alias = Path(tempfile.mkdtemp(prefix="calibration-wheel-"))
    atexit.register(shutil.rmtree, alias, True)
    (alias / "addon").symlink_to(installed, target_is_directory=True)
    sys.path.insert(0, str(alias))
    import addon

    if Path(addon.__file__).resolve().parent != installed:
        raise RuntimeError(f"wheel mode: addon is {addon.__file__}, not the installed package")
    return installed


if not WHEEL:
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
# the tests mirror the layout (tests/calibration/, tests/lenses/, ...) and import each other's
# helpers by module name (``from test_cli import run_launcher``), whichever file runs alone
for _folder in sorted((ROOT / "tests").iterdir()):
    if _folder.is_dir() and any(_folder.glob("test_*.py")):
        sys.path.insert(0, str(_folder))

sys.path.insert(0, str(ROOT / "tools"))
if WHEEL:
    INSTALLED = _installed_package_as_addon()
else:
    import blender_session  # noqa: E402

    _USER = blender_session.prepare_user_folder()  # removed again when the tests end
    PACKAGE = blender_session.PACKAGE


@pytest.fixture(scope="session")
def extension():
    """The add-on, enabled from the working tree (linked into the user extensions repo)."""
    if WHEEL:
        raise RuntimeError("wheel mode has no extension: this test should have been deselected")
    _bpy, package = blender_session.enable(_USER)
    return package


@pytest.fixture(scope="session")
def wheel_file() -> Path:
    """The wheel that this venv installed (wheel mode only)."""
    path = Path(WHEEL_FILE)
    assert path.is_file(), f"CALIBRATION_TEST_WHEEL={WHEEL_FILE}: no such wheel"
    return path


@pytest.fixture()
def bpy_scene(extension):
    """A fresh, empty scene with the add-on enabled; yields ``bpy``."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    assert extension.__name__ in bpy.context.preferences.addons
    yield bpy


# --------------------------------------------------------------------------------------------
# wheel mode: what the installed package cannot run

#: what, in a test's code (or a helper's or fixture's of the tests it uses), needs Blender:
#: bpy itself, the extension or its session (the ``extension`` fixture), the ``bin/calibration``
#: launcher run with this venv's Python (``run_launcher``, ``LAUNCHER``, ``_run_into_closed_pipe``,
#: ``calibration_cli``: the docs' blocks), and the zip built with bpy's extension tool
NEEDS_BLENDER = re.compile(r"\b(bpy|mathutils|blender_session|run_launcher|LAUNCHER|_run_into_closed_pipe|PYTHON=sys\.executable|"
                           r"calibration_cli|build_extension)\b")
#: OpenCV's contrib modules, which the tests use as references (the package needs the main ones)
NEEDS_CONTRIB = re.compile(r"\bcv2\.omnidir\b")


def _code_of(obj) -> str | None:
    """``obj``'s source without its comments and docstrings, or None when it has none."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(obj)))
    except (OSError, TypeError, SyntaxError):
        return None
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.body and \
                isinstance(node.body[0], ast.Expr) and isinstance(node.body[0].value, ast.Constant):
            node.body = node.body[1:] or [ast.Pass()]
    return ast.unparse(tree)


def _of_the_tests(obj) -> bool:
    path = getattr(sys.modules.get(getattr(obj, "__module__", "") or ""), "__file__", None)
    return bool(path) and Path(path).resolve().is_relative_to(ROOT / "tests")


def _needs(obj, seen: dict) -> set[str]:
    """The reasons (``bpy``, ``opencv-contrib``) that ``obj`` (a test, helper or fixture
    function, or a class of the tests) and the helpers and classes of the tests it names need."""
    key = id(obj)
    if key in seen:
        return seen[key]
    seen[key] = set()
    code = _code_of(obj)
    if code is None:
        return set()
    found = set()
    if NEEDS_BLENDER.search(code):
        found.add("bpy")
    if NEEDS_CONTRIB.search(code):
        found.add("opencv-contrib")
    names = getattr(inspect.unwrap(obj), "__globals__", None) or vars(sys.modules.get(obj.__module__, object()))
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Name) and node.id in names:
            used = names[node.id]
            if (inspect.isfunction(used) or inspect.isclass(used)) and _of_the_tests(used):
                found |= _needs(used, seen)
    seen[key] = found
    return found


WHY = {"repo": "check the repository itself (its docs, layers, zip), not the package: make test runs them",
       "bpy": "need bpy, the extension or the repo's Blender venv through a helper",
       "opencv-contrib": "need OpenCV's contrib modules (references; the package needs the main ones)",
       "wheel": "test the installed wheel (make test-wheel runs them)"}
_deselected: dict[str, int] = {}


def pytest_collection_modifyitems(config, items):
    if not WHEEL:
        _deselect(config, items, lambda item: {"wheel"} if "wheel_file" in item.fixturenames else set())
        return
    import cv2

    seen: dict = {}
    contrib = hasattr(cv2, "omnidir")

    def reasons(item) -> set[str]:
        if item.path.parent == ROOT / "tests" and item.path.name != "test_wheel.py":
            return {"repo"}
        function = getattr(item, "function", None)
        found = _needs(function, seen) if function is not None else set()
        for name in item.fixturenames:
            for definition in item._fixtureinfo.name2fixturedefs.get(name, ()):
                if _of_the_tests(definition.func):
                    found |= _needs(definition.func, seen)
        return found - {"opencv-contrib"} if contrib else found

    _deselect(config, items, reasons)


def _deselect(config, items, reasons) -> None:
    """Deselect (never skip) the items that ``reasons`` gives a reason for, counted by the first."""
    keep, drop = [], []
    for item in items:
        found = reasons(item)
        if found:
            drop.append(item)
            reason = min(found, key=list(WHY).index)
            _deselected[reason] = _deselected.get(reason, 0) + 1
        else:
            keep.append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep


def pytest_report_header(config):
    if WHEEL:
        import addon

        return f"wheel mode: addon is the installed package at {Path(addon.__file__).resolve().parent}"
    return None


def pytest_terminal_summary(terminalreporter):
    for reason, count in sorted(_deselected.items()):
        terminalreporter.write_line(f"{'wheel mode: ' if WHEEL else ''}{count} deselected: they {WHY[reason]}")
