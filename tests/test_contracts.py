"""The plug-in contracts (issue 19): registries with named codes, the Fields protocol, the
conformance checks of dfswarm.testing run on every built-in, a user's footprint and law
loaded from a mission file, and checks that catch a broken plug-in."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
import pytest
from click.testing import CliRunner

import dfswarm as dfs
from dfswarm.apps.cli import main
from dfswarm.core import footprints as fpmod
from dfswarm.core import kernels
from dfswarm.mission.load import bundled_path
from dfswarm.testing import (
    ConformanceError,
    check_footprint,
    check_knowledge,
    check_law,
    check_safety_filter,
    check_vehicle,
    isolated_registries,
)


def _camera(oriented: bool) -> dfs.RasterFootprint:
    u = np.linspace(-1.5, 1.5, 31)
    U, V = np.meshgrid(u, u[::-1])
    return dfs.RasterFootprint(np.exp(-((U - 0.8) ** 2 + V**2) / 0.25) * (U > -0.2), 0.1,
                               oriented)  # fmt: skip


# one or more instances of every built-in, by the name a mission file gives its class
BUILTIN_FOOTPRINTS = {
    "gaussian": [dfs.GaussianFootprint(1.0, 1.0, 2.0), dfs.GaussianFootprint(0.8, 1.2, None)],
    "disk": [dfs.DiskFootprint(1.0, 1.5, edge=0.3), dfs.DiskFootprint(2.0, 0.8)],
    "raster": [_camera(False), _camera(True)],
    "camera": [
        dfs.CameraFootprint(fov_deg=70.0),
        dfs.CameraFootprint(fov_deg=40.0, view="square", edge=0.1),
    ],
}
# every built-in shape flown at altitude (scale_with_altitude = true) conforms too
SCALED = [
    dfs.ScaledFootprint(fp, 1.3, dfs.Quality())
    for fp in (dfs.GaussianFootprint(1.0, 1.0, 2.0), dfs.DiskFootprint(1.0, 1.5, edge=0.3))
]
BUILTIN_VEHICLES = {
    "single_integrator": [dfs.SingleIntegrator(), dfs.SingleIntegrator(1.5)],
    "unicycle": [dfs.Unicycle(1.0, 1.0), dfs.Unicycle(2.0, 0.5, min_speed=0.2)],
    "double_integrator": [dfs.DoubleIntegrator(0.5), dfs.DoubleIntegrator(2.0, 1.2)],
}
KNOWLEDGE = {
    "global": dfs.Communication("global"),
    "neighbors": dfs.Communication("neighbors", range=2.0, loss=0.1, seed=2),
    "gossip": dfs.Communication("gossip", range=2.0, loss=0.2, delay=1, max_age=1.0, seed=3),
}


def test_every_registered_builtin_has_an_example_here():
    assert set(dfs.FOOTPRINTS) == set(BUILTIN_FOOTPRINTS)
    assert set(dfs.VEHICLES) == set(BUILTIN_VEHICLES)
    assert set(dfs.KNOWLEDGE) == set(KNOWLEDGE)
    assert list(dfs.LAWS) == ["gradient", "potential", "switching", "lloyd", "assignment",
                              "ergodic"]  # fmt: skip


@pytest.mark.parametrize(
    "fp", [fp for fps in BUILTIN_FOOTPRINTS.values() for fp in fps], ids=lambda fp: repr(fp)[:40]
)
def test_builtin_footprint_conforms(fp):
    done = check_footprint(fp)
    path = "NumPy window path" if isinstance(fp, dfs.CameraFootprint) else "compiled kernel"
    assert f"fast = reference ({path})" in done and "-dJ/dp (fast)" in done
    assert ("altitude derivative" in done) == isinstance(fp, dfs.CameraFootprint)


@pytest.mark.parametrize("fp", SCALED, ids=["gaussian", "disk"])
def test_builtin_shapes_flown_at_altitude_conform(fp):
    assert "altitude derivative" in check_footprint(fp)


@pytest.mark.parametrize("name", list(dfs.LAWS))
def test_builtin_law_conforms(name):
    done = check_law(dfs.make_law(name))
    assert {"global fields", "decentralised fields", "run"} <= set(done)
    if name in ("gradient", "potential", "switching"):
        assert "command_from" in done  # the expert policy's entry is the law itself


def test_a_law_that_needs_global_knowledge_conforms_by_refusing_decentralised_fields():
    done = check_law(dfs.LloydLaw(lloyd_density="error"))
    assert any(c.startswith("decentralised fields (refused") for c in done)


@pytest.mark.parametrize(
    "vehicle", [v for vs in BUILTIN_VEHICLES.values() for v in vs], ids=lambda v: repr(v)
)
def test_builtin_vehicle_conforms(vehicle):
    done = check_vehicle(vehicle)
    assert ("speed limit" in done) == (vehicle.max_speed is not None)


@pytest.mark.parametrize("name", list(KNOWLEDGE))
def test_builtin_knowledge_model_conforms(name):
    assert check_knowledge(KNOWLEDGE[name])[-1] == "run"


def test_builtin_safety_filter_conforms():
    cfg = dfs.SafetyConfig(0.3, (dfs.DiskZone((0.0, -2.0), 0.5),))
    assert check_safety_filter(dfs.SafetyFilter(cfg)) == ["filter", "probes", "run"]


def test_the_switching_check_mission_exercises_both_modes():
    from dfswarm.testing.checks import mission

    sim = dfs.Simulator(mission(law=dfs.SwitchingLaw()))
    ev = sim.evaluate(sim.reset())
    assert {int(dfs.Mode.GRADIENT), int(dfs.Mode.POTENTIAL)} <= set(ev.mode.tolist())


# ---------------------------------------------------------------- the probe: a new kind
@dataclass(frozen=True)
class Square(dfs.Footprint):
    """A hard square (an indicator): what the issue's probe used, with a made-up kind."""

    amplitude: float = 1.0
    half: float = 0.7
    kind: ClassVar[int] = 7

    @property
    def support(self) -> float:
        return math.sqrt(2.0) * self.half + 1e-9

    def evaluate(self, ox, oy, heading=0.0):
        ox, oy = np.asarray(ox, float), np.asarray(oy, float)
        v = np.where((np.abs(ox) < self.half) & (np.abs(oy) < self.half), self.amplitude, 0.0)
        z = np.zeros_like(v)
        return v, z, z, z


