"""``dfswarm sweep``: every run of a sweep file (:mod:`dfswarm.apps.sweep_spec`) on Dask.

The runs go to a Dask ``distributed`` cluster: a ``LocalCluster`` of one single-threaded
worker process per CPU by default, or an existing cluster (``scheduler=`` / ``--scheduler``,
or the ``DFSWARM_SCHEDULER`` environment variable). Each finished run's summary is written,
atomically, to ``DIR/runs/<id>.json`` by this process as its result arrives, so a worker
that dies loses only the runs it had not finished (Dask runs them again elsewhere), and a
sweep that is interrupted leaves only whole files; running it again skips the runs that are
done. A run that fails (a value the loader accepts but the simulation cannot use, a NaN) is
recorded with its one-line error and the sweep goes on. A run that the *cluster* did not
finish (the scheduler lost, its workers killed past Dask's retries) is not recorded at all:
the sweep waits ``reconnect`` seconds for a lost scheduler, then stops with
:class:`~dfswarm.apps.sweep_cluster.ClusterLost`, and running it again runs what is left
(:mod:`dfswarm.apps.sweep_cluster`). Dask's log goes to ``DIR/dask.log``. At the end:
``DIR/table.parquet`` and ``DIR/table.csv`` (every run's parameters and metrics) and
``DIR/sweep.png``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .sweep_cluster import (
    CONNECT_TIMEOUT_S,
    RECONNECT_S,
    ClusterLost,
    connect,
    dask_log,
    distributed_module,
    local_cluster,
    run_all,
)
from .sweep_spec import MAX_RUNS, Sweep

SCHEDULER_ENV = "DFSWARM_SCHEDULER"
__all__ = ["SCHEDULER_ENV", "ClusterLost", "estimate", "local_cluster", "run_one", "sweep"]


def run_one(doc: dict[str, Any], source: str, base_dir: str, duration: float | None):
    """One run (on a worker): build, simulate, measure. Failures come back as a record."""
    import time

    from ..mission.load import scenario_from_dict
    from ..output.metrics import run_metrics
    from ..sim.simulate import simulate

    t0, c0 = time.perf_counter(), time.process_time()
    try:
        sc = scenario_from_dict(doc, source=source, base_dir=base_dir)
        res = simulate(sc, duration=duration)
        out = {"status": "ok", "error": "", **run_metrics(res)}
    except Exception as exc:  # a failed run is a result of the sweep
        text = " ".join(str(exc).split()) or type(exc).__name__
        out = {"status": "failed", "error": f"{type(exc).__name__}: {text}"}
    out["run_time_s"] = time.perf_counter() - t0
    out["cpu_s"] = time.process_time() - c0  # below run_time_s when other work shares the CPU
    return out


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    from ..output.io import write_atomic

    text = json.dumps(doc, indent=1, allow_nan=True, default=str)

    def write(p: Path) -> None:
        p.write_text(text)

    write_atomic(path, write)


def _load(file: str | os.PathLike | Sweep, max_runs: int) -> Sweep:
    from .sweep_spec import load_sweep

    return file if isinstance(file, Sweep) else load_sweep(file, max_runs=max_runs)


def _todo(sw: Sweep, runs_dir: Path) -> tuple[list[str], list[tuple[str, dict[str, Any]]]]:
    """Every run's id, and the runs without a file yet (the ones to run)."""
    ids = [sw.run_id(p) for p in sw.runs]
    todo = [(i, p) for i, p in zip(ids, sw.runs, strict=True)
            if not (runs_dir / f"{i}.json").exists()]  # fmt: skip
    return ids, todo


