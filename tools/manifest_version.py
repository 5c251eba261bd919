"""The version, from its one place: ``version`` in ``blender_manifest.toml``.

``pyproject.toml`` reads it from here (``[tool.setuptools.dynamic]``, ``attr``), so the pip
package and the extension zip always carry the same number; print it with
``python tools/manifest_version.py``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

MANIFEST = Path(__file__).resolve().parents[1] / "blender_manifest.toml"


def manifest_version(manifest: Path = MANIFEST) -> str:
    return str(tomllib.loads(manifest.read_text(encoding="utf-8"))["version"])


VERSION = manifest_version()

if __name__ == "__main__":
    print(VERSION)