@pytest.mark.parametrize("kind", [7, fpmod.RASTER, fpmod.GAUSSIAN])
def test_a_footprint_without_a_kernel_splats_its_own_values_on_both_backends(kind):
    """A user's subclass never reaches a kernel written for another shape, whatever ``kind``
    it declares: the fast backend evaluates it itself (no NaN), equal to the reference."""
    sq = type("Sq", (Square,), {"kind": kind})(1.0, 0.7)
    assert fpmod.kernel_code(sq) == fpmod.NO_KERNEL
    grid = dfs.Grid(((-3.0, 3.0), (-3.0, 3.0)), 0.1)
    task = dfs.Task("t", [dfs.Target(sq, (0.0, 0.0)), dfs.Target(sq, (2.95, -1.0))])
    fields = [dfs.Engine(grid, [task], backend=b).desired(0, 0.0) for b in ("fast", "reference")]
    assert np.isfinite(fields[0]).all()
    np.testing.assert_array_equal(fields[0], fields[1])
    # a 1.4 × 1.4 square on 0.1 cells: 14 × 14 cells; the one at x = 2.95 keeps the 7 columns
    # of cells inside the domain (x ≤ 3)
    assert fields[0].sum() == 14 * 14 + 7 * 14


def test_a_subclass_that_changes_a_builtin_formula_loses_the_builtin_kernel():
    class Doubled(dfs.GaussianFootprint):
        def evaluate(self, ox, oy, heading=0.0):
            return tuple(2.0 * a for a in super().evaluate(ox, oy, heading))

    class Renamed(dfs.GaussianFootprint):
        """Changes nothing the kernel computes: keeps it."""

    assert fpmod.kernel_code(dfs.GaussianFootprint(1.0, 1.0, 2.0)) == fpmod.GAUSSIAN
    assert fpmod.kernel_code(Renamed(1.0, 1.0, 2.0)) == fpmod.GAUSSIAN
    assert fpmod.kernel_code(Doubled(1.0, 1.0, 2.0)) == fpmod.NO_KERNEL
    check_footprint(Doubled(1.0, 1.0, 2.0))  # the NumPy window path is right for it


