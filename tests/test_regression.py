"""Every bundled scenario gives the arrays it gave before the stepwise simulator existed
(tests/fixtures/bundled_runs.npz, recorded by the batch loop it replaced). Discrete records
(modes, statuses, membership) must match exactly; float records to 1e-12 (bit-identical on the
development machine; the tolerance only absorbs a different BLAS or compiler)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import dfswarm as dfs

FIXTURES = np.load(Path(__file__).parent / "fixtures" / "bundled_runs.npz")
NAMES = sorted({k.split("/")[0] for k in FIXTURES.files})
EXACT = ("mode", "status", "membership")
FLOAT = ("time", "positions", "headings", "cost", "task_cost", "target_positions")


def test_every_bundled_scenario_has_a_fixture():
    assert set(NAMES) == set(dfs.bundled_scenarios())


@pytest.mark.parametrize("name", NAMES)
def test_bundled_run_matches_fixture(name):
    res = dfs.simulate(dfs.load_scenario(name))
    for key in EXACT:
        np.testing.assert_array_equal(getattr(res, key), FIXTURES[f"{name}/{key}"], err_msg=key)
    for key in FLOAT:
        np.testing.assert_allclose(
            getattr(res, key), FIXTURES[f"{name}/{key}"], rtol=1e-12, atol=1e-12, err_msg=key
        )
