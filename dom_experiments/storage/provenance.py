"""Where a result came from: the source commit of the checkout that made it.

Public API: :class:`SourceState`, :func:`source_state`.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[2]
"""The checkout dom runs from (results name its commit)."""


@dataclass(frozen=True)
class SourceState:
    """``commit``: the checkout's HEAD (40 hex digits), or ``"unknown"`` outside a git checkout; ``dirty``: whether
    tracked files differ from it (then the commit alone does not reproduce the result)."""

    commit: str
    dirty: bool


def source_state(repository: Path = REPOSITORY) -> SourceState:
    """The :class:`SourceState` of ``repository``."""
    def git(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(repository), *args], capture_output=True, text=True, check=False)

    head = git("rev-parse", "HEAD")
    if head.returncode != 0:
        return SourceState("unknown", False)
    changed = git("status", "--porcelain", "--untracked-files=no")
    return SourceState(head.stdout.strip(), bool(changed.stdout.strip()))