def test_a_run_with_a_kernelless_footprint_is_the_reference_run():
    sc = dfs.Scenario(
        dfs.Grid(((-4.0, 4.0), (-4.0, 4.0)), 0.1),
        [dfs.AgentGroup([[-2.0, -2.0], [2.0, 1.0]], SoftSquare(half=0.6))],
        [dfs.Task("t", [dfs.Target(dfs.GaussianFootprint(1.0, 0.7, None), (-1.0, -1.5)),
                        dfs.Target(dfs.GaussianFootprint(1.0, 0.7, None), (1.5, 1.5))])],
        law=dfs.GradientLaw(2.0), duration=1.0,
    )  # fmt: skip
    fast, ref = (dfs.simulate(sc, backend=b) for b in ("fast", "reference"))
    assert np.isfinite(fast.positions).all() and fast.cost[-1] < 0.9 * fast.cost[0]
    np.testing.assert_allclose(fast.positions, ref.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.cost, ref.cost, rtol=1e-9)


def test_decentralised_knowledge_refuses_a_kernelless_footprint_in_one_line():
    sc = dfs.Scenario(dfs.Grid(((-3.0, 3.0), (-3.0, 3.0)), 0.1),
                      [dfs.AgentGroup([[0.0, 0.0]], Square())],
                      [dfs.Task("t", [dfs.Target(dfs.GaussianFootprint(1, 1, 2), (1.0, 1.0))])],
                      communication=dfs.Communication("gossip"))  # fmt: skip
    with pytest.raises(ValueError, match="Square has no compiled kernel") as info:
        dfs.Simulator(sc)
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------- compiled copies = NumPy
@pytest.mark.parametrize(
    "fp", [dfs.GaussianFootprint(1.3, 0.8, 1.5), dfs.DiskFootprint(1.0, 1.2, 0.2), _camera(True),
           _camera(False)], ids=["gaussian", "disk", "raster-oriented", "raster"]
)  # fmt: skip
def test_the_compiled_formulas_are_the_numpy_footprints(fp):
    """The kernels' one per-cell definition of each shape (kernels._cell, kernels._value)
    against the footprint's own NumPy evaluate: values and pose derivatives."""
    rng = np.random.default_rng(4)
    o = rng.uniform(-1.6, 1.6, (300, 2))
    th = 0.7
    code = fpmod.kernel_code(fp)
    prm = np.ascontiguousarray(fp.params(0.05), float)
    ras = np.ascontiguousarray(fp.raster_values(), float)
    c, s = kernels._turn(code, prm, th)
    want = fp.evaluate(o[:, 0], o[:, 1], th)
    got_v = [kernels._value(code, prm, ras, x, y, c, s) for x, y in o]
    np.testing.assert_allclose(got_v, want[0], rtol=1e-13, atol=1e-15)
    if code != fpmod.GAUSSIAN:  # the Gaussian's derivatives live in its separable kernels
        got = np.array([kernels._cell(code, prm, ras, x, y, c, s) for x, y in o])
        for k in range(4):
            np.testing.assert_allclose(got[:, k], want[k], rtol=1e-12, atol=1e-13)
    assert np.count_nonzero(want[0]) > 50


# ---------------------------------------------------------------- the Fields protocol
def test_both_views_implement_the_fields_protocol():
    from dfswarm.core.fields import Fields

    members = [m for m in vars(Fields) if not m.startswith("_")]
    sc = dfs.load_scenario("relay")
    sim = dfs.Simulator(sc, duration=0.1)
    ev = sim.evaluate(sim.reset())
    for view in (ev.fields, ev.informed):
        for m in members:
            assert hasattr(view, m), (type(view).__name__, m)
    assert ev.informed.error is None and ev.fields.error is not None


def test_lloyd_on_the_error_density_under_gossip_is_refused_before_any_work(tmp_path):
    """The probe: relay (gossip) with lloyd_density = "error" crashed with an AttributeError
    in the middle of a run; now the file is refused in one line, as is the Python call."""
    doc = tomllib.loads(bundled_path("relay").read_text())
    doc["controller"].update(law="lloyd", lloyd_density="error")
    with pytest.raises(
        dfs.ScenarioError,
        match=r"relay\.toml: communication\.knowledge: law "
        r"'lloyd': lloyd_density = 'error' reads the global error field E",
    ):
        dfs.scenario_from_dict(doc, "relay.toml")
    sc = dfs.load_scenario("relay")
    with pytest.raises(ValueError, match="lloyd_density = 'error'"):
        dfs.Simulator(sc, law=dfs.LloydLaw(lloyd_density="error"))
    sim = dfs.Simulator(sc, law="lloyd")  # the desired density needs no error field: it runs
    with pytest.raises(ValueError, match="do not have"):
        sim.set_law(dfs.LloydLaw(lloyd_density="error"))
    assert sim.laws[0] == dfs.LloydLaw()  # a refused edit leaves the laws as they were
    state = sim.reset()
    for _ in range(3):
        state, _ = sim.step(state)
    assert np.isfinite(state.positions).all()
    global_sc = replace(sc, communication=None)
    res = dfs.simulate(global_sc, law=dfs.LloydLaw(lloyd_density="error"), duration=0.5)
    moved = np.hypot(*(res.positions[-1] - res.positions[0]).T)
    assert moved.max() > 1.0  # with global knowledge the error density is real: agents go


