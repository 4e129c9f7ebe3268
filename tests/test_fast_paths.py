"""The fast paths give the reference's answers.

The fast backend (compiled kernels over each agent's support, the potential field by direct
sum or FFT) against the reference backend (every agent over every cell, plain NumPy): cost,
velocity commands, heading rates and switching modes, for every law, every kind of DF, two
tasks, agents on the domain's edge and agents on top of each other. The FFT evaluation of
Eq. 15 against the direct sum over the cells: within 1 % for every agent (issue 3), for the
single-level far field and the two-level one (far part on a grid coarsened c times).
"""

from __future__ import annotations

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.core import pf_kernels as kernels
from dfswarm.core.engine import Engine, Slot
from dfswarm.core.potential_fft import PotentialFFT
from dfswarm.sim.laws import GRADIENT, POTENTIAL

BOX = ((-5.0, 5.0), (-4.0, 4.0))


def _camera(oriented: bool) -> dfs.RasterFootprint:
    u = np.linspace(-1.2, 1.2, 25)
    U, V = np.meshgrid(u, u[::-1])
    return dfs.RasterFootprint(
        np.exp(-((U - 0.5) ** 2 + V**2) / 0.3) * (U > -0.3), cell=0.1, oriented=oriented
    )


FOOTPRINTS = {
    "gaussian": dfs.GaussianFootprint(1.0, 1.0, 2.0),
    "gaussian-untruncated": dfs.GaussianFootprint(0.8, 0.7, None),
    "disk": dfs.DiskFootprint(1.0, 1.2),
    "raster": _camera(False),
    "raster-oriented": _camera(True),
}
LAWS = {
    "gradient": dfs.GradientLaw(alpha=0.9, alpha_heading=0.5),
    "potential": dfs.PotentialLaw(),
    "switching": dfs.SwitchingLaw(gamma=0.4, neighborhood=1.5),
}


def _config(seed: int, n: int = 9):
    """Random agents, with some on the edges and corners of Q and two on top of each other."""
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = BOX
    pos = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])
    pos[0] = (x0, rng.uniform(y0, y1))  # on the left edge
    pos[1] = (x1, y1)  # in a corner
    pos[2] = (rng.uniform(x0, x1), y0 + 0.01)  # just inside the bottom edge
    pos[3] = pos[4] + 1e-3  # overlapping agents
    heads = rng.uniform(-np.pi, np.pi, n)
    targets = np.column_stack([rng.uniform(x0, x1, 4), rng.uniform(y0, y1, 4)])
    targets[0] = (x0 + 0.3, y1 - 0.2)  # a target by the edge
    return pos, heads, targets


def _engine(backend: str, fp, targets, spacing=0.1, pf_method="auto", two_tasks=False):
    target_fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    tasks = [dfs.Task("a", [dfs.Target(target_fp, tuple(t)) for t in targets[:3]])]
    if two_tasks:
        tasks.append(
            dfs.Task(
                "b",
                [dfs.Target(dfs.DiskFootprint(0.7, 1.0), tuple(targets[3]))],
                [dfs.DiskRegion((1.0, -1.0), 1.3, 0.5)],
                weight=0.6,
                sigma=lambda X, Y: 1.0 + 0.1 * X,
            )
        )
    return Engine(dfs.Grid(BOX, spacing), tasks, backend=backend, pf_method=pf_method)


def _slots(n: int, fp, two_tasks: bool) -> list[Slot]:
    slots = [Slot(a, 0, fp, 1.0) for a in range(n) if not (two_tasks and a % 3 == 2)]
    if two_tasks:  # two agents of three serve task b too, with its weight
        other = dfs.GaussianFootprint(0.9, 0.8, 1.6)
        slots += [Slot(a, 1, other, 0.6) for a in range(n) if a % 3 != 0]
    return slots


def _answers(engine: Engine, slots, pos, heads, law):
    engine.bind(slots)
    fs = engine.evaluate(pos, heads, 0.0)
    agents = np.arange(len(pos))
    u, turn, state = law.step(law.init(len(pos)), fs, agents)
    return fs.cost, fs.task_cost, u, turn, state.mode


