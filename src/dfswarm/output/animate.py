"""An animation of a run: agents moving over the final coverage, targets where they are.

GIF through matplotlib's PillowWriter (Pillow is a dependency already); MP4 through
matplotlib's FFMpegWriter, which needs an ``ffmpeg`` program on the PATH. At most
``max_frames`` frames (recorded samples are thinned evenly), written atomically.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..sim.result import Result


def animate(
    result: Result,
    path: str | Path,
    *,
    fps: int = 15,
    max_frames: int = 150,
    progress: bool = False,
) -> Path:
    """Write ``path`` (``.gif`` or ``.mp4``) showing the agents' positions over time."""
    from matplotlib import animation
    from matplotlib.figure import Figure

    from .plot import _extent, _thin_agents

    path = Path(path)
    kind = path.suffix.lower()
    writer: animation.AbstractMovieWriter
    if kind == ".gif":
        writer = animation.PillowWriter(fps=fps)
    elif kind == ".mp4":
        if not animation.FFMpegWriter.isAvailable():
            raise ValueError("an MP4 animation needs ffmpeg on the PATH (or use --animate gif)")
        writer = animation.FFMpegWriter(fps=fps)
    else:
        raise ValueError(f"{path}: an animation is a .gif or an .mp4 file")
    frames = np.unique(np.linspace(0, len(result.time) - 1, max_frames).round().astype(int))
    agents = _thin_agents(result.positions.shape[1])
    pos = result.positions[:, agents]
    tp = result.target_positions
    fig = Figure(figsize=(6, 6), layout="constrained")
    ax = fig.add_subplot()
    current = np.asarray(result.final_desired[0]) - np.asarray(result.final_error[0])
    ax.imshow(current.T, origin="lower", extent=_extent(result), cmap="Blues", alpha=0.6)
    ax.set_xlim(*_extent(result)[:2])
    ax.set_ylim(*_extent(result)[2:])
    ax.set_aspect("equal")
    dots = ax.plot([], [], "o", ms=4, color="#e76f51", ls="none", label="agents")[0]
    marks = ax.plot([], [], "x", ms=8, mew=2, color="black", ls="none", label="targets")[0]
    title = ax.set_title("")
    ax.legend(loc="upper right", fontsize="small")

    def draw(i: int):
        dots.set_data(pos[i, :, 0], pos[i, :, 1])
        if tp.size:
            marks.set_data(tp[i, :, 0], tp[i, :, 1])
        title.set_text(f"{result.scenario.name}: t = {result.time[i]:.2f} s")
        return dots, marks, title

    anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(frames), desc="animation", unit="frame", file=sys.stderr, leave=False)

    def tick(i: int, n: int) -> None:
        if bar is not None:
            bar.update(1)

    # the writers choose the format by the suffix: write "<dir>/.<name>.partial.gif", then rename
    tmp = path.with_name(f".{path.stem}.partial{kind}")
    try:
        anim.save(tmp, writer=writer, progress_callback=tick, dpi=100)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    return path
