"""Many missions of one shape stepped together (no torch or Gymnasium needed):
:class:`BatchSim` and :class:`MissionGenerator`."""

from __future__ import annotations

from .core import BatchActionError, BatchMemoryError, BatchMissionError, BatchSim, batch_bytes
from .missions import MissionGenerator

__all__ = ["BatchActionError", "BatchMemoryError", "BatchMissionError", "BatchSim",
           "MissionGenerator", "batch_bytes"]  # fmt: skip
