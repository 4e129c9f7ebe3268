"""Law dispatch: every group's law on the fields of one instant (used by the simulator and by
:meth:`Scenario.control`, so that a one-off command and a simulated step are the same code)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .state import INACTIVE

if TYPE_CHECKING:
    from ..core.fields import Fields
    from .laws import Law


def run_laws(
    laws: Sequence[Law],
    law_states: Sequence[Any],
    fields: Fields,
    members: Sequence[np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[Any, ...], list[str]]:
    """(u, heading rate, mode, new law states, potential-field methods used) for all agents.

    ``members[g]``: the active agents of group g (global indices). Agents in no group's
    ``members`` get u = 0 and mode INACTIVE.
    """
    n = len(fields.positions)
    u = np.zeros((n, 2))
    turn = np.zeros(n)
    mode = np.full(n, INACTIVE, dtype=np.int8)
    states = list(law_states)
    methods: list[str] = []
    engine = fields.engine
    for gi, lw in enumerate(laws):
        ag = members[gi]
        if ag.size == 0:
            continue
        ug, wg, st = lw.step(states[gi], fields, ag)
        u[ag], turn[ag], mode[ag] = ug, wg, st.mode
        states[gi] = st
        if engine.last_pf_method:
            methods.append(engine.last_pf_method)
            engine.last_pf_method = ""
    return u, turn, mode, tuple(states), methods
