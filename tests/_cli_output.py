"""What a command said on stderr, without its progress lines (which a busy machine may add to
any phase that takes over 2 s: ``label ...``, ``label: done (3 s)``, ``label: 40 % (...)``)."""

from __future__ import annotations

import re

PROGRESS = re.compile(r"( \.\.\.|: done \(\d+ s\)|: \d+ % \(.*\)|: [\d,]+ \w+ \(\d+ s\))$")


def messages(stderr: str) -> list[str]:
    """The lines of ``stderr`` that are not progress lines."""
    return [ln for ln in stderr.strip().splitlines() if not PROGRESS.search(ln)]
