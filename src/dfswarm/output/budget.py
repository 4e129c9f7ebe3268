"""What a run will take, said before it starts: memory and output size, against the machine.

The estimate is coarse on purpose (within a factor of about two; on a 2000 x 2000 grid it
said 584 MB where the peak resident memory was 472 MB): a step keeps about ten
float64 grids per task (D*, D, E, the gradient's two components, the potential field and the
FFT's scratch), the record keeps every agent's position, heading, mode, status and task
membership at every recorded sample, and trajectory.nc adds two grids per task (the final D*
and E).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..sim.scenario import Scenario

GRID_BYTES_PER_CELL = 80  # ten float64 grids per task while stepping (measured: ~73)
BASE_BYTES = 200_000_000  # the process itself: Python, NumPy, SciPy, Numba and its kernels
SAMPLE_BYTES_PER_AGENT = 8 * 3 + 1 + 1  # position (2) + heading as float64, mode, status
ANNOUNCE_BYTES = 1 << 30  # say what a run takes once it passes 1 GiB (memory or output)
TABLE_BYTES_PER_PAIR = 32  # what agent i knows of agent j: stamp, position (2), heading


@dataclass(frozen=True)
class Budget:
    """Estimated peak memory and output size of one run, in bytes."""

    memory: int
    output: int
    samples: int

    def describe(self) -> str:
        return (
            f"about {_size(self.memory)} of memory and {_size(self.output)} of output "
            f"({_count(self.samples)} recorded samples)"
        )


def _count(n: int) -> str:
    """A count as digits while a person can read them (1,234,567), then as 1.23e+20."""
    return f"{n:,}" if n < 10**15 else f"{n:.3g}"


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} TB"  # pragma: no cover


def estimate(scenario: Scenario, duration: float | None = None) -> Budget:
    """The memory and output a run of ``scenario`` (for ``duration``) will take."""
    cells = scenario.grid.size
    tasks = max(1, len(scenario.tasks))
    n = scenario.n_agents + sum(len(e.add) for e in scenario.events if e.add is not None)
    dur = scenario.duration if duration is None else duration
    steps = math.ceil(dur / scenario.dt - 1e-9) if dur > 0 else 0
    samples = steps // max(1, scenario.record_every) + 2
    per_sample = n * (SAMPLE_BYTES_PER_AGENT + tasks) + 8 * (1 + tasks)
    record = samples * per_sample
    final = 2 * tasks * cells * 8
    memory = BASE_BYTES + tasks * cells * GRID_BYTES_PER_CELL + 2 * record + final
    comm = getattr(scenario, "communication", None)
    if comm is not None and not comm.is_global:  # n x n tables, and `delay` more in flight
        memory += TABLE_BYTES_PER_PAIR * n * n * (2 + comm.delay)
    return Budget(memory=int(memory), output=int(record + final), samples=samples)


def available_memory() -> int | None:
    """Bytes of memory available to a new process (MemAvailable), None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_budget(
    scenario: Scenario,
    duration: float | None = None,
    force: bool = False,
    available: int | None = None,
) -> str:
    """Refuse (ValueError, one line) a run that would not fit in ``available`` memory (default:
    the machine's) unless ``force``; return a line announcing a large run ("" for a small one).
    """
    b = estimate(scenario, duration)
    avail = available_memory() if available is None else available
    if avail is not None and b.memory > avail and not force:
        g = scenario.grid
        area = (g.bounds[0][1] - g.bounds[0][0]) * (g.bounds[1][1] - g.bounds[1][0])
        tasks = max(1, len(scenario.tasks))
        grid_bytes = tasks * (GRID_BYTES_PER_CELL + 16)
        fit_cells = (0.8 * avail - (b.memory - tasks * g.size * GRID_BYTES_PER_CELL)) / grid_bytes
        comm = getattr(scenario, "communication", None)
        n = scenario.n_agents + sum(len(e.add) for e in scenario.events if e.add is not None)
        tables = 0 if comm is None or comm.is_global else TABLE_BYTES_PER_PAIR * n * n
        if comm is not None and tables * (2 + comm.delay) > b.memory / 2:
            hint = (f"the agents' communication tables take {_size(tables)} each, "
                    f"{2 + comm.delay:,} of them with communication.delay = {comm.delay:,}: "
                    "a shorter delay or fewer agents would fit")  # fmt: skip
        elif fit_cells >= 1:
            hint = f"a domain.spacing of {math.sqrt(area / fit_cells):.3g} or more would fit"
        else:
            hint = "even the coarsest grid would not fit: record fewer samples or agents"
        raise ValueError(
            f"{scenario.name}: the run needs {b.describe()}, but only {_size(avail)} of memory "
            f"is available; {hint} (a larger simulation.record_every also helps; "
            "--force runs it anyway)"
        )
    if b.memory >= ANNOUNCE_BYTES or b.output >= ANNOUNCE_BYTES:
        return f"{scenario.name}: this run takes {b.describe()}"
    return ""
