"""One agent's controller on its own vehicle: what agent K computes from what it knows.

In the simulator every agent acts on its own estimate Ê_K = D* − D_K(p_K) − Σ_j D_j(p̂_j)
over the agents it knows (:mod:`dfswarm.sim.information`). On a vehicle there is only K: its
own pose (from its odometry), the poses the others' messages brought, and the mission. This
module is that agent, in the simulation layer, built on the simulator's own code:

* knowledge: a message is heard only from a sender within the mission's ``range`` (the disk
  graph's test, :func:`dfswarm.sim.communication.adjacency`, on the receiver's pose and the
  sender's), merged by the freshest stamp (the gossip round's compiled merge,
  :func:`dfswarm.core.rounds.merge_freshest`) and forgotten after ``max_age``
  (:func:`dfswarm.sim.communication.forget`);
* estimate, law and safety: :meth:`Simulator.evaluate` of the mission's own
  :class:`~dfswarm.sim.simulator.Simulator`, on the state K believes (its pose, the others'
  last heard poses; an agent it does not know is left out), with the laws run for K alone
  (:class:`_OwnSimulator` changes only which agents the laws run for); on that state the
  shared field *is* Ê_K, so this is exactly what the decentralised simulator computes for K
  from the same table (tests/test_onboard.py checks it against the simulator, agent by
  agent). The mission's safety filter, if any, runs on the same state with its QP moving K
  only, the others held still (u_j = 0). Each agent so keeps 2 r·dt u_K ≥ −γ h for its pairs;
  two agents that both do, on exact poses, keep h' ≥ (1 − 2γ) h ≥ 0 for γ ≤ 1/2 (the default
  decay is 1/2). On stale poses nothing is guaranteed.

Times are mission times (s since the mission's t = 0). The mission's events (targets that
move or appear, agents lost or added, tasks reassigned) are mission knowledge: they are
applied when their time comes. The mission's ``loss``, ``delay`` and ``seed`` describe a
simulated network and are not used: onboard the network is real.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np

from .communication import Communication, adjacency, forget
from .safety import SafetyFilter
from .simulator import Simulator
from .state import ACTIVE, LOST, Mode

if TYPE_CHECKING:
    from .context import Context
    from .scenario import Scenario
    from .state import SimState

DEFAULT_MAX_AGE = 1.0  # s: an onboard agent forgets a silent neighbour (mission: max_age inf)
ENTRY_FIELDS = 5  # a table entry: agent, x, y, heading, stamp


class _OwnSimulator(Simulator):
    """The mission's simulator whose laws run for one agent only (the others stay in the
    fields: they are what the agent knows of them)."""

    def __init__(self, scenario: Scenario, agent: int, **kwargs: Any) -> None:
        super().__init__(scenario, **kwargs)
        self.agent = agent
        if self.safety is not None:  # the mission's filter, moving this agent only
            self.safety = _OwnSafety(scenario.safety, agent)

    def members(self, state: SimState) -> list[np.ndarray]:
        k = self.agent
        mine = np.array([k], dtype=np.int64)
        none = np.zeros(0, dtype=np.int64)
        own = bool(state.active[k]) if k < state.n_agents else False
        return [mine if own and state.group[k] == gi else none for gi in range(len(self.groups))]


class _OwnSafety(SafetyFilter):
    """The mission's safety filter for one agent: its QP moves that agent only, the others
    held at their commands (zero: an agent does not know the others' commands)."""

    def __init__(self, config: Any, agent: int) -> None:
        super().__init__(config)
        self.agent = agent
        self._mine = np.zeros(0, dtype=bool)

    def __call__(self, sim: Context, state: SimState, u: np.ndarray) -> np.ndarray:
        act = np.flatnonzero(state.active)  # the filter works on the active agents, in order
        self._mine = act == self.agent
        return super().__call__(sim, state, u)

    def _solve(self, u0, m0, cap, room, vel, i, j, a, b, who):
        who = who & self._mine
        if not who.any():  # no broken barrier of this agent's (the others do not move)
            return np.array(u0), True
        return super()._solve(u0, m0, cap, room, vel, i, j, a, b, who)


@dataclass(frozen=True)
class Decision:
    """What agent K does at one instant: ``velocity`` (vx, vy) in the mission frame, heading
    rate ``turn``, the law's ``mode`` (:class:`Mode`), ``cost``: the mission cost J as K
    estimates it (on Ê_K), ``active``: False once K is lost or not yet added (then it stops),
    ``known``: how many other agents K knows."""

    velocity: tuple[float, float]
    turn: float
    mode: int
    cost: float
    active: bool
    known: int


class Onboard:
    """Agent ``agent``'s controller for ``scenario``. ``communication`` overrides the
    mission's knowledge model (None: the mission's; a mission with global knowledge hears
    every agent, with no range); ``max_age`` (s) overrides when a silent agent is forgotten
    (default: the mission's, or :data:`DEFAULT_MAX_AGE` where that is unlimited, since a
    real agent that stops talking must be forgotten). ``threads``: cores for the kernels."""

    def __init__(
        self,
        scenario: Scenario,
        agent: int,
        *,
        communication: Communication | None = None,
        max_age: float | None = None,
        backend: str = "fast",
        threads: int | None = 1,
    ) -> None:
        comm = communication or getattr(scenario, "communication", None) or Communication()
        if max_age is None:
            max_age = comm.max_age if math.isfinite(comm.max_age) else DEFAULT_MAX_AGE
        if not (max_age > 0 and math.isfinite(max_age)):
            raise ValueError(f"max_age: must be > 0 and finite (got {max_age})")
        self.comm = replace(comm, max_age=float(max_age))
        # global knowledge in the agent's own model: the state it is given is what it knows
        self.sim = _OwnSimulator(
            scenario, agent, communication=Communication(), backend=backend, threads=threads
        )
        self._state = self.sim.reset()
        n = self._state.n_agents
        if not 0 <= agent < n:
            raise ValueError(f"agent: {agent} does not exist (the mission has {n} agents)")
        self.agent = agent
        self.n_agents = n
        self.stamp = np.full(n, -np.inf)  # what K knows of each agent: stamp, pose
        self.pos = np.zeros((n, 2))
        self.head = np.zeros(n)
        self._buf: SimpleNamespace | None = None  # scratch tables for hear()
        self.heard = 0  # messages merged
        self.out_of_range = 0  # messages from senders beyond the range

    @property
    def dt(self) -> float:
        return self.sim.dt

    @property
    def duration(self) -> float:
        return self.sim.duration

    @property
    def knowledge(self) -> str:
        return self.comm.knowledge

    # -------------------------------------------------------------- knowledge
    def hear(self, sender: int, entries: np.ndarray, own: tuple[float, float, float]) -> bool:
        """Merge a message from ``sender``: rows (agent, x, y, heading, stamp), the sender's own
        entry among them (neighbors and global: only that one; gossip: its table too).
        ``own``: K's pose now. Returns whether it was heard (False: beyond the range)."""
        e = check_entries(entries, self.n_agents)
        s = int(sender)
        if not 0 <= s < self.n_agents:
            raise ValueError(f"sender: agent {s} does not exist ({self.n_agents} agents)")
        mine = e[e[:, 0] == s]
        if len(mine) != 1:
            raise ValueError(f"entries: the sender's own entry (agent {s}) must appear once")
        t = float(mine[0, 4])
        if s == self.agent:
            return False
        if not math.isinf(self.comm.range):
            two = np.array([own[:2], mine[0, 1:3]], dtype=float)
            if not adjacency(self.comm, two, np.ones(2, dtype=bool))[0, 1]:
                self.out_of_range += 1
                return False
        from ..core.rounds import merge_freshest

        b = self._buffers()  # the sender's table, as the gossip round holds it (row s)
        others = e[e[:, 0] != s]
        if self.comm.knowledge == "gossip" and len(others):
            m = others[:, 0].astype(np.int64)
            b.stamp[s, m], b.pos[s, m], b.head[s, m] = others[:, 4], others[:, 1:3], others[:, 3]
        b.own_pos[s], b.own_head[s] = mine[0, 1:3], mine[0, 3]
        # K's table is the one receiver's row: merged in place
        merge_freshest(b.ptr, np.array([s], dtype=np.int64), b.stamp, b.pos, b.head, t,
                       b.own_pos, b.own_head, self.stamp.reshape(1, -1),
                       self.pos.reshape(1, -1, 2), self.head.reshape(1, -1))  # fmt: skip
        b.stamp[s] = -np.inf
        self.stamp[self.agent] = -np.inf  # K's own pose comes from its vehicle, not a table
        self.heard += 1
        return True

    def _buffers(self) -> SimpleNamespace:
        if self._buf is None:
            n = self.n_agents
            self._buf = SimpleNamespace(
                stamp=np.full((n, n), -np.inf), pos=np.zeros((n, n, 2)), head=np.zeros((n, n)),
                own_pos=np.zeros((n, 2)), own_head=np.zeros(n),
                ptr=np.array([0, 1], dtype=np.int64),
            )  # fmt: skip
        return self._buf

    def forget(self, time: float) -> None:
        """Forget the entries older than ``max_age`` at mission time ``time``."""
        forget(self.comm, self.stamp, time)

    def known(self) -> np.ndarray:
        """The agents K holds an entry for."""
        return np.flatnonzero(np.isfinite(self.stamp))

    def message(self, time: float, own: tuple[float, float, float]) -> np.ndarray:
        """What K broadcasts at ``time``: its own entry (pose ``own``), then with gossip every
        entry it holds (rows of :data:`ENTRY_FIELDS`)."""
        rows = [[self.agent, own[0], own[1], own[2], time]]
        if self.comm.knowledge == "gossip":
            for j in self.known():
                entry = (self.pos[j, 0], self.pos[j, 1], self.head[j], self.stamp[j])
                rows.append([j, *map(float, entry)])
        return np.array(rows, dtype=float)

    def broadcasts_every(self, rate: float) -> int:
        """Control ticks between broadcasts at ``rate`` Hz (the mission's ``period``, in steps
        of dt, as a wall-clock interval; at least every tick)."""
        return max(1, int(round(self.comm.period * self.dt * rate)))

    # -------------------------------------------------------------- the decision
    def believed(
        self,
        time: float,
        own: tuple[float, float, float],
        velocity: tuple[float, float] = (0.0, 0.0),
    ) -> SimState:
        """The swarm at mission time ``time`` as K believes it: the mission's events due by
        then applied, K at ``own``, each agent K knows at its last heard pose, the agents it
        does not know left out (lost in this state)."""
        sim = self.sim
        step = int(math.floor(time / sim.dt + 1e-9))
        st = sim._apply_due(self._state.replace(time=float(time), step=step), random=False)
        self._state = st  # events apply once (the template moves forward with time)
        pos = np.array(st.positions)
        head = np.array(st.headings)
        vel = np.zeros_like(pos)
        status = np.array(st.status)
        k = self.agent
        knows = np.isfinite(self.stamp)
        knows[k] = False
        pos[knows], head[knows] = self.pos[knows], self.head[knows]
        pos[k], head[k], vel[k] = own[:2], own[2], velocity
        unknown = (status == ACTIVE) & ~knows
        unknown[k] = False
        status[unknown] = LOST
        return st.replace(positions=pos, headings=head, velocities=vel, status=status)

    def decide(
        self,
        time: float,
        own: tuple[float, float, float],
        velocity: tuple[float, float] = (0.0, 0.0),
    ) -> Decision:
        """K's command at mission time ``time`` from pose ``own`` (x, y, heading) and what it
        knows (forgetting first what is older than ``max_age``)."""
        self.forget(time)
        state = self.believed(time, own, velocity)
        k = self.agent
        n_known = int(np.isfinite(self.stamp).sum())
        if not state.active[k]:
            return Decision((0.0, 0.0), 0.0, int(Mode.INACTIVE), math.nan, False, n_known)
        ev = self.sim.evaluate(state)
        self._state = self._state.replace(law_states=ev.law_states)
        u = np.array(ev.command, dtype=float)
        if self.sim.safety is not None:
            held = np.zeros_like(u)
            held[k] = u[k]
            u = self.sim.safety(self.sim.context, state, held)
        return Decision(
            (float(u[k, 0]), float(u[k, 1])),
            float(ev.turn[k]),
            int(ev.mode[k]),
            float(ev.cost),
            True,
            n_known,
        )


def check_entries(entries: Any, n_agents: int) -> np.ndarray:
    """Table entries as an (m, 5) float array: finite, agent ids whole numbers in range, each
    agent once; anything else is a ValueError (a malformed message)."""
    e = np.asarray(entries, dtype=float)
    if e.ndim != 2 or e.shape[1] != ENTRY_FIELDS or len(e) == 0:
        raise ValueError(f"entries: expected rows of {ENTRY_FIELDS} numbers (got {e.shape})")
    if not np.isfinite(e).all():
        raise ValueError("entries: a value is not finite")
    ids = e[:, 0]
    whole = ids.astype(np.int64)
    if (whole != ids).any() or whole.min() < 0 or whole.max() >= n_agents:
        raise ValueError(f"entries: an agent id is not one of the mission's {n_agents}")
    if len(set(whole.tolist())) != len(whole):
        raise ValueError("entries: an agent appears twice")
    return e