def _compare(fp, law, seed, two_tasks=False, pf_method="direct", u_tol=1e-9):
    pos, heads, targets = _config(seed)
    slots = _slots(len(pos), fp, two_tasks)
    fast = _answers(_engine("fast", fp, targets, pf_method=pf_method, two_tasks=two_tasks),
                    slots, pos, heads, law)  # fmt: skip
    ref = _answers(_engine("reference", fp, targets, two_tasks=two_tasks), slots, pos, heads, law)
    cost, task_cost, u, turn, mode = fast
    rcost, rtask, ru, rturn, rmode = ref
    assert cost == pytest.approx(rcost, rel=1e-10, abs=1e-12)
    np.testing.assert_allclose(task_cost, rtask, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(mode, rmode)
    scale = max(np.max(np.abs(ru)), 1e-12)
    np.testing.assert_allclose(u, ru, rtol=0, atol=u_tol * scale)
    np.testing.assert_allclose(turn, rturn, rtol=0, atol=u_tol * max(np.max(np.abs(rturn)), 1.0))
    return mode


# ------------------------------------------------------------------ fast == reference
@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("fp", FOOTPRINTS)
def test_fast_and_reference_agree_on_cost_controls_and_modes(fp, law):
    _compare(FOOTPRINTS[fp], LAWS[law], seed=11)


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_fast_and_reference_agree_with_two_tasks(law, seed):
    _compare(FOOTPRINTS["gaussian"], LAWS[law], seed=seed, two_tasks=True)


def test_random_configurations_exercise_both_switching_modes():
    """Over the random configurations above both modes occur, so the agreement covers both."""
    modes = np.concatenate(
        [_compare(FOOTPRINTS["gaussian"], LAWS["switching"], s, two_tasks=True) for s in (1, 2, 3)]
    )
    assert (modes == GRADIENT).any() and (modes == POTENTIAL).any()


@pytest.mark.parametrize("law", LAWS)
def test_fast_with_fft_potential_is_within_one_percent_of_reference(law):
    _compare(FOOTPRINTS["gaussian"], LAWS[law], seed=5, pf_method="fft", u_tol=1e-2)


def test_cells_exactly_on_the_cut_radius_are_treated_as_the_reference_does():
    """Agents on cell centres, cut radius and neighbourhood of exactly 10 cells (binary
    fractions, so d = R exactly on a ring of cells): those cells are outside the DF (d < R)
    and inside C_i^R (d ≤ R) in both paths."""
    g = dfs.Grid(((-2.0, 2.0), (-2.0, 2.0)), 0.125)
    fp = dfs.GaussianFootprint(1.0, 0.6, 1.25)
    pos = np.array([[0.0625, 0.0625], [-0.4375, 0.5625], [1.9375, -1.9375]])
    X, Y = g.mesh()
    assert np.sum((X - 0.0625) ** 2 + (Y - 0.0625) ** 2 == 1.25**2) >= 4  # the ring exists
    tasks = [dfs.Task("t", [dfs.Target(fp, (0.0625, -0.3125))])]
    slots = [Slot(a, 0, fp) for a in range(3)]
    out = []
    for backend in ("fast", "reference"):
        eng = Engine(g, tasks, backend=backend, pf_method="direct")
        eng.bind(slots)
        fs = eng.evaluate(pos, np.zeros(3))
        out.append((fs.current[0], fs.local(np.arange(3), 1.25)))
    np.testing.assert_allclose(out[0][0], out[1][0], rtol=0, atol=1e-15)
    for a, b in zip(out[0][1], out[1][1], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


def test_agents_outside_the_grid_touch_nothing_and_match_reference():
    """Kernels clip windows to the grid: an agent far outside contributes nothing."""
    g = dfs.Grid(BOX, 0.2)
    fp = FOOTPRINTS["gaussian"]
    pos = np.array([[20.0, 0.0], [-5.5, 3.9], [0.0, 0.0]])
    out = []
    for backend in ("fast", "reference"):
        eng = Engine(g, [dfs.Task("t", [dfs.Target(fp, (1.0, 1.0))])], backend=backend)
        out.append(eng.splat(fp, pos))
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-14)
    eng = Engine(g, [])
    assert np.all(eng.splat(fp, pos[:1]) == 0.0)


# ------------------------------------------------------------------ the FFT potential field
def _density(g: dfs.Grid, rng, n_targets=5, n_agents=4):
    """ρ = max(0, D* − D) ΔA of a target-assignment mission: truncated Gaussians (sharp
    edges), one target hugging the edge of Q."""
    fp = dfs.GaussianFootprint(1.0, 1.0, 2.0)
    eng = Engine(g, [])
    (x0, x1), (y0, y1) = g.bounds
    tg = np.column_stack([rng.uniform(x0, x1, n_targets), rng.uniform(y0, y1, n_targets)])
    tg[0] = (x0 + 0.4, rng.uniform(y0, y1))
    ag = np.column_stack([rng.uniform(x0, x1, n_agents), rng.uniform(y0, y1, n_agents)])
    return np.maximum(eng.splat(fp, tg) - eng.splat(fp, ag), 0.0) * g.cell_area


def _points(g: dfs.Grid, rng, n=40):
    """Random points, points on every edge, and the four corners."""
    (x0, x1), (y0, y1) = g.bounds
    p = [np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)])]
    s = rng.uniform(0, 1, 4)
    p.append([[x0, y0 + s[0] * (y1 - y0)], [x1, y0 + s[1] * (y1 - y0)]])
    p.append([[x0 + s[2] * (x1 - x0), y0], [x0 + s[3] * (x1 - x0), y1]])
    p.append([[x0, y0], [x0, y1], [x1, y0], [x1, y1]])
    return np.concatenate(p)


