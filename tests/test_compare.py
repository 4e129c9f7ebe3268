"""dfswarm compare: every law on one mission, the same measures for each, one figure."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import dfswarm as dfs
from dfswarm.apps.cli import main
from dfswarm.output.metrics import METRICS, min_separation, path_length, time_to_fraction
from dfswarm.sim.laws import LAWS

MISSION = """
name = "small"
[domain]
bounds = [[-5.0, 5.0], [-5.0, 5.0]]
spacing = 0.2
[footprints.s]
shape = "gaussian"
sigma = 0.5
radius = 1.0
[[agents]]
footprint = "s"
positions = [[-4.0, -4.0], [4.0, -4.0], [0.0, 4.0]]
[[targets]]
footprint = "s"
positions = [[-1.0, -1.0], [2.0, -2.0], [1.0, 3.0]]
[controller]
law = "switching"
assign_gain = 3.0
lloyd_gain = 2.0
[simulation]
dt = 0.05
duration = 6.0
"""


@pytest.fixture
def mission(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(MISSION)
    return p


@pytest.mark.slow
def test_compare_writes_one_row_per_law(mission, tmp_path):
    rows = dfs.compare(mission, out=tmp_path / "cmp")
    assert [r["law"] for r in rows] == list(LAWS)
    doc = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert [r["law"] for r in doc["rows"]] == list(LAWS)
    assert set(METRICS) <= set(doc["rows"][0])
    md = (tmp_path / "cmp" / "comparison.md").read_text()
    assert md.count("\n| ") == len(LAWS) + 1  # header + one line per law
    assert (tmp_path / "cmp" / "comparison.png").stat().st_size > 10_000
    by = {r["law"]: r for r in rows}
    # the assignment drives every agent onto its own target: nothing left unmet
    assert by["assignment"]["final_cost"] < 1e-6
    assert by["assignment"]["coverage"] == pytest.approx(1.0, abs=1e-6)
    for r in rows:
        assert 0.0 <= r["coverage"] <= 1.0 + 1e-12
        assert r["locational_cost"] >= 0 and r["wall_time_s"] > 0


def test_metrics_of_a_straight_flight(mission):
    sc = dfs.load_scenario(str(mission))
    res = dfs.simulate(sc, law=dfs.AssignmentLaw(assign_gain=3.0))
    start, end = res.positions[0], res.positions[-1]
    # go-to-goal flies straight: the path is the start-to-goal distance
    assert path_length(res) == pytest.approx(np.linalg.norm(end - start, axis=1).mean(), rel=1e-6)
    d = [np.linalg.norm(p[:, None] - p[None], axis=2) + np.diag([np.inf] * 3)
         for p in res.positions]  # fmt: skip
    assert min_separation(res) == pytest.approx(min(x.min() for x in d))
    t90 = time_to_fraction(res, 0.9)
    k = int(np.searchsorted(res.time, t90))
    assert res.cost[k] <= res.cost[0] - 0.9 * (res.cost[0] - res.cost[-1])
    assert res.cost[k - 1] > res.cost[0] - 0.9 * (res.cost[0] - res.cost[-1])


@pytest.mark.slow
def test_compare_cli(mission, tmp_path):
    r = CliRunner().invoke(
        main, ["compare", str(mission), "--laws", "lloyd,assignment", "--out", str(tmp_path / "o"),
               "--duration", "1", "-q"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "| lloyd |" in r.output and "| assignment |" in r.output
    bad = CliRunner().invoke(
        main, ["compare", str(mission), "--laws", "lloyd,voronoi", "--out", str(tmp_path / "x")]
    )
    assert bad.exit_code == 2
    assert bad.output.strip().splitlines() == [
        "error: --laws: unknown law 'voronoi' (choose from " + ", ".join(LAWS) + ")"
    ]
    assert not (tmp_path / "x").exists()
