"""The file reference, generated from a JSON Schema: every table and key, with an example.

:func:`reference_markdown` turns the schema of :mod:`.schema` (or the sweep file's) into a
Markdown page: one section per table, in the order a file reads (top-level tables first, then
the tables inside them), each with a row per key — type, default, bounds, unit and the key's
one-line description — and an example cut verbatim from a bundled file that has the table.
A unit is written at the end of a key's description in brackets (``"Time step [s]."``) and
gets its own column. ``scripts/make_reference.py`` writes the pages; a test checks that the
committed pages are what this module generates.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

# the units a description may end with, in brackets: anything else is an error
UNITS = ("length", "length/s", "length/s²", "s", "rad", "rad/s", "1/s", "steps", "m", "m/s", "deg")
_UNIT = re.compile(r"\s*\[([^\[\]]+)\]\.?$")

Example = Callable[[str], "tuple[str, str] | None"]  # header -> (TOML text, where it is from)


def split_unit(description: str) -> tuple[str, str]:
    """``"Time step [s]."`` -> ``("Time step.", "s")``; no bracket at the end: no unit."""
    m = _UNIT.search(description)
    if not m or m.group(1) not in UNITS:
        return description, ""
    text = description[: m.start()].rstrip()
    return (text if text.endswith(".") else text + "."), m.group(1)


def _plural(kind: str) -> str:
    return kind + "s" if kind in ("number", "integer", "string", "boolean") else kind


def _ref(node: dict[str, Any]) -> str | None:
    ref = node.get("$ref")
    return ref.rsplit("/", 1)[-1] if isinstance(ref, str) else None


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return str(value)


class _Page:
    def __init__(self, schema: dict[str, Any]) -> None:
        self.schema = schema
        self.defs: dict[str, dict[str, Any]] = schema.get("$defs", {})
        self.sections: list[tuple[str, str, str]] = []  # (def name, header, anchor)
        self.where: dict[str, list[str]] = {}  # def name -> every header it appears under
        self.anchor: dict[str, str] = {}

    # ------------------------------------------------------------ where each table sits
    def _children(self, node: dict[str, Any], prefix: str):
        """(def, header, anchor) of the tables directly inside ``node``'s properties."""
        for key, prop in node.get("properties", {}).items():
            path = f"{prefix}.{key}" if prefix else key
            if (name := _ref(prop)) is not None:
                yield name, f"[{path}]", path
            elif prop.get("type") == "array" and (name := _ref(prop.get("items", {}))):
                yield name, f"[[{path}]]", path
            elif prop.get("type") == "object" and isinstance(
                prop.get("additionalProperties"), dict
            ):
                inner = prop["additionalProperties"]
                if (name := _ref(inner)) is not None:
                    yield name, f"[{path}.NAME]", f"{path}-name"
                for branch in inner.get("anyOf", []):  # inline tables as values: {range = ...}
                    if (name := _ref(branch)) is not None:
                        shown = ", ".join(f"{k} = …" for k in self.defs[name].get("required", []))
                        yield name, f"{path}.KEY = {{{shown}}}", f"{path}-{name.lower()}"

    def locate(self) -> None:
        queue = [(self.schema, "")]
        while queue:
            node, prefix = queue.pop(0)
            for name, header, anchor in self._children(node, prefix):
                anchor = re.sub(r"[^a-z0-9]+", "-", anchor.lower()).strip("-")
                self.where.setdefault(name, []).append(header)
                if name in self.anchor:
                    continue
                self.anchor[name] = anchor
                self.sections.append((name, header, anchor))
                inner = header.strip("[]") if "=" not in header else ""
                queue.append((self.defs[name], inner))

    # ------------------------------------------------------------ one key
    def type_of(self, prop: dict[str, Any]) -> str:
        if (name := _ref(prop)) is not None:
            return f"table ([`{self.first(name)}`](#{self.anchor[name]}))"
        if "const" in prop:
            return f"`{_toml(prop['const'])}`"
        if "enum" in prop:
            return "one of " + ", ".join(f"`{_toml(v)}`" for v in prop["enum"])
        if "anyOf" in prop:
            return " or ".join(self.type_of(b) for b in prop["anyOf"])
        kind = prop.get("type")
        if kind == "array":
            items = prop.get("items", {})
            n = prop.get("minItems")
            if n is not None and n == prop.get("maxItems"):
                return f"[{n} × {self.type_of(items)}]" if "items" in items or "$ref" in items \
                    else f"[{n} {self.type_of(items)}s]"  # fmt: skip
            if (name := _ref(items)) is not None:
                return f"list of tables ([`{self.first(name)}`](#{self.anchor[name]}))"
            return f"list of {_plural(self.type_of(items))}" if items else "list"
        if kind == "object":
            inner = prop.get("additionalProperties")
            if isinstance(inner, dict):
                return f"table of name → {self.type_of(inner)}" if inner else "table"
            return "table"
        return kind or "any value"

    def first(self, name: str) -> str:
        return self.where[name][0]

    @staticmethod
    def bounds_of(prop: dict[str, Any]) -> str:
        out = []
        for key, op in (("exclusiveMinimum", ">"), ("minimum", "≥"), ("exclusiveMaximum", "<"),
                        ("maximum", "≤")):  # fmt: skip
            if key in prop:
                out.append(f"{op} {_toml(prop[key])}")
        if prop.get("type") == "array" and "minItems" in prop:
            if prop.get("maxItems") != prop["minItems"]:
                n = prop["minItems"]
                out.append(f"≥ {n} item{'s' * (n != 1)}")
        if prop.get("minLength") == 1 or prop.get("minProperties") == 1:
            out.append("not empty")
        for branch in prop.get("anyOf", []):
            inner = _Page.bounds_of(branch)
            if inner:
                kind = {"array": "list"}.get(branch.get("type", ""), branch.get("type", ""))
                out.append(f"{kind} {inner}".strip())
        return ", ".join(out)

    def rows(self, node: dict[str, Any]) -> list[str]:
        required = set(node.get("required", []))
        lines = [
            "| key | type | default | bounds | unit | description |",
            "|---|---|---|---|---|---|",
        ]
        for key, prop in node.get("properties", {}).items():
            text, unit = split_unit(prop.get("description", ""))
            if key in required:
                default = "**required**"
            elif "default" in prop and prop["default"] not in ([], ""):
                default = f"`{_toml(prop['default'])}`"
            else:
                default = "–"
            cells = [f"`{key}`", self.type_of(prop), default, self.bounds_of(prop), unit, text]
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        return lines

    @staticmethod
    def by_shape(node: dict[str, Any]) -> list[str]:
        """The keys each shape (model) takes, from the schema's if/then conditions."""
        lines = []
        for cond in node.get("allOf", []):
            ((disc, value),) = ((k, v["const"]) for k, v in cond["if"]["properties"].items())
            then = cond["then"]
            needed = set(then.get("required", []))
            keys = [k for k in then["propertyNames"]["enum"] if k != disc]
            shown = ", ".join(f"`{k}`" + (" (required)" if k in needed else "") for k in keys)
            lines.append(f"- `{disc} = {_toml(value)}`: {shown}")
        if lines:
            return ["", "Keys by " + (lines[0].split("`")[1].split(" =")[0]) + ":", "", *lines]
        return []