def _direct(g: dfs.Grid, rho, pos, gpf=1.0, gd=1e-6):
    X, Y = g.mesh()
    idx = np.flatnonzero(rho > 0)
    out = np.zeros((len(pos), 2))
    kernels.pf_direct(pos, X.ravel()[idx], Y.ravel()[idx], rho.ravel()[idx], gpf, gd, out)
    return out


@pytest.mark.parametrize("coarsen", [1, 2], ids=["one-level", "two-level"])
@pytest.mark.parametrize(
    ("spacing", "seeds"), [(0.2, (1, 2, 3, 4)), (0.05, (5, 6))], ids=["coarse", "fine"]
)
def test_fft_potential_matches_the_direct_sum_within_one_percent(spacing, seeds, coarsen):
    """|u_FFT − u_direct| ≤ 1 % |u_direct| for every point, edges and corners included."""
    g = dfs.Grid(((-10.0, 10.0), (-10.0, 10.0)), spacing)
    P = PotentialFFT(g, 1.0, 1e-6, coarsen=coarsen)
    worst = 0.0
    for seed in seeds:
        rng = np.random.default_rng(seed)
        rho = _density(g, rng)
        pos = _points(g, rng)
        d = _direct(g, rho, pos)
        err = np.linalg.norm(P(rho, pos) - d, axis=1) / np.linalg.norm(d, axis=1)
        worst = max(worst, float(err.max()))
    assert worst < 1e-2
    assert worst > 1e-8  # a different evaluation, not the direct sum again


@pytest.mark.parametrize("coarsen", [1, 2])
def test_fft_potential_with_other_gains_and_a_rectangular_grid(coarsen):
    g = dfs.Grid(((0.0, 12.0), (-3.0, 5.0)), 0.1)
    rng = np.random.default_rng(9)
    rho = _density(g, rng, 3, 2)
    pos = _points(g, rng, 20)
    for gpf, gd in ((0.5, 1e-6), (2.0, 1e-3)):
        d = _direct(g, rho, pos, gpf, gd)
        u = PotentialFFT(g, gpf, gd, coarsen=coarsen)(rho, pos)
        err = np.linalg.norm(u - d, axis=1) / np.linalg.norm(d, axis=1)
        assert err.max() < 1e-2


@pytest.mark.parametrize("coarsen", [2, 3])
@pytest.mark.parametrize("seed", [1, 3])
def test_two_level_potential_on_a_grid_not_divisible_by_the_coarsening(coarsen, seed):
    """121 × 41 cells (neither a multiple of 2 nor of 3): the last blocks are partial, the
    points on the upper edges and corners lie beyond the last full block; still within 1 %."""
    g = dfs.Grid(((0.0, 24.2), (-3.0, 5.2)), 0.2)
    assert g.shape == (121, 41)
    rng = np.random.default_rng(seed)
    rho = _density(g, rng, 6, 4)
    pos = _points(g, rng, 40)
    d = _direct(g, rho, pos)
    P = PotentialFFT(g, 1.0, 1e-6, coarsen=coarsen)
    err = np.linalg.norm(P(rho, pos) - d, axis=1) / np.linalg.norm(d, axis=1)
    assert err.max() < 1e-2
    assert err.max() > 1e-8


