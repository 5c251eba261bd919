"""Every internal link and image of the README and the guide resolves: relative file links to a
tracked-or-present file, ``#anchor``s to a heading of the target page by GitHub's slug rules
(lower case; punctuation but ``-`` and ``_`` dropped; spaces to ``-``; a repeated heading gets
``-1``, ``-2``, ...)."""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"(?ms)^```.*?^```")
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), ROOT / "CHANGELOG.md"]


def prose(text: str) -> str:
    """The page without its fenced code blocks and inline code spans (a link there is code)."""
    text = FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    return re.sub(r"`[^`\n]*`", "``", text)


def github_slug(heading: str) -> str:
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)   # a link in a heading: its text
    text = re.sub(r"<[^>]+>", "", text).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for line in FENCE.sub("", page.read_text()).splitlines():
        match = re.match(r"#{1,6} (.*?)#*\s*$", line)
        if match:
            slug = github_slug(match.group(1))
            count = seen.get(slug, 0)
            seen[slug] = count + 1
            out.add(slug if count == 0 else f"{slug}-{count}")
    return out


def links() -> list[tuple[Path, int, str]]:
    out = []
    for page in pages():
        text = prose(page.read_text())
        for match in LINK.finditer(text):
            target = match.group(1)
            if not re.match(r"[a-z][a-z0-9+.-]*:", target):     # http:, https:, mailto: are external
                out.append((page, text[: match.start()].count("\n") + 1, target))
    return out


def test_slugs_follow_github():
    assert github_slug("How `f_pin` is chosen (`alpha`)") == "how-f_pin-is-chosen-alpha"
    assert github_slug("Does the SDK's VIO track it?") == "does-the-sdks-vio-track-it"
    assert github_slug("Remap tables: OpenCV where it is exact") == "remap-tables-opencv-where-it-is-exact"
    assert github_slug("Set-up: the two commands") == "set-up-the-two-commands"


def test_pages_have_links():
    assert len(links()) > 50


@pytest.mark.parametrize("page, line, target", [
    pytest.param(page, line, target, id=f"{page.relative_to(ROOT).as_posix()}:line{line}:{target}")
    for page, line, target in links()])
def test_link_resolves(page, line, target):
    path, _, anchor = target.partition("#")
    file = (page.parent / unquote(path)).resolve() if path else page
    assert file.exists(), f"{page.relative_to(ROOT)}:{line}: {target}: no such file"
    assert ROOT in file.parents or file == ROOT, f"{page.relative_to(ROOT)}:{line}: {target}: outside the repository"
    if anchor:
        assert file.suffix == ".md", f"{page.relative_to(ROOT)}:{line}: {target}: an anchor into a file that is not a page"
        assert anchor in anchors(file), (f"{page.relative_to(ROOT)}:{line}: {target}: no heading "
                                         f"'{anchor}' in {file.relative_to(ROOT)}")


def test_every_guide_page_links_back_to_the_readme():
    for page in pages()[1:-1]:
        assert re.search(r"\]\((\.\./)+README\.md", page.read_text()), page.relative_to(ROOT)
