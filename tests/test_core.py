"""Mathematical facts of the core: integrals, derivatives, the three laws, the time loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.sim.laws import GRADIENT, POTENTIAL

BOX = ((-5.0, 5.0), (-5.0, 5.0))


def one_task(footprint, targets=(), regions=(), **kw):
    return dfs.Task("task", [dfs.Target(footprint, t) for t in targets], regions, **kw)


def scenario(positions, footprint, targets=(), regions=(), law=None, spacing=0.1, **kw):
    return dfs.Scenario(
        dfs.Grid(BOX, spacing),
        [dfs.AgentGroup(positions, footprint)],
        [one_task(footprint, targets, regions)],
        law=law or dfs.SwitchingLaw(),
        **kw,
    )


# ---------------------------------------------------------------- grid
def test_grid_cells_cover_the_box_exactly():
    g = dfs.Grid(((0.0, 3.0), (-1.0, 1.0)), 0.07)
    assert g.shape == (43, 29)
    assert g.nx * g.dx == pytest.approx(3.0, rel=1e-12)
    assert g.integrate(np.ones(g.shape)) == pytest.approx(6.0, rel=1e-12)
    assert g.xs[0] == pytest.approx(g.dx / 2) and g.xs[-1] == pytest.approx(3.0 - g.dx / 2)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan])
def test_grid_refuses_bad_spacing(bad):
    with pytest.raises(ValueError, match="spacing"):
        dfs.Grid(BOX, bad)


def test_clip_projects_onto_the_closed_box():
    g = dfs.Grid(BOX, 0.5)
    p = g.clip(np.array([[7.0, 1.0], [-9.0, -9.0], [1.0, 2.0]]))
    np.testing.assert_allclose(p, [[5.0, 1.0], [-5.0, -5.0], [1.0, 2.0]])


# ---------------------------------------------------------------- footprints
@pytest.mark.parametrize(("sigma", "radius"), [(1.0, 2.0), (0.7, 1.0), (1.5, None)])
def test_truncated_gaussian_integral_is_analytic(sigma, radius):
    """∫ a e^(−d²/σ²) over d < R = π σ² a (1 − e^(−R²/σ²)) (sum × cell area, fine grid)."""
    fp = dfs.GaussianFootprint(1.3, sigma, radius)
    g = dfs.Grid(((-10.0, 10.0), (-10.0, 10.0)), 0.01)
    tail = 0.0 if radius is None else math.exp(-((radius / sigma) ** 2))
    exact = math.pi * sigma**2 * 1.3 * (1 - tail)
    eng = dfs.Engine(g, [])
    numeric = g.integrate(eng.splat(fp, [[0.013, -0.021]]))
    assert numeric == pytest.approx(exact, rel=2e-3)
    assert fp.integral() == pytest.approx(exact, rel=1e-12)


def test_disk_integral_is_its_area():
    fp = dfs.DiskFootprint(2.0, 1.5).resolve(0.01)
    g = dfs.Grid(((-3.0, 3.0), (-3.0, 3.0)), 0.01)
    numeric = g.integrate(dfs.Engine(g, []).splat(fp, [[0.1, 0.2]]))
    assert numeric == pytest.approx(2.0 * math.pi * 1.5**2, rel=1e-3)


def _raster_camera(oriented=True):
    """A forward-looking wedge: bright ahead of the agent (to the right in the picture)."""
    m = 31
    u = np.linspace(-1.5, 1.5, m)
    U, V = np.meshgrid(u, u[::-1])  # picture layout: rows top (+y) to bottom
    wedge = np.exp(-((U - 0.8) ** 2 + V**2) / 0.25) * (U > -0.2)
    return dfs.RasterFootprint(wedge, cell=0.1, oriented=oriented)


FOOTPRINTS = {
    "gaussian": dfs.GaussianFootprint(1.0, 1.0, 2.0),
    "gaussian-untruncated": dfs.GaussianFootprint(0.8, 1.2, None),
    "disk": dfs.DiskFootprint(1.0, 1.5, edge=0.3),
    "raster-oriented": _raster_camera(True),
}


@pytest.mark.parametrize("name", FOOTPRINTS)
def test_footprint_pose_derivatives_match_finite_differences(name):
    fp = FOOTPRINTS[name]
    rng = np.random.default_rng(1)
    o = rng.uniform(-1.4, 1.4, (200, 2))
    th = 0.4
    h = 1e-6
    _, dx, dy, dth = fp.evaluate(o[:, 0], o[:, 1], th)
    # moving the agent by +h moves the offset q − p by −h
    fdx = fp.evaluate(o[:, 0] - h, o[:, 1], th)[0] - fp.evaluate(o[:, 0] + h, o[:, 1], th)[0]
    fdy = fp.evaluate(o[:, 0], o[:, 1] - h, th)[0] - fp.evaluate(o[:, 0], o[:, 1] + h, th)[0]
    fdt = fp.evaluate(o[:, 0], o[:, 1], th + h)[0] - fp.evaluate(o[:, 0], o[:, 1], th - h)[0]
    # skip points within h of a kink (truncation edge, ramp ends, pixel edges)
    smooth = (np.abs(fdx / (2 * h) - dx) < 1e-3) | (np.abs(fdx) < 1e-12)
    assert smooth.mean() > 0.9
    np.testing.assert_allclose(dx[smooth], fdx[smooth] / (2 * h), atol=1e-5)
    smooth = (np.abs(fdy / (2 * h) - dy) < 1e-3) | (np.abs(fdy) < 1e-12)
    assert smooth.mean() > 0.9
    np.testing.assert_allclose(dy[smooth], fdy[smooth] / (2 * h), atol=1e-5)
    ok = np.abs(fdt / (2 * h) - dth) < 1e-3
    assert ok.mean() > 0.9


def test_untruncated_support_is_exact_to_double_precision():
    fp = dfs.GaussianFootprint(1.0, 1.0, None)
    r = fp.support
    assert fp.evaluate(np.array([r]), np.array([0.0]))[0][0] < 1e-16


# ---------------------------------------------------------------- the gradient law (Eq. 8)
def _fd_gradient(sc, pos, h=1e-5):
    g = np.zeros_like(pos)
    for i in range(len(pos)):
        for c in range(2):
            p1, p2 = pos.copy(), pos.copy()
            p1[i, c] += h
            p2[i, c] -= h
            g[i, c] = (sc.cost(p1) - sc.cost(p2)) / (2 * h)
    return g


@pytest.mark.parametrize("name", ["gaussian-untruncated", "disk", "raster-oriented"])
def test_gradient_law_is_minus_alpha_grad_J(name):
    """u = −α ∂J/∂p by central finite differences of the discretised cost."""
    fp = FOOTPRINTS[name]
    target_fp = dfs.GaussianFootprint(1.0, 1.0, None)
    alpha = 0.7
    sc = dfs.Scenario(
        dfs.Grid(BOX, 0.1),
        [dfs.AgentGroup([[0.3, -0.2], [-1.1, 0.9], [1.6, 1.2]], fp)],
        [one_task(target_fp, [(0.0, 0.0), (-1.0, 1.5)])],
        law=dfs.GradientLaw(alpha),
    )
    pos = sc.initial_positions
    u = sc.control(pos)
    fd = _fd_gradient(sc, pos, h=1e-4 if name == "raster-oriented" else 1e-5)
    np.testing.assert_allclose(u, -alpha * fd, rtol=2e-3, atol=2e-4 * np.abs(fd).max())
    assert np.abs(u).max() > 0.05  # not trivially zero


def test_gradient_law_descends_with_a_non_default_penalty_and_weighting():
    fp = dfs.GaussianFootprint(1.0, 1.0, None)
    g = dfs.Grid(BOX, 0.1)
    X, _ = g.mesh()
    task = dfs.Task(
        "task",
        [dfs.Target(fp, (0.5, 0.5))],
        penalty=dfs.HingePenalty(3.0),
        sigma=1.0 + 0.1 * X**2,
        weight=2.0,
    )
    sc = dfs.Scenario(g, [dfs.AgentGroup([[-0.4, 0.1]], fp)], [task], law=dfs.GradientLaw(1.0))
    pos = sc.initial_positions
    np.testing.assert_allclose(sc.control(pos), -_fd_gradient(sc, pos), rtol=2e-3)


def test_gradient_law_cannot_see_beyond_a_truncated_footprint():
    fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    sc = scenario([[-4.0, -4.0]], fp, targets=[(2.0, 2.0)], law=dfs.GradientLaw())
    np.testing.assert_allclose(sc.control(sc.initial_positions), 0.0, atol=1e-15)


# ---------------------------------------------------------------- the potential-field law (Eq. 15)
def test_potential_field_points_at_a_lone_target_with_the_direct_sum_magnitude():
    fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    law = dfs.PotentialLaw(beta=1.5, gamma_pf=0.8, gamma_d=1e-3)
    sc = scenario([[-3.0, -1.0]], fp, targets=[(2.0, 1.5)], law=law)
    u = sc.control(sc.initial_positions)[0]
    # independent direct sum over every cell: E = D* there (the agent is far away)
    g = sc.grid
    X, Y = g.mesh()
    rho = np.maximum(fp.on_grid(g, (2.0, 1.5)) - fp.on_grid(g, (-3.0, -1.0)), 0) * g.cell_area
    ox, oy = X + 3.0, Y + 1.0
    d = np.hypot(ox, oy)
    k = 0.8 * rho / (d * (1e-3 + 0.64 * d**2))
    expected = 1.5 * np.array([np.sum(k * ox), np.sum(k * oy)])
    np.testing.assert_allclose(u, expected, rtol=1e-10)
    direction = np.array([5.0, 2.5]) / np.hypot(5.0, 2.5)
    assert np.dot(u, direction) / np.linalg.norm(u) > 0.999


def test_potential_field_of_the_paper_is_beta_one():
    fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    sc1 = scenario([[-3.0, 0.0]], fp, targets=[(3.0, 0.0)], law=dfs.PotentialLaw(beta=1.0))
    sc4 = scenario([[-3.0, 0.0]], fp, targets=[(3.0, 0.0)], law=dfs.PotentialLaw(beta=4.0))
    u1 = sc1.control(sc1.initial_positions)
    np.testing.assert_allclose(sc4.control(sc4.initial_positions), 4.0 * u1, rtol=1e-12)


# ---------------------------------------------------------------- the switching law (Eq. 16)
def test_switching_picks_each_law_at_the_two_extremes():
    """Far from any error: C ≤ γ∫D → potential field; on an uncovered target: gradient."""
    fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    sc = scenario([[-2.5, -2.5], [2.2, 2.0]], fp, targets=[(2.0, 2.0)])
    loc = sc.local(sc.initial_positions, radius=2.0)
    law = dfs.SwitchingLaw()
    modes = law.modes(loc)
    assert modes.tolist() == [POTENTIAL, GRADIENT]
    # the far agent's C is its own DF minus nothing: E + D_i = D_i − D_i = 0 ≤ γ ∫ D_i
    assert loc.contribution[0] == pytest.approx(0.0, abs=1e-12)
    assert loc.capacity[0] == pytest.approx(fp.integral(), rel=2e-2)
    u = sc.control(sc.initial_positions)
    pf = sc.control(sc.initial_positions, law="potential")[0]
    # the far agent follows the potential field, raised to the cruise speed (1 unit/s) ...
    assert np.linalg.norm(pf) < 1.0
    np.testing.assert_allclose(u[0], pf / np.linalg.norm(pf))
    np.testing.assert_allclose(u[1], sc.control(sc.initial_positions, law="gradient")[1])
    # ... and with cruise_speed = 0 exactly as the paper's law
    u0 = sc.control(sc.initial_positions, law=dfs.SwitchingLaw(cruise_speed=0.0))
    np.testing.assert_allclose(u0[0], pf)


def test_switching_sends_an_agent_away_from_an_already_covered_target():
    """Near a target another agent covers, C ≈ 0 → the potential field (Section 4.3)."""
    fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    sc = scenario([[2.0, 2.0], [2.3, 2.0]], fp, targets=[(2.0, 2.0)])
    loc = sc.local(sc.initial_positions, radius=2.0)
    assert dfs.SwitchingLaw().modes(loc)[1] == POTENTIAL


# ---------------------------------------------------------------- the time loop (Eq. 1)
def test_agents_stay_in_the_closed_domain_and_respect_the_speed_limit():
    fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    sc = dfs.Scenario(
        dfs.Grid(BOX, 0.2),
        [dfs.AgentGroup([[4.9, 4.9], [-4.0, 0.0]], fp, max_speed=0.5)],
        [one_task(fp, [(5.0, 5.0), (-5.0, 0.0)])],
        law=dfs.PotentialLaw(beta=50.0),
        dt=0.1,
        duration=3.0,
    )
    res = dfs.simulate(sc)
    p = res.positions
    assert (p[..., 0] >= -5.0).all() and (p[..., 0] <= 5.0).all()
    assert (p[..., 1] >= -5.0).all() and (p[..., 1] <= 5.0).all()
    speed = np.linalg.norm(np.diff(p, axis=0), axis=-1) / 0.1
    assert speed.max() <= 0.5 + 1e-9
    assert speed.max() > 0.45  # the limit is actually reached (beta is large)


@pytest.mark.slow
def test_switching_converges_on_the_papers_scale_with_defaults_only():
    """A mission of the paper's size with nothing but law = switching converges within 60 s."""
    fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    g = dfs.Grid(((-10.0, 10.0), (-10.0, 10.0)), 0.1)
    sc = dfs.Scenario(
        g,
        [dfs.AgentGroup([[-9.0, -9.0], [9.0, -9.0], [0.0, 9.0]], fp)],
        [one_task(fp, [(6.0, 6.0), (-6.0, 5.0), (0.0, -6.0)])],
        duration=60.0,
    )
    res = dfs.simulate(sc)
    assert res.cost[0] > 4.0
    assert res.cost[-1] < 1e-3 * res.cost[0]


def test_stop_tolerance_ends_the_run_early_and_simulation_is_deterministic():
    fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    sc = scenario([[1.0, 1.0]], fp, targets=[(1.5, 1.0)], stop_tolerance=1e-4, duration=30.0)
    a, b = dfs.simulate(sc), dfs.simulate(sc)
    assert a.stopped_early and a.cost[-1] <= 1e-4 and a.time[-1] < 30.0
    np.testing.assert_array_equal(a.positions, b.positions)


def test_cost_decreases_monotonically_under_the_gradient_law():
    fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    sc = scenario(
        [[0.5, 0.2], [-1.0, -1.2]], fp, targets=[(0.0, 0.0), (-1.5, -1.5)],
        law=dfs.GradientLaw(1.0), duration=5.0,
    )  # fmt: skip
    res = dfs.simulate(sc)
    assert (np.diff(res.cost) <= 1e-12).all()
    assert res.cost[-1] < 1e-3 * res.cost[0]
