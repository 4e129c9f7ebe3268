"""The live page in a real browser (Debian's chromium driven by Playwright): it loads without
console errors, the canvas moves while running and stands still while paused, a click adds
an agent, a clicked agent can be lost and the loss undone, a target can be dragged, a brush
stroke raises D* where it was drawn, and the downloaded TOML validates.

Skipped when chromium or Playwright is missing (``.ci/run`` installs both). Set
``DFSWARM_LIVE_SCREENSHOT=docs/live.png`` to keep a screenshot of the run.
"""

from __future__ import annotations

import os
import shutil
import time

import pytest

pytest.importorskip("starlette", reason="needs the live extra: pip install 'dfswarm[live]'")
httpx = pytest.importorskip("httpx")
sync_api = pytest.importorskip("playwright.sync_api")
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
if not os.path.exists(CHROMIUM):
    pytest.skip("chromium is not installed (apt-get install chromium)", allow_module_level=True)

from dfswarm.apps.live.server import LiveServer  # noqa: E402
from dfswarm.apps.live.session import LiveMission  # noqa: E402
from dfswarm.mission.load import load_scenario  # noqa: E402


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    mission = LiveMission(load_scenario("example"))
    with LiveServer(mission, save_dir=tmp_path_factory.mktemp("saved")) as srv:
        yield srv


@pytest.fixture(scope="module")
def page(live):
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        pg = browser.new_page(viewport={"width": 1000, "height": 860}, accept_downloads=True)
        pg.errors = []
        pg.on("console", lambda m: m.type == "error" and pg.errors.append(m.text))
        pg.on("pageerror", lambda e: pg.errors.append(str(e)))
        pg.goto(live.url("/"))
        pg.wait_for_function("document.getElementById('status').textContent.includes('step')")
        yield pg
        browser.close()


def _api(live, path, body=None):
    if body is None:
        return httpx.get(live.url(path), timeout=10).json()
    return httpx.post(live.url(path), json=body, timeout=10).json()


def _until(predicate, limit: float = 10.0):
    end = time.monotonic() + limit
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError("condition not met in time")


def _to_px(page, x, y):
    """Page coordinates of domain point (x, y) on the field canvas (the page's own mapping
    into its plot box, scaled from canvas pixels to the canvas' size on the page)."""
    box = page.locator("#field").bounding_box()
    cx, cy, width, height = page.evaluate(
        "([x, y]) => [...toPx(x, y), field.width, field.height]", [x, y]
    )
    return box["x"] + cx * box["width"] / width, box["y"] + cy * box["height"] / height


# pixels of a canvas region that are dark (a drawn line or dot), per column of the region
_DARK_COLUMNS = """([id, left, top, right, bottom]) => {
  const c = document.getElementById(id);
  const d = c.getContext("2d").getImageData(left, top, right - left, bottom - top).data;
  const w = right - left, cols = new Array(w).fill(0);
  for (let p = 0; p < d.length / 4; p++) {
    if (d[4 * p] < 90 && d[4 * p + 1] < 90 && d[4 * p + 2] < 90) cols[p % w]++;
  }
  return cols;
}"""


@pytest.mark.slow
def test_page_loads_without_console_errors(page):
    page.wait_for_timeout(300)
    assert page.errors == []
    assert "dfswarm live: example" in page.text_content("#title")


@pytest.mark.slow
def test_field_has_axes_scale_bar_and_colour_legend(page):
    """The plot box sits inside the canvas with room for tick labels; the domain's corners map
    onto its corners; the legend shows both colour scales with the frame's largest value."""
    left, top, w, h = page.evaluate(
        "(() => { const b = plotBox(); return [b.left, b.top, b.w, b.h]; })()"
    )
    assert left >= 40 and top >= 0 and w > 500 and abs(w - h) < 1  # a square domain: square box
    assert page.evaluate("toPx(-10, 10)") == [left, top]
    assert page.evaluate("toPx(10, -10)") == [left + w, top + h]
    # tick labels and axis titles are drawn in the margins (dark pixels left of and below it)
    margin_left = page.evaluate(_DARK_COLUMNS, ["field", 0, int(top), int(left) - 2, int(top + h)])
    below = page.evaluate(_DARK_COLUMNS, ["field", int(left), int(top + h) + 6, int(left + w),
                                          int(top + h) + 36])  # fmt: skip
    assert sum(margin_left) > 100 and sum(below) > 100
    for key in ("legend-dstar-max", "legend-error-max"):
        assert float(page.text_content(f"#{key}")) > 0
    assert "linear-gradient" in page.eval_on_selector("#legend-dstar", "e => e.style.background")


