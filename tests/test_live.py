"""The live interface (``dfswarm serve``): the live mission's edits and undo, the saved TOML
(validates, replays the same state), the binary frames, and the server's safety: token,
Host/Origin, one-line 400s, limits, and clients that flood or vanish without stopping the
others. Servers bind 127.0.0.1 on a free port and stop at the end of each test."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tomllib

import numpy as np
import pytest

pytest.importorskip("starlette", reason="needs the live extra: pip install 'dfswarm[live]'")
httpx = pytest.importorskip("httpx")
wsc = pytest.importorskip("websockets.sync.client")
from websockets.exceptions import ConnectionClosed, InvalidStatus  # noqa: E402

from dfswarm.apps.live.export import mission_files  # noqa: E402
from dfswarm.apps.live.frames import decode, downsample, encode  # noqa: E402
from dfswarm.apps.live.server import LiveServer, host_warning  # noqa: E402
from dfswarm.apps.live.session import MAX_POINTS, LiveError, LiveMission  # noqa: E402
from dfswarm.mission.load import ScenarioError, load_scenario, scenario_from_dict  # noqa: E402
from dfswarm.sim.simulator import Simulator  # noqa: E402


@pytest.fixture
def mission():
    return LiveMission(load_scenario("example"), max_agents=20)


@pytest.fixture
def server(mission, tmp_path):
    with LiveServer(mission, save_dir=tmp_path / "saved") as srv:
        yield srv


def _ws(srv, **kw):
    return wsc.connect(srv.url("/ws").replace("http://", "ws://"), open_timeout=5, **kw)


def _frame_with_version(ws, version: int, limit: float = 5.0) -> dict:
    end = time.monotonic() + limit
    while time.monotonic() < end:
        f = decode(ws.recv(timeout=limit))
        if f["version"] >= version:
            return f
    raise AssertionError(f"no frame with version {version}")


# --------------------------------------------------------------------------- the mission
def test_paint_raises_dstar_where_drawn_erase_and_undo_restore(mission):
    before = mission.probe(-7.0, 0.0)["dstar"][0]
    far = mission.probe(7.0, 7.0)["dstar"][0]
    mission.edit_regions({"op": "paint", "points": [[-7, 0], [-7, 0.5]], "radius": 1.0,
                          "level": 0.4})  # fmt: skip
    assert mission.probe(-7.0, 0.0)["dstar"][0] == pytest.approx(before + 0.8, abs=1e-12)
    assert mission.probe(7.0, 7.0)["dstar"][0] == far  # only where drawn
    out = mission.edit_regions({"op": "erase", "points": [[-7, 0.2]], "radius": 1.0})
    assert out["changed"] == 2
    assert mission.probe(-7.0, 0.0)["dstar"][0] == pytest.approx(before, abs=1e-12)
    mission.undo()  # the erase
    assert mission.probe(-7.0, 0.0)["dstar"][0] == pytest.approx(before + 0.8, abs=1e-12)
    mission.undo()  # the paint
    assert mission.probe(-7.0, 0.0)["dstar"][0] == pytest.approx(before, abs=1e-12)
    with pytest.raises(LiveError, match="nothing to undo"):
        mission.undo()


def test_agents_added_lost_and_undone(mission):
    n = mission.state.n_agents
    out = mission.edit_agents({"op": "add", "positions": [[1.0, 1.0], [2.0, 2.0]]})
    assert out["agents"] == [n, n + 1] and mission.describe()["agents"]["active"] == n + 2
    mission.advance(3)
    assert np.isfinite(mission.state.positions).all()
    mission.edit_agents({"op": "lose", "agents": [0, n]})
    assert mission.describe()["agents"]["active"] == n
    mission.undo()
    assert mission.describe()["agents"]["active"] == n + 2
    mission.undo()
    assert mission.state.n_agents == n and len(mission.sim.groups) == 2
    mission.advance(2)  # the simulator still steps with the groups it had
    with pytest.raises(LiveError, match=r"agents: positions: the swarm would have 21 agents"):
        mission.edit_agents({"op": "add", "positions": [[0, 0]] * 16})


def test_law_gains_and_targets(mission):
    mission.set_law({"law": "gradient", "alpha": 3.0})
    assert [lw.name for lw in mission.sim.laws] == ["gradient", "gradient"]
    assert mission.sim.laws[1].gains()["alpha"] == 3.0
    mission.undo()
    assert [lw.name for lw in mission.sim.laws] == ["switching", "switching"]
    mission.edit_targets({"op": "move", "index": 1, "position": [-9.0, -9.0]})
    assert mission.describe()["tasks"][0]["targets"][1]["position"] == [-9.0, -9.0]
    # the probed cell's centre is 0.05 off the target in x and y: exp(-(2 * 0.05**2) / 1**2)
    peak = mission.probe(-9.0, -9.0)["dstar"][0]
    assert peak == pytest.approx(np.exp(-2 * 0.05**2), abs=1e-9)


@pytest.mark.parametrize(
    ("call", "payload", "message"),
    [
        ("edit_regions", {"op": "paint", "points": [[0, 0]], "radius": 9.0},
         "regions: radius: must be <= 5 (a quarter of the domain) (got 9)"),
        ("edit_regions", {"op": "paint", "points": [[0, 0]] * (MAX_POINTS + 1), "radius": 1.0},
         f"regions: points: takes at most {MAX_POINTS} items (got {MAX_POINTS + 1})"),
        ("edit_regions", {"op": "paint", "points": [[0, "x"]], "radius": 1},
         "regions: points[0][1]: expected a number (got 'x')"),
        ("edit_regions", {"op": "paint", "points": [[0, 0]], "radius": 1, "level": 1e9},
         "regions: level: must be <= 100 (got 1000000000.0)"),
        ("edit_agents", {"op": "add", "positions": [[50, 0]]},
         "agents: positions[0]: (50, 0) is outside the domain"),
        ("edit_agents", {"op": "fly"}, "agents: op: must be 'add' or 'lose' (got 'fly')"),
        ("edit_agents", {"op": "lose", "agents": [99]}, "agents: agents: no agent 99 (5 agents)"),
        ("set_law", {"alpha": -1.0}, "law: alpha: must be > 0 (got -1.0)"),
        ("set_law", {"law": "magic"}, "law: law: must be 'gradient', 'potential', 'switching'"),
        ("set_law", {"spin": 1}, "law: spin: unknown key"),
        ("edit_targets", {"op": "move", "index": 7, "position": [0, 0]},
         "targets: index: 7 out of range (3 targets)"),
        ("edit_targets", {"op": "add", "position": [0, 0], "footprint": "camera"},
         "targets: footprint: unknown footprint 'camera' (known: sensor)"),
        ("run_control", {"action": "speed", "speed": 1e6}, "run: speed: must be <= 1000"),
    ],
)  # fmt: skip
def test_bad_payloads_are_one_line(mission, call, payload, message):
    with pytest.raises(LiveError) as err:
        getattr(mission, call)(payload)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_a_failing_step_pauses_the_run_instead_of_ending_it(mission, monkeypatch):
    from dfswarm.sim.simulator import SimulationError

    def blow_up(state, command=None):
        raise SimulationError(state.step, state.time, "the cost J")

    monkeypatch.setattr(mission.sim, "step", blow_up)
    v = mission.version
    mission.advance(3)
    assert not mission.running and mission.version == v + 1
    assert "the cost J is not finite" in mission.describe()["error"]
    monkeypatch.undo()
    mission.run_control({"action": "resume"})
    mission.advance(2)
    assert mission.running and mission.state.step == 2 and mission.error == ""


def test_saving_with_no_active_agent_is_refused_in_one_line(mission):
    mission.edit_agents({"op": "lose", "agents": list(range(5))})
    mission.advance(2)  # the swarm is empty but the mission still steps
    with pytest.raises(LiveError, match=r"^save: no active agent left"):
        mission_files(mission)


# --------------------------------------------------------------------------- saving
def test_saved_toml_validates_and_replays_the_live_state(mission, tmp_path):
    mission.advance(10)
    mission.edit_regions({"op": "paint", "points": [[5, 5]], "radius": 1.5, "level": 0.7})
    mission.edit_agents({"op": "add", "positions": [[0.0, -2.0]]})
    mission.edit_agents({"op": "lose", "agents": [1]})
    mission.set_law({"law": "gradient", "alpha": 1.5})
    files = mission_files(mission, "m")
    assert list(files) == ["m.toml"]
    (tmp_path / "m.toml").write_bytes(files["m.toml"])
    sc = load_scenario(tmp_path / "m.toml")
    sim = Simulator(sc)
    state = sim.reset()
    live = mission.state
    act = live.active
    assert state.n_agents == int(act.sum())
    np.testing.assert_allclose(state.positions, live.positions[act], rtol=0, atol=1e-12)
    ev, lev = sim.evaluate(state), mission.evaluation
    np.testing.assert_allclose(ev.fields.desired[0], lev.fields.desired[0], rtol=0, atol=1e-12)
    assert ev.cost == pytest.approx(lev.cost, rel=1e-10)
    np.testing.assert_allclose(ev.command, lev.command[act], rtol=1e-9, atol=1e-12)
    from click.testing import CliRunner

    from dfswarm.apps.cli import main

    res = CliRunner().invoke(main, ["validate", str(tmp_path / "m.toml")])
    assert res.exit_code == 0 and "ok (5 agents, 1 task" in res.output


def test_raster_data_is_written_beside_the_toml():
    m = LiveMission(load_scenario("camera"))
    files = mission_files(m, "cam")
    assert any(f.endswith(".npy") for f in files)
    doc = tomllib.loads(files["cam.toml"].decode())
    assert doc["agents"][0]["positions"]  # and mission_files loaded it back (else LiveError)
    where = r"cam\.toml: footprints\.camera\.file: file not found: /nonexistent/cam\.footprint"
    with pytest.raises(ScenarioError, match=where):  # the raster is a file beside the TOML
        scenario_from_dict(doc, source="cam.toml", base_dir="/nonexistent")


# --------------------------------------------------------------------------- frames
def test_frame_round_trip(mission):
    f = decode(encode(mission, 7))
    s, ev = mission.state, mission.evaluation
    assert (f["seq"], f["step"], f["version"], f["running"]) == (7, s.step, 0, True)
    np.testing.assert_allclose(f["agents"]["x"], s.positions[:, 0], atol=1e-5)
    assert f["cost"] == ev.cost and len(f["targets"]) == 3
    # block maxima: the map keeps the field's maximum, quantised to 1/255 of it
    d = ev.fields.desired[0]
    assert f["dstar"].max() == pytest.approx(d.max(), rel=1e-6)
    np.testing.assert_allclose(f["dstar"], downsample(d), atol=d.max() / 255 / 2 + 1e-12)
    assert downsample(np.arange(6.0).reshape(3, 2), cells=1).tolist() == [[5.0]]


# --------------------------------------------------------------------------- the server
@pytest.mark.slow
def test_token_host_and_origin_are_required(server):
    assert httpx.get(server.url("/api/state")).status_code == 200
    assert httpx.get(server.base + "/api/state").status_code == 403
    r = httpx.get(server.base + "/api/state?token=wrong")
    assert r.status_code == 403 and "token" in r.json()["error"]
    r = httpx.get(server.url("/api/state"), headers={"Origin": "http://evil.example"})
    assert r.status_code == 403 and "Origin" in r.json()["error"]
    r = httpx.get(server.url("/api/state"), headers={"Host": "evil.example:80"})
    assert r.status_code == 403 and "Host" in r.json()["error"]
    with pytest.raises(InvalidStatus) as refused:  # refused at the handshake
        _ws(server, origin="http://evil.example")
    assert refused.value.response.status_code == 403
    with pytest.raises(InvalidStatus) as refused:
        wsc.connect(server.base.replace("http://", "ws://") + "/ws?token=nope")
    assert refused.value.response.status_code == 403
    assert host_warning("127.0.0.1") is None and "0.0.0.0" in host_warning("0.0.0.0")


@pytest.mark.slow
def test_bad_requests_are_400_and_the_server_lives_on(server):
    cases = [
        ("/api/regions", b"{not json"),
        ("/api/regions", b"[1, 2]"),
        ("/api/agents", b'{"op": "add", "positions": [[1e400, 0]]}'),
        ("/api/law", b'{"alpha": "fast"}'),
        ("/api/run", b'{"action": "jump"}'),
        ("/api/targets", b'{"op": "remove", "index": -1}'),
    ]
    for path, body in cases:
        r = httpx.post(server.url(path), content=body)
        assert r.status_code == 400, (path, r.text)
        msg = r.json()["error"]
        assert msg and "\n" not in msg and "Traceback" not in msg
    r = httpx.post(server.url("/api/regions"), content=b"x" * 300_000)
    assert r.status_code == 413
    r = httpx.get(server.url("/api/probe?x=a&y=1"))
    assert r.status_code == 400
    assert httpx.get(server.url("/api/state")).json()["agents"]["count"] == 5


@pytest.mark.slow
def test_edit_shows_in_the_next_frame_and_two_clients_agree(server):
    with _ws(server) as a, _ws(server) as b:
        decode(a.recv(timeout=5)), decode(b.recv(timeout=5))
        httpx.post(server.url("/api/run"), json={"action": "pause"}).raise_for_status()
        r = httpx.post(server.url("/api/agents"), json={"op": "add", "positions": [[3, 3]]})
        v = r.json()["version"]
        fa, fb = _frame_with_version(a, v), _frame_with_version(b, v)
        assert len(fa["agents"]) == len(fb["agents"]) == 6
        assert fa["step"] == fb["step"] and not fa["running"]
        np.testing.assert_array_equal(fa["agents"], fb["agents"])
        assert tuple(fa["agents"][5][["x", "y"]]) == (3.0, 3.0)


def test_flooding_or_vanishing_clients_do_not_stop_the_others(server):
    with _ws(server) as good, _ws(server) as flood, _ws(server) as quitter:
        decode(good.recv(timeout=5))
        with pytest.raises(ConnectionClosed) as closed:  # the server closes the flooder
            for _ in range(500):  # far more than 50 messages a second
                flood.send(b"x" * 1000)
            for _ in range(200):
                flood.recv(timeout=5)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008  # policy
        quitter.socket.close()  # gone without a close handshake
        step0 = decode(good.recv(timeout=5))["step"]
        latest = None
        for _ in range(200):  # the others still get fresh frames
            latest = decode(good.recv(timeout=5))
            if latest["step"] > step0 + 3:
                break
        assert latest["step"] > step0 + 3
        deadline = time.monotonic() + 5
        while httpx.get(server.url("/api/stats")).json()["clients"] != 1:
            assert time.monotonic() < deadline, "closed clients are still counted"
            time.sleep(0.05)


@pytest.mark.slow
def test_save_and_recording_endpoints(server, tmp_path):
    import io
    import zipfile

    r = httpx.get(server.url("/api/save"))
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    scenario_from_dict(tomllib.loads(r.text), source="mission.toml")
    r = httpx.post(server.url("/api/save"), json={"name": "mine"})
    assert r.status_code == 200
    assert load_scenario(tmp_path / "saved" / "mine.toml").n_agents == 5
    r = httpx.post(server.url("/api/save"), json={"name": "../escape"})
    assert r.status_code == 400 and "name" in r.json()["error"]
    r = httpx.get(server.url("/api/recording"), timeout=60)  # NetCDF: seconds on a busy machine
    names = zipfile.ZipFile(io.BytesIO(r.content)).namelist()
    assert sorted(names) == ["summary.json", "trajectory.nc"]
    r = httpx.post(server.url("/api/recording"), json={"name": "rec"}, timeout=60)
    assert r.status_code == 200 and (tmp_path / "saved" / "rec" / "summary.json").is_file()
    assert not list((tmp_path / "saved").glob(".*.tmp"))  # nothing half-written


@pytest.mark.slow
def test_recording_after_adding_an_agent_moving_a_target_and_undoing(server, tmp_path):
    """The documented API sequence that answered 400 "zip() argument 2 is longer than
    argument 1": the recording now lists the group added while running."""
    import json

    post = lambda path, body: httpx.post(server.url(path), json=body, timeout=60)  # noqa: E731
    assert post("/api/run", {"action": "pause"}).status_code == 200
    assert post("/api/agents", {"op": "add", "positions": [[1.0, 1.0]]}).status_code == 200
    assert post("/api/run", {"action": "step", "steps": 3}).status_code == 200
    r = post("/api/targets", {"op": "move", "task": 0, "index": 0, "position": [2.0, 2.0]})
    assert r.status_code == 200
    assert post("/api/undo", {}).json()["undone"] == "move target"
    r = post("/api/recording", {"name": "after-edits"})
    assert r.status_code == 200, r.text
    summary = json.loads((tmp_path / "saved" / "after-edits" / "summary.json").read_text())
    groups = [(g["group"], g["n_agents"]) for g in summary["groups"]]
    assert groups == [("north", 3), ("south", 2), ("added", 1)]


