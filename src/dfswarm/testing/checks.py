"""What the conformance checks share: the error they raise, the record of what ran, and the
small missions they build around a plug-in."""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from ..core.footprints import Footprint, GaussianFootprint
from ..core.grid import Grid
from ..core.params import params_of, problem
from ..core.registry import Registry
from ..core.tasks import Target, Task
from ..sim.scenario import AgentGroup, Scenario


class ConformanceError(AssertionError):
    """A plug-in that breaks its contract (one line: ``check: what was found``)."""


class Checks:
    """The checks run so far on one plug-in (``what``: its name in messages)."""

    def __init__(self, what: str) -> None:
        self.what = what
        self.passed: list[str] = []

    def fail(self, check: str, message: str) -> None:
        raise ConformanceError(f"{self.what}: {check}: {message}")

    def ok(self, check: str) -> None:
        self.passed.append(check)

    def that(self, check: str, condition: Any, message: str) -> None:
        if not bool(condition):
            self.fail(check, message)

    def close(self, check: str, got, want, *, rtol: float, atol: float, what: str) -> None:
        """``got`` ≈ ``want`` elementwise (NaN nowhere), else a failure with the worst gap."""
        got, want = np.asarray(got, float), np.asarray(want, float)
        if got.shape != want.shape:
            self.fail(check, f"{what}: shape {got.shape}, expected {want.shape}")
        if not np.isfinite(got).all():
            self.fail(check, f"{what}: not finite ({int((~np.isfinite(got)).sum())} entries)")
        gap = np.abs(got - want)
        bad = gap > atol + rtol * np.abs(want)
        if bad.any():
            i = np.unravel_index(int(np.argmax(np.where(bad, gap, -1.0))), gap.shape)
            self.fail(check, f"{what}: {float(got[i]):.6g} against {float(want[i]):.6g} at "
                             f"{tuple(int(k) for k in i)} (gap {float(gap[i]):.3g})")  # fmt: skip


def unchanged(before: Sequence[np.ndarray], after: Sequence[np.ndarray]) -> bool:
    """Whether arrays still hold what their copies ``before`` hold (NaN equal to NaN)."""
    return all(np.array_equal(a, b, equal_nan=True) for a, b in zip(before, after, strict=True))


def refuses_bad_values(cls: type, obj: Any, checks: Checks, check: str) -> None:
    """For each declared parameter with a bound, a value beyond it must be refused by the
    constructor (ValueError), as the mission file refuses it."""
    if not dataclasses.is_dataclass(obj):
        return
    for p in params_of(cls):
        b = p.bounds
        lower = b.gt if b.gt is not None else b.ge
        bad: float | str | None = None
        if lower is not None:
            bad = lower - 1.0
        elif b.choices:
            bad = "\0not-a-choice"
        if bad is None or problem(p, bad) is None:
            continue
        try:
            dataclasses.replace(obj, **{p.name: bad})  # type: ignore[type-var]
        except ValueError:
            continue
        except TypeError as exc:
            checks.fail(check, f"{p.name} = {bad!r}: TypeError instead of ValueError ({exc})")
        checks.fail(check, f"{p.name} = {bad!r} violates its declared bound but was accepted")


def rebuilt_equal(obj: Any, build: Callable[[dict[str, Any]], Any], checks: Checks,
                  check: str) -> None:  # fmt: skip
    """A dataclass plug-in rebuilt from its declared parameters equals itself."""
    if not dataclasses.is_dataclass(obj):
        return
    values = {p.name: getattr(obj, p.name) for p in params_of(type(obj))}
    try:
        again = build(values)
    except (TypeError, ValueError) as exc:
        checks.fail(check, f"cannot be rebuilt from its declared parameters ({exc})")
    checks.that(check, again == obj, f"rebuilt from its parameters {values} it differs")


@contextlib.contextmanager
def isolated_registries() -> Iterator[None]:
    """Plug-ins registered inside the ``with`` block are forgotten when it ends (the
    registries are process-wide: a test that registers a shape should not leave it behind)."""
    from ..core.altitude import FOOTPRINTS  # the altitude shapes registered before the snapshot
    from ..sim.dynamics import VEHICLES
    from ..sim.information import KNOWLEDGE
    from ..sim.laws import LAWS
    from ..sim.safety import SAFETY_FILTERS

    registries: tuple[Registry[Any], ...] = (FOOTPRINTS, LAWS, VEHICLES, KNOWLEDGE,
                                             SAFETY_FILTERS)  # fmt: skip
    saved = [r.snapshot() for r in registries]
    try:
        yield
    finally:
        for r, snap in zip(registries, saved, strict=True):
            r.restore(snap)


# --------------------------------------------------------------------------- small missions
BOX = ((-4.0, 4.0), (-4.0, 4.0))
TARGETS = [(-2.0, 2.0), (2.0, -1.5), (0.5, 0.5), (2.2, 2.2)]
START = [[-2.3, 1.8], [1.8, -1.2], [-3.0, -3.2], [3.1, -3.3], [0.2, 3.4], [-0.5, -0.4],
         [0.9, 0.7]]  # fmt: skip


def mission(
    footprint: Footprint | None = None,
    *,
    law: Any = None,
    vehicle: Any = None,
    communication: Any = None,
    spacing: float = 0.1,
    positions: Sequence[Sequence[float]] = START,
    duration: float = 0.25,
) -> Scenario:
    """A small single-task mission: four targets, agents on some and far from others (both
    modes of the switching law occur), Gaussian DFs unless ``footprint`` is given."""
    fp = footprint if footprint is not None else GaussianFootprint(1.0, 0.6, 1.2)
    task = Task("t", [Target(GaussianFootprint(1.0, 0.6, 1.2), p) for p in TARGETS])
    group = AgentGroup(np.array(positions, float), fp, vehicle=vehicle)
    kw: dict[str, Any] = {} if law is None else {"law": law}
    return Scenario(Grid(BOX, spacing), [group], [task], dt=0.05, duration=duration,
                    communication=communication, name="conformance", **kw)  # fmt: skip
