"""Draw the gallery: every bundled scenario, run to its end, as a small picture.

    python scripts/make_gallery.py            # every scenario (a few minutes)

Writes docs/gallery/<name>.png (the agents' tracks over the final coverage of the first task;
targets as crosses) and docs/gallery.md. Run it after adding or changing a bundled scenario;
tests/test_docs_site.py fails while a bundled scenario has no picture on the page.
"""

from __future__ import annotations

from pathlib import Path

import dfswarm as dfs
from dfswarm.mission.load import bundled_path, bundled_scenarios

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "gallery"
PAGE = ROOT / "docs" / "gallery.md"


def draw(name: str) -> dict:
    """Run scenario ``name``, save its picture, return what the page says about it."""
    from matplotlib.figure import Figure

    from dfswarm.output.plot import plot_trajectories, render_png

    sc = dfs.load_scenario(name)
    res = dfs.simulate(sc)
    fig = Figure(figsize=(4.2, 4.2), layout="constrained")
    ax = fig.add_subplot()
    plot_trajectories(res, ax, legend=False)
    ax.set_title(name, fontsize=11)
    ax.tick_params(labelsize=8)
    OUT.mkdir(parents=True, exist_ok=True)
    render_png(fig, OUT / f"{name}.png", dpi=72)
    nx, ny = sc.grid.shape
    return {
        "agents": sc.n_agents,
        "tasks": len(sc.tasks),
        "grid": f"{nx} × {ny}",
        "law": res.summary()["law"],
        "duration": res.time[-1],
        "cost": (res.cost[0], res.cost[-1]),
    }


def page(facts: dict[str, dict]) -> str:
    import platform

    lines = [
        "# Gallery",
        "",
        "Every bundled scenario, run to its end by `python scripts/make_gallery.py` (which also",
        "writes this page): the agents' tracks (a circle where each starts, a square where it",
        "ends, a cross where it was lost) over the final coverage of the first task, targets as",
        "crosses, the desired DF outlined at half its maximum; the cost J from the start to the",
        "end. `dfswarm show NAME` prints a scenario's file, `dfswarm run NAME --out DIR` runs it.",
        "",
    ]
    for name, f in facts.items():
        text = " ".join(dfs_description(name).split())
        lines += [f"## {name}", "", text, ""]
        j0, j1 = f["cost"]
        tasks = f"{f['tasks']} task{'s' * (f['tasks'] != 1)}"
        lines += [
            f"![{name}: the agents' tracks](gallery/{name}.png)",
            "",
            f"{f['agents']} agent{'s' * (f['agents'] != 1)}, {tasks}, grid {f['grid']}, "
            f"law `{f['law']}`; "
            f"J {j0:.3g} → {j1:.3g} in {f['duration']:g} s.",
            "",
        ]
    lines += [
        f"Drawn with dfswarm {dfs.__version__} on {platform.machine()} (Python "
        f"{platform.python_version()}).",
    ]
    return "\n".join(lines) + "\n"


def dfs_description(name: str) -> str:
    import tomllib

    with bundled_path(name).open("rb") as f:
        return str(tomllib.load(f).get("description", ""))


def main() -> None:
    facts = {}
    for name in bundled_scenarios():
        print(f"{name} ...", flush=True)
        facts[name] = draw(name)
    for stale in OUT.glob("*.png"):  # a scenario that is no longer bundled
        if stale.stem not in facts:
            stale.unlink()
    PAGE.write_text(page(facts), encoding="utf-8")


if __name__ == "__main__":
    main()
