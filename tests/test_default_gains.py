"""Missions that finish with default gains (a file that names none): the switching law's
cruise speed brings a far free agent to a lost agent's target in time; the paper's figure
files keep the paper's law (cruise_speed = 0 pinned)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.mission.load import bundled_path
from dfswarm.sim.laws import SwitchingLaw, make_law

# The paper's scale (Eq. 19 DFs, [-10, 10]², dt 0.05) and no [controller] table at all.
LOST_14 = """
name = "lost14"
[domain]
bounds = [[-10.0, 10.0], [-10.0, 10.0]]
spacing = 0.1
[footprints.sensor]
shape = "gaussian"
sigma = 1.0
radius = 2.0
[[agents]]
footprint = "sensor"
# agents 0-3 sit on their targets; agent 4 is the only free one, 14 units from target 3
positions = [[-5.0, 5.0], [5.0, 5.0], [0.0, 1.0], [6.0, -6.0], [-8.0, -6.0]]
[[targets]]
footprint = "sensor"
positions = [[-5.0, 5.0], [5.0, 5.0], [0.0, 1.0], [6.0, -6.0]]
[[events]]
time = 5.0
lose = [3]                   # the agent on target 3
[simulation]
duration = 40.0
"""


def _recovery(res, t_loss: float) -> float:
    """Seconds after the loss until the cost is ≤ 1 % of what the loss left (inf: never)."""
    k = int(np.searchsorted(res.time, t_loss + 1e-9))
    ok = np.flatnonzero((res.time > t_loss) & (res.cost <= 0.01 * res.cost[k]))
    return float(res.time[ok[0]] - t_loss) if ok.size else np.inf


@pytest.fixture(scope="module")
def lost14(tmp_path_factory):
    path = tmp_path_factory.mktemp("lost14") / "lost14.toml"
    path.write_text(LOST_14)
    return dfs.load_scenario(path)


@pytest.mark.slow
def test_lost_target_14_units_away_is_covered_again_within_30_s(lost14):
    assert isinstance(lost14.law, SwitchingLaw) and lost14.law.cruise_speed == 1.0
    free, target = lost14.initial_positions[4], lost14.target_positions()[3]
    assert np.isclose(np.hypot(*(free - target)), 14.0)
    res = dfs.simulate(lost14)
    k = int(np.searchsorted(res.time, 5.0 + 1e-9))
    assert res.cost[k] > 1.0  # the loss uncovered a whole target (∫ D*² ≈ 1.57)
    t = _recovery(res, 5.0)
    assert t <= 30.0, t  # measured: 12.9 s
    assert np.hypot(*(res.positions[-1, 4] - target)) < 0.05


@pytest.mark.slow
def test_without_cruise_speed_the_same_mission_is_too_slow(lost14):
    # the cause: Eq. 15 decays like 1/d², the free agent crawls (measured: 32 s)
    res = dfs.simulate(dataclasses.replace(lost14, law=make_law("switching", cruise_speed=0.0)))
    assert _recovery(res, 5.0) > 30.0


def test_cruise_speed_is_a_lower_bound_on_free_potential_field_agents(lost14):
    sim = dfs.Simulator(lost14)
    s = sim.reset()
    for _ in range(120):  # t = 6 s: the free agent is on its way, far from any demand
        s, info = sim.step(s)
    assert info.mode[4] == 1  # potential field
    assert np.isclose(np.hypot(*info.command[4]), 1.0)


@pytest.mark.slow
def test_fig4a_with_default_gains_still_converges(tmp_path):
    text = bundled_path("fig4a").read_text()
    path = tmp_path / "fig4a_defaults.toml"
    path.write_text(text[: text.index("[controller]")] + text[text.index("[simulation]") :])
    sc = dfs.load_scenario(path)
    assert sc.law == SwitchingLaw()  # nothing named: every default
    res = dfs.simulate(sc)
    assert res.cost[-1] <= 1e-6 * res.cost[0]  # measured: 1e-28 (16.8 s to 1 %)


@pytest.mark.parametrize("name", ["fig2d", "fig4a", "fig4b", "fig4c", "fig6"])
def test_paper_switching_files_pin_the_papers_law(name):
    law = dfs.load_scenario(name).law
    assert isinstance(law, SwitchingLaw) and law.cruise_speed == 0.0