def _lead(description: str) -> str:
    """A table's description without the ``[header]``: prefix its docstring starts with."""
    return re.sub(r"^`[^`]*`(\s*\(and `[^`]*`\))?:\s*", "", description).strip()


def reference_markdown(schema: dict[str, Any], title: str, intro: str, example: Example) -> str:
    """The reference page of ``schema`` (a JSON Schema with ``$defs``), as Markdown text.

    Args:
        schema: the file's JSON Schema (tables as ``$ref`` into ``$defs``).
        title: the page's title.
        intro: Markdown text under the title.
        example: ``example(header)`` gives ``(toml_text, source)`` of a bundled file's table
            (``header`` is ``"top level"``, ``"[domain]"``, ``"[[agents]]"``, ...) or None.

    Returns:
        The page, ending with a newline.
    """
    page = _Page(schema)
    page.locate()
    out = [f"# {title}", "", intro.strip(), ""]
    out += ["## Top level", "", _lead(schema.get("description", "")), ""]
    out += ["The keys outside any table:", "", *page.rows(schema)]
    out += _example(example, "top level")
    for key, prop in schema.get("properties", {}).items():  # free-form tables: [parameters]
        inner = prop.get("additionalProperties")
        if prop.get("type") == "object" and isinstance(inner, dict) and _ref(inner) is None:
            out += _example(example, f"[{key}]")
    for name, header, anchor in page.sections:
        node = page.defs[name]
        out += ["", f"## `{header}` {{#{anchor}}}", ""]
        also = [h for h in page.where[name] if h != header]
        lead = _lead(node.get("description", ""))
        if lead:
            out += [lead[:1].upper() + lead[1:], ""]
        if also:
            out += ["The same keys under " + ", ".join(f"`{h}`" for h in also) + ".", ""]
        out += page.rows(node) + page.by_shape(node)
        out += _example(example, header)
    return "\n".join(out).rstrip() + "\n"


def _example(example: Example, header: str) -> list[str]:
    found = example(header)
    if found is None:
        return []
    text, source = found
    return ["", f"Example ({source}):", "", "```toml", text.rstrip(), "```"]


# ---------------------------------------------------------------- examples from files
def _header_pattern(header: str) -> re.Pattern[str]:
    body = re.escape(header).replace(re.escape(".NAME"), r"\.[A-Za-z0-9_\"-]+")
    return re.compile(rf"^{body}\s*(#.*)?$")


def toml_block(text: str, header: str) -> str | None:
    """The lines of ``header``'s first table in TOML ``text`` (verbatim, comments kept), up to
    the next table; ``"top level"``: the keys before the first table. None if there is none."""
    lines = text.splitlines()
    is_header = re.compile(r"^\s*\[")
    if header == "top level":
        start = 0
        while start < len(lines) and lines[start].startswith("#"):
            start += 1  # the file's opening comment is about the file, not the keys
        end = next((i for i, s in enumerate(lines) if is_header.match(s)), len(lines))
        block = lines[start:end]
    else:
        pat = _header_pattern(header)
        begin = next((i for i, s in enumerate(lines) if pat.match(s)), None)
        if begin is None:
            return None
        end = next((i for i in range(begin + 1, len(lines)) if is_header.match(lines[i])),
                   len(lines))  # fmt: skip
        block = lines[begin:end]
    while block and not block[-1].strip():
        block.pop()
    while block and not block[0].strip():
        block.pop(0)
    return "\n".join(block) if block else None


def examples_from(files: list[tuple[str, str]]) -> Example:
    """An ``example`` function for :func:`reference_markdown` over (label, TOML text) pairs:
    the first file, in the given order, that has the table."""

    def example(header: str) -> tuple[str, str] | None:
        for label, text in files:
            block = toml_block(text, header)
            if block is not None:
                return block, label
        return None

    return example


__all__ = ["UNITS", "examples_from", "reference_markdown", "split_unit", "toml_block"]
