"""CHANGELOG.md is in the Keep a Changelog form, and its latest release is the manifest's version."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def releases() -> list[tuple[str, str]]:
    """(version, date) of every release heading, newest first; ``[Unreleased]`` is not one."""
    text = (ROOT / "CHANGELOG.md").read_text()
    return re.findall(r"(?m)^## \[(\d+\.\d+\.\d+)\] - (\d{4}-\d{2}-\d{2})$", text)


def test_latest_release_is_the_manifest_version():
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    assert releases(), "CHANGELOG.md has no release"
    assert releases()[0][0] == manifest["version"]


def test_keep_a_changelog_form():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert text.startswith("# Changelog\n")
    headings = re.findall(r"(?m)^## (.*)$", text)
    assert all(h == "[Unreleased]" or re.fullmatch(r"\[\d+\.\d+\.\d+\] - \d{4}-\d{2}-\d{2}", h) for h in headings), headings
    assert headings.index("[Unreleased]") == 0 if "[Unreleased]" in headings else True
    versions = [tuple(map(int, v.split("."))) for v, _date in releases()]
    assert versions == sorted(versions, reverse=True) and len(set(versions)) == len(versions)
    kinds = set(re.findall(r"(?m)^### (.*)$", text))
    assert kinds <= {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}, kinds
