""":func:`check_footprint`: the contract of :class:`dfswarm.Footprint`."""

from __future__ import annotations

import math

import numpy as np

from ..core.altitude import AltitudeFootprint
from ..core.binding import Slot
from ..core.engine import Engine
from ..core.footprints import NO_KERNEL, Footprint, GaussianFootprint, kernel_code
from ..core.grid import Grid
from ..core.tasks import Target, Task
from .checks import Checks, refuses_bad_values, unchanged


def check_footprint(fp: Footprint, *, seed: int = 0) -> list[str]:
    """Check a footprint against its contract; returns the names of the checks that passed,
    raises :class:`~dfswarm.testing.ConformanceError` at the first that does not:

    * ``support`` — a finite positive radius;
    * ``evaluate`` — four finite arrays of the offsets' shape, values >= 0, inputs untouched,
      the same answer twice; ∂D/∂θ = 0 unless ``oriented``;
    * ``zero beyond support`` — value and derivatives 0 past ``support`` (to 1e-15 of their
      largest value: an untruncated Gaussian is cut where it is below that);
    * ``pose derivatives`` — (∂D/∂p_x, ∂D/∂p_y, ∂D/∂θ) against central finite differences of
      the value (points within a step of a kink or an edge are left out: at least 80 % agree);
    * ``-dJ/dp`` — the gradient the laws read (:meth:`FieldState.local`) against central
      finite differences of the cost J (Eq. 7) on a grid, on both backends (and −∂J/∂θ for an
      oriented DF);
    * ``fast = reference`` — the fast backend (its compiled kernel, or the NumPy window path
      for a footprint without one) against the dense reference: D on the grid, −∂J/∂p,
      −∂J/∂θ, ∫D_i and C_i^R, for agents inside the domain and across its edge;
    * ``declared parameters`` — a bound a parameter declares is refused by the constructor;
    * ``altitude derivative`` — for a DF that depends on altitude
      (:class:`dfswarm.core.altitude.AltitudeFootprint`): ∂D/∂z of ``evaluate_z`` against
      central finite differences of the value in z, at three altitudes.
    """
    checks = Checks(type(fp).__name__)
    rng = np.random.default_rng(seed)
    supp = _support(fp, checks)
    _evaluate(fp, supp, rng, checks)
    _beyond_support(fp, supp, checks)
    _pose_derivatives(fp, supp, rng, checks)
    h = supp / 12.0
    grid = Grid(((-3.0 * supp, 3.0 * supp), (-3.0 * supp, 3.0 * supp)), h)
    for backend in ("fast", "reference"):
        _cost_gradient(fp, grid, backend, rng, checks)
    _fast_is_reference(fp, grid, rng, checks)
    refuses_bad_values(type(fp), fp, checks, "declared parameters")
    checks.ok("declared parameters")
    if isinstance(fp, AltitudeFootprint):
        _altitude_derivative(fp, rng, checks)
    return checks.passed


def _altitude_derivative(fp: AltitudeFootprint, rng, checks: Checks) -> None:
    c = "altitude derivative"
    for z in (0.6 * fp.ref_altitude, fp.ref_altitude, 1.7 * fp.ref_altitude):
        supp = float(fp.at(z).support)
        o = rng.uniform(-supp, supp, (400, 2))
        h = 1e-6 * z
        v, *_, dz = fp.evaluate_z(o[:, 0], o[:, 1], z, 0.4)
        up, down = (fp.evaluate_z(o[:, 0], o[:, 1], z + s, 0.4)[0] for s in (h, -h))
        f = (up - down) / (2 * h)
        tol = 1e-4 * max(float(np.abs(f).max(initial=0.0)), float(np.abs(dz).max()), 1e-300)
        smooth = np.abs(up - 2 * v + down) <= tol * h  # away from a ramp's kinks
        checks.that(c, smooth.mean() >= 0.8, f"D is not smooth in z at z = {z:g}")
        bad = smooth & (np.abs(f - dz) > tol)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            checks.fail(c, f"∂D/∂z = {dz[i]:.6g} at z = {z:g}, offset {tuple(np.round(o[i], 4))};"
                           f" finite differences give {f[i]:.6g}")  # fmt: skip
    checks.ok(c)


def path_of(fp: Footprint) -> str:
    """How the fast backend computes ``fp``: its compiled kernel, or the NumPy window path."""
    return "NumPy window path" if kernel_code(fp) == NO_KERNEL else "compiled kernel"


