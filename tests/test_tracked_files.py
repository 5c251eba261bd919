"""The repository's tracked text files hold no merge-conflict markers: a merge resolved by hand
(the work arrives on branches) must not land a half-resolved file, and a changelog, a page or a
module with ``<<<<<<<`` in it still parses or renders, so nothing else would say so."""

from __future__ import annotations

import re
from pathlib import Path

from test_readme import tracked_files

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(rb"^(<{7} |={7}$|>{7} )", re.M)


def test_no_tracked_file_holds_a_merge_conflict_marker():
    names = tracked_files()
    assert len(names) > 100, "git ls-files listed almost nothing"
    found = []
    for name in names:
        path = ROOT / name
        if not path.is_file() or path.is_symlink():
            continue
        data = path.read_bytes()
        if b"\0" in data[:8192]:  # a binary file (an image, a video)
            continue
        for m in MARKER.finditer(data):
            line = data[: m.start()].count(b"\n") + 1
            found.append(f"{name}:{line}: {m.group(0).decode().strip()}")
    assert not found, "merge-conflict markers: " + ", ".join(found)
