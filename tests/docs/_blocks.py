"""Collects the fenced code blocks of the README and of docs/, with where each one starts.

The language tag of a block says what the tests do with it (tests/docs/test_code_blocks.py):

- ``python``: run in a fresh Python process against the test's `merit serve`;
- ``bash``: run under ``bash -euo pipefail`` against that server, with the environment's
  ``bin/`` (so ``merit``) first on the PATH;
- ``shell``: shown, not run, for commands that start something long-running (``make demo``,
  ``merit serve``, a full benchmark); each of its ``merit …`` lines must still parse with
  merit's own argument parsers, and each ``make`` target must exist;
- anything else (``text`` for output and equations, ``json``, …): neither run nor checked.

In a run block, ``127.0.0.1:8000`` and ``localhost:8000`` (the default server) are replaced by
the test server's address, and ``MERIT_SERVER`` points at it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
RUN = ("python", "bash")
SHOWN = "shell"
_FENCE = re.compile(r"^(?P<indent> *)(?P<fence>`{3,}|~{3,})(?P<info>[^`]*)$")


@dataclass(frozen=True)
class Block:
    """One fenced block: its file (relative to the repository), first line, language, code."""

    path: str
    line: int
    language: str
    code: str

    @property
    def id(self) -> str:
        return f"{self.path}:{self.line}"


def pages() -> list[Path]:
    """Gives the README and every Markdown page of docs/ (the results folder excluded)."""
    docs = sorted(p for p in (REPO / "docs").rglob("*.md") if "results" not in p.parts)
    return [REPO / "README.md", *docs]


def blocks_of(path: Path) -> list[Block]:
    """Gives the fenced blocks of one Markdown file, in order."""
    found: list[Block] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        match = _FENCE.match(lines[i])
        if not match:
            i += 1
            continue
        fence, indent = match["fence"], len(match["indent"])
        language = match["info"].strip().split(" ")[0].lower() if match["info"].strip() else ""
        start, body = i + 1, []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i][indent:] if lines[i][:indent].strip() == "" else lines[i])
            i += 1
        found.append(Block(str(path.relative_to(REPO)), start, language, "\n".join(body) + "\n"))
        i += 1
    return found


def all_blocks() -> list[Block]:
    """Gives every fenced block of the README and docs/."""
    return [block for page in pages() for block in blocks_of(page)]
