"""Every relative link of the README, the docs and the published boards names a file that
exists and, with a ``#fragment``, one of that page's headings."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [
    ROOT / "README.md",
    *sorted((ROOT / "docs").rglob("*.md")),
    *sorted((ROOT / "leaderboards").glob("*.md")),
]


def unfenced(text: str) -> str:
    """``text`` without its fenced blocks."""
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


def prose(text: str) -> str:
    """``text`` without its fenced blocks and inline code, where a ``](...)`` is not a link."""
    return re.sub(r"`[^`\n]*`", "", unfenced(text))


def anchors(text: str) -> set[str]:
    """The fragments a page's headings get, as GitHub makes them: lowercase, punctuation
    dropped, spaces as hyphens, a repeated heading numbered from 1."""
    found: set[str] = set()
    seen: dict[str, int] = {}
    for line in unfenced(text).splitlines():
        heading = re.match(r"#{1,6} (.+)", line)
        if heading is None:
            continue
        slug = re.sub(r"[^\w\- ]", "", heading.group(1).strip().lower()).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        found.add(slug if count == 0 else f"{slug}-{count}")
    return found


def broken_links(page: Path) -> list[str]:
    problems = []
    for match in re.finditer(r"\]\(([^)\s]+)\)", prose(page.read_text())):
        target = match.group(1)
        if re.match(r"[a-z]+:", target):  # https:, mailto:
            continue
        path, _, fragment = target.partition("#")
        destination = (page.parent / path) if path else page
        if not destination.exists():
            problems.append(f"{target}: no such file")
        elif (
            fragment
            and destination.suffix == ".md"
            and fragment not in anchors(destination.read_text())
        ):
            problems.append(f"{target}: no heading #{fragment} in {destination.name}")
    return problems


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(ROOT)))
def test_every_relative_link_resolves(page: Path) -> None:
    assert broken_links(page) == []


def test_a_missing_file_or_heading_is_reported(tmp_path: Path) -> None:
    (tmp_path / "other.md").write_text("# Other page\n\n## The paper's orderings\n")
    page = tmp_path / "page.md"
    page.write_text(
        "# Page\n\nSee [it](other.md#the-papers-orderings), [here](#page),\n"
        "[gone](gone.md), [typo](other.md#the-paper-orderings) and `[code](gone.md)`.\n"
        "```\n[fenced](gone.md)\n```\n"
    )
    assert broken_links(page) == [
        "gone.md: no such file",
        "other.md#the-paper-orderings: no heading #the-paper-orderings in other.md",
    ]


def test_headings_get_githubs_fragments() -> None:
    text = "# Fitting a method: `vsbench fit`\n## Notes\n## Notes\n```\n# not a heading\n```\n"
    assert anchors(text) == {"fitting-a-method-vsbench-fit", "notes", "notes-1"}