# --------------------------------------------------------------------------- the command
@pytest.mark.slow
def test_serve_command_prints_url_and_ctrl_c_ends_cleanly(tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "dfswarm", "serve", "example", "--port", "0", "--no-browser",
           "--save-dir", str(tmp_path)]  # fmt: skip
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = p.stdout.readline()
        assert "http://127.0.0.1:" in line and "token=" in line, line
        url = line.split(" at ")[1].split()[0]
        base, token = url.split("/?token=")
        r = httpx.get(f"{base}/api/state", headers={"X-DFSwarm-Token": token}, timeout=10)
        assert r.json()["name"] == "example"
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=15) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert "stopped" in p.stdout.read()
    assert "Traceback" not in p.stderr.read()


def test_serve_refuses_bad_input_in_one_line():
    from click.testing import CliRunner

    from dfswarm.apps.cli import main

    res = CliRunner().invoke(main, ["serve", "no-such-mission", "--no-browser"])
    assert res.exit_code == 2 and res.output.startswith("error: no such scenario")


@pytest.mark.slow
def test_the_web_packages_are_optional():
    code = (
        "import sys; sys.modules['starlette'] = None\n"
        "import dfswarm.apps.cli\n"
        "from dfswarm.apps.live.server import LiveUnavailable, require\n"
        "assert 'uvicorn' not in sys.modules\n"
        "try:\n    require()\nexcept LiveUnavailable as e:\n    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "pip install 'dfswarm[live]'" in out.stdout
