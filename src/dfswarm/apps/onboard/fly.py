"""``dfswarm fly MISSION --out DIR``: the world and one agent process per vehicle on this
machine, supervised.

Each process is a ``dfswarm world`` / ``dfswarm agent`` of its own (``python -m dfswarm``),
on one DDS domain and namespace. A crashed agent is reported and not restarted (unless
``--restart``); Ctrl-C or SIGTERM stops every process, each by its pid (SIGTERM, then SIGKILL
after :data:`GRACE_S`); on Linux a child also gets SIGTERM if ``fly`` itself dies. ``--agents
0,3`` starts only those agents; ``--no-world`` only agents (for vehicles that are real: then
mission time 0 is ``fly``'s start, passed to every agent as ``--t0``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import click

from ..common import BadInput, handled, load, out_path
from .options import dds_options, forward

GRACE_S = 5.0  # s between SIGTERM and SIGKILL
END_WAIT_S = 15.0  # s the agents get to stop by themselves after the world has finished


_STOPS = {signal.SIGINT, signal.SIGTERM}  # what stops fly (Ctrl-C, or a SIGTERM)


def _child_setup(mask: set[int | signal.Signals]) -> None:  # pragma: no cover - runs in the child
    """In the child before exec: the signal mask ``fly`` had before :func:`spawn_into` held
    its stops (a mask is inherited), and on Linux SIGTERM when its parent dies, even by
    SIGKILL."""
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def spawn_into(procs: dict[str, subprocess.Popen], name: str, args: list[str]) -> None:
    """``procs[name]`` = ``python -m dfswarm ARGS``, a child that dies with this process.

    Ctrl-C and SIGTERM are held until the child is in ``procs``: one that came while Popen
    waited for the child's exec lost the child (never in ``procs``, so never stopped nor
    reaped; a fresh-clone CI run found a restarted agent still there after ``fly`` ended)."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _STOPS)
    try:
        procs[name] = subprocess.Popen(
            [sys.executable, "-m", "dfswarm", *args], preexec_fn=lambda: _child_setup(old)
        )
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)  # a stop held meanwhile comes now


def stop(procs: list[subprocess.Popen], grace: float = GRACE_S) -> None:
    """SIGTERM every process still running, by its pid; SIGKILL those still there after
    ``grace`` s; reap them all."""
    for p in procs:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGTERM)
    t = time.monotonic()
    for p in procs:
        try:
            p.wait(timeout=max(0.1, grace - (time.monotonic() - t)))
        except subprocess.TimeoutExpired:
            os.kill(p.pid, signal.SIGKILL)
            p.wait()


def parse_agents(text: str | None, n: int) -> list[int]:
    if text is None:
        return list(range(n))
    try:
        ids = sorted({int(x) for x in text.split(",") if x.strip()})
    except ValueError:
        raise BadInput(
            f"--agents: expected agent numbers separated by commas (got {text!r})"
        ) from None
    bad = [k for k in ids if not 0 <= k < n]
    if bad or not ids:
        raise BadInput(
            f"--agents: agent {bad[0] if bad else '?'} is not one of the mission's "
            f"{n} (0 … {n - 1})"
        )
    return ids