def test_spreading_onto_coarse_nodes_keeps_the_moments_up_to_order_three():
    """Σ_nodes m f(node) = Σ_cells ρ f(cell) for a cubic f: the spread masses are the
    adjoint of cubic interpolation, which reproduces cubics."""
    g = dfs.Grid(((0.0, 9.3), (0.0, 6.1)), 0.1)  # 93 × 61 cells
    rho = np.random.default_rng(2).random(g.shape)
    X, Y = g.mesh()

    def f(x, y):
        return 1.0 + 0.3 * x - 0.2 * y + 0.05 * x * y**2 - 0.01 * x**3 + 0.02 * y**3

    for c in (2, 3):
        P = PotentialFFT(g, 1.0, 1e-6, coarsen=c)
        m = np.zeros(P.nodes)
        kernels.anterpolate_cubic(rho, c, P._f0x, P._f0y, m)
        nx_, ny_ = P.nodes
        NX = P.node_origin[0] + np.arange(nx_)[:, None] * P.spacing[0]
        NY = P.node_origin[1] + np.arange(ny_)[None, :] * P.spacing[1]
        want = np.sum(rho * f(X, Y))
        assert np.sum(m * f(NX, NY)) == pytest.approx(want, rel=1e-12)
        assert np.sum(m) == pytest.approx(np.sum(rho), rel=1e-12)


def test_bad_coarsening_is_refused():
    g = dfs.Grid(BOX, 0.5)
    for bad in (0, 1.5, -2):
        with pytest.raises(ValueError, match="coarsen"):
            PotentialFFT(g, 1.0, 1e-6, coarsen=bad)


def test_fft_node_field_is_the_cell_field_with_extrapolated_borders():
    g = dfs.Grid(((-3.0, 3.0), (-2.0, 2.0)), 0.1)
    rho = _density(g, np.random.default_rng(4), 2, 1)
    P = PotentialFFT(g, 1.0, 1e-6)
    F = P.node_field(rho)
    fx, fy = P.cell_fields(rho)
    assert F.shape == (g.nx + 2, g.ny + 2, 2)
    np.testing.assert_allclose(F[1:-1, 1:-1, 0], fx, rtol=0, atol=1e-6 * np.abs(fx).max())
    np.testing.assert_allclose(F[1:-1, 1:-1, 1], fy, rtol=0, atol=1e-6 * np.abs(fy).max())
    np.testing.assert_allclose(F[0, 1:-1], 2 * F[1, 1:-1] - F[2, 1:-1], atol=1e-9)


@pytest.mark.parametrize("seed", [1, 2])
def test_pf_methods_direct_fft_and_auto_give_the_same_answers(seed):
    pos, heads, targets = _config(seed)
    fp = FOOTPRINTS["gaussian"]
    slots = _slots(len(pos), fp, two_tasks=True)
    law = dfs.PotentialLaw()
    u, used = {}, {}
    for method in ("direct", "fft", "auto"):
        eng = _engine("fast", fp, targets, pf_method=method, two_tasks=True)
        u[method] = _answers(eng, slots, pos, heads, law)[2]
        used[method] = eng.last_pf_method
    assert used["direct"] == "direct" and used["fft"] == "fft"
    chosen = used["auto"]
    assert chosen in ("direct", "fft")
    scale = np.max(np.abs(u["direct"]))
    np.testing.assert_allclose(u["fft"], u["direct"], rtol=0, atol=1e-2 * scale)
    np.testing.assert_allclose(u["auto"], u[chosen], rtol=1e-12, atol=1e-14 * scale)


def test_auto_picks_the_direct_sum_for_few_agents_and_the_fft_for_many():
    g = dfs.Grid(((-10.0, 10.0), (-10.0, 10.0)), 0.05)
    rng = np.random.default_rng(3)
    rho = _density(g, rng, 8, 0)
    eng = Engine(g, [])
    few = rng.uniform(-10, 10, (3, 2))
    many = rng.uniform(-10, 10, (2000, 2))
    eng.potential(rho, few, 1.0, 1e-6)
    assert eng.last_pf_method == "direct"
    eng.potential(rho, many, 1.0, 1e-6)
    assert eng.last_pf_method == "fft"


def test_unknown_backend_and_pf_method_are_refused():
    g = dfs.Grid(BOX, 0.5)
    with pytest.raises(ValueError, match="backend"):
        Engine(g, [], backend="gpu")
    with pytest.raises(ValueError, match="pf_method"):
        Engine(g, [], pf_method="multipole")
