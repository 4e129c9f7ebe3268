"""Reproduce every figure of the paper: run the bundled ``fig*`` scenarios, check the paper's
claims against what the runs measure, draw each figure in the paper's manner and write
``REPRODUCTION.md``.

The paper gives no target coordinates, gains α, grid or time step; the scenario files say what
we chose and why (their ``OUR CHOICES`` comment, copied into the report). :func:`check_claims`
is the single place where a claim of the paper becomes a measurement and a verdict; the report
and the tests (tests/test_paper.py) both use it.

Definitions used by the claims (stated once, here, and in the report):

* a target w is **covered** ("observed", Section 5) when the final error E = D* − D in its
  neighbourhood {q : |q − w| < R} (R: the target DF's radius) is at most ``COVER_TOL`` = 5 % of
  the target DF's peak — "E = 0" exactly cannot be asked of a discretised, truncated DF;
* the cost is **≈ 0** when J(T) ≤ ``ZERO_COST`` = 10⁻³ · J(0);
* an agent is **on** a target when it ends within ``ON_TARGET`` = 0.25 (a quarter of σ) of it.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..core.tasks import DiskRegion
from .measures import (
    COVER_TOL,
    covered,
    detour,
    far_agents,
    inside_need,
    nearest_targets,
    per_target,
    plateau,
    region_clearance,
    target_errors,
    target_positions,
    task_targets,
)

if TYPE_CHECKING:
    from ..sim.result import Result

SCENARIOS = ("fig2a", "fig2b", "fig2c", "fig2d", "fig4a", "fig4b", "fig4c", "fig5", "fig6")
COMPARISONS = {  # figures that compare the cost curves of other figures' runs
    "fig3": ("fig2a", "fig2b", "fig2c", "fig2d"),
    "fig7": ("fig5", "fig6"),
}
FIGURES = ("fig2a", "fig2b", "fig2c", "fig2d", "fig3", "fig4a", "fig4b", "fig4c", "fig5",
           "fig6", "fig7")  # fmt: skip
ZERO_COST = 1e-3
ON_TARGET = 0.25
REPORT = "REPRODUCTION.md"


@dataclass(frozen=True)
class Claim:
    """One statement of the paper beside what our run measured.

    ``kind`` is ``"claim"`` for the results the paper states (issue 2 lists them; the tests
    require them) and ``"behaviour"`` for how the paper describes the runs (reported, and
    tested where it holds robustly).
    """

    figure: str
    statement: str
    measured: str
    holds: bool
    kind: str = "claim"


# ------------------------------------------------------------------ running
def figure_names(names: Iterable[str] | None) -> list[str]:
    """The figures asked for (None or "all": every one), checked, in paper order."""
    wanted = list(FIGURES) if names is None else list(names)
    if "all" in wanted:
        wanted = list(FIGURES)
    unknown = [n for n in wanted if n not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure {unknown[0]!r} (known: {', '.join(FIGURES)}, or 'all')")
    return [f for f in FIGURES if f in wanted]


def scenarios_for(figures: Iterable[str]) -> list[str]:
    """The scenario runs the figures need (a comparison needs the runs it compares)."""
    need: set[str] = set()
    for f in figures:
        need.update(COMPARISONS.get(f, (f,)))
    return [s for s in SCENARIOS if s in need]


def run_scenarios(
    names: Iterable[str],
    log: Callable[[str], None] | None = None,
    progress: Callable[[str], Callable[[int, int], None] | None] | None = None,
) -> dict[str, Result]:
    """Load and simulate each bundled scenario; ``log`` gets one line per run;
    ``progress(label)`` may return a ``(step, steps)`` callback for that run."""
    from ..mission.load import load_scenario
    from ..sim.simulate import simulate

    results = {}
    names = list(names)
    for k, name in enumerate(names):
        steps = progress(f"{name} ({k + 1}/{len(names)})") if progress is not None else None
        res = simulate(load_scenario(name), progress=steps)
        getattr(steps, "close", lambda: None)()  # a bar ends before the run's line
        results[name] = res
        if log is not None:
            log(
                f"{name}: {res.law}, {res.steps} steps, J {res.cost[0]:.4g} -> "
                f"{res.cost[-1]:.4g}, {res.wall_time_s:.2f} s"
            )
    return results


def _fmt_j(x: float) -> str:
    return f"{x:.3g}"


# ------------------------------------------------------------------ claims
def check_claims(results: Mapping[str, Result]) -> list[Claim]:
    """Every claim (and described behaviour) of the paper whose runs are in ``results``."""
    claims: list[Claim] = []
    r = results
    add = claims.append

    if "fig2a" in r:
        a = r["fig2a"]
        inside = all(inside_need(a, p) for p in a.positions[-1])
        drop = 1 - a.cost[-1] / a.cost[0]
        add(Claim("fig2a", "the gradient law succeeds: every agent ends on the region and the "
                  "cost falls to a minimum", f"all inside: {inside}; J {_fmt_j(a.cost[0])} → "
                  f"{_fmt_j(a.cost[-1])} (−{100 * drop:.0f} %)", inside and drop > 0.9,
                  "behaviour"))  # fmt: skip
    if "fig2b" in r:
        b = r["fig2b"]
        far = far_agents(b)
        moved = [float(np.abs(b.positions[:, a] - b.positions[0, a]).max()) for a in far]
        gap = [region_clearance(b, a) for a in far]
        add(Claim("fig2b", "the bottom-left agent, whose DF does not intersect the region, "
                  "does not move under the gradient law",
                  f"agent(s) {far}: DF misses the region by {', '.join(f'{x:.2f}' for x in gap)};"
                  f" largest displacement {max(moved, default=float('nan')):.1e}",
                  len(far) == 1 and max(moved) < 1e-9))  # fmt: skip
    if "fig2c" in r:
        c = r["fig2c"]
        centre = c.final_desired[0] > 0
        X, Y = c.scenario.grid.mesh()
        mid = np.array([X[centre].mean(), Y[centre].mean()])
        spread = float(np.linalg.norm(c.positions[-1] - mid, axis=1).max())
        add(Claim("fig2c", "under the potential-field law all agents end at the same point, the "
                  "centre of the region", f"farthest agent {spread:.3f} from the centre",
                  spread < 0.1, "behaviour"))  # fmt: skip
    if "fig2d" in r:
        d = r["fig2d"]
        far = far_agents(d)
        reached = bool(far) and all(inside_need(d, d.positions[-1, a]) for a in far)
        disk = d.scenario.tasks[0].regions[0]
        assert isinstance(disk, DiskRegion)  # the Fig. 2 missions' one region
        off = [float(np.linalg.norm(d.positions[-1, a] - disk.center)) for a in far]
        add(Claim("fig2d", "under the switching law the far agent reaches the region",
                  f"agent(s) {far} end {', '.join(f'{x:.2f}' for x in off)} from the centre "
                  f"(region radius {disk.radius:g})", len(far) == 1 and reached))  # fmt: skip
        if "fig2b" in r:
            jb, jd = r["fig2b"].cost[-1], d.cost[-1]
            add(Claim("fig2d", "the final cost under switching (2d) is lower than under the "
                      "gradient law from the same start (2b)",
                      f"J(2d) = {_fmt_j(jd)} < J(2b) = {_fmt_j(jb)}", jd < jb))  # fmt: skip
    if all(n in r for n in COMPARISONS["fig3"]):
        J = {n: r[n].cost[-1] for n in COMPARISONS["fig3"]}
        best = J["fig2d"] <= min(J["fig2b"], J["fig2c"]) and abs(J["fig2d"] - J["fig2a"]) <= (
            0.01 * J["fig2a"]
        )
        add(Claim("fig3", "the switching law reaches the optimal solution: the lowest cost of "
                  "the three laws from one start, equal to the gradient law's from a good start",
                  "final J: " + ", ".join(f"{n[3:]} {_fmt_j(v)}" for n, v in J.items()), best,
                  "behaviour"))  # fmt: skip

    for name in ("fig4a", "fig4b"):
        if name in r:
            res = r[name]
            zero = res.cost[-1] <= ZERO_COST * res.cost[0]
            err = target_errors(res)
            add(Claim(name, "the final cost is ≈ 0", f"J {_fmt_j(res.cost[0])} → "
                      f"{_fmt_j(res.cost[-1])}", bool(zero)))  # fmt: skip
            add(Claim(name, "every target is covered", f"{int((err <= COVER_TOL).sum())}/"
                      f"{len(err)} covered; worst max E = {100 * err.max():.1f} % of the peak",
                      bool((err <= COVER_TOL).all())))  # fmt: skip
    if "fig4a" in r:
        res = r["fig4a"]
        p = plateau(res)
        falls = p is not None and res.cost[-1] <= ZERO_COST * p[2]
        text = "none" if p is None else (f"J ≈ {p[2]:.3g} from {p[0]:.1f} s to {p[1]:.1f} s "
                                         f"while agent {p[3]} alone uses the potential field "
                                         "(paper: 12–24 s); then J falls to "
                                         f"{_fmt_j(res.cost[-1])}")  # fmt: skip
        add(Claim("fig4a", "a plateau in the cost while one agent uses the potential field and "
                  "the others already cover their targets; then the cost falls again", text,
                  bool(p is not None and p[1] - p[0] >= 5.0 and falls), "behaviour"))  # fmt: skip
        gain, agent, w, holder, t = detour(res)
        cov = covered(res)
        add(Claim("fig4a", "although initially more agents go to the same target, full "
                  "assignment is achieved", f"agent {agent} first closes {gain:.1f} on target {w} "
                  f"(closest at {t:.1f} s), which agent {holder} takes; "
                  f"{int(cov.sum())}/{len(cov)} targets covered",
                  bool(gain >= 2.0 and cov.all()), "behaviour"))  # fmt: skip
    if "fig4b" in r:
        res = r["fig4b"]
        n = per_target(res, 1.5)
        add(Claim("fig4b", "two targets are covered by two agents each",
                  f"agents within 1.5 of each target: {n.tolist()}",
                  sorted(n.tolist()) == [1, 2, 2], "behaviour"))  # fmt: skip
    if "fig4c" in r:
        res = r["fig4c"]
        j, dist = nearest_targets(res)
        distinct = len(set(j.tolist())) == len(j)
        add(Claim("fig4c", "every agent ends on a distinct target",
                  f"targets {j.tolist()}, farthest agent {dist.max():.3f} from its target",
                  bool(distinct and dist.max() <= ON_TARGET)))  # fmt: skip
        add(Claim("fig4c", "the final cost stays above 0 (five agents cannot cover ten targets)",
                  f"J {_fmt_j(res.cost[0])} → {_fmt_j(res.cost[-1])}; "
                  f"{int(covered(res).sum())}/{len(res.target_task)} targets covered",
                  bool(res.cost[-1] > 0.1 * res.cost[0])))  # fmt: skip

    if "fig5" in r and "fig6" in r:
        j5, j6 = r["fig5"].cost[-1], r["fig6"].cost[-1]
        add(Claim("fig7", "the switching law ends with a lower cost than the potential-field law",
                  f"J(fig6, switching) = {_fmt_j(j6)} < J(fig5, potential) = {_fmt_j(j5)} "
                  f"({100 * (j5 - j6) / j5:.1f} % lower)", j6 < j5))  # fmt: skip
        d5, d6 = _ordinary_distances(r["fig5"]), _ordinary_distances(r["fig6"])
        add(Claim("fig5", "the agents get close to the targets, but not as close as under "
                  "switching", f"mean distance of the agents on ordinary targets to them: "
                  f"{d5.mean():.2f} (fig5) vs {d6.mean():.2f} (fig6)",
                  bool(d5.mean() > d6.mean()), "behaviour"))  # fmt: skip
    if "fig6" in r:
        res = r["fig6"]
        big = _largest_target(res)
        j, dist = nearest_targets(res)
        n_big = int(((j == big) & (dist <= 1.0)).sum())
        add(Claim("fig6", "two agents cover the large target",
                  f"{n_big} agents end within 1.0 of the large target",
                  n_big == 2, "behaviour"))  # fmt: skip
    return claims


def _ordinary_distances(result: Result) -> np.ndarray:
    """Distances of the agents whose nearest target is not the large one, to that target."""
    j, d = nearest_targets(result)
    return d[j != _largest_target(result)]


def _largest_target(result: Result) -> int:
    """Index of the target whose DF carries the most (Eq. 22's wider one in Example 2)."""
    widths = [getattr(tg.footprint, "sigma", 0.0) for _, tg in task_targets(result)]
    return int(np.argmax(widths))


# ------------------------------------------------------------------ report
def _choices(name: str) -> list[str]:
    """The items of the ``OUR CHOICES`` comment block of a bundled scenario file."""
    from ..mission.load import bundled_path

    lines, keep = [], False
    for line in bundled_path(name).read_text(encoding="utf-8").splitlines():
        if line.startswith("# OUR CHOICES"):
            keep = True
            continue
        if keep and not line.startswith("#"):
            break
        if keep:
            lines.append(line[2:] if line.startswith("# ") else line[1:])
    items: list[str] = []
    for line in lines:
        if line.startswith("* ") or not items:
            items.append(line)
        else:
            items[-1] += "\n" + line
    return [i.strip() for i in items if i.strip()]


def _item_label(item: str) -> str:
    """A choice item's subject: its text up to the first ':' or ';' (e.g. "Grid")."""
    head = item.lstrip("* ").split("\n")[0]
    cut = min((head.index(c) for c in ":;" if c in head), default=len(head))
    return head[:cut].strip()


def _setting(result: Result) -> str:
    sc = result.scenario
    g = sc.grid
    W = target_positions(result)
    gains = ", ".join(f"{k} = {v:g}" for k, v in result.gains()[0]["gains"].items())
    (x0, x1), (y0, y1) = g.bounds
    rows = [
        f"- law: **{result.law}**; gains: {gains}",
        f"- grid: [{x0:g}, {x1:g}] × [{y0:g}, {y1:g}], spacing {g.spacing:g} ({g.nx} × {g.ny} "
        f"cells); dt = {result.dt:g} s; {result.duration:g} s ({result.steps} steps, "
        f"{result.wall_time_s:.2f} s wall time)",
        "- agents start at: " + ", ".join(f"({x:g}, {y:g})" for x, y in result.positions[0]),
    ]
    if len(W):
        rows.append("- targets: " + ", ".join(f"({x:g}, {y:g})" for x, y in W))
    return "\n".join(rows)


_NOTES = {
    "fig2c": "With the Section 5 gains (γ_PF = 1, γ_D = 10⁻⁶) the potential field's kernel "
    "falls like 1/d², so each agent is held by the error nearest to it and the four spread "
    "over the disk; the paper's picture (all agents at the centre) needs a kernel that weighs "
    "the whole error: γ_PF = 0.1, γ_D = 1 (see the scenario file).",
    "fig4c": 'The paper also says of Fig. 4c that "all targets are covered"; that cannot be '
    "(five agents, ten targets whose DFs do not overlap, and it says itself that the final "
    'cost is > 0). We read it as "every agent covers a target".',
    "fig6": "The paper's text has four agents on four ordinary targets and two on the large "
    "one — six agents, while Example 2 has five. With five, we get three ordinary targets "
    "covered and two agents on the large one; three ordinary targets stay uncovered.",
    "fig7": "The gap is small: our potential-field law (Eq. 15 with γ_PF = 1, γ_D = 10⁻⁶) "
    "brings agents to within a few tenths of their targets, and the switching law wins only "
    "by putting them exactly on them (the uncovered targets pull the potential-field agents "
    "off). The paper's far larger gap is not reproduced.",
}


def write_report(
    out: Path, figures: list[str], results: Mapping[str, Result], claims: list[Claim]
) -> Path:
    """REPRODUCTION.md: per figure the scenario, our choices, each claim beside the measured
    value, and the pictures."""
    from ..output.io import write_atomic

    ok = all(c.holds for c in claims if c.kind == "claim")
    lines = [
        "# Reproduction of Niccolini, Pollini & Innocenti (JSAN 2014)",
        "",
        "Written by `dfswarm reproduce`. Each figure of the paper is a bundled scenario "
        "(`src/dfswarm/scenarios/<name>.toml`); the paper gives no target coordinates, gains "
        "α, grid or time step, so the files say what we chose and why (copied below).",
        "",
        "Definitions: a target is **covered** when max E over |q − w| < R (R: its DF's "
        f"radius) is ≤ {100 * COVER_TOL:g} % of its DF's peak; the cost is **≈ 0** when "
        f"J(T) ≤ {ZERO_COST:g} · J(0); an agent is **on** a target within {ON_TARGET:g} of it. "
        "*Claims* are the results the paper states (the tests require them); *behaviours* are "
        "how it describes the runs.",
        "",
        f"**Claims: {sum(c.holds for c in claims if c.kind == 'claim')}/"
        f"{sum(c.kind == 'claim' for c in claims)} hold; behaviours: "
        f"{sum(c.holds for c in claims if c.kind != 'claim')}/"
        f"{sum(c.kind != 'claim' for c in claims)}.**" + ("" if ok else " (SOME CLAIMS FAIL)"),
        "",
    ]
    seen: dict[str, str] = {}  # choice item -> first figure that stated it
    for f in figures:
        lines += [f"## {f}", ""]
        if f in COMPARISONS:
            lines.append("Cost curves of " + ", ".join(f"`{n}`" for n in COMPARISONS[f]) + ".")
        else:
            res = results[f]
            items = _choices(f)
            new = [i for i in items if i not in seen]
            old = sorted({seen[i] for i in items if i in seen})
            lines += [f"Scenario `{f}` — {res.scenario.notes.strip()}", "", _setting(res), ""]
            if new:
                lines += ["Our choices (from the scenario file):", "", "```text", *new, "```"]
            if old:
                where = [
                    f"{', '.join(_item_label(i) for i in items if seen.get(i) == o)} as in `{o}`"
                    for o in old
                ]
                lines += ["", "Other choices: " + "; ".join(where) + "."]
            seen.update({i: f for i in new})
        lines.append("")
        mine = [c for c in claims if c.figure == f]
        if mine:
            lines += ["| | paper | measured | |", "|---|---|---|---|"]
            for c in mine:
                verdict = "PASS" if c.holds else "FAIL"
                lines.append(f"| {c.kind} | {c.statement} | {c.measured} | **{verdict}** |")
            lines.append("")
        if f in _NOTES:
            lines += [f"Note: {_NOTES[f]}", ""]
        pics = [f"{f}/{f}.png"] + ([] if f in COMPARISONS else [f"{f}/figure.png"])
        lines += [f"![{f}]({pics[0]})", ""]
        if len(pics) > 1:
            lines += [f"Run data: [`{f}/summary.json`]({f}/summary.json), "
                      f"[`{f}/trajectory.nc`]({f}/trajectory.nc), "
                      f"[overview figure]({pics[1]}).", ""]  # fmt: skip
    text = "\n".join(lines)
    return write_atomic(out / REPORT, lambda p: _write(p, text))


def _write(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def reproduce(
    names: list[str] | None,
    out: Path,
    *,
    quiet: bool = False,
    progress: Callable[[str], Callable[[int, int], None] | None] | None = None,
) -> Path:
    """Run the figures asked for (None or ["all"]: every one), save each run under
    ``out/<name>/`` with its paper-style picture ``<name>.png``, and write ``out/REPRODUCTION.md``.
    Returns the report's path. Unless ``quiet``, a line on stderr says what each stage does;
    ``progress(label)`` may return a ``(step, steps)`` callback for each run."""
    from ..output.plot import save_figure
    from .figures import comparison_figure, scenario_figure

    figures = figure_names(names)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        if not quiet:
            print(msg, file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    results = run_scenarios(scenarios_for(figures), log, None if quiet else progress)
    for k, (name, res) in enumerate(results.items()):
        log(f"{name}: writing its run and pictures ({k + 1}/{len(results)}) ...")
        res.save(out / name)
        fig = scenario_figure(name, res)
        save_figure(fig, out / name / f"{name}.png")
    for f in figures:
        if f in COMPARISONS:
            log(f"{f}: drawing the comparison of {', '.join(COMPARISONS[f])} ...")
            (out / f).mkdir(exist_ok=True)
            save_figure(comparison_figure(f, results), out / f / f"{f}.png")
            runs = ", ".join(f"../{r}/" for r in COMPARISONS[f])
            (out / f / "README.md").write_text(
                f"{f}.png compares the cost curves of the runs in {runs}; "
                "this figure has no run of its own.\n",
                encoding="utf-8",
            )
    log("checking the paper's claims and writing REPRODUCTION.md ...")
    claims = check_claims(results)
    wanted = set(figures)
    claims = [c for c in claims if c.figure in wanted]
    report = write_report(out, figures, results, claims)
    log(f"{len(results)} runs, {time.perf_counter() - t0:.1f} s")  # the caller names the report
    return report
