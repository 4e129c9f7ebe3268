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
tables (:mod:`.communication`) and the per-agent fields (:mod:`.informed`).

A round happens at reset and after every step's motion and events, on the new poses, so that
with no loss and no delay an agent knows at step k what its neighbours' poses are at step k.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .communication import (
    ENTRY_BYTES,
    KNOWLEDGE,
    Communication,
    Tables,
    adjacency,
    communicate,
    empty_tables,
)
from .informed import InformedFields

if TYPE_CHECKING:
    from ..core.engine import FieldState
    from .simulator import Simulator
    from .state import SimState

__all__ = ["ENTRY_BYTES", "KEY", "KNOWLEDGE", "PROBES", "Communication", "InformedFields",
           "Tables", "adjacency", "communicate", "empty_tables", "informed"]  # fmt: skip
KEY = "communication"  # where the tables travel in SimState.extra


def informed(sim: Simulator, state: SimState, fs: FieldState):
    """The fields the laws read at ``state``: ``fs`` itself with global knowledge."""
    comm = sim.communication
    if comm is None or comm.is_global:
        return fs
    tables = state.extra.get(KEY)
    if tables is None:  # a state made elsewhere: what one round at this instant would give
        tables = communicate(comm, state, empty_tables(comm, state.n_agents))
    return InformedFields(fs, tables, state)


def _estimate_error(sim, state, ev) -> np.ndarray:
    view = ev.informed
    return np.zeros(state.n_agents) if view is None else view.estimate_error()


def _tables(state) -> Tables:
    return state.extra[KEY]


PROBES = {
    "estimate_error": _estimate_error,
    "neighbors": lambda sim, state, ev: _tables(state).degree.astype(float),
    "messages": lambda sim, state, ev: float(_tables(state).sent),
    "bytes": lambda sim, state, ev: float(_tables(state).bytes),
    "delivered": lambda sim, state, ev: float(_tables(state).delivered),
    "dropped": lambda sim, state, ev: float(_tables(state).dropped),
    "components": lambda sim, state, ev: float(_tables(state).components),
    "messages_total": lambda sim, state, ev: float(_tables(state).totals[0]),
    "bytes_total": lambda sim, state, ev: float(_tables(state).totals[1]),
    "dropped_total": lambda sim, state, ev: float(_tables(state).totals[3]),
}
