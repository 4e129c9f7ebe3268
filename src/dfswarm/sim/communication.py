"""The communication model: who hears whom, and every agent's table of the others' poses.

Every agent knows the mission and its own pose exactly; it learns the others' poses only from
messages over a disk graph (i hears j when |p_i − p_j| ≤ range). ``neighbors``: every
``period`` steps each agent broadcasts its own pose and time stamp, a receiver keeps the latest
entry from each sender (one hop). ``gossip``: every agent relays its whole table, merged by the
freshest stamp (max-consensus, one hop per round). Each link drops a message with probability
``loss`` (one seeded generator, carried in the tables); a message sent at step k is merged at
step k + ``delay``; an entry older than ``max_age`` seconds is forgotten. A new, read-only
:class:`Tables` every round (copy on write).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.registry import Registry

if TYPE_CHECKING:
    from .state import SimState

MAX_ACCURACY = 0.5  # the largest error accepted for the per-agent corrections (0: exact)
KNOWLEDGE_NAMES = ("global", "neighbors", "gossip")  # the built-in knowledge models
# name -> factory(Communication) -> knowledge model; filled by dfswarm.sim.information
KNOWLEDGE: Registry[Any] = Registry("knowledge model")
ENTRY_BYTES = 36  # one table entry on the wire: agent id (int32), x, y, θ, stamp (float64)


@dataclass(frozen=True)
class Communication:
    """How agents learn each other's poses (see the module's text). ``range`` in length units
    (inf: everyone hears everyone), ``delay`` and ``period`` in steps, ``max_age`` in s.
    ``accuracy``: 0 (the default) computes every agent's estimate exactly; > 0 lets its
    potential-field correction err by about that fraction, for speed
    (:mod:`dfswarm.core.coarse`)."""

    knowledge: str = "global"
    range: float = math.inf
    loss: float = 0.0
    delay: int = 0
    period: int = 1
    max_age: float = math.inf
    seed: int = 0
    accuracy: float = 0.0

    def __post_init__(self) -> None:
        if self.knowledge not in KNOWLEDGE and self.knowledge not in KNOWLEDGE_NAMES:
            known = dict.fromkeys((*KNOWLEDGE_NAMES, *KNOWLEDGE))
            raise ValueError(
                f"communication.knowledge: must be one of {', '.join(map(repr, known))} "
                f"(got {self.knowledge!r})"
            )
        if not (self.range >= 0):
            raise ValueError(f"communication.range: must be >= 0 (got {self.range})")
        if not (0.0 <= self.loss <= 1.0):
            raise ValueError(f"communication.loss: must be in [0, 1] (got {self.loss})")
        for name in ("delay", "period", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise ValueError(f"communication.{name}: expected an integer (got {v!r})")
        if self.delay < 0 or self.period < 1 or self.seed < 0:
            raise ValueError(
                "communication: delay must be >= 0, period >= 1 and seed >= 0 "
                f"(got {self.delay}, {self.period}, {self.seed})"
            )
        if not (self.max_age >= 0):
            raise ValueError(f"communication.max_age: must be >= 0 (got {self.max_age})")
        if not (0.0 <= self.accuracy <= MAX_ACCURACY):
            raise ValueError(
                f"communication.accuracy: must be in [0, {MAX_ACCURACY}] (got {self.accuracy})"
            )

    @property
    def is_global(self) -> bool:
        """Whether every agent knows the true error (``knowledge == "global"``)."""
        return self.knowledge == "global"


@dataclass(frozen=True, eq=False)
class Tables:
    """Every agent's table (row i: what agent i knows of agent m) and the messages in flight.

    ``stamp[i, m]`` is the time of the pose i holds for m (−inf: unknown). ``queue`` holds the
    rounds still in flight, oldest first, each as the (stamp, pos, head) tables the receivers
    will merge. The counters describe the last round.
    """

    stamp: np.ndarray  # (n, n)
    pos: np.ndarray  # (n, n, 2)
    head: np.ndarray  # (n, n)
    queue: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...] = ()
    rng_state: Any = None
    sent: int = 0  # broadcasts
    bytes: int = 0
    delivered: int = 0  # links that carried a message
    dropped: int = 0
    degree: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    components: int = 0
    totals: tuple[int, ...] = (0, 0, 0, 0)  # since reset: sent, bytes, delivered, dropped

    @property
    def n(self) -> int:
        """The number of agents the tables cover."""
        return len(self.stamp)


def _frozen(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.flags.writeable = False


def empty_tables(comm: Communication, n: int) -> Tables:
    """The tables at the start: nobody has heard from anybody (the random stream seeded)."""
    rng = np.random.default_rng(comm.seed)
    return Tables(
        stamp=np.full((n, n), -np.inf),
        pos=np.zeros((n, n, 2)),
        head=np.zeros((n, n)),
        rng_state=rng.bit_generator.state,
    )


def fit_tables(t: Tables, n: int) -> Tables:
    """Tables padded for agents added while running (they are unknown to everyone)."""
    m = t.n
    if m == n:
        return t

    def pad(a: np.ndarray, fill: float) -> np.ndarray:
        out = np.full((n, n, *a.shape[2:]), fill)
        out[:m, :m] = a
        return out

    q = tuple((pad(s, -np.inf), pad(p, 0.0), pad(h, 0.0)) for s, p, h in t.queue)
    return replace(t, stamp=pad(t.stamp, -np.inf), pos=pad(t.pos, 0.0), head=pad(t.head, 0.0),
                   queue=q)  # fmt: skip


def adjacency(comm: Communication, pos: np.ndarray, active: np.ndarray) -> np.ndarray:
    """A[i, j]: active agent i hears active agent j ≠ i (|p_i − p_j| ≤ range), dense (n, n)."""
    A = active[:, None] & active[None, :]
    if not math.isinf(comm.range):
        d2 = (pos[:, 0, None] - pos[None, :, 0]) ** 2 + (pos[:, 1, None] - pos[None, :, 1]) ** 2
        A &= d2 <= comm.range * comm.range
    np.fill_diagonal(A, False)
    return A


def _components(A: np.ndarray, active: np.ndarray, unlimited: bool) -> int:
    n_active = int(active.sum())
    if n_active <= 1 or unlimited:
        return min(n_active, 1)
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    sub = A if n_active == len(active) else A[np.ix_(active, active)]
    # the links as a CSR graph straight from the flat indices: csr_matrix(dense) and
    # np.nonzero take 7 and 2.5 ms at 1,000 agents, this 0.6
    m = sub.shape[1]
    ptr = np.zeros(sub.shape[0] + 1, dtype=np.int64)
    np.cumsum(sub.sum(axis=1), out=ptr[1:])
    cols = np.flatnonzero(sub) % m
    graph = csr_matrix((np.ones(cols.size, dtype=np.int8), cols, ptr), shape=sub.shape)
    return int(connected_components(graph, directed=False)[0])


def forget(comm: Communication, stamp: np.ndarray, t: float) -> None:
    """Forget, in place, every entry older than ``max_age`` at time ``t`` (stamps of any shape:
    the simulator's tables, or one onboard agent's row)."""
    if math.isfinite(comm.max_age):
        stamp[t - stamp > comm.max_age + 1e-9] = -np.inf


def communicate(comm: Communication, state: SimState, tables: Tables) -> Tables:
    """One round at ``state``: broadcasts, losses, delivery of what is due, forgetting."""
    # (its kernels run on the threads the engine's kernels last asked for: same bits either way)
    from ..core.rounds import deliver_own, merge_freshest

    n, t = state.n_agents, state.time
    tables = fit_tables(tables, n)
    act = state.active
    pos = np.where(np.isnan(state.positions), 0.0, state.positions)
    head = np.asarray(state.headings)
    A = adjacency(comm, pos, act)
    degree = A.sum(axis=1)
    components = _components(A, act, math.isinf(comm.range))
    broadcasting = state.step % comm.period == 0
    sent = nbytes = delivered = dropped = 0
    rng_state = tables.rng_state
    live = None  # the links that carry a message this round
    if broadcasting and act.any():
        senders = np.flatnonzero(act)
        sent = int(senders.size)
        live = A
        if comm.loss > 0:
            rng = np.random.Generator(np.random.PCG64())
            rng.bit_generator.state = rng_state
            n_links = int(degree.sum())
            live = A.copy()  # one draw per link, links in (receiver, sender) order
            live[A] = rng.random(n_links) >= comm.loss
            rng_state = rng.bit_generator.state
            dropped = n_links - int(live.sum())
        delivered = int(live.sum())
    if live is not None and comm.knowledge == "neighbors" and comm.delay == 0:
        # the new tables in one pass: the senders' poses (t is fresher than anything held)
        st, ps, hd = deliver_own(live, t, pos, head, tables.stamp, tables.pos, tables.head)
        nbytes = sent * ENTRY_BYTES
    else:
        st, ps, hd = np.array(tables.stamp), np.array(tables.pos), np.array(tables.head)
        # this round's messages go straight into the tables (no delay) or into the queue
        if comm.delay == 0:
            inc_s, inc_p, inc_h = st, ps, hd
        else:
            inc_s, inc_p = np.full((n, n), -np.inf), np.zeros((n, n, 2))
            inc_h = np.zeros((n, n))
        if live is not None and comm.knowledge == "neighbors":
            nbytes = sent * ENTRY_BYTES
            inc_s[live] = t
            np.copyto(inc_p, pos[None, :, :], where=live[:, :, None])
            np.copyto(inc_h, head[None, :], where=live)
        elif live is not None:  # gossip: each sender's table (as it was), its own entry now
            known = np.isfinite(tables.stamp[senders])
            known[np.arange(senders.size), senders] = True
            nbytes = int(known.sum()) * ENTRY_BYTES
            _, snd = np.nonzero(live)
            ptr = np.zeros(n + 1, dtype=np.int64)
            np.cumsum(live.sum(axis=1), out=ptr[1:])
            merge_freshest(ptr, snd, tables.stamp, tables.pos, tables.head, t, pos, head,
                           inc_s, inc_p, inc_h)  # fmt: skip
    queue = tables.queue
    if comm.delay > 0:
        queue = (*queue, (inc_s, inc_p, inc_h))
    while len(queue) > comm.delay:  # what was sent `delay` rounds ago arrives now
        due, queue = queue[0], queue[1:]
        fresher = due[0] > st
        np.copyto(st, due[0], where=fresher)
        np.copyto(ps, due[1], where=fresher[:, :, None])
        np.copyto(hd, due[2], where=fresher)
    forget(comm, st, t)
    st[~act, :] = -np.inf  # an agent that is not active keeps no table
    _frozen(st, ps, hd, degree, *[a for q in queue for a in q])
    tot = tuple(
        a + b for a, b in zip(tables.totals, (sent, nbytes, delivered, dropped), strict=True)
    )
    return Tables(st, ps, hd, queue, rng_state, sent, nbytes, delivered, dropped, degree,
                  components, tot)  # fmt: skip
