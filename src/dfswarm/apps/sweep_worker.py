"""Inside the worker processes of a sweep's own LocalCluster: their stderr goes to the sweep's
``dask.log``. They inherit the terminal from the ``dfswarm sweep`` process, and on Ctrl-C (which
reaches them too) or a lost connection Dask's worker code prints warnings and tracebacks there.
Imported only where Dask is (a plug-in runs in every worker, restarted ones included)."""

from __future__ import annotations

import os
import sys
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin


class StderrToFile(WorkerPlugin):
    """Point the worker process's file descriptor 2 (so ``sys.stderr`` and every logging
    handler on it) at ``path``, appended."""

    idempotent = True
    name = "dfswarm-stderr-to-file"

    def __init__(self, path: str) -> None:
        self.path = path

    def setup(self, worker: Any) -> None:
        sys.stderr.flush()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.dup2(fd, 2)
        finally:
            os.close(fd)