@pytest.mark.slow
def test_cost_chart_draws_from_the_first_frame(live, page):
    """A page opened on a paused mission draws J from its first frame (a dot with axes); once
    running, the J line spans the chart."""
    _api(live, "/api/run", {"action": "pause"})
    fresh = page.context.browser.new_page(viewport={"width": 1000, "height": 860})
    try:
        fresh.goto(live.url("/"))
        fresh.wait_for_function("document.getElementById('status').textContent.includes('paused')")
        fresh.wait_for_function("history.length >= 1")
        box = fresh.evaluate("[CM.left, CM.top, chart.width - CM.right, chart.height - CM.bottom]")
        inside = [int(box[0]) + 2, int(box[1]) + 2, int(box[2]) - 2, int(box[3]) - 2]
        assert sum(fresh.evaluate(_DARK_COLUMNS, ["chart", *inside])) > 0  # the first J
        axis = fresh.evaluate(_DARK_COLUMNS, ["chart", 0, 0, int(box[0]) - 2, int(box[3])])
        assert sum(axis) > 20  # the y tick labels and the axis title
        _api(live, "/api/run", {"action": "resume"})
        fresh.wait_for_function("history.length >= 20")
        cols = fresh.evaluate(_DARK_COLUMNS, ["chart", *inside])
        drawn = [i for i, c in enumerate(cols) if c]
        assert drawn and drawn[-1] - drawn[0] > 0.8 * len(cols)  # from the first time to now
    finally:
        _api(live, "/api/run", {"action": "pause"})
        fresh.close()


@pytest.mark.slow
def test_canvas_moves_while_running_and_not_while_paused(page, live):
    _api(live, "/api/run", {"action": "resume"})
    canvas = page.locator("#field")
    a = canvas.screenshot()
    page.wait_for_timeout(400)
    assert canvas.screenshot() != a
    _api(live, "/api/run", {"action": "pause"})
    page.wait_for_function("document.getElementById('status').textContent.includes('paused')")
    page.wait_for_timeout(200)
    b = canvas.screenshot()
    page.wait_for_timeout(400)
    assert canvas.screenshot() == b


@pytest.mark.slow
def test_click_adds_an_agent(page, live):
    n = _api(live, "/api/state")["agents"]["count"]
    page.check("input[name=tool][value=add]")
    page.mouse.click(*_to_px(page, 2.0, -6.0))
    state = _until(lambda: (s := _api(live, "/api/state"))["agents"]["count"] == n + 1 and s)
    x, y = state["agents"]["positions"][n]
    assert abs(x - 2.0) < 0.1 and abs(y + 6.0) < 0.1  # where it was clicked (1 px = 0.03)


@pytest.mark.slow
def test_select_and_lose_an_agent_then_undo(page, live):
    x, y = _api(live, "/api/state")["agents"]["positions"][0]  # paused: it stays there
    page.check("input[name=tool][value=select]")
    page.mouse.click(*_to_px(page, x, y))
    page.click("#lose")
    _until(lambda: _api(live, "/api/state")["agents"]["status"][0] == "lost")
    page.click("#undo")
    _until(lambda: _api(live, "/api/state")["agents"]["status"][0] == "active")


@pytest.mark.slow
def test_drag_a_target(page, live):
    tx, ty = _api(live, "/api/state")["tasks"][0]["targets"][2]["position"]
    page.check("input[name=tool][value=select]")
    page.mouse.move(*_to_px(page, tx, ty))
    page.mouse.down()
    page.mouse.move(*_to_px(page, tx + 1.0, ty - 1.0), steps=5)
    page.mouse.up()
    moved = _until(lambda: (p := _api(live, "/api/state")["tasks"][0]["targets"][2]["position"])
                   != [tx, ty] and p)  # fmt: skip
    assert abs(moved[0] - (tx + 1.0)) < 0.1 and abs(moved[1] - (ty - 1.0)) < 0.1


@pytest.mark.slow
def test_brush_stroke_raises_dstar_where_drawn(page, live):
    before = _api(live, "/api/probe?x=-7&y=-8")["dstar"][0]
    away = _api(live, "/api/probe?x=7&y=8")["dstar"][0]
    page.check("input[name=tool][value=paint]")
    page.mouse.move(*_to_px(page, -8.0, -8.0))
    page.mouse.down()
    for k in range(1, 11):
        page.mouse.move(*_to_px(page, -8.0 + 0.2 * k, -8.0))
    page.mouse.up()
    _until(lambda: _api(live, "/api/probe?x=-7&y=-8")["dstar"][0] > before + 0.1)
    assert _api(live, "/api/probe?x=7&y=8")["dstar"][0] == away
    page.check("input[name=tool][value=select]")
    assert page.errors == []


@pytest.mark.slow
def test_saved_toml_validates(page, live, tmp_path):
    from click.testing import CliRunner

    from dfswarm.apps.cli import main

    with page.expect_download() as dl:
        page.click("#save")
    path = tmp_path / "mission.toml"
    dl.value.save_as(path)
    res = CliRunner().invoke(main, ["validate", str(path)])
    assert res.exit_code == 0, res.output
    assert "6 agents" in res.output  # the agent the click added is in it
    shot = os.environ.get("DFSWARM_LIVE_SCREENSHOT")
    if shot:
        _api(live, "/api/run", {"action": "resume"})
        page.wait_for_timeout(1500)
        page.screenshot(path=shot)
    assert page.errors == []
