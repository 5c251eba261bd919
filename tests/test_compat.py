"""The one place that knows Blender releases apart (compat.py), and that it is the only one."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_still_image_format_is_set_and_restored_on_this_blender(bpy_scene, extension):
    import importlib

    compat = importlib.import_module(extension.__name__ + ".compat")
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
    assert any(p.name == "binding.py" for p in sources)
    version_check = re.compile(r"bpy\.app\.version\b|hasattr\((image|render|scene|bpy\.types)|\bmedia_type\b")
    offenders = [f"{p.relative_to(ROOT)}:{n}" for p in sources for n, line in enumerate(p.read_text().splitlines(), 1)
                 if version_check.search(line)]
    assert not offenders, offenders
