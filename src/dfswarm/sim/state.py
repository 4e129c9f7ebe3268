"""The simulator's immutable snapshot of one instant, and the status and mode codes.

A :class:`SimState` is what :meth:`dfswarm.Simulator.step` takes and returns: poses,
velocities, status and task membership of every agent, each group's law state and the random
generator's state. Its arrays are read-only, so a state can be kept, compared or stepped again
(the same state stepped twice gives the same next state).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from enum import IntEnum
from functools import cached_property
from typing import Any

import numpy as np


class Status(IntEnum):
    """An agent's status (recorded as int8)."""

    PENDING = 0  # will join later (an event adds it)
    ACTIVE = 1
    LOST = 2


class Mode(IntEnum):
    """Which law drove an agent at a step (recorded as int8)."""

    INACTIVE = -1  # not active (pending or lost)
    GRADIENT = 0
    POTENTIAL = 1
    EXTERNAL = 2  # driven by an outside command (a person, a policy)
    BASELINE = 3  # a classical baseline law (Lloyd, assignment, ergodic)


# plain ints for per-step array comparisons (an IntEnum operand costs NumPy attribute look-ups):
# every module takes them from here
PENDING, ACTIVE, LOST = int(Status.PENDING), int(Status.ACTIVE), int(Status.LOST)
INACTIVE, GRADIENT, POTENTIAL = int(Mode.INACTIVE), int(Mode.GRADIENT), int(Mode.POTENTIAL)
EXTERNAL, BASELINE = int(Mode.EXTERNAL), int(Mode.BASELINE)

STATUS_NAMES = {int(s): s.name.lower() for s in Status}
MODE_NAMES = {int(m): m.name.lower() for m in Mode}


def frozen(a: np.ndarray) -> np.ndarray:
    """A read-only copy-free view (the caller must not keep a writable alias)."""
    a = np.asarray(a)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class SimState:
    """One instant of a run. Agents are numbered as in :meth:`Scenario.all_groups` order,
    then agents added while running."""

    step: int  # integration steps taken since reset
    time: float  # s
    positions: np.ndarray  # (n, 2); NaN while pending, frozen once lost
    headings: np.ndarray  # (n,) rad
    velocities: np.ndarray  # (n, 2) the velocity each agent moved with in the last step
    status: np.ndarray  # (n,) int8 Status
    group: np.ndarray  # (n,) index into Simulator.groups
    taskmaps: tuple[Mapping[str, Any], ...]  # per agent: task name -> footprint
    primary: tuple[str | None, ...]  # per agent: the task it moves for (None: all)
    law_states: tuple[Any, ...]  # per group: the law's carried state (None before its 1st step)
    rng_state: Mapping[str, Any] | None = None  # random losses' generator (PCG64 state)
    next_event: int = 0  # index of the first scheduled event not yet applied
    extra: Mapping[str, Any] = field(default_factory=dict)  # plug-ins' carried state
    altitudes: np.ndarray | None = None  # (n,) above take-off; None: a planar mission

    def __post_init__(self) -> None:
        for name in ("positions", "headings", "velocities", "status", "group"):
            frozen(getattr(self, name))
        if self.altitudes is not None:
            frozen(self.altitudes)

    @property
    def n_agents(self) -> int:
        """The number of agents in the state (lost ones included)."""
        return len(self.status)

    @cached_property
    def active(self) -> np.ndarray:
        """(n,) bool: active agents (computed once per state: states are immutable)."""
        return self.status == ACTIVE

    def replace(self, **changes: Any) -> SimState:
        """A copy of the state with ``changes`` (the arrays stay read-only).

        What ``dataclasses.replace`` does, without rebuilding every field through ``__init__``
        (a quarter of a few agents' step went there): the fields are copied, the changes set
        and checked as ``__init__`` would; ``active`` is kept while ``status`` is the same
        (read-only) array."""
        unknown = changes.keys() - _FIELDS
        if unknown:
            return replace(self, **changes)  # its TypeError names the field
        new = object.__new__(type(self))
        d = new.__dict__
        d.update(self.__dict__)
        if "status" in changes:
            d.pop("active", None)
        d.update(changes)
        new.__post_init__()
        return new


_FIELDS = frozenset(f.name for f in fields(SimState))
