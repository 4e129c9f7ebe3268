"""Pictures that explain themselves (issue 23): agents numbered on the tracks as in the mode
panel, distinct palettes for laws and agents with a marker legend, and an animation with one
colour per agent, numbers, a colour scale and targets under the agents."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.colors import to_rgba

import dfswarm as dfs
from dfswarm.output.plot import figure_for, plot_trajectories
from dfswarm.output.plot_base import _colour


@pytest.fixture(scope="module")
def example():
    return dfs.simulate(dfs.load_scenario("example"), duration=8.0)


def test_tracks_carry_the_numbers_of_the_mode_rows(example):
    fig = figure_for(example)
    tracks, modes = fig.axes[0], fig.axes[3]
    assert modes.get_title(loc="left") == "control mode"
    art = plot_trajectories(example, tracks)
    n = example.positions.shape[1]
    assert [t.get_text() for t in art["numbers"]] == [str(a) for a in range(n)]
    for a, (num, track) in enumerate(zip(art["numbers"], art["tracks"], strict=True)):
        assert to_rgba(num.get_color()) == to_rgba(track.get_color()) == _colour(a, n)
        np.testing.assert_allclose(num.xy, example.positions[0, a])  # at the track's start
    fig.canvas.draw()
    rows = modes.get_yticklabels()
    assert [r.get_text() for r in rows] == [str(a) for a in range(n)]
    assert [to_rgba(r.get_color()) for r in rows] == [_colour(a, n) for a in range(n)]


def test_comparison_laws_and_agents_do_not_share_colours(example):
    from dfswarm.output.comparison import comparison_figure

    res = {"switching": example, "gradient": dfs.simulate(example.scenario, law="gradient",
                                                         duration=2.0)}  # fmt: skip
    fig = comparison_figure(res, "example")
    cost = fig.axes[0]
    law_colours = {to_rgba(ln.get_color()) for ln in cost.get_lines()}
    styles = {(ln.get_linestyle(), ln.get_marker()) for ln in cost.get_lines()}
    n = example.positions.shape[1]
    agent_colours = {_colour(a, n) for a in range(n)}
    assert len(law_colours) == len(res) == len(styles)
    assert law_colours.isdisjoint(agent_colours)
    key = fig.axes[-1].get_legend()
    labels = [t.get_text() for t in key.get_texts()]
    assert {"start", "end", "target"} <= set(labels)
    assert "numbered" in key.get_title().get_text()
    for panel, law in zip(fig.axes[1:3], res, strict=True):  # titles in the law's colour
        assert to_rgba(panel.title.get_color()) in law_colours and law in panel.get_title()


def test_animation_one_colour_per_agent_numbers_and_targets_under_agents(example, tmp_path):
    from PIL import Image

    from dfswarm.output.animate import _Scene, animate

    scene = _Scene(example, dpi=100, even=False)
    assert scene.marks.get_zorder() < scene.dots.get_zorder() < scene.numbers[1].get_zorder()
    assert scene.fig.axes[1].get_ylabel().startswith("demand D*")  # the colour bar
    ticks: list[tuple[int, int]] = []
    path = animate(
        example, tmp_path / "a.gif", max_frames=20, progress=lambda d, t: ticks.append((d, t))
    )
    assert ticks[-1] == (len(ticks), len(ticks)) and len(ticks) >= 15
    with Image.open(path) as im:
        assert im.n_frames == len(ticks)
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB")).astype(int)
    n = example.positions.shape[1]
    # each agent's own colour is on the last frame, near where the agent ended
    ax = scene.fig.axes[0]
    h = last.shape[0]
    for a in range(n):
        colour = (np.array(_colour(a, n)[:3]) * 255).round().astype(int)
        px, py = ax.transData.transform(example.positions[-1, a])
        x, y = int(round(px)), int(round(h - py))
        patch = last[max(0, y - 8) : y + 9, max(0, x - 8) : x + 9]
        assert (np.abs(patch - colour).sum(axis=2) <= 6).sum() >= 4, f"agent {a}"