def _support(fp: Footprint, checks: Checks) -> float:
    try:
        supp = float(fp.support)
    except Exception as exc:
        checks.fail("support", f"raised {type(exc).__name__}: {exc}")
    checks.that("support", math.isfinite(supp) and supp > 0, f"must be finite > 0 (got {supp})")
    checks.ok("support")
    return supp


def _evaluate(fp: Footprint, supp: float, rng, checks: Checks) -> None:
    c = "evaluate"
    ox, oy = rng.uniform(-1.2 * supp, 1.2 * supp, (2, 7, 11))
    keep = (ox.copy(), oy.copy())
    out = fp.evaluate(ox, oy, 0.3)
    checks.that(c, len(out) == 4, f"returned {len(out)} arrays, expected 4 (D, ∂x, ∂y, ∂θ)")
    for name, a in zip(("D", "∂D/∂p_x", "∂D/∂p_y", "∂D/∂θ"), out, strict=True):
        a = np.asarray(a)
        checks.that(c, a.shape == ox.shape, f"{name} has shape {a.shape}, expected {ox.shape}")
        checks.that(c, np.isfinite(a).all(), f"{name} is not finite")
    checks.that(c, (np.asarray(out[0]) >= 0).all(), "a DF value is negative (a capability)")
    checks.that(c, unchanged(keep, (ox, oy)), "changed its input offsets")
    again = fp.evaluate(ox, oy, 0.3)
    same = all(np.array_equal(a, b) for a, b in zip(out, again, strict=True))
    checks.that(c, same, "gave another answer to the same question (not pure)")
    if not fp.oriented:
        checks.that(c, not np.any(out[3]), "∂D/∂θ ≠ 0 although the footprint is not oriented")
    checks.ok(c)


def _beyond_support(fp: Footprint, supp: float, checks: Checks) -> None:
    ang = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    r = supp * np.array([1.0 + 1e-9, 1.01, 1.2, 2.0])
    R, A = np.meshgrid(r, ang)
    inside = fp.evaluate(np.linspace(-supp, supp, 101), np.zeros(101), 0.0)
    scale = max(float(np.abs(np.asarray(a)).max()) for a in inside)
    for th in (0.0, 1.1, -2.5):
        out = fp.evaluate(R * np.cos(A), R * np.sin(A), th)
        top = max(float(np.abs(np.asarray(a)).max()) for a in out)
        if top > 1e-15 * scale:
            checks.fail(
                "zero beyond support",
                f"|value or derivative| reaches {top:.3g} past "
                f"the support {supp:g} (at most 1e-15 of the peak {scale:.3g})",
            )
    checks.ok("zero beyond support")


def _pose_derivatives(fp: Footprint, supp: float, rng, checks: Checks) -> None:
    c = "pose derivatives"
    o = rng.uniform(-supp, supp, (400, 2))
    th = 0.4
    h = 1e-6 * supp
    _, dx, dy, dth = (np.asarray(a, float) for a in fp.evaluate(o[:, 0], o[:, 1], th))
    scale = max(float(np.abs(np.concatenate([dx, dy])).max()), 1e-300)
    # moving the agent by +h moves the offset q − p by −h
    fd = [
        (fp.evaluate(o[:, 0] - h, o[:, 1], th)[0] - fp.evaluate(o[:, 0] + h, o[:, 1], th)[0]),
        (fp.evaluate(o[:, 0], o[:, 1] - h, th)[0] - fp.evaluate(o[:, 0], o[:, 1] + h, th)[0]),
        (fp.evaluate(o[:, 0], o[:, 1], th + h)[0] - fp.evaluate(o[:, 0], o[:, 1], th - h)[0]),
    ]
    for name, got, f in zip(("∂D/∂p_x", "∂D/∂p_y", "∂D/∂θ"), (dx, dy, dth), fd, strict=True):
        f = np.asarray(f, float) / (2 * h)
        tol = 1e-4 * max(scale, float(np.abs(f).max(initial=0.0)))
        agree = np.abs(f - got) <= tol
        live = (np.abs(got) > tol) | (np.abs(f) > tol)  # where there is something to compare
        share = float(agree[live].mean()) if live.any() else 1.0
        if share < 0.8:
            i = int(np.flatnonzero(live & ~agree)[0])
            where = tuple(np.round(o[i], 4))
            checks.fail(c, f"{name} = {got[i]:.6g} at offset {where}, finite differences "
                           f"give {f[i]:.6g} ({share:.0%} of the points agree)")  # fmt: skip
    checks.ok(c)


