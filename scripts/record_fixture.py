"""Add (or re-record) bundled scenarios' entries in tests/fixtures/bundled_runs.npz.

    python scripts/record_fixture.py swarm40 [more names]

tests/test_regression.py needs one entry per bundled scenario; the entries of the other
scenarios are copied unchanged, byte for byte in value.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import dfswarm as dfs

FIXTURE = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "bundled_runs.npz"
KEYS = ("time", "positions", "headings", "cost", "task_cost", "target_positions", "mode",
        "status", "membership")  # fmt: skip


def main(names: list[str]) -> None:
    if not names:
        raise SystemExit(__doc__)
    with np.load(FIXTURE) as old:
        arrays = {k: old[k] for k in old.files if k.split("/")[0] not in names}
    for name in names:
        res = dfs.simulate(dfs.load_scenario(name))
        for key in KEYS:
            arrays[f"{name}/{key}"] = getattr(res, key)
    np.savez_compressed(FIXTURE, **arrays)
    print(f"{FIXTURE}: {', '.join(names)} recorded")


if __name__ == "__main__":
    main(sys.argv[1:])