# ---------------------------------------------------------------- a user's plug-ins
@dataclass(frozen=True)
class SoftSquare(dfs.Footprint):
    """A square camera view with edge ramps (so that the gradient law can move it)."""

    amplitude: float = dfs.param(1.0, gt=0)
    half: float = dfs.param(1.0, gt=0, required=True)
    edge: float = dfs.param(0.2, gt=0)

    def __post_init__(self) -> None:
        dfs.check_params(self)

    @property
    def support(self) -> float:
        return math.sqrt(2.0) * (self.half + self.edge / 2)

    def evaluate(self, ox, oy, heading=0.0):
        sx, dsx = self._ramp(np.asarray(ox, float))
        sy, dsy = self._ramp(np.asarray(oy, float))
        a = self.amplitude
        return a * sx * sy, -a * dsx * sy, -a * sx * dsy, np.zeros_like(sx)

    def _ramp(self, t):
        s = np.clip((self.half - np.abs(t)) / self.edge + 0.5, 0.0, 1.0)
        ramp = np.abs(np.abs(t) - self.half) < self.edge / 2
        return s, np.where(ramp, -np.sign(t) / self.edge, 0.0)


@dataclass(frozen=True)
class Steepest:
    speed: float = dfs.param(1.0, gt=0)
    flat: float = dfs.param(1e-6, ge=0)
    name: ClassVar[str] = "steepest-test"

    def __post_init__(self) -> None:
        dfs.check_params(self)

    def gains(self):
        return dfs.law_gains(self)

    def init(self, n):
        return dfs.LawState(np.full(n, int(dfs.Mode.GRADIENT), dtype=np.int8))

    def step(self, state, fields: dfs.Fields, agents):
        g = fields.local(agents).descent
        norm = np.hypot(g[:, 0], g[:, 1])
        unit = g / np.maximum(norm, 1e-300)[:, None]
        u = np.where((norm > self.flat)[:, None], self.speed * unit, 0.0)
        return u, np.zeros(len(agents)), self.init(len(agents))


MISSION = """\
[domain]
bounds = [[-5.0, 5.0], [-5.0, 5.0]]
spacing = 0.1

[footprints.camera]
shape = "soft-square"
{camera}

[footprints.target]
shape = "gaussian"
sigma = 0.7
radius = 1.4

[[agents]]
footprint = "camera"
positions = [[-2.5, -1.5], [2.6, 0.3], [0.2, 3.0]]

[[targets]]
footprint = "target"
positions = [[-1.5, -1.0], [2.0, 1.0], [0.5, 2.0]]

[controller]
law = "steepest-test"
{controller}

[simulation]
duration = 3.0
"""


@pytest.fixture
def plugins():
    with isolated_registries():
        dfs.register_footprint("soft-square", SoftSquare)
        dfs.register_law(Steepest)
        yield


def _mission(tmp_path, camera="half = 0.8", controller="speed = 0.5"):
    path = tmp_path / "m.toml"
    path.write_text(MISSION.format(camera=camera, controller=controller))
    return path


def test_a_users_footprint_and_law_load_from_a_file_and_conform(plugins, tmp_path):
    sc = dfs.load_scenario(_mission(tmp_path))
    assert sc.footprints["camera"] == SoftSquare(half=0.8)
    assert sc.law == Steepest(speed=0.5)
    assert check_footprint(SoftSquare(half=0.8))[-3] == "-dJ/dp (reference)"
    done = check_law(Steepest(speed=0.5), footprint=SoftSquare())
    assert "decentralised fields (on Gaussian DFs)" in done  # its DFs have no kernel
    res = dfs.simulate(sc)
    assert res.cost[-1] < 0.5 * res.cost[0]
    assert res.gains()[0]["gains"] == {"speed": 0.5, "flat": 1e-6}
    speed = np.hypot(*np.diff(res.positions, axis=0).T) / sc.dt
    assert speed.max() <= 0.5 * (1 + 1e-9)  # the law's own gain, from the file


