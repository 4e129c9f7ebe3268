"""Record bundled scenarios' runs: re-record entries of tests/fixtures/bundled_runs.npz, or
write a baseline of this machine to compare a change with bit for bit.

    python scripts/record_fixture.py swarm40 [more names]      # re-record these entries
    python scripts/record_fixture.py --all --out /tmp/base.npz  # every bundled run, elsewhere
    python scripts/record_fixture.py --compare /tmp/base.npz    # bit for bit against a baseline

tests/test_regression.py needs one entry per bundled scenario; re-recording copies the other
scenarios' entries unchanged. Re-record only when a change of behaviour is intended, and say
which and why in the commit. ``--compare`` is how a change that must keep the results exact
(a faster kernel, a refactoring) is checked on the machine it was made on: the regression
test itself allows the differences between processors.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import dfswarm as dfs

FIXTURE = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "bundled_runs.npz"
KEYS = ("time", "positions", "headings", "cost", "task_cost", "target_positions", "mode",
        "status", "membership")  # fmt: skip


def record(names: list[str]) -> dict[str, np.ndarray]:
    arrays = {}
    for name in names:
        res = dfs.simulate(dfs.load_scenario(name))
        for key in KEYS:
            arrays[f"{name}/{key}"] = getattr(res, key)
    return arrays


def compare(path: Path) -> int:
    """Bundled runs against a baseline recorded by ``--out``: 0 when every array is equal."""
    changed = 0
    with np.load(path) as base:
        names = sorted({k.split("/")[0] for k in base.files})
        for name in names:
            now = record([name])
            diff = [k.split("/")[1] for k in now if not np.array_equal(now[k], base[k],
                                                                       equal_nan=True)]  # fmt: skip
            changed += bool(diff)
            print(f"{name}: {'identical' if not diff else 'differs in ' + ', '.join(diff)}")
    return 1 if changed else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--all", action="store_true", help="every bundled scenario")
    ap.add_argument("--out", type=Path, help="write here instead of the test fixture")
    ap.add_argument("--compare", type=Path, help="compare every run with this baseline")
    a = ap.parse_args()
    if a.compare:
        return compare(a.compare)
    names = dfs.bundled_scenarios() if a.all else a.names
    unknown = set(names) - set(dfs.bundled_scenarios())
    if unknown or not names:
        ap.error(f"name bundled scenarios (unknown: {sorted(unknown)})")
    if a.out:
        np.savez_compressed(a.out, **record(names))
        print(f"{a.out}: {', '.join(names)} recorded")
        return 0
    with np.load(FIXTURE) as old:
        arrays = {k: old[k] for k in old.files if k.split("/")[0] not in names}
    arrays.update(record(names))
    np.savez_compressed(FIXTURE, **arrays)
    print(f"{FIXTURE}: {', '.join(names)} recorded")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