def _engine(fp: Footprint, grid: Grid, backend: str, target: Footprint, n: int) -> Engine:
    task = Task("t", [Target(target, (0.0, 0.0))])
    eng = Engine(grid, [task], backend=backend)
    eng.bind([Slot(a, 0, fp) for a in range(n)])
    return eng


def _cost_gradient(fp: Footprint, grid: Grid, backend: str, rng, checks: Checks) -> None:
    """−∂J/∂p (and −∂J/∂θ) of one agent against central differences of J, at a pose where no
    cell's value jumps within the difference step (a discontinuity of D, such as a Gaussian's
    cut, makes J jump there)."""
    c = f"-dJ/dp ({backend})"
    supp = float(fp.support)
    target = GaussianFootprint(1.5 * fp.peak, 0.7 * supp, None)  # smooth demand near the agent
    eng = _engine(fp, grid, backend, target, 1)
    h = 1e-4 * grid.dx
    X, Y = eng.mesh()
    for _ in range(25):
        p = rng.uniform(-0.6 * supp, 0.6 * supp, 2)
        th = float(rng.uniform(-np.pi, np.pi))
        moves = [(h, 0.0, 0.0), (0.0, h, 0.0)] + ([(0.0, 0.0, h)] if fp.oriented else [])
        smooth = True
        for mx, my, mt in moves:
            a = fp.evaluate(X - (p[0] + mx), Y - (p[1] + my), th + mt)
            b = fp.evaluate(X - (p[0] - mx), Y - (p[1] - my), th - mt)
            dv = np.abs(np.asarray(a[0]) - np.asarray(b[0]))
            slope = max(np.abs(np.asarray(d)).max() for d in (*a[1:], *b[1:]))
            if dv.max(initial=0.0) > 10.0 * 2 * h * max(slope, 1e-300) + 1e-13:
                smooth = False
        if smooth:
            break
    else:
        checks.fail(c, "found no pose where D is continuous within the step (25 tries)")

    def cost(q, t):
        return eng.evaluate(np.array([q]), np.array([t]), 0.0).cost

    fs = eng.evaluate(np.array([p]), np.array([th]), 0.0)
    loc = fs.local(np.array([0]))
    ex, ey = np.array([h, 0.0]), np.array([0.0, h])
    fd = np.array([cost(p + ex, th) - cost(p - ex, th),
                   cost(p + ey, th) - cost(p - ey, th)]) / (2 * h)  # fmt: skip
    checks.that(c, np.abs(fd).max() > 0, "J does not change with the agent's position here")
    checks.close(c, loc.descent[0], -fd, rtol=2e-3, atol=2e-4 * float(np.abs(fd).max()),
                 what="−∂J/∂p against finite differences of J")  # fmt: skip
    if fp.oriented:
        fdt = (cost(p, th + h) - cost(p, th - h)) / (2 * h)
        checks.close(c, loc.descent_heading[0], -fdt, rtol=2e-3,
                     atol=2e-4 * max(abs(fdt), float(np.abs(fd).max())),
                     what="−∂J/∂θ against finite differences of J")  # fmt: skip
    checks.ok(c)


def _fast_is_reference(fp: Footprint, grid: Grid, rng, checks: Checks) -> None:
    c = f"fast = reference ({path_of(fp)})"
    supp = float(fp.support)
    (x0, x1), (y0, y1) = grid.bounds
    inside = rng.uniform(-2.0 * supp, 2.0 * supp, (5, 2))
    edge = np.array([[x0 + 0.3 * supp, 0.2 * supp], [0.1, y1 - 0.2 * supp], [x1, y0]])
    pos = np.concatenate([inside, edge])
    th = rng.uniform(-np.pi, np.pi, len(pos))
    target = GaussianFootprint(2.0 * fp.peak, supp, None)
    out: list[tuple] = []
    for backend in ("fast", "reference"):
        eng = _engine(fp, grid, backend, target, len(pos))
        fs = eng.evaluate(pos, th, 0.0)
        loc = fs.local(np.arange(len(pos)), supp)
        out.append((fs.current[0], fs.cost, *loc))
    peak = max(float(np.abs(out[1][0]).max()), 1e-300)
    names = ("D on the grid", "J", "−∂J/∂p", "−∂J/∂θ", "∫D_i", "C_i^R")
    for name, got, want in zip(names, out[0], out[1], strict=True):
        scale = max(float(np.abs(want).max()), peak * grid.cell_area)
        checks.close(c, got, want, rtol=1e-9, atol=1e-11 * scale, what=name)
    checks.ok(c)
