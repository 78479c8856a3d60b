"""The documentation pages describe what is, and list each page once in the sidebar.

How the code got to its state belongs in CHANGELOG.md's versioned sections; a docs page
(docs/*.md) that names an issue number, a follow-up or a session tells history. The
patterns are few and precise, so that legitimate text ("the paper's issue", a URL
fragment such as ``#t=1.2``, code) does not trip them.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"
PAGES = sorted(DOCS.glob("*.md"))

# phrases that signal history, searched in the prose of a page (code removed)
HISTORY = {
    "an issue number": re.compile(r"\bissues?[\s-]+#?\d+", re.I),
    "a ticket number": re.compile(r"(?<![\w&/#])#\d+\b"),
    "a follow-up": re.compile(r"\bfollow[- ]ups?\b", re.I),
    "a session": re.compile(
        r"\b(?:this|last|previous|earlier|next|first|second)\s+session\b", re.I
    ),
    "an earlier state": re.compile(r"\b(?:earlier|earliest|previous|old)\s+state\b", re.I),
}

_FENCE = re.compile(r"^(`{3,}|~{3,}).*?^\1[ \t]*$", re.S | re.M)
_INDENTED = re.compile(r"^(?: {4}|\t).*$", re.M)
_CODE_SPAN = re.compile(r"(`+)(?:(?!\1).)+?\1", re.S)
_LINK_TARGET = re.compile(r"\]\([^)]*\)")


def prose(text: str) -> str:
    """The text of a Markdown page without fenced, indented and inline code or link targets."""
    text = _FENCE.sub("", text)
    text = _INDENTED.sub("", text)
    text = _CODE_SPAN.sub("", text)
    return _LINK_TARGET.sub("]", text)


def history_phrases(text: str) -> list[str]:
    """Every history phrase of ``text``'s prose, as ``kind: 'match'``."""
    body = prose(text)
    return [f"{kind}: {m.group(0)!r}" for kind, rx in HISTORY.items() for m in rx.finditer(body)]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_the_page_tells_no_history(page):
    found = history_phrases(page.read_text())
    assert not found, f"{page.name} tells history (move it to CHANGELOG.md): {found}"


@pytest.mark.parametrize(
    "text",
    [
        "The robot walks (issue 6).",
        "as in Issue #13, point 7",
        "after the issue-6 follow-up",
        "fixed in #42 and",
        "## Results (follow-up 3)",
        "the follow-ups changed it",
        "measured in the last session",
        "with the overflow fix of this session",
        "the changes of the second session",
        "The paragraph below is the earlier state.",
    ],
)
def test_history_phrases_are_found(text):
    assert history_phrases(text), text


@pytest.mark.parametrize(
    "text",
    [
        "the paper's issue with the horizon",
        "The URL fragment `#t=1.2` pauses at 1.2 s",
        "see [the results](walking_physics.md#results) and [x](page.md#3-steps)",
        "```\nrobust-mpc walk  # issue 6\n```\n",
        "    pip install x   # issue 6 (an indented code block)\n",
        "the state of the generator; a follower foot",
        "Fig. 13 and eq. (16), 5 of 2270 samples",
    ],
)
def test_legitimate_text_passes(text):
    assert not history_phrases(text), text


def _toctree_entries() -> list[tuple[str, str]]:
    """(page holding the toctree, entry) for every entry of every toctree of the site."""
    block = re.compile(r"^```\{toctree\}[^\n]*\n(.*?)^```", re.S | re.M)
    entries = []
    for page in PAGES:
        for body in block.findall(page.read_text()):
            for line in body.splitlines():
                line = line.strip()
                if line and not line.startswith(":"):
                    entries.append((page.name, line))
                elif line.startswith(":glob:"):
                    entries.append((page.name, ":glob:"))
    return entries


def test_every_page_is_in_the_sidebar_exactly_once():
    entries = _toctree_entries()
    assert ":glob:" not in [e for _, e in entries], "a glob toctree lists pages a second time"
    names = [e.removesuffix(".md") for _, e in entries]
    pages = {p.stem for p in PAGES} - {"index"}
    twice = sorted({n for n in names if names.count(n) > 1})
    assert not twice, f"listed more than once in the toctrees: {twice}"
    assert set(names) == pages, (
        f"missing: {sorted(pages - set(names))}, unknown: {sorted(set(names) - pages)}"
    )
