"""The live page on a mission with altitudes: the frames carry each agent's altitude and its
footprint's ground support at that altitude (planar frames unchanged), and the page in a real
browser (chromium via Playwright) draws the altitude beside each agent.

Set ``DFSWARM_LIVE_SCREENSHOT_AERIAL=docs/live-aerial.png`` to keep a screenshot.
"""

from __future__ import annotations

import math
import os
import shutil

import numpy as np
import pytest

pytest.importorskip("starlette", reason="needs the live extra: pip install 'dfswarm[live]'")

from dfswarm.apps.live.frames import ALTITUDE, HEADER, decode, encode
from dfswarm.apps.live.session import LiveMission
from dfswarm.mission.load import load_scenario


def test_aerial_frame_carries_altitudes_and_ground_support():
    mission = LiveMission(load_scenario("aerial"))
    f = decode(encode(mission, 1))
    z = mission.state.altitudes
    np.testing.assert_array_equal(f["altitudes"], z.astype(np.float32))
    # the camera (fov 60°) at z: a disk of radius z·tan 30°, its edge ramp 3 cells (0.1) wide
    ground = z * math.tan(math.radians(30.0)) + 1.5 * 0.1
    np.testing.assert_allclose(f["ground"], ground, rtol=1e-6)
    # after a climb, the next frame's altitude and footprint follow it
    sim = mission.sim
    n = mission.state.n_agents
    cmd = np.zeros((n, 3))
    cmd[:, 2] = 0.5
    mission.state, _ = sim.step(mission.state, command=cmd)
    mission.evaluation = sim.evaluate(mission.state)
    g = decode(encode(mission, 2))
    np.testing.assert_allclose(g["altitudes"], z + 0.5 * sim.dt, rtol=1e-6)
    assert (g["ground"] > f["ground"]).all()


def test_planar_frame_has_no_altitude_block():
    mission = LiveMission(load_scenario("example"), max_agents=20)
    raw = encode(mission, 1)
    f = decode(raw)
    assert f["altitudes"] is None and f["ground"] is None
    assert raw[56] & 2 == 0  # the altitudes flag is clear
    aerial = LiveMission(load_scenario("aerial"))
    a = encode(aerial, 1)
    fa = decode(a)
    # the aerial frame is the planar layout plus n × 8 bytes at the end
    body = HEADER.size + 8 * 1 + 16 * 4 + 12 * len(fa["targets"]) + 2 * fa["dstar"].size
    assert len(a) == body + ALTITUDE.itemsize * 4 and a[56] & 2


CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"

# dark pixels of a region of the field canvas (drawn text or lines)
_DARK = """([left, top, right, bottom]) => {
  const d = field.getContext("2d").getImageData(left, top, right - left, bottom - top).data;
  let k = 0;
  for (let p = 0; p < d.length / 4; p++) {
    if (d[4 * p] < 90 && d[4 * p + 1] < 90 && d[4 * p + 2] < 90) k++;
  }
  return k;
}"""


@pytest.mark.slow
def test_page_shows_the_altitude_beside_each_agent(tmp_path):
    httpx = pytest.importorskip("httpx")
    sync_api = pytest.importorskip("playwright.sync_api")
    if not os.path.exists(CHROMIUM):
        pytest.skip("chromium is not installed (apt-get install chromium)")
    from dfswarm.apps.live.server import LiveServer

    mission = LiveMission(load_scenario("aerial"))
    with LiveServer(mission, save_dir=tmp_path) as srv, sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1000, "height": 860})
        errors: list[str] = []
        page.on("console", lambda m: m.type == "error" and errors.append(m.text))
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(srv.url("/"))
        page.wait_for_function("document.getElementById('status').textContent.includes('step')")
        httpx.post(srv.url("/api/run"), json={"action": "resume"}, timeout=10)
        page.wait_for_timeout(1000)
        httpx.post(srv.url("/api/run"), json={"action": "pause"}, timeout=10)
        page.wait_for_function("document.getElementById('status').textContent.includes('paused')")
        page.wait_for_timeout(300)
        alt = page.evaluate("frame.alt")
        z = mission.state.altitudes
        assert [a["z"] for a in alt] == pytest.approx(z.tolist(), rel=1e-6)
        shot = os.environ.get("DFSWARM_LIVE_SCREENSHOT_AERIAL")
        if shot:
            page.screenshot(path=shot)
        # the label box right of each agent: dark text with the altitudes, none without
        boxes = page.evaluate(
            "frame.agents.map((a) => { const [x, y] = toPx(a.x, a.y);"
            " return [x + 6, y - 16, x + 60, y - 5].map(Math.round); })"
        )
        with_labels = [page.evaluate(_DARK, b) for b in boxes]
        page.evaluate("frame.alt = null; draw()")
        without = [page.evaluate(_DARK, b) for b in boxes]
        browser.close()
    pairs = list(zip(with_labels, without, strict=True))
    assert all(w > o + 10 for w, o in pairs), pairs
    assert errors == []