def sweep(
    file: str | os.PathLike | Sweep,
    out: str | os.PathLike,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    processes: bool = True,
    progress: bool | Callable[[int, int], None] = False,
    max_runs: int = MAX_RUNS,
    reconnect: float = RECONNECT_S,
    connect_timeout: float = CONNECT_TIMEOUT_S,
    notify: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the sweep file ``file`` (or a loaded :class:`~dfswarm.apps.sweep_spec.Sweep`) into
    directory ``out`` and return ``{"runs": n, "skipped": done before, "ran": n run now,
    "failed": n failed, "table": path}``.

    ``scheduler``: address of an existing Dask scheduler (default: ``$DFSWARM_SCHEDULER``,
    else a LocalCluster of ``workers`` processes, default one per CPU). ``progress``: True
    for a bar on stderr, or a callable ``(done, total)``. Every combination is validated first
    (:class:`dfswarm.apps.sweep_spec.SweepError`, before anything runs or is written; more than
    ``max_runs`` runs is one). A scheduler that does not answer within ``connect_timeout``
    seconds, or is lost and not back within ``reconnect`` seconds, raises
    :class:`~dfswarm.apps.sweep_cluster.ClusterLost` (the finished runs are kept);
    ``notify(line)`` is told when the sweep starts waiting for it.
    """
    from ..output.sweep_table import plot_sweep, write_table
    from .sweep_spec import _plain, scenario_doc, table_value

    sw = _load(file, max_runs)
    distributed_module()
    out = Path(out)
    runs_dir = out / "runs"
    ids, todo = _todo(sw, runs_dir)
    scheduler = scheduler or os.environ.get(SCHEDULER_ENV) or None
    if progress is True:
        from .common import Progress

        progress = Progress(
            "sweep", unit="run", quiet_start=0.0
        )  # a bar on a terminal, else plain lines
    report = progress if callable(progress) else None
    done = [len(ids) - len(todo)]  # the runs done before count from the first new result on

    def on_result(rid: str, rec: dict[str, Any]) -> None:
        _write_json(runs_dir / f"{rid}.json", {"id": rid, "params": _plain(params[rid]), **rec})
        done[0] += 1
        if report is not None:
            report(done[0], len(ids))

    bar = getattr(report, "bar", None)  # a Progress's tqdm bar, cleared around a message

    def say(line: str) -> None:
        if notify is None:
            return
        if bar is not None:
            bar.clear()
        notify(line)
        if bar is not None:
            bar.refresh()

    params = dict(todo)
    args = (str(sw.base), str(sw.base.parent), sw.duration)
    tasks = [(rid, lambda p=p: (scenario_doc(sw, p), *args)) for rid, p in todo]
    try:
        if todo:
            _on_cluster(scheduler, workers, processes, connect_timeout, tasks, on_result,
                        reconnect, say, out)  # fmt: skip
    except ClusterLost as exc:  # counted over the whole sweep, the runs done before included
        exc.count(len(ids) - exc.left, exc.left)
        raise
    finally:
        if callable(getattr(report, "close", None)):
            report.close()  # type: ignore[union-attr]
    rows = []
    for rid, p in zip(ids, sw.runs, strict=True):
        rec = json.loads((runs_dir / f"{rid}.json").read_text())
        rec.pop("params", None)
        rows.append({"id": rid, **{k: table_value(v) for k, v in p.items()}, **rec})
    table = write_table(out, rows, list(sw.parameters))
    if sw.x is not None:
        plot_sweep(out / "sweep.png", rows, sw.x, sw.metric, list(sw.parameters))
    return {"runs": len(ids), "skipped": len(ids) - len(todo), "ran": len(todo),
            "failed": sum(r["status"] != "ok" for r in rows), "table": table}  # fmt: skip


def _on_cluster(scheduler, workers, processes, connect_timeout, tasks, on_result, reconnect,
                say, out: Path) -> None:  # fmt: skip
    """Start (or reach) the cluster, then make ``out`` and run ``tasks`` there (Dask's log in
    ``out/dask.log``); the LocalCluster is ours to stop."""
    with dask_log() as log:
        cluster = local_cluster(workers, processes) if scheduler is None else None
        try:
            try:
                client = connect(cluster if cluster is not None else scheduler, connect_timeout)
            except ClusterLost as exc:  # nothing written: the sweep did not start
                exc.count(0, len(tasks))
                exc.log = log.summary()
                raise
            (out / "runs").mkdir(parents=True, exist_ok=True)
            log.write_to(out / "dask.log")
            address = cluster.scheduler_address if cluster is not None else scheduler
            if cluster is not None and processes:
                from .sweep_worker import StderrToFile  # the workers are ours: their stderr too

                client.register_plugin(StderrToFile(str((out / "dask.log").resolve())))
            run_all(client, address, tasks, run_one, on_result, reconnect=reconnect, notify=say,
                    log=log)  # fmt: skip
        finally:
            if cluster is not None:
                cluster.close()


def estimate(
    file: str | os.PathLike | Sweep,
    out: str | os.PathLike | None = None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    max_runs: int = MAX_RUNS,
    connect_timeout: float = CONNECT_TIMEOUT_S,
) -> dict[str, Any]:
    """What a sweep would cost, submitting nothing and writing nothing: ``{"runs", "done"
    (already in ``out``), "todo", "run_s" (one run, timed in this process after a one-step
    warm-up that loads the compiled kernels), "status" (that run's), "workers", "total_s"
    (todo runs of run_s each, spread over the workers)}``. ``workers``: the worker threads
    of the scheduler at ``scheduler`` (asked, 0 if it has none yet), else ``workers``, else
    one per CPU (a LocalCluster's)."""
    from ..mission.load import scenario_from_dict
    from ..sim.simulate import simulate
    from .sweep_spec import scenario_doc

    sw = _load(file, max_runs)
    runs, todo = _todo(sw, Path(out) / "runs") if out is not None else (sw.runs, sw.runs)
    scheduler = scheduler or os.environ.get(SCHEDULER_ENV) or None
    if scheduler is not None:
        with dask_log():
            client = connect(scheduler, connect_timeout)
            try:
                n_workers = int(sum(client.nthreads().values()))
            finally:
                client.close()
    else:
        n_workers = workers or os.cpu_count() or 1
    first = sw.runs[0]
    doc = scenario_doc(sw, first)
    src, base_dir = str(sw.base), str(sw.base.parent)
    try:  # one step: imports done, kernels compiled or loaded from Numba's cache
        sc = scenario_from_dict(doc, source=src, base_dir=base_dir)
        simulate(sc, duration=sc.dt)
    except Exception:  # the timed run below records the failure
        pass
    rec = run_one(doc, src, base_dir, sw.duration)
    t = float(rec["run_time_s"])
    spread = math.ceil(len(todo) / n_workers) if n_workers else len(todo)
    return {"runs": len(runs), "done": len(runs) - len(todo), "todo": len(todo), "run_s": t,
            "status": rec["status"], "error": rec["error"], "workers": n_workers,
            "total_s": spread * t}  # fmt: skip


def command():
    """The ``dfswarm sweep`` click command (built on demand: it uses the CLI's helpers)."""
    import shlex

    import click

    from .common import BadInput, ClusterError, Progress, check_out_dir, handled
    from .sweep_spec import SweepError

    @click.command(name="sweep")
    @click.argument("sweep_file", metavar="SWEEP.toml")
    @click.option("--out", required=True, type=click.Path(path_type=Path),
                  help="Output directory (runs/, table.parquet, .csv, sweep.png, "
                       "dask.log).")  # fmt: skip
    @click.option("--scheduler", default=None,
                  help=f"Address of a Dask scheduler (default: ${SCHEDULER_ENV}, else a "
                       "LocalCluster on this machine).")  # fmt: skip
    @click.option("--workers", type=click.IntRange(min=1), default=None,
                  help="Workers of the LocalCluster (default: one per CPU).")  # fmt: skip
    @click.option("--max-runs", type=click.IntRange(min=1), default=MAX_RUNS, show_default=True,
                  help="Refuse a sweep of more runs than this (counted before any is "
                       "made).")  # fmt: skip
    @click.option("--reconnect", type=click.FloatRange(min=0), default=RECONNECT_S,
                  show_default=True, metavar="SECONDS",
                  help="How long to wait for a lost scheduler to return before stopping "
                       "(exit status 4; the finished runs are kept).")  # fmt: skip
    @click.option("--dry-run", is_flag=True,
                  help="Count the runs and time one here; submit nothing, write "
                       "nothing.")  # fmt: skip
    @click.option("--quiet", "-q", is_flag=True, help="No progress.")
    @handled
    def sweep_cmd(sweep_file: str, out: Path, scheduler, workers, max_runs: int,
                  reconnect: float, dry_run: bool, quiet: bool) -> None:  # fmt: skip
        """Run every combination of SWEEP.toml on Dask; resumable (finished runs are kept)."""
        from .sweep_cluster import check_address
        from .sweep_spec import load_sweep

        where = scheduler or os.environ.get(SCHEDULER_ENV) or None
        try:
            sw = load_sweep(sweep_file, max_runs=max_runs)  # every combination, before any runs
            distributed_module()
            if where is not None:
                where = check_address(where)
        except ImportError as exc:
            raise BadInput(exc) from None
        except ValueError as exc:  # SweepError, or an address Dask cannot parse
            raise BadInput(exc if isinstance(exc, SweepError) else
                           f"--scheduler {scheduler or where!r}: {exc}") from None  # fmt: skip
        check_out_dir(out)
        resume = ["dfswarm", "sweep", sweep_file, "--out", str(out)]
        resume += ["--scheduler", scheduler] if scheduler else []
        resume += ["--max-runs", str(max_runs)] if max_runs != MAX_RUNS else []
        try:
            if dry_run:
                ids, todo = _todo(sw, out / "runs")  # said first: timing a run takes a while
                click.echo(f"{len(ids)} runs ({len(ids) - len(todo)} done before, "
                           f"{len(todo)} to run)")  # fmt: skip
                _print_estimate(estimate(sw, out, scheduler=where, workers=workers), where)
                return
            progress: bool | Callable[[int, int], None] = False
            if not quiet:
                progress = Progress("sweep", unit="run", quiet_start=0.0)
            res = sweep(sw, out, scheduler=where, workers=workers, progress=progress,
                        reconnect=reconnect, notify=lambda s: click.echo(s, err=True))  # fmt: skip
        except ClusterLost as exc:
            again = f"; to resume: {shlex.join(resume)}" if exc.done else ""
            raise ClusterError(f"{exc}{again}", note=exc.log) from None
        click.echo(
            f"{res['runs']} runs ({res['skipped']} done before, {res['ran']} now, "
            f"{res['failed']} failed) -> {res['table']}"
        )

    return sweep_cmd


def _print_estimate(est: dict[str, Any], scheduler: str | None) -> None:
    import click

    def dur(s: float) -> str:
        return f"{s:.1f} s" if s < 120 else f"{s / 60:.1f} min" if s < 7200 else f"{s / 3600:.1f} h"

    failed = f" (it failed: {est['error']})" if est["status"] != "ok" else ""
    click.echo(f"one run: {dur(est['run_s'])}, timed here{failed}")
    cluster = f"the scheduler at {scheduler}" if scheduler else "a LocalCluster"
    if est["workers"]:
        click.echo(f"estimate: {dur(est['total_s'])} on {est['workers']} workers ({cluster}), "
                   "if every run takes as long and each worker is as fast as this "
                   "machine")  # fmt: skip
    else:
        click.echo(f"estimate: {dur(est['total_s'])} on one worker; {cluster} has no workers yet")
    click.echo("nothing submitted, nothing written (--dry-run)")
