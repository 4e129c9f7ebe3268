"""Text from a mission file, made safe to show: names reach terminals and figure titles."""

from __future__ import annotations


def printable(text: str) -> str:
    """``text`` with control and other unprintable characters escaped (``\\x00``, ``\\x1b``):
    a name read from a file is shown, never obeyed, by a terminal (nor missing from a font)."""
    return "".join(
        c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text
    )
