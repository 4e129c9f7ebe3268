"""The paper's figures, reproduced: every claim of Niccolini, Pollini & Innocenti (2014) as a
test on the bundled ``fig*`` scenarios (issue 2, item 11).

The nine runs are simulated once (module fixture). Each claim is asserted twice over: on the
raw arrays (positions, costs, errors), so that a test reads as the claim it checks, and through
:func:`dfswarm.reproduce.check_claims`, the verdicts the reproduction report prints.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.paper import measures as ms
from dfswarm.paper import reproduce as rp
from dfswarm.sim.laws import POTENTIAL

FAR_AGENT = 3  # fig2b/2d: the bottom-left agent at (-8, -8)
REGION_RADIUS = 4.0


@pytest.fixture(scope="module")
def runs() -> dict[str, dfs.Result]:
    return rp.run_scenarios(rp.SCENARIOS)


@pytest.fixture(scope="module")
def claims(runs) -> list[rp.Claim]:
    return rp.check_claims(runs)


def _claim(claims: list[rp.Claim], figure: str, start: str) -> rp.Claim:
    found = [c for c in claims if c.figure == figure and c.statement.startswith(start)]
    assert len(found) == 1, f"no single claim {figure!r} {start!r}"
    return found[0]


# ------------------------------------------------------------------ every scenario
@pytest.mark.slow
def test_every_fig_scenario_is_bundled_loads_and_runs(runs):
    bundled = set(dfs.bundled_scenarios())
    assert set(rp.SCENARIOS) <= bundled
    assert {n for n in bundled if n.startswith("fig")} == set(rp.SCENARIOS)
    for name, res in runs.items():
        assert res.scenario.name == name
        assert res.steps == round(res.scenario.duration / res.scenario.dt), name
        assert np.isfinite(res.cost).all() and np.isfinite(res.positions).all(), name
        assert res.cost[-1] < res.cost[0], name  # every run makes progress


@pytest.mark.slow
def test_laws_are_the_figures_laws(runs):
    laws = {name: res.law for name, res in runs.items()}
    assert laws == {
        "fig2a": "gradient",
        "fig2b": "gradient",
        "fig2c": "potential",
        "fig2d": "switching",
        "fig4a": "switching",
        "fig4b": "switching",
        "fig4c": "switching",
        "fig5": "potential",
        "fig6": "switching",
    }


@pytest.mark.slow
def test_example_1_starts_at_eq_21(runs):
    eq21 = np.array([[9, 4], [-7.5, 9.5], [-0.5, -4], [7, 0], [-6, 0]], float)
    for name in ("fig4a", "fig4b", "fig4c", "fig5", "fig6"):
        np.testing.assert_allclose(runs[name].positions[0], eq21, atol=1e-12, err_msg=name)
    assert [len(ms.target_positions(runs[n])) for n in ("fig4a", "fig4b", "fig4c")] == [5, 3, 10]


# ------------------------------------------------------------------ Figure 2 and 3
@pytest.mark.slow
def test_fig2b_far_agent_does_not_move(runs, claims):
    res = runs["fig2b"]
    start = res.positions[0, FAR_AGENT]
    support = ms.agent_footprint(res, FAR_AGENT).support
    # the premise: its DF does not reach the disk
    assert np.linalg.norm(start) - REGION_RADIUS > support
    assert np.abs(res.positions[:, FAR_AGENT] - start).max() < 1e-9
    assert _claim(claims, "fig2b", "the bottom-left agent").holds


@pytest.mark.slow
def test_fig2d_far_agent_reaches_region_and_cost_is_lower(runs, claims):
    d, b = runs["fig2d"], runs["fig2b"]
    np.testing.assert_allclose(d.positions[0], b.positions[0])  # the same start
    assert np.linalg.norm(d.positions[-1, FAR_AGENT]) < REGION_RADIUS
    assert (d.mode[:, FAR_AGENT] == POTENTIAL).any()  # it got there on the potential field
    assert d.cost[-1] < 0.5 * b.cost[-1]
    assert _claim(claims, "fig2d", "under the switching law").holds
    assert _claim(claims, "fig2d", "the final cost").holds


@pytest.mark.slow
def test_fig2c_potential_field_gathers_agents_at_the_centre(runs, claims):
    final = runs["fig2c"].positions[-1]
    assert np.linalg.norm(final, axis=1).max() < 0.1
    assert _claim(claims, "fig2c", "under the potential-field law").holds


@pytest.mark.slow
def test_fig3_switching_reaches_the_optimum(runs, claims):
    J = {n: runs[n].cost[-1] for n in ("fig2a", "fig2b", "fig2c", "fig2d")}
    assert J["fig2d"] < J["fig2b"] and J["fig2d"] < J["fig2c"]
    assert J["fig2d"] == pytest.approx(J["fig2a"], rel=0.01)  # the gradient law's from a good start
    assert _claim(claims, "fig3", "the switching law").holds


# ------------------------------------------------------------------ Figure 4 (Example 1)
@pytest.mark.slow
@pytest.mark.parametrize("name", ["fig4a", "fig4b"])
def test_fig4ab_cost_vanishes_and_every_target_is_covered(runs, claims, name):
    res = runs[name]
    assert res.cost[-1] <= rp.ZERO_COST * res.cost[0]
    err = ms.target_errors(res)
    assert (err <= ms.COVER_TOL).all(), err
    assert _claim(claims, name, "the final cost is").holds
    assert _claim(claims, name, "every target is covered").holds


@pytest.mark.slow
def test_fig4a_plateau_while_one_agent_follows_the_potential_field(runs, claims):
    res = runs["fig4a"]
    start, end, level, agent = ms.plateau(res)
    one_target = np.pi / 2 * (1 - np.exp(-8.0))  # J of one uncovered Eq. 19 target
    assert end - start >= 10.0
    assert level == pytest.approx(one_target, rel=0.01)
    assert agent == 4  # the agent that ends in the bottom-left corner
    assert ms.target_positions(res)[ms.nearest_targets(res)[0][agent]][1] < -5
    assert _claim(claims, "fig4a", "a plateau").holds
    assert _claim(claims, "fig4a", "although initially").holds


@pytest.mark.slow
def test_fig4b_two_targets_get_two_agents_each(runs, claims):
    assert sorted(ms.per_target(runs["fig4b"], 1.5).tolist()) == [1, 2, 2]
    assert _claim(claims, "fig4b", "two targets").holds


@pytest.mark.slow
def test_fig4c_agents_on_distinct_targets_and_cost_stays_positive(runs, claims):
    res = runs["fig4c"]
    j, d = ms.nearest_targets(res)
    assert len(set(j.tolist())) == 5
    assert d.max() <= rp.ON_TARGET
    assert ms.covered(res).sum() == 5  # one covered target per agent, the other five not
    assert res.cost[-1] > 0.1 * res.cost[0]
    assert _claim(claims, "fig4c", "every agent ends").holds
    assert _claim(claims, "fig4c", "the final cost").holds


# ------------------------------------------------------------------ Figures 5-7 (Example 2)
@pytest.mark.slow
def test_example_2_switching_ends_lower_than_potential_field(runs, claims):
    j5, j6 = runs["fig5"].cost[-1], runs["fig6"].cost[-1]
    assert j6 < j5 - 0.01
    assert _claim(claims, "fig7", "the switching law ends").holds


@pytest.mark.slow
def test_example_2_described_behaviour(runs, claims):
    big = rp._largest_target(runs["fig6"])
    np.testing.assert_allclose(ms.target_positions(runs["fig6"])[big], [-5.0, -6.0])
    j, d = ms.nearest_targets(runs["fig6"])
    assert ((j == big) & (d <= 1.0)).sum() == 2  # two agents on the large target
    assert rp._ordinary_distances(runs["fig5"]).mean() > rp._ordinary_distances(runs["fig6"]).mean()
    assert _claim(claims, "fig6", "two agents").holds
    assert _claim(claims, "fig5", "the agents get close").holds


# ------------------------------------------------------------------ the checker itself
@pytest.mark.slow
def test_every_claim_and_behaviour_holds(claims):
    kinds = {c.kind for c in claims}
    assert kinds == {"claim", "behaviour"}
    assert sum(c.kind == "claim" for c in claims) == 10
    assert [c for c in claims if not c.holds] == []


@pytest.mark.slow
def test_check_claims_can_fail(runs):
    bad = dict(runs)
    bad["fig4a"] = dataclasses.replace(runs["fig4a"], cost=runs["fig4a"].cost + 1.0)
    bad["fig6"] = dataclasses.replace(runs["fig6"], cost=runs["fig5"].cost + 0.5)
    failed = {(c.figure, c.statement[:20]) for c in rp.check_claims(bad) if not c.holds}
    assert ("fig4a", "the final cost is ≈ ") in failed
    assert ("fig7", "the switching law en") in failed


def test_unknown_figure_is_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown figure 'fig8'"):
        rp.reproduce(["fig8"], tmp_path, quiet=True)
    assert rp.figure_names(["all"]) == list(rp.FIGURES)
    assert rp.scenarios_for(["fig7"]) == ["fig5", "fig6"]


@pytest.mark.slow
def test_reproduce_writes_runs_pictures_and_report(tmp_path):
    pytest.importorskip("matplotlib")
    report = rp.reproduce(["fig4c"], tmp_path, quiet=True)
    assert report == tmp_path / "REPRODUCTION.md"
    for f in ("summary.json", "trajectory.nc", "figure.png", "fig4c.png"):
        assert (tmp_path / "fig4c" / f).stat().st_size > 0, f
    text = report.read_text(encoding="utf-8")
    assert "## fig4c" in text and "## fig4a" not in text
    assert text.count("**PASS**") == 2 and "FAIL" not in text
    assert "(0, 8)" in text  # the chosen target coordinates are in the report
