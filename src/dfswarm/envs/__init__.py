"""Learning environments on descriptor-function missions (the optional extra ``dfswarm[rl]``).

``import dfswarm.envs`` registers ``"dfswarm/Mission-v0"`` with Gymnasium::

    import gymnasium, dfswarm.envs
    env = gymnasium.make("dfswarm/Mission-v0", scenario="fig4a")     # SwarmEnv
    par = dfswarm.envs.ParallelSwarmEnv("teams")                      # PettingZoo
    vec = dfswarm.envs.VectorSwarmEnv("fig4a", num_envs=1024)         # batched (VectorEnv)

Both drive :class:`dfswarm.Simulator` (one ``step`` per environment step); see
:mod:`dfswarm.envs.observe` for what an agent observes.
"""

from __future__ import annotations

from .driver import require_rl

require_rl()

import gymnasium  # noqa: E402

from .driver import ActionError  # noqa: E402
from .expert import expert_policy  # noqa: E402
from .observe import ObservationConfig  # noqa: E402
from .parallel import ParallelSwarmEnv  # noqa: E402
from .single import SwarmEnv  # noqa: E402
from .vector import VectorSwarmEnv  # noqa: E402
from .vmas_layout import MultiAgentVectorEnv  # noqa: E402

ENV_ID = "dfswarm/Mission-v0"
if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="dfswarm.envs.single:SwarmEnv")

__all__ = ["ENV_ID", "ActionError", "MultiAgentVectorEnv", "ObservationConfig",
           "ParallelSwarmEnv", "SwarmEnv", "VectorSwarmEnv", "expert_policy"]  # fmt: skip
