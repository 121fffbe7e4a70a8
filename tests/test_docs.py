"""The documentation's links hold: every relative link in README.md and docs/*.md names a file
inside the repository that exists (and, into a Markdown file, a heading that exists), and
docs/results.md names the commands its figures come from."""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])

_FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.S | re.M)
_CODE = re.compile(r"`[^`\n]*`")
_INLINE = re.compile(r"!?\[[^\]\n]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_REFERENCE = re.compile(r"^\s*\[[^\]\n]+\]:\s*<?(\S+?)>?(?:\s+\S.*)?$", re.M)
_SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")


def _text_without_code(path: Path) -> str:
    return _CODE.sub("", _FENCE.sub("", path.read_text(encoding="utf-8")))


def links(path: Path) -> list[str]:
    """Link targets of a Markdown file (inline, image and reference links), code left out."""
    text = _text_without_code(path)
    return _INLINE.findall(text) + _REFERENCE.findall(text)


def heading_anchors(path: Path) -> set[str]:
    """The anchors GitHub gives a Markdown file's headings (lower case, punctuation dropped,
    spaces to hyphens, a repeated heading suffixed -1, -2, ...)."""
    seen: Counter[str] = Counter()
    out = set()
    for line in _FENCE.sub("", path.read_text(encoding="utf-8")).splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = re.sub(r"[^\w\- ]", "", m.group(1).replace("`", "").lower()).replace(" ", "-")
        out.add(slug if not seen[slug] else f"{slug}-{seen[slug]}")
        seen[slug] += 1
    return out


def _relative(path: Path) -> list[str]:
    return [t for t in links(path) if not _SCHEME.match(t) and not t.startswith("//")]


def test_the_link_finder_sees_inline_image_and_reference_links_not_code(tmp_path) -> None:
    md = tmp_path / "x.md"
    md.write_text(
        '[a](a.md) ![b](fig/b.png "t") `[c](c.md)`\n```\n[d](d.md)\n```\n[e]: e.md\n'
        "[w](https://example.org) [h](#here)\n## Here, `code` (and more)\n## Here, code and more\n",
        encoding="utf-8",
    )
    assert sorted(links(md)) == ["#here", "a.md", "e.md", "fig/b.png", "https://example.org"]
    assert heading_anchors(md) == {"here-code-and-more", "here-code-and-more-1"}


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_names_a_file_in_the_repository(doc: Path) -> None:
    bad = []
    for target in _relative(doc):
        file_part, _, anchor = target.partition("#")
        dest = (doc.parent / file_part).resolve() if file_part else doc
        if not dest.is_relative_to(ROOT):
            bad.append(f"{target}: outside the repository")
        elif not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in heading_anchors(dest):
            bad.append(f"{target}: no heading '#{anchor}' in {dest.relative_to(ROOT)}")
    assert not bad, f"{doc.relative_to(ROOT)}: " + "; ".join(bad)


def test_the_readme_links_only_to_files_inside_the_repository() -> None:
    targets = _relative(ROOT / "README.md")
    assert targets, "README.md links to no file of the repository"
    assert not [t for t in targets if t.startswith("/")], "absolute paths in README.md"


def test_results_names_the_commands_its_figures_come_from() -> None:
    results = ROOT / "docs" / "results.md"
    assert results.is_file(), "docs/results.md is missing"
    text = results.read_text(encoding="utf-8")
    for command in ("pilotclone dagger", "pilotclone transfer", "pilotclone bench"):
        assert command in text, f"docs/results.md does not name `{command}`"