def command() -> click.Command:
    @click.command(name="fly")
    @click.argument("mission")
    @click.option(
        "--out",
        "out",
        default=None,
        callback=out_path,
        help="The world's output directory (required unless --no-world).",
    )
    @click.option("--agents", default=None, help="Only these agents, e.g. 0,3 (default: all).")
    @click.option("--no-world", is_flag=True, help="Only the agents (the vehicles are real).")
    @click.option("--restart", is_flag=True, help="Restart an agent that crashed.")
    @click.option(
        "--rate",
        type=click.FloatRange(min=0.1, max=1000.0),
        default=10.0,
        show_default=True,
        help="The agents' control rate [Hz].",
    )
    @click.option(
        "--duration",
        type=click.FloatRange(min=0.0),
        default=None,
        help="Override the mission's duration [s].",
    )
    @click.option(
        "--max-age",
        type=click.FloatRange(min=0.0, min_open=True),
        default=None,
        help="Forget (agents) or lose (world) a silent agent after this long [s].",
    )
    @click.option(
        "--agent-stats",
        type=click.Path(file_okay=False),
        default=None,
        help="Each agent writes DIR/agent_K.json (timing, messages).",
    )
    @click.option("--overwrite", is_flag=True, help="Replace the run already in --out.")
    @click.option("--no-figure", is_flag=True, help="The world does not draw figure.png.")
    @dds_options
    @handled
    def fly(
        mission: str,
        out: Path | None,
        agents: str | None,
        no_world: bool,
        restart: bool,
        rate: float,
        duration: float | None,
        max_age: float | None,
        agent_stats: str | None,
        overwrite: bool,
        no_figure: bool,
        **dds: Any,
    ) -> None:
        """Run MISSION's world and one agent process per vehicle, and supervise them."""
        from ...output.io import check_output_dir

        sc = load(mission)
        ids = parse_agents(agents, sc.n_agents)
        if not no_world:
            if out is None:
                raise BadInput("--out: required (the world's run directory), or --no-world")
            check_output_dir(out, overwrite)
        common = forward(dds)
        timing = [] if max_age is None else ["--max-age", repr(max_age)]
        if duration is not None:
            timing_w = [*timing, "--duration", repr(duration)]
        else:
            timing_w = timing
        if agent_stats is not None:
            Path(agent_stats).mkdir(parents=True, exist_ok=True)
        t0 = time.time() if no_world else None

        def agent_args(k: int) -> list[str]:
            a = ["agent", mission, "--id", str(k), "--rate", repr(rate), *timing, *common]
            if t0 is not None:
                a += ["--t0", repr(t0)]
            if agent_stats is not None:
                a += ["--stats", str(Path(agent_stats) / f"agent_{k}.json")]
            return a

        procs: dict[str, subprocess.Popen] = {}
        say = (lambda s: None) if dds["quiet"] else (lambda s: click.echo(s, err=True))
        try:
            if not no_world:
                wargs = ["world", mission, "--out", str(out), *timing_w, *common]
                wargs += ["--overwrite"] if overwrite else []
                spawn_into(procs, "world", [*wargs, *(["--no-figure"] if no_figure else [])])
            for k in ids:
                spawn_into(procs, f"agent {k}", agent_args(k))
            say(f"fly: {', '.join(f'{n} (pid {p.pid})' for n, p in procs.items())}")
            status = _supervise(procs, agent_args, restart, say)
        except KeyboardInterrupt:
            say("fly: stopping every process")
            stop(list(procs.values()))
            raise
        stop(list(procs.values()))
        if status:
            sys.exit(status)

    return fly


def _supervise(procs: dict[str, subprocess.Popen], agent_args, restart: bool, say) -> int:
    """Wait for the world (or, without one, every agent) to end; report crashed agents and
    restart them if asked. Returns the exit status for ``fly``."""
    reported: set[str] = set()
    world = procs.get("world")
    ended_at: float | None = None
    while True:
        for name, p in list(procs.items()):
            rc = p.poll()
            if rc is None or name == "world" or name in reported:
                continue
            if rc != 0:
                say(
                    f"fly: {name} (pid {p.pid}) exited with status {rc}"
                    + (
                        "; restarting it"
                        if restart and world is not None and world.poll() is None
                        else "; not restarted"
                    )
                )
                if restart and world is not None and world.poll() is None:
                    k = int(name.split()[1])
                    spawn_into(procs, name, agent_args(k))
                    continue
            reported.add(name)
        if world is not None and world.poll() is not None:
            ended_at = ended_at or time.monotonic()
            agents_left = [p for n, p in procs.items() if n != "world" and p.poll() is None]
            if not agents_left or time.monotonic() - ended_at > END_WAIT_S:
                return int(world.returncode)
        if world is None and all(p.poll() is not None for p in procs.values()):
            return max((abs(int(p.returncode)) for p in procs.values()), default=0)
        try:
            next(iter(procs.values())).wait(timeout=0.2)  # wakes when the first one ends
        except subprocess.TimeoutExpired:
            pass
