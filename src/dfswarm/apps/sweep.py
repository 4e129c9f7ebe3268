"""``dfswarm sweep``: every run of a sweep file (:mod:`dfswarm.apps.sweep_spec`) on Dask.

The runs go to a Dask ``distributed`` cluster: a ``LocalCluster`` of one single-threaded
worker process per CPU by default, or an existing cluster (``scheduler=`` / ``--scheduler``,
or the ``DFSWARM_SCHEDULER`` environment variable). Each finished run's summary is written,
atomically, to ``DIR/runs/<id>.json`` by this process as its result arrives, so a worker
that dies loses only the runs it had not finished (Dask runs them again elsewhere), and a
sweep that is interrupted leaves only whole files; running it again skips the runs that are
done. A run that fails (a value the loader accepts but the simulation cannot use, a NaN) is
recorded with its one-line error and the sweep goes on. At the end: ``DIR/table.parquet`` and
``DIR/table.csv`` (every run's parameters and metrics) and ``DIR/sweep.png``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..output.sweep_table import EXTRA_HINT  # the one wording of the [sweep] extra's hint

SCHEDULER_ENV = "DFSWARM_SCHEDULER"


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ImportError(f"dfswarm sweep needs Dask distributed ({EXTRA_HINT})") from None
    return distributed


def local_cluster(workers: int | None = None, processes: bool = True):
    """A LocalCluster of single-threaded workers, one per CPU by default, tuned for many short
    simulations: the workers' statistical profiler is off (it samples every 10 ms), and they
    keep glibc's own memory-trimming threshold instead of Dask's 64 KiB, which returned every
    freed field array to the OS and made the same run take about 1.6x the CPU time (both
    measured on this 2-CPU machine, same runs, same process count)."""
    import dask

    distributed = _distributed()
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    settings = {
        "distributed.worker.profile.enabled": False,
        "distributed.nanny.pre-spawn-environ": environ,
    }
    with dask.config.set(settings):
        return distributed.LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,
            processes=processes,
            dashboard_address=None,
        )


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
    write_atomic(path, lambda p: p.write_text(text))


def sweep(
    file: str | os.PathLike,
    out: str | os.PathLike,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    processes: bool = True,
    progress: bool | Callable[[int, int], None] = False,
) -> dict[str, Any]:
    """Run the sweep file ``file`` into directory ``out`` and return
    ``{"runs": n, "skipped": done before, "ran": n run now, "failed": n failed, "table": path}``.

    ``scheduler``: address of an existing Dask scheduler (default: ``$DFSWARM_SCHEDULER``,
    else a LocalCluster of ``workers`` processes, default one per CPU). ``progress``: True
    for a bar on stderr, or a callable ``(done, total)``. Every combination is validated first
    (:class:`dfswarm.apps.sweep_spec.SweepError`, before anything runs or is written).
    """
    from ..output.sweep_table import plot_sweep, write_table
    from .sweep_spec import _plain, load_sweep, scenario_doc, table_value

    sw = load_sweep(file)
    distributed = _distributed()
    out = Path(out)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    ids = [sw.run_id(p) for p in sw.runs]
    todo = [
        (i, p) for i, p in zip(ids, sw.runs, strict=True) if not (runs_dir / f"{i}.json").exists()
    ]
    scheduler = scheduler or os.environ.get(SCHEDULER_ENV) or None
    bar = None
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=len(ids), initial=len(ids) - len(todo), desc="sweep", unit="run")
    report = progress if callable(progress) else None
    failed = 0
    if todo:
        cluster = None
        if scheduler is None:
            cluster = local_cluster(workers, processes)
        client = distributed.Client(cluster if cluster is not None else scheduler)
        try:
            futures = {}
            for rid, params in todo:
                doc = scenario_doc(sw, params)
                fut = client.submit(run_one, doc, str(sw.base), str(sw.base.parent), sw.duration,
                                    key=f"dfswarm-run-{rid}", pure=False)  # fmt: skip
                futures[fut] = (rid, params)
            done = len(ids) - len(todo)
            for fut in distributed.as_completed(futures):
                rid, params = futures[fut]
                try:
                    rec = fut.result()
                except Exception as exc:  # e.g. every worker it ran on died
                    rec = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
                failed += rec["status"] != "ok"
                _write_json(runs_dir / f"{rid}.json",
                            {"id": rid, "params": _plain(params), **rec})  # fmt: skip
                done += 1
                if bar is not None:
                    bar.update(1)
                if report is not None:
                    report(done, len(ids))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
            if bar is not None:
                bar.close()
    rows = []
    for rid, params in zip(ids, sw.runs, strict=True):
        rec = json.loads((runs_dir / f"{rid}.json").read_text())
        rec.pop("params", None)
        rows.append({"id": rid, **{k: table_value(v) for k, v in params.items()}, **rec})
    table = write_table(out, rows, list(sw.parameters))
    if sw.x is not None:
        plot_sweep(out / "sweep.png", rows, sw.x, sw.metric, list(sw.parameters))
    return {"runs": len(ids), "skipped": len(ids) - len(todo), "ran": len(todo),
            "failed": sum(r["status"] != "ok" for r in rows), "table": table}  # fmt: skip


def command():
    """The ``dfswarm sweep`` click command (built on demand: it uses the CLI's helpers)."""
    import sys

    import click

    from .common import BadInput, check_out_dir, handled

    @click.command(name="sweep")
    @click.argument("sweep_file", metavar="SWEEP.toml")
    @click.option("--out", required=True, type=click.Path(path_type=Path),
                  help="Output directory (runs/, table.parquet, .csv, sweep.png).")  # fmt: skip
    @click.option("--scheduler", default=None,
                  help=f"Address of a Dask scheduler (default: ${SCHEDULER_ENV}, else a "
                       "LocalCluster on this machine).")  # fmt: skip
    @click.option("--workers", type=click.IntRange(min=1), default=None,
                  help="Workers of the LocalCluster (default: one per CPU).")  # fmt: skip
    @click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
    @handled
    def sweep_cmd(sweep_file: str, out: Path, scheduler, workers, quiet: bool) -> None:
        """Run every combination of SWEEP.toml on Dask; resumable (finished runs are kept)."""
        from .sweep_spec import load_sweep

        try:
            load_sweep(sweep_file)  # every combination, before anything runs
            _distributed()
        except (ValueError, ImportError) as exc:
            raise BadInput(exc) from None
        check_out_dir(out)
        res = sweep(sweep_file, out, scheduler=scheduler, workers=workers,
                    progress=not quiet and sys.stderr.isatty())  # fmt: skip
        click.echo(
            f"{res['runs']} runs ({res['skipped']} done before, {res['ran']} now, "
            f"{res['failed']} failed) -> {res['table']}"
        )

    return sweep_cmd
