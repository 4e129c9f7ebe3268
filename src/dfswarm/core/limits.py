"""The largest values that keep a run's arithmetic finite, and why each is there.

One definition for the plug-ins' declared parameters (``param(..., limit=GAIN)``,
:mod:`dfswarm.core.params`) and the mission file's schema (:mod:`dfswarm.mission.spec` turns
them into bounds of its keys): a value past one is refused before any work, with the reason.
"""

from __future__ import annotations

from typing import NamedTuple


class Bound(NamedTuple):
    """An upper bound (``le``), an optional lower one (``ge``) and the reason for them."""

    le: float
    why: str
    ge: float | None = None


MAX_EXTENT = 1e12  # |coordinate|: widths, cell areas and squared distances stay finite
COORDINATE = Bound(MAX_EXTENT, "coordinates lie within ±1e12 so that widths, areas and "
                   "squared distances stay finite", -MAX_EXTENT)  # fmt: skip
LENGTH = Bound(1e13, "no length needs to exceed the diagonal of the largest domain "
               "(coordinates within ±1e12), and its square stays finite")  # fmt: skip
SPEED = Bound(1e12, "a vehicle this fast crosses the largest domain in a second: any "
              "faster is no limit, and speed × time must stay finite")  # fmt: skip
ACCEL = Bound(1e15, "past this an acceleration limit is no limit at any time step, "
              "and accel × time² must stay finite")  # fmt: skip
TIME = Bound(1e12, "times (s) within ±1e12 (31,700 years) keep step counts "
             "and time × speed finite", -1e12)  # fmt: skip
RATE = Bound(1e9, "a rate (1/s) past 1e9 acts fully within any time step, and "
             "rate × time must stay finite")  # fmt: skip
GAIN = Bound(1e9, "a gain past 1e9 overflows the commands or throws every agent across "
             "the domain in one step")  # fmt: skip
LEVEL = Bound(1e6, "DF amplitudes and demand levels past 1e6 overflow the cost "
              "max(0, E)^p over a swarm")  # fmt: skip
WEIGHT = Bound(1e6, "weights past 1e6 overflow the weighted costs")
POWER = Bound(64.0, "max(0, E)^p with p past 64 underflows to 0 for every E below "
              "about 1e-5 (and overflows above 1e5): the cost would vanish or explode")  # fmt: skip
RATIO = Bound(1e9, "a threshold ratio past 1e9 overflows γ ∫ D_i dq")
ANGLE = Bound(1e6, "headings (rad) past ±1e6 lose every digit of the angle", -1e6)
COST = Bound(1e300, "a cost past 1e300 is refused as infinite at t = 0")
STEPS = 10_000_000  # simulator.MAX_STEPS: the most steps a run may take
COUNT = Bound(STEPS, "at most 10,000,000 steps in a run (the record must fit in memory)")
SEED = Bound(2**63 - 1, "seeds are stored as 64-bit integers in trajectory.nc")
INDEX = Bound(2**31 - 1, "agents are numbered with 32-bit integers")
