"""What each agent knows: global knowledge, or a communication graph with range, loss and delay.

Every agent knows the mission (D*, the targets' schedules, who is in the swarm and with which
DFs) and its own pose exactly. With ``knowledge = "neighbors"`` or ``"gossip"`` it learns the
others' poses only from messages over a disk graph (i hears j when |p_i − p_j| ≤ range):

* ``neighbors`` — one hop: every ``period`` steps each agent broadcasts its own pose and time
  stamp; a receiver keeps the latest entry it heard from each sender;
* ``gossip`` — every agent relays its whole table of (agent, pose, stamp), merged by the
  freshest stamp: a max-consensus on the swarm's state, one hop per round, multi-hop.

Each link drops a message with probability ``loss`` (one seeded generator, carried in the
state); a message sent at step k is merged into the receiver's table at step k + ``delay``;
an entry older than ``max_age`` seconds is forgotten. The tables are carried, read-only, in
``SimState.extra["communication"]`` (a new :class:`Tables` every round: copy on write).

Agent i then acts on Ê_i = D* − D_i − Σ_j D_j(p̂_j) over the agents it knows, for every law and
task: :class:`InformedFields` answers the laws' questions (``local``, ``potential``) on Ê_i,
computed from the shared fields plus per-agent corrections (:mod:`dfswarm.core.estimate`).

This module ties the two halves together for the simulator: the communication model and its
tables (:mod:`.communication`) and the per-agent fields (:mod:`.informed`), as *knowledge
models* (:class:`Knowledge`) registered by name in :data:`KNOWLEDGE` — what
``[communication] knowledge = "..."`` names: ``global`` (the laws read the shared fields) and
``neighbors`` and ``gossip`` (tables over a communication graph, each agent on its estimate).

A round happens at reset and after every step's motion and events, on the new poses, so that
with no loss and no delay an agent knows at step k what its neighbours' poses are at step k.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .communication import (
    ENTRY_BYTES,
    KNOWLEDGE,
    KNOWLEDGE_NAMES,
    Communication,
    Tables,
    adjacency,
    communicate,
    empty_tables,
)
from .informed import InformedFields

if TYPE_CHECKING:
    from ..core.engine import FieldState
    from ..core.fields import Fields
    from ..core.footprints import Footprint
    from .state import SimState

__all__ = ["ENTRY_BYTES", "KEY", "KNOWLEDGE", "PROBES", "Communication", "InformedFields",
           "Knowledge", "Tables", "adjacency", "communicate", "empty_tables", "informed",
           "knowledge_model", "register_knowledge"]  # fmt: skip
KEY = "communication"  # where the tables travel in SimState.extra

Probe = Callable[[Any, "SimState", Any], Any]


class Knowledge(Protocol):
    """What each agent knows, for the simulator: a communication round after each step, and
    the :class:`~dfswarm.core.fields.Fields` the laws read.

    ``round`` returns the state with what the agents heard (carried in ``state.extra``, a
    read-only value: copy on write); ``fields`` the laws' view of ``state`` from the shared
    fields ``fs``; ``check`` refuses, in one line, laws or footprints it cannot serve (before
    a run starts); ``probes`` are what the recorder keeps of it."""

    @property
    def name(self) -> str:
        """The model's name, as ``communication.knowledge`` gives it."""
        ...

    @property
    def provides_error(self) -> bool:
        """Whether its fields have the global error E (``Fields.error``)."""
        ...

    @property
    def probes(self) -> Mapping[str, Probe]:
        """What the recorder keeps of the model: name → probe of (context, state, evaluation)."""
        ...

    def check(self, laws: Sequence[Any], footprints: Sequence[Footprint]) -> None:
        """Refuse, in one line (ValueError), laws or footprints the model cannot serve."""
        ...

    def round(self, state: SimState, before: SimState | None) -> SimState:
        """``state`` with what the agents heard in one communication round after a step."""
        ...

    def fields(self, fs: FieldState, state: SimState) -> Fields:
        """The laws' view of ``state`` built from the shared fields ``fs``."""
        ...


def check_laws(knowledge: Knowledge, laws: Sequence[Any]) -> None:
    """ValueError when a law needs the global error field and ``knowledge`` has none."""
    from .laws import needs_global

    if knowledge.provides_error:
        return
    for law in laws:
        why = needs_global(law)
        if why is not None:
            raise ValueError(
                f"law {law.name!r}: {why}, which agents acting on their own estimates "
                f"(communication.knowledge = {knowledge.name!r}) do not have: use global "
                "knowledge or another setting of the law"
            )