@pytest.mark.parametrize(
    ("camera", "controller", "key", "problem"),
    [
        ("half = -1.0", "", "footprints.camera.half", "must be > 0 (got -1.0)"),
        ("", "", "footprints.camera.half", "missing required key (for a 'soft-square' "
         "footprint)"),
        ("half = 0.8\nsigma = 1.0", "", "footprints.camera.sigma",
         "unknown key for a 'soft-square' footprint (keys: amplitude, half, edge)"),
        ("half = 0.8", "speed = 0.0", "controller.speed", "must be > 0 (got 0.0)"),
        ("half = 0.8", 'speed = "fast"', "controller.speed", "expected a number (got 'fast')"),
        ("half = 0.8", "sped = 1.0", "controller.sped", "unknown key 'sped' (did you mean "
         "'speed'?)"),
    ],
)  # fmt: skip
def test_a_users_keys_are_checked_like_the_builtins(plugins, tmp_path, camera, controller, key,
                                                    problem):  # fmt: skip
    path = _mission(tmp_path, camera, controller)
    with pytest.raises(dfs.ScenarioError) as info:
        dfs.load_scenario(path)
    assert str(info.value) == f"{path}: {key}: {problem}"


def test_the_file_schema_is_the_registries(plugins, tmp_path):
    """The keys a file may use come from the registered classes: unregistered, the user's
    shape and gains are unknown again (and the built-ins' messages list only them)."""
    from dfswarm.mission.spec import ControllerSpec

    ControllerSpec.model_validate({"law": "steepest-test", "speed": 2.0, "alpha": 1.0})
    dfs.LAWS.unregister("steepest-test")
    with pytest.raises(dfs.ScenarioError, match=r"controller\.law: must be 'gradient', "):
        dfs.load_scenario(_mission(tmp_path, controller=""))
    with pytest.raises(dfs.ScenarioError, match=r"controller\.speed: unknown key 'speed'"):
        dfs.load_scenario(_rewrite(tmp_path, "speed = 0.5"))
    dfs.load_scenario(_rewrite(tmp_path, ""))  # the footprint is still known
    dfs.FOOTPRINTS.unregister("soft-square")
    with pytest.raises(dfs.ScenarioError, match="shape: must be 'gaussian', 'disk', 'raster' or "
                       r"'camera' \(got 'soft-square'\)"):  # fmt: skip
        dfs.load_scenario(_rewrite(tmp_path, ""))


def _rewrite(tmp_path, controller):
    """The mission with a built-in law (and ``controller``'s gains)."""
    path = _mission(tmp_path, controller=controller)
    path.write_text(path.read_text().replace('"steepest-test"', '"gradient"'))
    return path


def test_a_gain_declared_differently_by_two_laws_is_refused(plugins):
    @dataclass(frozen=True)
    class Other(Steepest):
        speed: float = dfs.param(1.0, ge=-1.0)  # the same flat key, other bounds
        name: ClassVar[str] = "other"

    with pytest.raises(ValueError, match="gain 'speed' is declared differently by law "
                       "'steepest-test'"):  # fmt: skip
        dfs.register_law(Other)
    with pytest.raises(ValueError, match="already registered"):
        dfs.register_footprint("gaussian", SoftSquare)


def test_gains_and_their_schema_have_one_definition():
    """Every [controller] key is a declared gain of a registered law, with its bounds: the
    constructor and the file refuse the same values."""
    from dfswarm.mission.spec import ControllerSpec
    from dfswarm.sim.laws import gain_params

    gains = gain_params()
    assert {"alpha", "beta", "gamma", "cruise_speed", "lloyd_density", "ergodic_speed"} <= set(
        gains
    )
    for name, p in gains.items():
        bound = p.bounds.gt if p.bounds.gt is not None else p.bounds.ge
        if bound is None:
            continue
        with pytest.raises(Exception, match=name):
            ControllerSpec.model_validate({name: bound - 1.0})
    with pytest.raises(ValueError, match="alpha must be > 0"):
        dfs.GradientLaw(alpha=0.0)
    law = dfs.make_law("switching", alpha=2.0, beta=3.0, gamma=0.1, lloyd_gain=5.0)
    assert (law.gradient.alpha, law.potential.beta, law.gamma) == (2.0, 3.0, 0.1)
    assert dfs.make_law("lloyd", **{"lloyd_density": "error"}).lloyd_density == "error"


