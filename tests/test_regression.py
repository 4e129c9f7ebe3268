"""Every bundled scenario against its recorded run (tests/fixtures/bundled_runs.npz, recorded
on an Intel Xeon), with checks that hold on any x86-64 processor and still catch a real change.

Why not exact floats: the compiled kernels sum with ``reassoc`` (their SIMD width depends on
the processor) and NumPy's ``exp`` dispatches on it too, so the last bits of a step differ from
one processor to another. Measured on 2026-12-16, each bundled run against the Xeon's record:

* on an AMD EPYC (AVX2) and on the same EPYC with ``NUMBA_CPU_NAME=generic`` (SSE2), every
  run but two stays within 3e-13 of the record in positions and costs; ``fig5``'s headings
  differ by 4.5e-8 (a heading follows the direction of the agent's velocity, which is ill-
  conditioned where the velocity nearly vanishes; its positions agree to 6e-15);
* ``relay`` (gossip over a lossy graph, 60 agents) and ``safety`` (a QP filter on 100 agents
  packed at their minimum separation) are chaotic: their positions differ by 1e-7 and 2.4e-4
  across those three builds, and an initial perturbation of 1e-12 grows to 8e-6 and 1.5e-4,
  one of 1e-9 to 0.13 and 1.2 units. What they keep under a 1e-9 perturbation (three seeds),
  against what a real change of 1 % in a gain moves (``test_a_real_change_is_caught``):

  =========  ==========================  ===================  =================================
  run        cost(t), every sample        final cost           a 1 % change
  =========  ==========================  ===================  =================================
  relay      ≤ 7.3e-5·J(0)               ≤ 4.7e-6·J(0)        γ: 4.1e-2 and 2.3e-4·J(0)
  safety     ≤ 2.3e-6·J(0)               ≤ 6.5e-9·J(0)        β: 3.1e-5 and 8.3e-7·J(0)
  =========  ==========================  ===================  =================================

  and at most 1 of 1,980 recorded modes different, the statuses and the minimum separation
  unchanged. (In ``safety`` every agent is in potential-field mode at its speed limit, so α and
  γ change nothing there; β, the filter's decay and the speed limit do.)

So a *smooth* run is compared to 1e-9 (3,000× the spread measured across processors, and a
real change of a law, a kernel or a gain moves it by far more: see the last test), and a
*chaotic* run by those invariants, with the margins stated in ``CHAOTIC``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

import dfswarm as dfs
from dfswarm.output import metrics

FIXTURES = np.load(Path(__file__).parent / "fixtures" / "bundled_runs.npz")
NAMES = sorted({k.split("/")[0] for k in FIXTURES.files})
FLOAT = ("time", "positions", "headings", "cost", "task_cost", "target_positions")
SMOOTH_TOL = 1e-9
# per scenario and record: the measured spread across processors was 4.5e-8 (module docstring)
LOOSER = {("fig5", "headings"): 1e-6}


@dataclass(frozen=True)
class Chaotic:
    """Invariants of a chaotic run, as fractions of J(0) and of the recorded modes."""

    cost_every_sample: float = 1e-3  # measured ≤ 7.3e-5 under a 1e-9 perturbation
    final_cost: float = 1e-4  # measured ≤ 4.7e-6
    modes_differing: float = 0.01  # measured ≤ 1 / 1,980
    coverage: float = 1e-3  # measured ≤ 1.3e-4 (metrics.coverage, a fraction of demand)


CHAOTIC = {
    "relay": Chaotic(),
    # a smoother cost: agents held at their separation and speed limit (measured above)
    "safety": Chaotic(cost_every_sample=1e-5, final_cost=1e-7),
    # eight drones leaving one launch site choose among crowds and targets: under a 1e-9 m
    # perturbation (three seeds) cost(t) moved by up to 8.7e-3·J(0), the final cost by
    # 6.0e-3·J(0), 1.0 % of the modes and the coverage by 2.9e-2 (measured 2026-12, EPYC)
    "survey": Chaotic(cost_every_sample=2e-2, final_cost=2e-2, modes_differing=0.02, coverage=0.06),
}


def _record(name: str) -> dict[str, np.ndarray]:
    return {k.split("/", 1)[1]: FIXTURES[k] for k in FIXTURES.files if k.startswith(name + "/")}


def differences(name: str, res: dfs.Result, rec: dict[str, np.ndarray]) -> list[str]:
    """What keeps ``res`` from matching the record ``rec`` of scenario ``name`` (empty: it
    matches)."""
    bad: list[str] = []
    for key in ("status", "membership"):
        if not np.array_equal(getattr(res, key), rec[key]):
            bad.append(f"{key} differs")
    if res.time.shape != rec["time"].shape:
        return [*bad, f"{len(res.time)} samples instead of {len(rec['time'])}"]
    chaos = CHAOTIC.get(name)
    if chaos is None:
        if not np.array_equal(res.mode, rec["mode"]):
            bad.append(f"{int((res.mode != rec['mode']).sum())} modes differ")
        for key in FLOAT:
            tol = LOOSER.get((name, key), SMOOTH_TOL)
            a, b = getattr(res, key), rec[key]
            if a.shape != b.shape or not np.allclose(a, b, rtol=tol, atol=tol, equal_nan=True):
                d = np.nanmax(np.abs(a - b)) if a.shape == b.shape else "shape"
                bad.append(f"{key} differs by {d} (tolerance {tol:g})")
        return bad
    j0 = float(rec["cost"][0])
    if not np.array_equal(np.isnan(res.positions), np.isnan(rec["positions"])):
        bad.append("agents present at other samples")
    if np.max(np.abs(res.cost - rec["cost"])) > chaos.cost_every_sample * j0:
        bad.append(f"cost(t) differs by {np.max(np.abs(res.cost - rec['cost'])) / j0:.2e}·J(0)")
    if abs(res.cost[-1] - rec["cost"][-1]) > chaos.final_cost * j0:
        bad.append(f"final cost differs by {abs(res.cost[-1] - rec['cost'][-1]) / j0:.2e}·J(0)")
    share = float(np.mean(res.mode != rec["mode"]))
    if share > chaos.modes_differing:
        bad.append(f"{share:.2%} of the modes differ")
    recorded = replace(res, positions=rec["positions"], cost=rec["cost"], mode=rec["mode"])
    cov, cov0 = metrics.coverage(res), metrics.coverage(recorded)
    if abs(cov - cov0) > chaos.coverage:
        bad.append(f"coverage {cov:.6f} instead of {cov0:.6f}")
    safety = res.scenario.safety
    if safety is not None and safety.min_separation > 0:
        sep = metrics.min_separation(res)
        if sep < safety.min_separation - 1e-9:
            bad.append(f"minimum separation {sep} < {safety.min_separation}")
    return bad


def test_every_bundled_scenario_has_a_fixture():
    assert set(NAMES) == set(dfs.bundled_scenarios())


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_bundled_run_matches_fixture(name):
    res = dfs.simulate(dfs.load_scenario(name))
    assert differences(name, res, _record(name)) == []


@pytest.mark.parametrize(
    ("name", "change"),
    [
        ("fig4a", {"alpha": 1 + 1e-6}),  # smooth: a gain changed by one part in a million
        ("relay", {"gamma": 0.4 * 1.01}),  # chaotic: a gain changed by one per cent
        ("safety", {"beta": 10 * 1.01}),
    ],
)
@pytest.mark.slow
def test_a_real_change_is_caught(name, change):
    """The tolerances are loose enough for any processor and tight enough for a real change."""
    sim = dfs.Simulator(dfs.load_scenario(name))
    sim.set_gains(**change)
    res = dfs.simulate(sim.scenario, simulator=sim)
    assert differences(name, res, _record(name)) != []