class GlobalKnowledge:
    """Every agent knows E itself: the laws read the shared fields (the paper's setting)."""

    name = "global"
    provides_error = True
    probes: Mapping[str, Probe] = {}

    def __init__(self, comm: Communication | None = None) -> None:
        self.comm = comm

    def check(self, laws: Sequence[Any], footprints: Sequence[Footprint]) -> None:
        return None

    def round(self, state: SimState, before: SimState | None) -> SimState:
        return state

    def fields(self, fs: FieldState, state: SimState) -> Fields:
        return fs


class TableKnowledge:
    """``neighbors`` and ``gossip``: tables of the others' poses learnt over the graph of
    ``comm`` (:mod:`.communication`), each agent acting on its own estimate
    (:class:`.informed.InformedFields`)."""

    provides_error = False

    def __init__(self, comm: Communication) -> None:
        self.comm = comm
        self.name = comm.knowledge

    @property
    def probes(self) -> Mapping[str, Probe]:
        return PROBES

    def check(self, laws: Sequence[Any], footprints: Sequence[Footprint]) -> None:
        from ..core.estimate import no_kernel_message
        from ..core.footprints import NO_KERNEL, kernel_code

        check_laws(self, laws)
        for fp in footprints:
            if kernel_code(fp) == NO_KERNEL:
                raise ValueError(no_kernel_message(fp))

    def round(self, state: SimState, before: SimState | None) -> SimState:
        """One round on the new poses (from empty tables at reset)."""
        prev = None if before is None else before.extra.get(KEY)
        if prev is None:
            prev = empty_tables(self.comm, state.n_agents)
        tables = communicate(self.comm, state, prev)
        return state.replace(extra={**state.extra, KEY: tables})

    def fields(self, fs: FieldState, state: SimState) -> Fields:
        tables = state.extra.get(KEY)
        if tables is None:  # a state made elsewhere: what one round at this instant would give
            tables = communicate(self.comm, state, empty_tables(self.comm, state.n_agents))
        return InformedFields(fs, tables, state, self.comm.accuracy)


KNOWLEDGE.register("global", GlobalKnowledge)
KNOWLEDGE.register("neighbors", TableKnowledge)
KNOWLEDGE.register("gossip", TableKnowledge)
assert KNOWLEDGE.names() == KNOWLEDGE_NAMES  # Communication validates against these names


def register_knowledge(
    name: str, factory: Callable[[Communication], Knowledge], *, replace: bool = False
) -> None:
    """Let ``[communication] knowledge = name`` (or ``Communication(name, ...)``) select the
    knowledge model ``factory(communication settings)``."""
    KNOWLEDGE.register(name, factory, replace=replace)


def knowledge_model(comm: Communication | None) -> Knowledge:
    """The knowledge model of these settings (None: global knowledge)."""
    if comm is None:
        return GlobalKnowledge()
    return KNOWLEDGE[comm.knowledge](comm)


def informed(comm: Communication | None, state: SimState, fs: FieldState) -> Fields:
    """The fields the laws read at ``state``: ``fs`` itself with global knowledge."""
    return knowledge_model(comm).fields(fs, state)


def _estimate_error(ctx, state, ev) -> np.ndarray:
    view = ev.informed
    return np.zeros(state.n_agents) if view is None else view.estimate_error()


def _tables(state) -> Tables:
    return state.extra[KEY]


PROBES: Mapping[str, Probe] = {
    "estimate_error": _estimate_error,
    "neighbors": lambda ctx, state, ev: _tables(state).degree.astype(float),
    "messages": lambda ctx, state, ev: float(_tables(state).sent),
    "bytes": lambda ctx, state, ev: float(_tables(state).bytes),
    "delivered": lambda ctx, state, ev: float(_tables(state).delivered),
    "dropped": lambda ctx, state, ev: float(_tables(state).dropped),
    "components": lambda ctx, state, ev: float(_tables(state).components),
    "messages_total": lambda ctx, state, ev: float(_tables(state).totals[0]),
    "bytes_total": lambda ctx, state, ev: float(_tables(state).totals[1]),
    "dropped_total": lambda ctx, state, ev: float(_tables(state).totals[3]),
}