# ---------------------------------------------------------------- the checks can fail
class _Broken(SoftSquare):
    pass


def _flipped(self, ox, oy, heading=0.0):
    v, dx, dy, dt = SoftSquare.evaluate(self, ox, oy)
    return v, -dx, dy, dt  # ∂D/∂p_x with the wrong sign


def _negative(self, ox, oy, heading=0.0):
    v, dx, dy, dt = SoftSquare.evaluate(self, ox, oy)
    return v - 0.01, dx, dy, dt


@pytest.mark.parametrize(
    ("change", "check"),
    [
        ({"support": property(lambda self: 0.5)}, "zero beyond support"),
        ({"evaluate": _flipped}, "pose derivatives"),
        ({"evaluate": _negative}, "evaluate"),
    ],
)
def test_check_footprint_catches_a_broken_footprint(change, check):
    broken = dataclass(frozen=True)(type("Broken", (_Broken,), dict(change)))(half=0.8)
    with pytest.raises(ConformanceError, match=f"Broken: {check}: "):
        check_footprint(broken)


def test_check_footprint_compares_the_fast_path_with_the_reference(monkeypatch):
    from dfswarm.core import window

    real = window.splat

    def off_by_1e7(fp, grid, mesh, pos, th, out):
        real(fp, grid, mesh, pos, th, out)
        out *= 1 + 1e-7
        return out

    monkeypatch.setattr(window, "splat", off_by_1e7)
    with pytest.raises(ConformanceError, match=r"fast = reference \(NumPy window path\): D on"):
        check_footprint(SoftSquare(half=0.8))


def test_check_law_catches_a_law_with_hidden_state_or_nan():
    @dataclass(frozen=True)
    class Drifting(Steepest):
        calls: ClassVar[list] = []  # hidden state, outside the law's declared gains

        def step(self, state, fields, agents):
            u, t, s = super().step(state, fields, agents)
            self.calls.append(1)
            return u * len(self.calls), t, s

    with pytest.raises(ConformanceError, match="global fields: another answer"):
        check_law(Drifting())

    @dataclass(frozen=True)
    class Nan(Steepest):
        def step(self, state, fields, agents):
            u, t, s = super().step(state, fields, agents)
            return u * np.nan, t, s

    with pytest.raises(ConformanceError, match="commands are not finite"):
        check_law(Nan())


def test_check_law_catches_a_law_that_reads_the_global_error_without_saying_so():
    """Agents acting on their own estimates have no error field E: a law that reads it
    without declaring requires_global() fails under decentralised fields."""

    @dataclass(frozen=True)
    class Peek(Steepest):
        def step(self, state, fields, agents):
            u, t, s = super().step(state, fields, agents)
            return u * float(fields.error[0].max()), t, s

    with pytest.raises(ConformanceError, match="decentralised fields: raised TypeError"):
        check_law(Peek())


@dataclass(frozen=True)
class _NoClip(dfs.SingleIntegrator):
    def move(self, grid, positions, headings, velocities, command, turn, dt):
        return positions + dt * command, headings, np.array(command)


@dataclass(frozen=True)
class _Speeding(dfs.SingleIntegrator):
    def move(self, grid, positions, headings, velocities, command, turn, dt):
        vel = 2.0 * np.asarray(command)  # ignores its max_speed
        return grid.clip(positions + dt * vel), headings, vel


def test_check_vehicle_catches_leaving_q_and_speeding():
    with pytest.raises(ConformanceError, match="stays in Q: agent 0 went from"):
        check_vehicle(_NoClip())
    with pytest.raises(ConformanceError, match="speed limit: a velocity of"):
        check_vehicle(_Speeding(1.0))


def test_check_safety_filter_catches_one_that_edits_its_input():
    def in_place(ctx, state, u):
        u *= 0.5
        return u

    with pytest.raises(ConformanceError, match="filter: must return a new array"):
        check_safety_filter(in_place)


