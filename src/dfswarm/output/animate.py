"""An animation of a run: each agent in its own colour, numbered as in figure.png, with a short
trail, moving over the mission's demand D* (with its colour scale); targets are drawn under
the agents, lost agents as grey crosses.

The still parts (the field, its colour bar, the axes) are drawn once; each frame only puts
back that picture and draws the moving artists over it (matplotlib's blitting), and goes to
the encoder as pixels: a GIF through Pillow (one palette for every frame, built once), an MP4
through an ``ffmpeg`` program on the PATH fed raw frames. At most ``max_frames`` frames
(recorded samples thinned evenly), written atomically.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..sim.state import Status
from .text import printable

if TYPE_CHECKING:
    from ..sim.result import Result

TRAIL = 12  # frames of trail behind each agent


def animate(
    result: Result,
    path: str | Path,
    *,
    fps: int = 15,
    max_frames: int = 150,
    dpi: int = 100,
    progress: Callable[[int, int], None] | bool | None = None,
) -> Path:
    """Write ``path`` (``.gif`` or ``.mp4``) showing the agents' positions over time.

    ``progress(done, total)`` is called after each frame is encoded (``True``: a bar on
    stderr)."""
    path = Path(path)
    kind = path.suffix.lower()
    if kind not in (".gif", ".mp4"):
        raise ValueError(f"{path}: an animation is a .gif or an .mp4 file")
    ffmpeg = _ffmpeg() if kind == ".mp4" else None
    if kind == ".mp4" and ffmpeg is None:
        raise ValueError("an MP4 animation needs ffmpeg on the PATH (or use --animate gif)")
    frames = np.unique(np.linspace(0, len(result.time) - 1, max_frames).round().astype(int))
    report = _progress(progress, len(frames))
    scene = _Scene(result, dpi, even=kind == ".mp4")
    # the writers choose the format by the suffix: write "<dir>/.<name>.partial.gif", then rename
    tmp = path.with_name(f".{path.stem}.partial{kind}")
    try:
        pictures = scene.frames(frames, report)
        if ffmpeg is None:
            _write_gif(tmp, pictures, fps, scene.exact_colours())
        else:
            _write_mp4(tmp, pictures, fps, scene.size, ffmpeg)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        close = getattr(report, "close", None)
        if close is not None:
            close()
    return path


class _Scene:
    """The figure of one run: still parts drawn once, moving artists redrawn per frame."""

    def __init__(self, result: Result, dpi: int, even: bool) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure

        from .plot_base import MAX_NUMBERED, _colour, _extent, _thin_agents

        self.result = result
        sc = result.scenario
        self.agents = _thin_agents(result.positions.shape[1])
        n_all = result.positions.shape[1]
        fig = Figure(figsize=(7.0, 6.4), dpi=dpi, layout="constrained")
        self.canvas = FigureCanvasAgg(fig)
        grid = fig.add_gridspec(2, 1, height_ratios=[1.0, 0.035])
        ax = fig.add_subplot(grid[0])
        extent = _extent(result)
        demand = sum(np.asarray(d, dtype=float) for d in result.final_desired)
        im = ax.imshow(np.asarray(demand).T, origin="lower", extent=extent, cmap="Blues",
                       vmin=0.0, vmax=max(float(np.max(demand)), 1e-12),
                       interpolation="bilinear")  # fmt: skip
        when = "at the end" if any(t.moving for k in sc.tasks for t in k.targets) else ""
        fig.colorbar(im, ax=ax, shrink=0.8, pad=0.02, label=f"demand D* {when}".strip())
        ax.set_xlim(*extent[:2])
        ax.set_ylim(*extent[2:])
        ax.set_aspect("equal")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        colours = np.array([_colour(int(a), n_all) for a in self.agents])
        self.colours = colours
        tp = result.target_positions
        self.targets = tp
        # moving artists, under-to-over: targets, trails, lost agents, agents, numbers; one
        # artist each (a draw costs about the same for 1 or 100 items)
        self.marks = ax.plot([], [], "x", ms=8, mew=2, color="black", ls="none",
                             zorder=3, label="target")[0]  # fmt: skip
        # opaque: a blended colour would not be in the GIF palette made from the first frame
        self.trails = LineCollection([], colors=colours, linewidths=1.3, zorder=4)
        ax.add_collection(self.trails)
        self.dots = ax.scatter(np.zeros(len(self.agents)), np.zeros(len(self.agents)), s=42,
                               c=colours, edgecolors="black", linewidths=0.6, zorder=5,
                               label="agent")  # fmt: skip
        # under the active agents: one that takes over a lost agent's place stays visible
        self.lost = ax.plot([], [], "X", ms=8, mfc="0.45", mec="black", ls="none", zorder=4.5,
                            label="lost")[0]  # fmt: skip
        self.numbers: list[Any] = []
        if len(self.agents) <= MAX_NUMBERED:
            (x0, x1), (y0, y1) = sc.grid.bounds
            self.offset = 0.022 * max(x1 - x0, y1 - y0)
            self.numbers = _labels(self.agents, colours, ax)
        ax.set_title(f"{printable(sc.name)}: {result.law}")
        ax.legend(handles=[self.dots, self.marks, self.lost], loc="upper right",
                  fontsize="small", framealpha=0.8)  # fmt: skip
        # the time as a bar that fills (a text redrawn per frame would cost more than the rest)
        clock = fig.add_subplot(grid[1])
        t_end = float(result.time[-1]) or 1.0
        clock.set_xlim(0.0, t_end)
        clock.set_ylim(0.0, 1.0)
        clock.set_yticks([])
        clock.set_xlabel("time [s]", fontsize="small")
        clock.tick_params(labelsize="small")
        self.clock = clock.barh([0.5], [0.0], height=1.0, color="0.35")[0]
        self.clock_axes = clock
        self.moving: list[Any] = [self.marks, self.trails, self.dots, self.lost,
                                  *self.numbers, self.clock]  # fmt: skip
        for a in self.moving:
            a.set_animated(True)
        if even:  # H.264 wants even sizes
            w, h = fig.get_size_inches() * dpi
            fig.set_size_inches((2 * round(w / 2)) / dpi, (2 * round(h / 2)) / dpi)
        self.canvas.draw()  # the still parts, once (animated artists are left out)
        self.fig = fig
        self.background = self.canvas.copy_from_bbox(fig.bbox)
        self.size = self.canvas.get_width_height()

    def exact_colours(self) -> np.ndarray:
        """The colours a frame must keep exactly: the agents', black, white and grey (uint8)."""
        rgb = [tuple(c[:3]) for c in self.colours] + [(0, 0, 0), (1, 1, 1), (0.45,) * 3]
        return np.unique((np.asarray(rgb) * 255).round().astype(np.uint8), axis=0)

    def frames(self, samples: np.ndarray, report: Callable[[int, int], None] | None
               ) -> Iterator[np.ndarray]:  # fmt: skip
        """Each sample's picture as an (h, w, 4) uint8 RGBA array (the canvas' own buffer:
        valid until the next frame)."""
        r, a = self.result, self.agents
        pos = r.positions[:, a]
        status = r.status[:, a]
        for k, i in enumerate(samples.tolist()):
            self.canvas.restore_region(self.background)
            if self.targets.size:
                self.marks.set_data(self.targets[i, :, 0], self.targets[i, :, 1])
            p = pos[i]
            active = status[i] == Status.ACTIVE
            gone = status[i] == Status.LOST
            shown = np.where(active[:, None], p, np.nan)
            self.dots.set_offsets(np.nan_to_num(shown, nan=-1e30))
            self.lost.set_data(p[gone, 0], p[gone, 1])
            first = samples[max(0, k - TRAIL)]
            self.trails.set_segments(list(np.swapaxes(pos[first : i + 1], 0, 1)))
            at = np.where(active[:, None], p + self.offset, -1e30)  # the lost: a cross only
            for layer in self.numbers:
                layer.set_offsets(at)
            self.clock.set_width(float(r.time[i]))
            for artist in self.moving:
                self.fig.draw_artist(artist)
            yield np.asarray(self.canvas.buffer_rgba())
            if report is not None:
                report(k + 1, len(samples))


