"""The one place that knows Blender releases apart (blender/compat.py), and that it is the only one."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_still_image_format_is_set_and_restored_on_this_blender(bpy_scene, extension):
    import importlib

    compat = importlib.import_module(extension.__name__ + ".blender.compat")
    image = bpy_scene.context.scene.render.image_settings
    names = compat.image_format_attributes(image)
    assert names[-1] == "file_format"
    before = [getattr(image, n) for n in names]
    compat.set_still_image_format(image, "OPEN_EXR")
    assert image.file_format == "OPEN_EXR"
    compat.set_still_image_format(image, "PNG")
    assert image.file_format == "PNG"
    for name, value in zip(names, before):
        setattr(image, name, value)
    assert [getattr(image, n) for n in names] == before


def test_no_other_module_tells_blender_releases_apart():
    sources = [p for p in ROOT.glob("**/*.py") if ".venv" not in p.parts[len(ROOT.parts):][0] and p.name != "compat.py"
               and p.parts[len(ROOT.parts)] not in ("tests", "tools", "benchmarks")]
    assert any(p.parent.name == "binding" for p in sources)
    version_check = re.compile(r"bpy\.app\.version\b|hasattr\((image|render|scene|bpy\.types)|\bmedia_type\b")
    offenders = [f"{p.relative_to(ROOT)}:{n}" for p in sources for n, line in enumerate(p.read_text().splitlines(), 1)
                 if version_check.search(line)]
    assert not offenders, offenders


def _background_python(code: str) -> subprocess.CompletedProcess:
    """``code`` in a new process with the extension enabled (``package``) in bpy's background mode."""
    env = {k: v for k, v in os.environ.items() if k != "BLENDER_USER_RESOURCES"}
    prologue = ("import os, sys; sys.path.insert(0, 'tools'); import importlib, blender_session\n"
                "bpy, package = blender_session.start()\n"
                "compat = importlib.import_module(package.__name__ + '.blender.compat')\n")
    return subprocess.run([sys.executable, "-c", prologue + code], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)


def test_gpu_work_drops_the_egl_noise_and_passes_everything_else_on():
    """A Workbench render on a machine without a GPU makes Blender print EGL_BAD_MATCH lines (on
    this machine: without the filter they are there); every other line written to stderr, from C
    or Python, before, during or after, is kept, in order, a last line without a newline too."""
    done = _background_python(
        "scene = bpy.context.scene\n"
        "scene.render.engine = 'BLENDER_WORKBENCH'\n"
        "scene.render.resolution_x, scene.render.resolution_y = 16, 16\n"
        "os.write(2, b'before\\n')\n"
        "with compat.gpu_work_quietly():\n"
        "    os.write(2, b'a real error\\n' + compat.EGL_NOISE + b': Arguments are inconsistent\\nsecond ')\n"
        "    print('from Python', file=sys.stderr)\n"
        "    bpy.ops.render.render(write_still=False)\n"
        "    os.write(2, b'no newline')\n"
        "os.write(2, b'\\nafter\\n')\n")
    assert done.returncode == 0, done.stderr
    assert "EGL" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if line in ("before", "a real error", "second from Python",
                                                                    "no newline", "after")]
    assert lines == ["before", "a real error", "second from Python", "no newline", "after"], done.stderr
    unfiltered = _background_python("bpy.context.scene.render.engine = 'BLENDER_WORKBENCH'\n"
                                    "bpy.context.scene.render.resolution_x = 16\n"
                                    "bpy.ops.render.render(write_still=False)\n")
    # what the filter is for: the lines Blender prints on a machine without a GPU (5.3, on a machine
    # with the libraries Debian's ffmpeg brings for the SDK oracle, was seen printing none)
    assert unfiltered.returncode == 0
    if "EGL_BAD_MATCH" not in unfiltered.stderr:
        assert "EGL" not in unfiltered.stderr, unfiltered.stderr


def test_report_says_nothing_of_egl_on_stderr(tmp_path):
    env = dict(os.environ, PYTHON=sys.executable)
    env.pop("BLENDER_USER_RESOURCES", None)
    page = tmp_path / "report.html"
    done = subprocess.run([str(ROOT / "bin" / "calibration"), "report", str(ROOT / "examples" / "calibration.json"),
                           "-o", str(page)], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0 and page.is_file(), done.stderr
    assert "EGL" not in done.stderr and done.stdout.startswith("OK "), done.stderr