def test_the_cli_validates_a_mission_whose_law_needs_what_gossip_lacks(tmp_path):
    path = tmp_path / "relay.toml"
    text = bundled_path("relay").read_text().replace('law = "switching"', 'law = "lloyd"\n'
                                                     'lloyd_density = "error"')  # fmt: skip
    assert 'lloyd_density = "error"' in text
    path.write_text(text)
    res = CliRunner().invoke(main, ["validate", str(path)])
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1, res.output
    assert "communication.knowledge: law 'lloyd'" in res.stderr


PLUGIN = '''\
"""A plug-in package's module: a footprint shape registered on import."""
import math
from dataclasses import dataclass

import numpy as np

import dfswarm as dfs


@dataclass(frozen=True)
class Tile(dfs.Footprint):
    half: float = dfs.param(1.0, gt=0, required=True)
    edge: float = dfs.param(0.2, gt=0)

    @property
    def support(self):
        return math.sqrt(2.0) * (self.half + self.edge / 2)

    def evaluate(self, ox, oy, heading=0.0):
        s = [np.clip((self.half - np.abs(np.asarray(t, float))) / self.edge + 0.5, 0, 1)
             for t in (ox, oy)]
        z = np.zeros_like(s[0])
        return s[0] * s[1], z, z, z


dfs.register_footprint("tile", Tile)
'''


def _site(tmp_path, source):
    """A directory that Python sees as an installed distribution with one dfswarm plug-in."""
    site = tmp_path / "site"
    site.mkdir(parents=True)
    (site / "tile_plugin.py").write_text(source)
    dist = site / "tile_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: tile-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[dfswarm.plugins]\ntile = tile_plugin\n")
    return site


@pytest.mark.slow
def test_an_installed_plugin_is_found_by_the_command_line(tmp_path):
    """A package that declares a `dfswarm.plugins` entry point (read by importlib.metadata
    from its dist-info) registers its shape before the CLI reads a mission file."""
    import os
    import subprocess
    import sys

    mission = tmp_path / "tile.toml"
    mission.write_text(MISSION.format(camera="half = 0.8", controller="")
                       .replace('"soft-square"', '"tile"').replace('"steepest-test"',
                                                                   '"gradient"'))  # fmt: skip

    def validate(site):
        env = {**os.environ, "PYTHONPATH": str(site)} if site else dict(os.environ)
        cmd = [sys.executable, "-m", "dfswarm", "validate", str(mission)]
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)

    ok = validate(_site(tmp_path, PLUGIN))
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.strip() == f"{mission}: ok (3 agents, 1 task, grid 100 x 100)"
    plain = validate(None)
    assert plain.returncode == 2 and len(plain.stderr.strip().splitlines()) == 1
    assert (
        "footprints.camera.shape: must be 'gaussian', 'disk', 'raster' or 'camera' (got 'tile')"
        in (plain.stderr)
    )
    broken = validate(_site(tmp_path / "b", "raise RuntimeError('no licence')\n"))
    assert broken.returncode == 2 and len(broken.stderr.strip().splitlines()) == 1
    assert "plug-in 'tile' (tile_plugin, entry point group 'dfswarm.plugins') failed to load: " \
           "RuntimeError: no licence" in broken.stderr  # fmt: skip


@pytest.mark.slow
def test_the_cli_law_option_takes_a_registered_law(plugins, tmp_path):
    res = CliRunner().invoke(main, ["run", "fig4a", "--out", str(tmp_path / "o"), "--law",
                                    "steepest-test", "--duration", "0.2"])  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = __import__("json").loads((tmp_path / "o" / "summary.json").read_text())
    assert doc["law"] == "steepest-test"
    dfs.LAWS.unregister("steepest-test")
    res = CliRunner().invoke(main, ["run", "fig4a", "--out", str(tmp_path / "p"), "--law",
                                    "steepest-test"])  # fmt: skip
    assert res.exit_code == 2 and "'steepest-test' is not a registered law" in res.stderr


def test_the_live_page_refuses_a_law_the_agents_knowledge_cannot_serve():
    from dfswarm.apps.live.session import LiveError, LiveMission

    m = LiveMission(dfs.load_scenario("relay"), max_agents=100)
    m.set_law({"law": "lloyd", "lloyd_density": "desired"})
    with pytest.raises(LiveError, match="law: law 'lloyd': lloyd_density = 'error' reads"):
        m.set_law({"lloyd_density": "error"})
    assert m.sim.laws[0] == dfs.LloydLaw()  # the refused edit changed nothing
