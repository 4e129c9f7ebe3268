"""TOML text from a document (a dict as :func:`tomllib.loads` returns it), written compactly.

Arrays are written inline, wrapped at the line width: a long array of numbers or of rows
(positions, vertices, waypoints) gets as many items on each line as fit, tables as ``[a.b]`` and
arrays of tables as ``[[a]]``; a mapping wrapped in :class:`Inline` is written as an inline
table (``tasks = {survey = "wide"}``). Floats are written with ``repr``, which reads back as
the same float, so a document survives ``tomllib.loads(dumps(doc)) == doc`` exactly.
(``tomli_w`` writes every number of a nested array on its own line.)
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

WIDTH = 100
INDENT = "    "
_BARE = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}  # fmt: skip


class Inline(dict):
    """A mapping written as an inline table (``{a = 1, b = 2}``) rather than a ``[table]``."""


def dumps(doc: Mapping[str, Any], header: str = "") -> str:
    """The TOML text of ``doc``; ``header`` lines come first, as comments."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    _table(doc, (), lines)
    return "\n".join(lines).lstrip("\n") + "\n"


# --------------------------------------------------------------------------- tables
def _is_table(v: Any) -> bool:
    return isinstance(v, Mapping) and not isinstance(v, Inline)


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(_is_table(x) for x in v)


def _table(doc: Mapping[str, Any], path: tuple[str, ...], lines: list[str]) -> None:
    """The plain keys of ``doc`` first, then its tables and arrays of tables (TOML puts every
    key after a ``[header]`` into that table)."""
    for k, v in doc.items():
        if not (_is_table(v) or _is_table_array(v)):
            lines.append(f"{key(k)} = {value(v, len(key(k)) + 3)}")
    for k, v in doc.items():
        sub = (*path, k)
        if _is_table(v):
            plain = [x for x in v.values() if not (_is_table(x) or _is_table_array(x))]
            if plain or not v:  # a table of tables only needs no header of its own
                lines += ["", f"[{'.'.join(map(key, sub))}]"]
            _table(v, sub, lines)
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{'.'.join(map(key, sub))}]]"]
                _table(item, sub, lines)


# --------------------------------------------------------------------------- values
def key(k: str) -> str:
    return k if _BARE.fullmatch(k) else string(k)


def string(s: str) -> str:
    """A TOML basic string (control characters, DEL and lone surrogates escaped)."""
    out = []
    for ch in s:
        code = ord(ch)
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        elif 0xD800 <= code <= 0xDFFF:  # not valid in UTF-8: written as U+FFFD
            out.append("\\uFFFD")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return string(v)
    raise TypeError(f"cannot write a {type(v).__name__} to TOML")


def value(v: Any, used: int = 0) -> str:
    """``v`` written after ``used`` characters of its line."""
    if isinstance(v, Inline):
        return "{" + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, Mapping):
        raise TypeError("a table inside an array: wrap it in Inline")
    if isinstance(v, Sequence) and not isinstance(v, str):
        return _array(list(v), used)
    return scalar(v)


def _array(items: list[Any], used: int) -> str:
    parts = [value(x) for x in items]
    one = "[" + ", ".join(parts) + "]"
    if used + len(one) <= WIDTH or len(items) <= 1:
        return one
    rows, row = [], ""
    for p in parts:  # numbers, strings or short rows: as many per line as fit
        if row and len(INDENT) + len(row) + len(p) + 3 > WIDTH:  # ", " p ","
            rows.append(row)
            row = ""
        row += (", " if row else "") + p
    rows.append(row)
    return "[\n" + "".join(f"{INDENT}{r},\n" for r in rows) + "]"