def _labels(agents: np.ndarray, colours: np.ndarray, ax: Any) -> list[Any]:
    """Every agent's number as marker paths in the agent's colour over a white halo: two
    collections, each drawn in one call (a text artist per agent costs ~10x more a frame)."""
    from matplotlib.collections import PathCollection
    from matplotlib.markers import MarkerStyle
    from matplotlib.transforms import IdentityTransform

    paths, sizes = [], []
    for a in agents:
        m = MarkerStyle(f"${int(a)}$")
        paths.append(m.get_path().transformed(m.get_transform()))
        sizes.append((7.0 + 2.5 * len(str(int(a)))) ** 2)
    layers = []
    for face, edge, width, z in (("white", "white", 2.2, 6.9), (colours, "none", 0.0, 7.0)):
        layer = PathCollection(paths, sizes=sizes, facecolors=face, edgecolors=edge,
                               linewidths=width, offsets=np.zeros((len(agents), 2)),
                               offset_transform=ax.transData, transform=IdentityTransform(),
                               zorder=z)  # fmt: skip
        ax.add_collection(layer, autolim=False)
        layers.append(layer)
    return layers


def _write_gif(path: Path, pictures: Iterator[np.ndarray], fps: int, extra: np.ndarray) -> None:
    """Frames through Pillow with one palette for all: the first frame's colours (the still
    picture) plus ``extra`` exact colours (the agents', black, grey), so that no frame is
    quantised on its own (a median cut per frame) and a small dot keeps its colour."""
    from PIL import Image

    it = iter(pictures)
    first = Image.fromarray(next(it)).convert("RGB")
    room = 256 - len(extra)
    base = first.quantize(colors=room, method=Image.Quantize.MEDIANCUT).getpalette() or []
    entries = list(base[: 3 * room]) + [int(v) for v in extra.reshape(-1)]
    palette = Image.new("P", (1, 1))
    palette.putpalette(entries + [0] * (768 - len(entries)))

    def paletted(rgb: Image.Image) -> Image.Image:
        return rgb.quantize(palette=palette, dither=Image.Dither.NONE)

    rest = (paletted(Image.fromarray(rgba).convert("RGB")) for rgba in it)
    paletted(first).save(path, format="GIF", save_all=True, append_images=rest,
                         duration=round(1000 / fps), loop=0, optimize=False)  # fmt: skip


def _write_mp4(path: Path, pictures: Iterator[np.ndarray], fps: int, size: tuple[int, int],
               ffmpeg: str) -> None:  # fmt: skip
    w, h = size
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{w}x{h}", "-r", str(fps), "-i", "-", "-an", "-vcodec", "libx264",
           "-pix_fmt", "yuv420p", "-f", "mp4", str(path)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None
    try:
        for rgb in pictures:
            proc.stdin.write(np.ascontiguousarray(rgb[:, :, :3]).tobytes())
        proc.stdin.close()
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if proc.wait() != 0:
        raise OSError(f"ffmpeg failed: {' '.join(err.split())[:300]}")


def _ffmpeg() -> str | None:
    from matplotlib import animation

    if not animation.FFMpegWriter.isAvailable():
        return None
    return str(animation.FFMpegWriter.bin_path())


def _progress(progress: Callable[[int, int], None] | bool | None, total: int):
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="animation", unit="frame", leave=False)

        def tick(done: int, n: int) -> None:
            bar.update(done - bar.n)

        tick.close = bar.close  # type: ignore[attr-defined]
        return tick
    return progress or None
