"""Outside commands: what :meth:`dfswarm.Simulator.step` accepts in place of the laws'
velocity commands, checked (one clear :class:`CommandError` for a bad one).

A command names agents: a mapping {agent: (vx, vy)} or an (n, 2) array whose NaN rows leave
those agents to their law. In a mission with altitudes a command may also give a climb rate:
{agent: (vx, vy, vz)} or an (n, 3) array (the vertical limits clip vz as they clip the laws'
climb rates); a two-component command holds the agent's altitude.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .state import SimState, Status


class CommandError(ValueError):
    """An outside command that cannot be applied (wrong shape, not finite, inactive agent)."""


def parse_command(state: SimState, command) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(agent indices, (k, 2) velocities, (k,) climb rates or None) of an outside command."""
    n = state.n_agents
    aerial = state.altitudes is not None
    widths = (2, 3) if aerial else (2,)
    what = "(vx, vy) or (vx, vy, vz)" if aerial else "(vx, vy)"
    if isinstance(command, Mapping):
        idx = np.array([int(a) for a in command], dtype=np.int64)
        try:
            cmd = np.array([np.asarray(v, dtype=float) for v in command.values()],
                           dtype=float).reshape(len(idx), -1)  # fmt: skip
        except (TypeError, ValueError) as exc:
            raise CommandError(f"command: values must be {what} ({exc})") from None
        if cmd.size and cmd.shape[1] not in widths:
            raise CommandError(f"command: each value must be {what} (got {cmd.shape[1]})")
        cmd = cmd.reshape(len(idx), -1) if cmd.size else np.zeros((len(idx), 2))
        out = idx[(idx < 0) | (idx >= n)]
        if out.size:
            raise CommandError(f"command: agent {int(out[0])} does not exist ({n} agents)")
    else:
        arr = np.asarray(command, dtype=float)
        if arr.ndim != 2 or arr.shape[0] != n or arr.shape[1] not in widths:
            shapes = " or ".join(f"({n}, {w})" for w in widths)
            raise CommandError(f"command: expected shape {shapes}, got {arr.shape}")
        idx = np.flatnonzero(~np.isnan(arr).any(axis=1))
        cmd = arr[idx]
    if not np.isfinite(cmd).all():
        bad = int(idx[~np.isfinite(cmd).all(axis=1)][0])
        raise CommandError(f"command: agent {bad}: velocity is not finite")
    inactive = idx[state.status[idx] != Status.ACTIVE]
    if inactive.size:
        a = int(inactive[0])
        raise CommandError(f"command: agent {a} is {Status(state.status[a]).name.lower()}")
    if cmd.shape[1] == 3:
        return idx, cmd[:, :2], cmd[:, 2].copy()
    return idx, cmd, None
