"""Saving results (summary.json, trajectory.nc, figure.png): content, round trip, atomicity;
and the figures drawn from a result."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

import dfswarm as dfs
from dfswarm.core.tasks import DiskRegion, Target, Task
from dfswarm.output import io

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

LOST_AGENT = 1
ADDED_AGENT = 3  # joins at t = 0.3
RTOL = 1e-12


def _scenario(multi: bool = False) -> dfs.Scenario:
    """A coarse 24 x 24 mission: 3 agents, one still and one moving target, a loss at 0.5 s
    and an agent that joins at 0.3 s (with ``multi``: a second task served by one group)."""
    fp = dfs.GaussianFootprint(1.0, 0.8)
    survey = Task(
        "survey",
        targets=[
            Target(dfs.GaussianFootprint(2.0, 1.0), (0.5, 0.5)),
            Target(fp, (-1.0, 1.5), velocity=(0.5, 0.0)),
        ],
    )
    tasks = [survey]
    fps = {"survey": fp} if multi else fp
    groups = [dfs.AgentGroup([[-2.5, -2.5], [2.5, -2.5], [0.0, 2.5]], fps)]
    if multi:
        tasks.append(Task("area", regions=[DiskRegion((-1.5, -1.5), 1.0)], weight=0.5))
        groups.append(dfs.AgentGroup([[2.0, 2.0]], {"area": dfs.DiskFootprint(1.0, 0.5)}))
    added = dfs.AgentGroup([[2.5, 2.5]], fps)
    events = [dfs.Event(0.5, lose=[LOST_AGENT]), dfs.Event(0.3, add=added)]
    return dfs.Scenario(
        dfs.Grid(((-3.0, 3.0), (-3.0, 3.0)), 0.25),
        groups,
        tasks,
        dt=0.1,
        duration=1.0,
        events=events,
        name="io-test",
        source="io-test.toml",
    )


@pytest.fixture(scope="module")
def result() -> dfs.Result:
    return dfs.simulate(_scenario())


@pytest.fixture(scope="module")
def multi_result() -> dfs.Result:
    return dfs.simulate(_scenario(multi=True))


# ------------------------------------------------------------------ summary
def test_summary_states_the_run(result):
    s = io.summary(result)
    json.dumps(s, allow_nan=False)  # JSON-safe: no NaN, no NumPy types
    assert s["scenario"] == "io-test" and s["source"] == "io-test.toml"
    assert s["law"] == "switching"
    assert s["n_agents"] == 4 and s["n_tasks"] == 1
    assert s["steps"] == 10 and s["time"] == pytest.approx(1.0)
    assert s["dt"] == pytest.approx(0.1) and s["duration"] == pytest.approx(1.0)
    assert s["initial_cost"] == pytest.approx(result.cost[0], rel=RTOL)
    assert s["final_cost"] == pytest.approx(result.cost[-1], rel=RTOL)
    assert s["final_cost"] < s["initial_cost"]
    assert s["tasks"]["survey"]["final_cost"] == pytest.approx(result.task_cost[-1, 0], rel=RTOL)
    assert s["tasks"]["survey"]["weight"] == pytest.approx(1.0)
    assert s["agent_status"] == ["active", "lost", "active", "active"]
    assert len(s["modes_final"]) == 4 and s["modes_final"][LOST_AGENT] == "inactive"
    assert set(s["modes_final"]) <= {"gradient", "potential", "inactive"}
    # targets at t = 0, in task order
    np.testing.assert_allclose(s["targets"], [[0.5, 0.5], [-1.0, 1.5]])
    assert s["grid"] == {"bounds": [[-3.0, 3.0], [-3.0, 3.0]], "spacing": 0.25, "shape": [24, 24]}
    assert s["dfswarm_version"] == dfs.__version__
    assert s["wall_time_s"] > 0


def test_summary_positions_lost_and_pending_agents(result):
    s = io.summary(result)
    # an agent not yet present at t = 0 has no initial position
    assert s["initial_positions"][ADDED_AGENT] is None
    np.testing.assert_allclose(s["initial_positions"][:3], [[-2.5, -2.5], [2.5, -2.5], [0, 2.5]])
    # the lost agent keeps the position where it was lost, and did move before that
    lost_at = int(np.argmax(result.status[:, LOST_AGENT] == 2))
    assert result.time[lost_at] == pytest.approx(0.5)
    where = result.positions[lost_at, LOST_AGENT]
    np.testing.assert_allclose(s["final_positions"][LOST_AGENT], where, rtol=RTOL)
    np.testing.assert_allclose(result.positions[-1, LOST_AGENT], where, rtol=RTOL)
    assert np.hypot(*(where - [2.5, -2.5])) > 0.05
    # every agent has a finite final position
    assert np.isfinite(np.array(s["final_positions"], float)).all()


# ------------------------------------------------------------------ save / load
@pytest.mark.slow
def test_save_round_trip(result, tmp_path):
    out = io.save_result(result, tmp_path / "run", figure=True)
    assert out == tmp_path / "run"
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "summary.json", "trajectory.nc"]
    assert (out / "figure.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    saved = json.loads((out / "summary.json").read_text())
    assert saved["final_cost"] == pytest.approx(result.cost[-1], rel=RTOL)
    assert saved["agent_status"] == result.final_status

    ds = io.load_trajectory(out / "trajectory.nc")
    np.testing.assert_allclose(ds.positions.values, result.positions, rtol=RTOL, equal_nan=True)
    np.testing.assert_allclose(ds.time.values, result.time, rtol=RTOL)
    np.testing.assert_allclose(ds.cost.values, result.cost, rtol=RTOL)
    np.testing.assert_allclose(ds.task_cost.values, result.task_cost, rtol=RTOL)
    np.testing.assert_allclose(ds.headings.values, result.headings, rtol=RTOL)
    np.testing.assert_array_equal(ds["mode"].values, result.mode)
    np.testing.assert_array_equal(ds.status.values, result.status)
    np.testing.assert_array_equal(ds.membership.values.astype(bool), result.membership)
    np.testing.assert_allclose(
        ds.target_positions.values, result.target_positions, rtol=RTOL, equal_nan=True
    )
    np.testing.assert_allclose(ds.final_error.values[0], result.final_error[0], rtol=RTOL)
    np.testing.assert_allclose(ds.final_desired.values[0], result.final_desired[0], rtol=RTOL)
    np.testing.assert_allclose(ds.x.values, result.scenario.grid.xs, rtol=RTOL)
    np.testing.assert_allclose(ds.y.values, result.scenario.grid.ys, rtol=RTOL)
    assert ds.sizes == {"time": 11, "agent": 4, "xy": 2, "task": 1, "target": 2, "x": 24, "y": 24}
    # a moving target: its recorded path follows the constant velocity
    np.testing.assert_allclose(ds.target_positions.values[-1, 1], [-0.5, 1.5], atol=1e-12)
    # NetCDF3-safe types
    assert ds["mode"].dtype == np.int8 and ds.status.dtype == np.int8
    for name in ds.variables:
        assert ds[name].dtype != np.int64, name


def test_trajectory_attributes(result, tmp_path):
    (tmp_path / "figure.png").write_bytes(b"a figure of an earlier run")
    io.save_result(result, tmp_path, figure=False)
    assert not (tmp_path / "figure.png").exists()  # no stale figure next to new data
    with xr.open_dataset(tmp_path / "trajectory.nc") as ds:
        for name in ds.variables:
            assert ds[name].attrs.get("units"), f"{name} has no units"
            assert ds[name].attrs.get("long_name"), f"{name} has no long_name"
        a = ds.attrs
        assert a["scenario"] == "io-test" and a["law"] == "switching"
        assert a["dt"] == pytest.approx(0.1) and a["duration"] == pytest.approx(1.0)
        assert a["spacing"] == pytest.approx(0.25)
        np.testing.assert_allclose(a["bounds"], [-3, 3, -3, 3])
        assert a["dfswarm_version"] == dfs.__version__
        assert json.loads(a["task_names"]) == ["survey"]
        gains = result.scenario.law.gains()
        assert a["gain_alpha"] == pytest.approx(gains["alpha"])
        assert a["gain_gamma"] == pytest.approx(gains["gamma"])
        assert "1: potential" in a["mode_codes"] and "2: lost" in a["status_codes"]
        assert ds["mode"].attrs["flag_meanings"] == "inactive gradient potential external baseline"
        assert ds.status.attrs["flag_meanings"] == "pending active lost"


def test_multi_task_round_trip(multi_result, tmp_path):
    res = multi_result
    io.save_result(res, tmp_path, figure=False)
    ds = io.load_trajectory(tmp_path)  # a run directory works too
    assert ds.sizes["task"] == 2
    np.testing.assert_allclose(ds.task_cost.values, res.task_cost, rtol=RTOL)
    np.testing.assert_array_equal(ds.membership.values.astype(bool), res.membership)
    # the "area" group serves only its task
    assert not ds.membership.values[:, 3, 0].any() and ds.membership.values[:, 3, 1].all()
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["tasks"]["area"]["weight"] == pytest.approx(0.5)
    w = [0.0 + t["weight"] for t in s["tasks"].values()]
    final = [t["final_cost"] for t in s["tasks"].values()]
    assert s["final_cost"] == pytest.approx(float(np.dot(w, final)), rel=1e-9)


# ------------------------------------------------------------------ atomicity
def _leftovers(directory):
    return sorted(p.name for p in directory.iterdir()) if directory.exists() else None


def test_failure_writing_netcdf_leaves_nothing(result, tmp_path, monkeypatch):
    def broken(self, path, *args, **kwargs):
        with open(path, "wb") as f:
            f.write(b"CDF\x01 partial")
        raise OSError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", broken)
    target = tmp_path / "a" / "b"
    with pytest.raises(OSError, match="disk full"):
        io.save_result(result, target)
    assert not (tmp_path / "a").exists()  # the directories it made are gone again


def test_interrupt_during_figure_leaves_no_result(result, tmp_path, monkeypatch):
    from dfswarm.output import plot

    def interrupted(fig, path, dpi=100):
        path.write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    # an existing complete result is there; the failed overwrite leaves it as it was
    io.save_result(result, tmp_path, figure=False)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    monkeypatch.setattr(plot, "render_png", interrupted)
    with pytest.raises(KeyboardInterrupt):
        io.save_result(result, tmp_path)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert sorted(before) == ["summary.json", "trajectory.nc"]
    mine = f".{tmp_path.name}."
    assert [p.name for p in tmp_path.parent.iterdir() if p.name.startswith(mine)] == []


def test_failure_in_summary_leaves_no_summary(result, tmp_path, monkeypatch):
    def broken(res):
        raise RuntimeError("boom")

    monkeypatch.setattr(io, "summary", broken)
    with pytest.raises(RuntimeError, match="boom"):
        io.save_result(result, tmp_path / "run", figure=False)
    assert not (tmp_path / "run").exists()


def test_write_atomic_keeps_old_file_on_failure(tmp_path):
    path = tmp_path / "x.txt"
    path.write_text("old")

    def broken(p):
        p.write_text("new but incomplete")
        raise ValueError("stop")

    with pytest.raises(ValueError, match="stop"):
        io.write_atomic(path, broken)
    assert path.read_text() == "old"
    assert _leftovers(tmp_path) == ["x.txt"]


# ------------------------------------------------------------------ figures
def _axes(**kw):
    from matplotlib.figure import Figure

    return Figure().add_subplot(**kw)


def test_plot_trajectories_marks_lost_agent_and_targets(result):
    from dfswarm.output.plot import plot_trajectories

    art = plot_trajectories(result, ax=_axes())
    assert len(art["tracks"]) == 4 and len(art["ends"]) == 4
    ends = [e.get_marker() for e in art["ends"]]
    assert ends[LOST_AGENT] == "X" and ends.count("s") == 3
    # the end marker sits at the last position of each agent
    last = result.final_positions()
    for a, e in enumerate(art["ends"]):
        np.testing.assert_allclose(np.ravel(e.get_xydata()), last[a], rtol=RTOL)
    # the added agent's track starts where it joined
    np.testing.assert_allclose(np.ravel(art["starts"][ADDED_AGENT].get_xydata()), [2.5, 2.5])
    assert len(art["targets"]) == 2 and len(art["target_paths"]) == 1  # one moving target
    assert art["target_paths"][0].get_linestyle() == "--"
    radii = sorted(c.get_radius() for c in art["reach"])
    assert radii == pytest.approx([0.8, 1.0])  # σ of each untruncated Gaussian target
    # the default background is the final coverage D = D* − E, drawn from 0
    bg = art["background"]
    coverage = result.final_desired[0] - result.final_error[0]
    np.testing.assert_allclose(np.asarray(bg.get_array()).T, coverage, rtol=RTOL)
    assert bg.get_clim()[0] == 0.0 and tuple(bg.get_extent()) == (-3.0, 3.0, -3.0, 3.0)
    assert art["headings"] == []  # no oriented DF: no heading arrows


def test_plot_cost_and_modes(multi_result):
    from dfswarm.output.plot import plot_cost, plot_membership, plot_modes

    ax = _axes()
    lines = plot_cost(multi_result, ax=ax, log=True)
    assert ax.get_yscale() == "log"
    np.testing.assert_allclose(lines[0].get_ydata(), multi_result.cost)
    assert len([ln for ln in lines if ln.get_label().startswith("J_")]) == 2
    im = plot_modes(multi_result, ax=_axes())
    codes = np.asarray(im.get_array()).T  # agents x time back to time x agents
    assert (codes[multi_result.status == 2] == 3).all()
    im = plot_membership(multi_result, ax=_axes())
    assert im.get_array().shape == (5, len(multi_result.time))
    ax = _axes()
    plot_cost(multi_result, ax=ax, per_task=False)
    assert ax.get_yscale() == "linear" and len(ax.get_lines()) == 1 + 2  # J and two events


def test_plot_error_surface_image_and_3d(result):
    from dfswarm.output.plot import plot_error_surface

    im = plot_error_surface(result, ax=_axes())
    np.testing.assert_allclose(np.asarray(im.get_array()).T, result.final_error[0])
    ax3 = _axes(projection="3d")
    surf = plot_error_surface(result, ax=ax3)
    # a surface of E over the 24 x 24 grid: 23 x 23 faces coloured by their mean E, on a
    # colour scale symmetric about 0
    E = result.final_error[0]
    faces = np.asarray(surf.get_array())
    assert faces.shape == (23 * 23,) and E.min() <= faces.min() < faces.max() <= E.max()
    assert surf.get_clim() == pytest.approx((-np.abs(E).max(), np.abs(E).max()))
    assert ax3.get_zlabel() == "E"
    with pytest.raises(ValueError, match="task index"):
        plot_error_surface(result, ax=_axes(), task=3)


@pytest.mark.slow
def test_plot_result_figure_and_save(multi_result, tmp_path):
    import matplotlib.pyplot as plt

    from dfswarm.output.plot import plot_result, save_figure

    fig = plot_result(multi_result)
    try:
        titles = [a.get_title(loc="left") or a.get_title() for a in fig.axes]
        assert "control mode" in titles and "tasks served" in titles
        path = save_figure(fig, tmp_path / "f.png")
        assert path.read_bytes()[:4] == b"\x89PNG"
        assert _leftovers(tmp_path) == ["f.png"]
    finally:
        plt.close(fig)
    art = multi_result.plot(ax=_axes(), task=1)
    assert len(art["tracks"]) == 5


def test_oriented_agent_gets_a_heading_arrow():
    from dfswarm.output.plot import plot_trajectories

    cam = dfs.RasterFootprint(np.ones((3, 5)), cell=0.25, oriented=True)
    task = Task("t", targets=[Target(dfs.GaussianFootprint(1.0, 0.8), (1.0, 1.0))])
    sc = dfs.Scenario(
        dfs.Grid(((-3.0, 3.0), (-3.0, 3.0)), 0.25),
        [
            dfs.AgentGroup([[-1.0, -1.0]], cam),
            dfs.AgentGroup([[2.0, -2.0]], dfs.GaussianFootprint(1.0, 0.8)),
        ],
        [task],
        dt=0.1,
        duration=0.3,
    )
    art = plot_trajectories(dfs.simulate(sc), ax=_axes())
    assert len(art["headings"]) == 1


@pytest.mark.parametrize("name", dfs.bundled_scenarios())
def test_every_bundled_scenario_saves_and_reads_back(name, tmp_path):
    """A few steps of each bundled scenario: the three files, readable, agreeing with the run."""
    sc = dfs.load_scenario(name)
    res = dfs.simulate(sc, duration=4 * sc.dt)
    out = res.save(tmp_path / name, figure=False)
    ds = dfs.load_trajectory(out)
    np.testing.assert_allclose(ds["cost"].values, res.cost, rtol=1e-12)
    assert ds["positions"].shape == res.positions.shape
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 4 and summary["scenario"] == sc.name
    assert len(summary["targets"]) == res.target_task.size
