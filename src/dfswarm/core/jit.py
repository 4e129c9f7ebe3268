"""Numba, imported once for the whole core: where compiled kernels are cached, and how many
threads they use.

Compiled code is cached so that it is built once per machine, not once per process. Numba
writes its cache next to the source (``__pycache__``) when it can; on a read-only install
(a system package, a container image) it would fall back to compiling every run, so when the
package directory is not writable ``NUMBA_CACHE_DIR`` is pointed at the user's cache
directory (``$XDG_CACHE_HOME/dfswarm/numba``, by default ``~/.cache/dfswarm/numba``). A
``NUMBA_CACHE_DIR`` set by the user is left alone. This must happen before Numba is first
imported, which is why every core module imports Numba from here.

Threads: the kernels run their agents (or rows of the grid) in parallel with ``prange``;
:func:`use_threads` sets how many threads the next calls use. Every parallel loop gives each
output element to exactly one thread and keeps the serial order of additions, so results do
not depend on the number of threads (bit-identical; tests check it).
"""

from __future__ import annotations

import functools
import math
import os
import sys
import threading
import types
from pathlib import Path


def user_cache_dir() -> Path:
    """The per-user cache directory for dfswarm's compiled kernels."""
    if sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    elif os.name == "nt":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "dfswarm" / "numba"


def _choose_cache_dir() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    here = Path(__file__).resolve().parent
    pycache = here / "__pycache__"
    target = pycache if pycache.is_dir() else here
    if not os.access(target, os.W_OK):
        os.environ["NUMBA_CACHE_DIR"] = str(user_cache_dir())


_choose_cache_dir()
# OpenMP worker threads that spin after a parallel loop steal the core the next serial step
# needs (a step alternates parallel kernels and NumPy passes): on this project's shared 2-core
# machine all cores ran 0.6× one core with spinning workers, 1.0–1.3× with passive ones.
# Only a default: a value set by the user is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba as nb  # noqa: E402  (after the cache directory is chosen)

MAX_THREADS: int = nb.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]  # set at import


def njit_dual(**flags):
    """Compile a kernel twice: serially (used on one thread, and the only variant a small run
    ever compiles: parallel compilation takes several times longer) and with ``parallel=True``
    (``prange`` loops on every thread). The Python-level function picks by the current thread
    count (:func:`use_threads`); both run the same code, so they give the same bits."""

    def wrap(fn):
        serial = nb.njit(**flags)(fn)
        clone = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__,
                                   fn.__closure__)  # fmt: skip
        clone.__qualname__ = fn.__qualname__ + "_parallel"  # its own cache entry
        parallel = nb.njit(parallel=True, **flags)(clone)

        @functools.wraps(fn)
        def call(*args):
            return (parallel if parallel_now() else serial)(*args)

        call.serial, call.parallel = serial, parallel
        return call

    return wrap


def parallel_now() -> bool:
    """Whether :func:`njit_dual` kernels called now (in this thread) run their parallel variant."""
    return getattr(_state, "threads", 1) > 1


def resolve_threads(threads: int | None) -> int:
    """``None``: every core Numba may use; otherwise an integer in 1 … :data:`MAX_THREADS`."""
    if threads is None:
        return MAX_THREADS
    if isinstance(threads, bool) or int(threads) != threads or threads < 1:
        raise ValueError(f"threads must be an integer ≥ 1 or None, got {threads!r}")
    return min(int(threads), MAX_THREADS)


_state = threading.local()  # the thread count last set by use_threads in this thread

# Below this many cell visits a kernel call runs on one thread: waking the others costs
# 0.02–0.2 ms on a busy machine, more than such a call takes (a few agents on 400² cells).
PARALLEL_WORK = 1 << 19


def use_threads(threads: int, work: float = math.inf) -> None:
    """Run the following kernel calls (in this thread) on ``threads`` threads, or on one when
    their ``work`` (cell visits) is too small to share."""
    n = threads if work >= PARALLEL_WORK else 1
    if getattr(_state, "threads", None) != n:
        nb.set_num_threads(n)  # Numba's count is per calling thread, and so is ours
        _state.threads = n


__all__ = [
    "MAX_THREADS",
    "PARALLEL_WORK",
    "nb",
    "njit_dual",
    "parallel_now",
    "resolve_threads",
    "use_threads",
    "user_cache_dir",
]
