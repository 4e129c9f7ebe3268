"""Named plug-ins of one kind (footprint shapes, laws, vehicle models, knowledge models, safety
filters): what a mission file's ``shape = "..."``, ``law = "..."`` or ``model = "..."`` names.

A :class:`Registry` maps names to entries, keeps them in registration order (the order the
error messages and ``dfswarm --help`` list them in) and refuses, in one line, a name it does
not hold or one registered twice. The mission builder, the CLI and the checks in
:mod:`dfswarm.testing` read the registries; nothing else lists the built-ins again.

Installed packages can ship plug-ins: every module named in the ``dfswarm.plugins``
entry-point group is imported, once, before the first mission file is read and when the
command line starts (:func:`load_entry_points`), so that its ``register_*`` calls have run.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Generic, TypeVar

T = TypeVar("T")
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]*\Z")
ENTRY_POINTS = "dfswarm.plugins"  # the entry-point group of installed plug-in modules
_loaded: list[str] | None = None


class UnknownName(ValueError, KeyError):
    """A name that is not registered (a ValueError: bad input; a KeyError: a failed look-up)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class Registry(Generic[T]):
    """The registered plug-ins of one ``kind`` (a noun for messages: ``"footprint shape"``)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._items: dict[str, T] = {}
        self.version = 0  # bumped by every change (caches of derived schemas key on it)

    def register(self, name: str, item: T, *, replace: bool = False) -> T:
        """Add ``item`` as ``name``; a name already taken needs ``replace=True``."""
        if not isinstance(name, str) or not _NAME.match(name):
            raise ValueError(
                f"{self.kind} name must start with a letter and hold only letters, digits, "
                f"'_' and '-' (got {name!r})"
            )
        if name in self._items and self._items[name] is not item and not replace:
            raise ValueError(
                f"{self.kind} {name!r} is already registered (pass replace=True to replace it)"
            )
        self._items[name] = item
        self.version += 1
        return item

    def unregister(self, name: str) -> None:
        """Remove ``name`` (for tests and interactive sessions)."""
        self[name]
        del self._items[name]
        self.version += 1

    def snapshot(self) -> dict[str, T]:
        """The entries now (for :meth:`restore`)."""
        return dict(self._items)

    def restore(self, snapshot: dict[str, T]) -> None:
        """Back to the entries of a :meth:`snapshot` (tests register plug-ins and leave)."""
        self._items = dict(snapshot)
        self.version += 1

    def __getitem__(self, name: str) -> T:
        try:
            return self._items[name]
        except (KeyError, TypeError):
            raise UnknownName(f"unknown {self.kind} {name!r} ({self.choices()})") from None

    def get(self, name: str) -> T | None:
        return self._items.get(name)

    def choices(self) -> str:
        """``choose one of 'a', 'b' or 'c'`` for messages."""
        return f"choose one of {self.listing()}"

    def listing(self) -> str:
        """``'a', 'b' or 'c'``: the registered names as pydantic lists a Literal's."""
        names = [repr(n) for n in self._items]
        if len(names) <= 1:
            return "".join(names) or "none registered"
        return f"{', '.join(names[:-1])} or {names[-1]}"

    def names(self) -> tuple[str, ...]:
        return tuple(self._items)

    def items(self) -> list[tuple[str, T]]:
        return list(self._items.items())

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(self._items))

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self._items)})"


def load_entry_points() -> list[str]:
    """Import the modules of the ``dfswarm.plugins`` entry points (once per process) and
    return their names; a module that fails to import is a one-line ValueError naming it."""
    global _loaded
    if _loaded is not None:
        return _loaded
    from importlib.metadata import entry_points

    names = []
    for ep in sorted(entry_points(group=ENTRY_POINTS), key=lambda e: e.name):
        try:
            ep.load()
        except Exception as exc:
            raise ValueError(
                f"plug-in {ep.name!r} ({ep.value}, entry point group {ENTRY_POINTS!r}) "
                f"failed to load: {type(exc).__name__}: {' '.join(str(exc).split())}"
            ) from None
        names.append(ep.name)
    _loaded = names
    return names
