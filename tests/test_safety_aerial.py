"""Vertical separation in the safety filter (``[safety] vertical_separation``): agents crossing
at one altitude keep min_separation horizontally, agents more than h apart vertically pass
over one another unfiltered, a closing vertical gap is kept exactly, the altitude bounds and
climb rate hold at every step, and bad input is one line, exit 2."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.distance import pdist

import dfswarm as dfs
from dfswarm.apps.cli import main
from dfswarm.sim.altitude import climb_bounds
from dfswarm.sim.safety import SafetyConfig
from dfswarm.sim.safety_vertical import filter_3d

D, H = 0.5, 0.4  # min_separation, vertical_separation
ZMIN, ZMAX, CLIMB = 0.5, 2.0, 0.3

MISSION = """
name = "crossing"
[domain]
bounds = [[-3.0, 3.0], [-3.0, 3.0]]
spacing = 0.1
[footprints.f]
shape = "disk"
radius = 0.5
[[regions]]
shape = "polygon"
vertices = [[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]]
[[agents]]
footprint = "f"
positions = [[-2.0, 0.0], [2.0, 0.0], [0.0, -2.0], [0.0, 2.0]]
{altitudes}
[agents.vehicle]
max_speed = 1.0
{limits}
[controller]
law = "gradient"
{safety}
[simulation]
dt = 0.05
duration = 5.0
"""
ALTITUDES = "altitudes = [{}]"
LIMITS = f"min_altitude = {ZMIN}\nmax_altitude = {ZMAX}\nmax_climb_rate = {CLIMB}"
SAFETY = f"[safety]\nmin_separation = {D}\nvertical_separation = {H}"
# every agent flies through the centre at full speed (outside commands)
CROSS = {0: (1.0, 0.0), 1: (-1.0, 0.0), 2: (0.0, 1.0), 3: (0.0, -1.0)}


def _write(tmp_path, z="1.0, 1.0, 1.0, 1.0", limits=LIMITS, safety=SAFETY):
    path = tmp_path / "m.toml"
    alt = ALTITUDES.format(z) if z is not None else ""
    path.write_text(MISSION.format(altitudes=alt, limits=limits, safety=safety))
    return path


def _cross(path, steps=100):
    sim = dfs.Simulator(dfs.load_scenario(path))
    s = sim.reset()
    P, Z, changed = [s.positions.copy()], [s.altitudes.copy()], []
    for _ in range(steps):
        s, info = sim.step(s, CROSS)
        want = np.array([CROSS[i] for i in range(4)])
        changed.append(not np.array_equal(info.command, want))
        P.append(s.positions.copy())
        Z.append(s.altitudes.copy())
    return np.array(P), np.array(Z), np.array(changed)


def _separated(P, Z):
    """Per step and pair: d apart horizontally or h apart vertically (round-off slack)."""
    hx = np.array([pdist(p) for p in P])
    vz = np.array([pdist(z[:, None]) for z in Z])
    return (hx >= D * (1 - 1e-9)) | (vz >= H * (1 - 1e-9)), hx


def test_crossing_at_one_altitude_keeps_the_separation(tmp_path):
    P, Z, changed = _cross(_write(tmp_path))
    ok, hx = _separated(P, Z)
    assert ok.all()
    assert changed.any()  # the filter did work: unfiltered, they would meet at the centre
    assert hx.min() <= D * 1.001  # and it lets them close in to d, not over-cautious
    assert (Z >= ZMIN).all() and (Z <= ZMAX).all()
    assert (np.abs(np.diff(Z, axis=0)) <= CLIMB * 0.05 * (1 + 1e-9)).all()


def test_agents_apart_vertically_cross_unfiltered(tmp_path):
    # every pair more than h apart in altitude: nothing to filter, the paths cross
    P, Z, changed = _cross(_write(tmp_path, z="0.5, 0.95, 1.4, 1.85"))
    assert not changed.any()
    np.testing.assert_array_equal(Z, np.broadcast_to(Z[0], Z.shape))
    ok, hx = _separated(P, Z)
    assert ok.all() and hx.min() < 1e-9  # through the centre, one above another
    # without vertical_separation the same start is filtered horizontally at any altitude
    path = _write(tmp_path, z="0.5, 0.95, 1.4, 1.85", safety=f"[safety]\nmin_separation = {D}")
    P2, _, changed2 = _cross(path)
    assert changed2.any() and _separated(P2, np.zeros_like(Z))[1].min() >= D * (1 - 1e-9)


@pytest.mark.parametrize("decay", [1.0, 0.5])
def test_a_closing_vertical_gap_is_kept_exactly(tmp_path, decay):
    # two agents on one spot, h + 0.3 apart vertically, driven together at 2 climb rates a
    # step: the vertical barrier h_z = |Δz| − h keeps h_z(next) ≥ (1 − γ) h_z, exactly
    path = _write(tmp_path, z="0.6, 1.3, 1.0, 1.0")
    sc = dfs.load_scenario(path)
    g = dataclasses.replace(sc.agents[0], positions=[[0.0, 0.0], [0.0, 0.0]], headings=None,
                            altitudes=np.array([0.6, 1.3]))  # fmt: skip
    sc = dataclasses.replace(
        sc, agents=[g], safety=SafetyConfig(min_separation=D, vertical_separation=H, decay=decay)
    )
    sim = dfs.Simulator(sc)
    s = sim.reset()
    hz = [abs(s.altitudes[1] - s.altitudes[0]) - H]
    for _ in range(40):
        u = np.zeros((2, 2))
        lo, hi = climb_bounds(sim.groups, sim.altitude_limits, s, [np.arange(2)], sim.dt)
        u2, w = filter_3d(sim.safety, sim.context, s, u, np.array([CLIMB, -CLIMB]), (lo, hi))
        np.testing.assert_array_equal(u2, u)  # nothing horizontal to change
        assert (w >= lo).all() and (w <= hi).all() and (np.abs(w) <= CLIMB).all()
        s = s.replace(altitudes=s.altitudes + sim.dt * w, step=s.step + 1)
        hz.append(abs(s.altitudes[1] - s.altitudes[0]) - H)
    hz = np.array(hz)
    assert hz.min() >= -1e-12  # never closer than h vertically
    assert (hz[1:] >= (1 - decay) * hz[:-1] - 1e-9).all()
    assert hz[-1] <= 1e-3  # and the gap closes to h, not over-cautious


def _stacked_cameras(safety):
    """The bundled aerial example's cameras in pairs, one 0.6 above the other and 0.6 beside
    it; the lower ones climb at up to 0.5, the upper at up to 0.1: the vertical gaps close."""
    sc = dfs.load_scenario("aerial")
    a = sc.agents[0]
    slow = dataclasses.replace(a.altitude_limits, max_climb_rate=0.1)
    low = dataclasses.replace(a, positions=[[-2, -0.3], [3, -0.3]], headings=None,
                              altitudes=np.array([2.5, 2.5]))  # fmt: skip
    high = dataclasses.replace(a, positions=[[-2, 0.3], [3, 0.3]], headings=None,
                               altitudes=np.array([3.1, 3.1]), altitude_limits=slow)  # fmt: skip
    sc = dataclasses.replace(sc, agents=[low, high], safety=safety, duration=15.0)
    res = dfs.simulate(sc)
    hx = np.array([pdist(p) for p in res.positions])
    vz = np.array([pdist(z[:, None]) for z in res.altitudes])
    return sc, res, (hx >= 1.5 * (1 - 1e-9)) | (vz >= 0.5 * (1 - 1e-9))


@pytest.mark.slow
def test_law_driven_cameras_keep_separation_and_vertical_limits():
    # unfiltered, the climbing cameras come within 0.5 below the slow ones while < 1.5 apart
    _, _, ok = _stacked_cameras(None)
    assert not ok.all()
    sc, res, ok = _stacked_cameras(SafetyConfig(min_separation=1.5, vertical_separation=0.5))
    assert ok.all()
    z = res.altitudes
    for k, g in enumerate(sc.agents):
        lim, zg = g.altitude_limits, z[:, 2 * k : 2 * k + 2]
        assert (zg >= lim.min_altitude).all() and (zg <= lim.max_altitude).all()
        assert (np.abs(np.diff(zg, axis=0)) <= lim.max_climb_rate * sc.dt * (1 + 1e-9)).all()


@pytest.mark.parametrize(
    ("z", "safety", "key", "problem"),
    [
        ("1.0, 1.0, 1.0, 1.0", f"[safety]\nmin_separation = {D}\nvertical_separation = -1.0",
         "safety.vertical_separation", "must be > 0"),
        ("1.0, 1.0, 1.0, 1.0", "[safety]\nvertical_separation = 0.4",
         "safety.vertical_separation", "needs safety.min_separation"),
        (None, SAFETY, "safety.vertical_separation", "no group gives altitudes"),
        ("1.0, 1.0, 1.0, 1.0", "[safety]\nmin_separation = 3.0\nvertical_separation = 0.4",
         "agents[0].positions[2]", "closer than safety.min_separation = 3 horizontally and "
         "safety.vertical_separation = 0.4 vertically to agents[0].positions[0]"),
    ],
)  # fmt: skip
def test_bad_vertical_separation_is_one_line_exit_2(tmp_path, z, safety, key, problem):
    path = _write(tmp_path, z=z, limits=LIMITS if z else "", safety=safety)
    with pytest.raises(dfs.ScenarioError) as info:
        dfs.load_scenario(path)
    assert str(info.value).startswith(f"{path}: {key}: "), str(info.value)
    assert problem in str(info.value), str(info.value)
    res = CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1, res.output


def test_vertically_apart_start_loads(tmp_path):
    # 3 apart is not enough horizontally, but 0.5 vertically is: a safe start
    path = _write(tmp_path, z="0.5, 1.0, 1.5, 2.0",
                  safety="[safety]\nmin_separation = 3.0\nvertical_separation = 0.4")  # fmt: skip
    assert dfs.load_scenario(path).safety.vertical_separation == 0.4
