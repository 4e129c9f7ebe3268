"""Descriptor-function shapes (agent DFs, Eq. 3, 19, 22): value, ∂/∂p and support.

A footprint is evaluated at offsets ``o = q − p`` from the agent position ``p`` (and, for an
oriented footprint, at the agent heading θ). ``evaluate`` returns the value and its derivatives
with respect to the agent's pose: ``(D, ∂D/∂p_x, ∂D/∂p_y, ∂D/∂θ)``. Each footprint also states
its *support*: the radius beyond which value and derivatives vanish. An untruncated Gaussian has
no support in theory; numerically it is cut at 6.1 σ, where e^(−d²/σ²) < 1e−16 of the peak, so
results are exact to double precision while work stays local.

The three built-in shapes have compiled kernels (:mod:`dfswarm.core.kernels`, ``splat`` and
``estimate``), which read a flat ``params`` vector and dispatch on the named code ``kind``
(:data:`GAUSSIAN`, :data:`DISK`, :data:`RASTER`). Any other footprint — a user's subclass, or
a subclass of a built-in that changes what it computes — has no kernel (:func:`kernel_code`
gives :data:`NO_KERNEL`) and the fast backend evaluates it with its own ``evaluate`` over each
agent's window (:mod:`dfswarm.core.window`): never a kernel written for another shape.

Shapes a mission file can name (``shape = "gaussian"``) are registered in :data:`FOOTPRINTS`
with :func:`register_footprint`; a new shape is one class and one call (see
docs/guide/extending.md).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np

from .limits import LENGTH, LEVEL
from .params import Bounds, Param, check_params, param, params_of
from .registry import Registry

# the compiled kernels' codes (core/kernels.py, splat.py, estimate.py dispatch on these names)
GAUSSIAN, DISK, RASTER = 0, 1, 2
NO_KERNEL = -1  # no compiled kernel: the fast backend evaluates the footprint in NumPy
_GAUSS_CUT = 6.1  # e^(-6.1²) ≈ 4e-17: beyond this an untruncated Gaussian is zero in float64

Derivatives = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class Footprint(ABC):
    """Interface of an agent descriptor function.

    A subclass states its ``support`` and ``evaluate``s the DF and its pose derivatives at
    offsets; ``params`` is what the compiled kernels read (a footprint without a kernel may
    return any vector: its ``params(spacing)[3]`` is not read, ``support`` is). ``kind`` is the
    compiled kernel's code, meaningful only for the built-in classes (:func:`kernel_code`).
    """

    kind: ClassVar[int] = NO_KERNEL
    oriented: bool = False

    @property
    @abstractmethod
    def support(self) -> float:
        """Radius beyond which the value and all derivatives are zero."""

    @abstractmethod
    def evaluate(self, ox: np.ndarray, oy: np.ndarray, heading: float = 0.0) -> Derivatives:
        """Value and pose derivatives at offsets ``(ox, oy) = q − p``."""

    def params(self, spacing: float) -> np.ndarray:
        """Flat parameter vector for the compiled kernels (``spacing``: the grid cell size);
        entry 3 is the support on that grid."""
        return np.array([0.0, 0.0, 0.0, self.resolve(spacing).support])

    def raster_values(self) -> np.ndarray:
        """The raster's pixel values (a raster footprint's; a 1 × 1 zero for the others)."""
        return np.zeros((1, 1))

    def resolve(self, spacing: float) -> Footprint:
        """This footprint with any grid-dependent default fixed for a grid of ``spacing``."""
        return self

    @property
    def peak(self) -> float:
        """Largest value of the DF (used to judge whether a target is covered)."""
        return float(np.max(self.evaluate(np.zeros(1), np.zeros(1))[0]))

    def on_grid(self, grid, position, heading: float = 0.0) -> np.ndarray:
        """The DF of an agent at ``position`` sampled on every cell of ``grid`` (dense)."""
        X, Y = grid.mesh()
        return self.evaluate(X - position[0], Y - position[1], heading)[0]


@dataclass(frozen=True)
class GaussianFootprint(Footprint):
    """``a·exp(−|q−p|²/σ²)`` for ``|q−p| < radius`` (Eq. 19; Eq. 22 is σ² → 1.8 σ²)."""

    amplitude: float = param(1.0, gt=0, doc="Peak value of the DF.", limit=LEVEL)
    sigma: float = param(
        1.0, gt=0, required=True, doc="Width σ of exp(−d²/σ²) (Eq. 19) [length].", limit=LENGTH
    )
    radius: float | None = param(
        None, gt=0, doc="Truncation radius (omitted: untruncated) [length].", limit=LENGTH
    )
    kind: ClassVar[int] = GAUSSIAN

    def __post_init__(self) -> None:
        check_params(self)

    @property
    def support(self) -> float:
        """Radius beyond which the DF and its derivatives are zero: the truncation radius, or
        6.1 σ."""
        cut = _GAUSS_CUT * self.sigma
        return cut if self.radius is None else min(self.radius, cut)

    def evaluate(self, ox, oy, heading: float = 0.0) -> Derivatives:
        """Value and pose derivatives ``(v, ∂v/∂x, ∂v/∂y, ∂v/∂θ)`` at offsets ``(ox, oy) = q
        − p``."""
        ox, oy = np.asarray(ox, float), np.asarray(oy, float)
        d2 = ox * ox + oy * oy
        v = self.amplitude * np.exp(-d2 / self.sigma**2)
        if self.radius is not None:
            v = np.where(d2 < self.radius**2, v, 0.0)
        k = 2.0 / self.sigma**2
        return v, v * k * ox, v * k * oy, np.zeros_like(v)

    def integral(self) -> float:
        """∫_{R²} D dq = π σ² a (1 − e^(−R²/σ²)), the analytic total capability."""
        tail = 0.0 if self.radius is None else math.exp(-((self.radius / self.sigma) ** 2))
        return math.pi * self.sigma**2 * self.amplitude * (1.0 - tail)

    def params(self, spacing: float) -> np.ndarray:
        """``[amplitude, sigma, radius, support]`` for the compiled kernels."""
        r = math.inf if self.radius is None else self.radius
        return np.array([self.amplitude, self.sigma, r, self.support])

    @property
    def peak(self) -> float:
        """The amplitude: the DF's value at its centre."""
        return self.amplitude


@dataclass(frozen=True)
class DiskFootprint(Footprint):
    """A uniform disk ``a·[|q−p| < r]`` with an edge ramp of width ``edge``.

    The ramp (``a·clip((r − d)/edge + ½, 0, 1)``) is the cell-area fraction of an ideal disk's
    edge; its derivative is the disk's boundary term, without which the gradient law could not
    move a uniform footprint at all. ``edge=None`` uses the grid cell size.
    """

    amplitude: float = param(1.0, gt=0, doc="Value of the DF inside the disk.", limit=LEVEL)
    radius: float = param(1.0, gt=0, required=True, doc="The disk's radius [length].", limit=LENGTH)
    edge: float | None = param(
        None,
        gt=0,
        doc="Width of the edge ramp that gives the disk a gradient (default: one cell) [length].",
        limit=LENGTH,
    )
    kind: ClassVar[int] = DISK

    def __post_init__(self) -> None:
        check_params(self)

    def _edge(self) -> float:
        return self.edge if self.edge is not None else self.radius / 20.0

    def resolve(self, spacing: float) -> DiskFootprint:
        """This disk with its edge ramp fixed: ``edge`` if given, else the grid's ``spacing``."""
        return self if self.edge is not None else replace(self, edge=float(spacing))

    @property
    def support(self) -> float:
        """The radius plus half the edge ramp: the DF is zero beyond it."""
        return self.radius + 0.5 * self._edge()

    def evaluate(self, ox, oy, heading: float = 0.0) -> Derivatives:
        """Value and pose derivatives at offsets ``(ox, oy) = q − p`` (the ramp gives the
        gradient)."""
        w = self._edge()
        ox, oy = np.asarray(ox, float), np.asarray(oy, float)
        d = np.hypot(ox, oy)
        v = self.amplitude * np.clip((self.radius - d) / w + 0.5, 0.0, 1.0)
        ramp = np.abs(d - self.radius) < 0.5 * w
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(ramp & (d > 0), self.amplitude / (w * np.where(d > 0, d, 1.0)), 0.0)
        return v, s * ox, s * oy, np.zeros_like(v)

    def integral(self) -> float:
        """∫ D dq of the ideal disk, π r² a."""
        return math.pi * self.radius**2 * self.amplitude

    def params(self, spacing: float) -> np.ndarray:
        """``[amplitude, radius, edge, support]`` for the compiled kernels (edge resolved)."""
        w = self.resolve(spacing)._edge()
        return np.array([self.amplitude, self.radius, w, self.radius + 0.5 * w])

    @property
    def peak(self) -> float:
        """The amplitude: the disk's value inside."""
        return self.amplitude


@dataclass(frozen=True, eq=False)
class RasterFootprint(Footprint):
    """An arbitrary DF given as an image of values centred on the agent.

    ``values`` is read like a picture seen from above with the agent at its centre heading
    to the right (+x): row 0 is the top (+y side), column 0 the left (−x side); ``cell``
    is the size of one pixel in domain units. Values between pixel centres are bilinear, zero
    half a pixel beyond the edge. With ``oriented=True`` the picture turns with the agent's
    heading θ, which makes θ a controlled state (∂D/∂θ is returned too).
    """

    values: np.ndarray
    cell: float = param(gt=0, limit=LENGTH)
    oriented: bool = False
    source: str = field(default="<array>")
    kind: ClassVar[int] = RASTER

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=float)
        if v.ndim != 2 or v.size == 0:
            raise ValueError(f"raster must be a non-empty 2-D array (got shape {v.shape})")
        if not np.isfinite(v).all() or (v < 0).any():
            raise ValueError("raster values must be finite and >= 0")
        check_params(self)
        # store in field layout [ix, iy] (x to the right, y up), agent at the array centre
        object.__setattr__(self, "values", np.ascontiguousarray(v[::-1, :].T))

    @property
    def support(self) -> float:
        """Radius beyond which the raster is zero: its half diagonal plus one pixel."""
        m, n = self.values.shape
        return math.hypot((0.5 * m + 1) * self.cell, (0.5 * n + 1) * self.cell)

    def raster_values(self) -> np.ndarray:
        """The raster's pixel values (row 0 the top, +y side; column 0 the left, −x side)."""
        return self.values

    def params(self, spacing: float) -> np.ndarray:
        """``[rows, columns, cell, support, oriented]`` for the compiled kernels."""
        m, n = self.values.shape
        return np.array([float(m), float(n), self.cell, self.support, float(self.oriented)])

    def evaluate(self, ox, oy, heading: float = 0.0) -> Derivatives:
        """Bilinear value and pose derivatives at offsets ``(ox, oy) = q − p``, turned by
        ``heading`` when the footprint is oriented."""
        ox, oy = np.asarray(ox, float), np.asarray(oy, float)
        c, s = (math.cos(heading), math.sin(heading)) if self.oriented else (1.0, 0.0)
        lu = c * ox + s * oy
        lv = -s * ox + c * oy
        v, vu, vv = _bilinear(self.values, self.cell, lu, lv)
        # D(p, θ) = V(R(−θ)(q − p)); ∂/∂p = −R(θ)∇V; ∂/∂θ = V_u·l_v − V_v·l_u
        dpx = -(c * vu - s * vv)
        dpy = -(s * vu + c * vv)
        dth = (vu * lv - vv * lu) if self.oriented else np.zeros_like(v)
        return v, dpx, dpy, dth

    @classmethod
    def from_file(cls, path: str | Path, cell: float, oriented: bool = False) -> RasterFootprint:
        """A raster footprint from a ``.npy`` array or a greyscale PNG (see :func:`load_raster`).

        Example:
            ``RasterFootprint.from_file("camera.png", cell=0.1, oriented=True)``"""
        return cls(load_raster(path), cell, oriented, source=str(path))


def _bilinear(V: np.ndarray, cell: float, lu: np.ndarray, lv: np.ndarray):
    """Bilinear interpolation of ``V`` (zero outside) and its partial derivatives."""
    m, n = V.shape
    a = lu / cell + 0.5 * (m - 1)
    b = lv / cell + 0.5 * (n - 1)
    a0 = np.floor(a).astype(np.int64)
    b0 = np.floor(b).astype(np.int64)
    ta, tb = a - a0, b - b0

    def at(i, j):
        ok = (i >= 0) & (i < m) & (j >= 0) & (j < n)
        return np.where(ok, V[np.clip(i, 0, m - 1), np.clip(j, 0, n - 1)], 0.0)

    v00, v10, v01, v11 = at(a0, b0), at(a0 + 1, b0), at(a0, b0 + 1), at(a0 + 1, b0 + 1)
    v = (1 - ta) * (1 - tb) * v00 + ta * (1 - tb) * v10 + (1 - ta) * tb * v01 + ta * tb * v11
    du = ((1 - tb) * (v10 - v00) + tb * (v11 - v01)) / cell
    dv = ((1 - ta) * (v01 - v00) + ta * (v11 - v10)) / cell
    return v, du, dv


def load_raster(path: str | Path) -> np.ndarray:
    """Read a raster from ``.npy`` (2-D, finite, >= 0) or a greyscale PNG (scaled to [0, 1])."""
    p = Path(path)
    if p.suffix.lower() == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ValueError(f"cannot read raster {p}: {exc}") from None
        if arr.ndim != 2:
            raise ValueError(f"raster {p} must be 2-D (got shape {arr.shape})")
        return np.asarray(arr, dtype=float)
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(p) as img:
            mode = img.mode
            if mode not in ("L", "I;16", "I", "F", "1", "LA"):
                raise ValueError(f"raster {p} must be a greyscale image (its mode is {mode})")
            arr = np.asarray(img.convert("F") if mode != "LA" else img.getchannel(0), float)
            scale = {"1": 1.0, "L": 255.0, "LA": 255.0, "I;16": 65535.0}.get(mode, 1.0)
    except (OSError, UnidentifiedImageError) as exc:
        raise ValueError(f"cannot read raster {p}: {exc}") from None
    return arr / (255.0 if mode == "1" and arr.max() > 1 else scale)


# --------------------------------------------------------------------------- kernels
_KERNEL_OWNERS: dict[int, type[Footprint]] = {
    GAUSSIAN: GaussianFootprint,
    DISK: DiskFootprint,
    RASTER: RasterFootprint,
}
_COMPUTED = ("evaluate", "params", "raster_values", "resolve", "support")


def kernel_code(fp: Footprint) -> int:
    """The code of the compiled kernel that computes ``fp``, or :data:`NO_KERNEL`.

    A kernel computes its own class's ``evaluate``: an instance of that class (or of a
    subclass that overrides none of what the kernel reproduces) gets its code; any other
    footprint gets NO_KERNEL, whatever ``kind`` it declares."""
    cls = type(fp)
    owner = _KERNEL_OWNERS.get(getattr(cls, "kind", NO_KERNEL))
    if owner is None or not isinstance(fp, owner):
        return NO_KERNEL
    if any(getattr(cls, name) is not getattr(owner, name) for name in _COMPUTED):
        return NO_KERNEL
    return owner.kind


# --------------------------------------------------------------------------- the registry
class Files(Protocol):
    """What a shape's builder may read from the mission's files (given by the mission layer)."""

    def raster(self, key: str) -> tuple[np.ndarray, str]:
        """The 2-D array (finite, >= 0) in the file the table's ``key`` names, and its path."""
        ...


Build = Callable[[Mapping[str, Any], Files], Footprint]


@dataclass(frozen=True)
class Shape:
    """A footprint shape a mission file can name: its class, the keys its table takes
    (beyond ``shape``) and how a table becomes a footprint (the given keys only)."""

    name: str
    cls: type[Footprint]
    params: tuple[Param, ...]
    build: Build


FOOTPRINTS: Registry[Shape] = Registry("footprint shape")


def register_footprint(
    name: str,
    cls: type[Footprint],
    *,
    params: tuple[Param, ...] | None = None,
    build: Build | None = None,
    replace: bool = False,
) -> type[Footprint]:
    """Let mission files name ``cls`` as ``shape = name``. ``params``: the table's keys
    (default: the dataclass's parameters, :func:`dfswarm.core.params.params_of`); ``build``:
    ``(values, files) -> footprint`` (default: ``cls(**values)``). Returns ``cls``."""
    old = FOOTPRINTS.get(name)
    if old is not None and old.cls is cls and params is None and build is None:
        return cls  # the same registration again (a module imported twice): nothing to do
    keys = params_of(cls) if params is None else tuple(params)
    make = build if build is not None else (lambda values, files: cls(**values))
    FOOTPRINTS.register(name, Shape(name, cls, keys, make), replace=replace)
    return cls


def _raster_from_table(values: Mapping[str, Any], files: Files) -> Footprint:
    arr, source = files.raster("file")
    scale = values.get("scale", 1.0)
    return RasterFootprint(arr * scale, values["cell"], values.get("oriented", False), source)


register_footprint("gaussian", GaussianFootprint)
register_footprint("disk", DiskFootprint)
register_footprint(
    "raster",
    RasterFootprint,
    params=(
        Param(
            "file",
            str,
            bounds=Bounds(
                doc="A .npy array or greyscale PNG, relative to the scenario file, seen from "
                "above with the agent at the centre heading +x."
            ),
        ),
        Param(
            "cell",
            float,
            bounds=Bounds(
                gt=0, le=LENGTH.le, why=LENGTH.why, doc="The size of one pixel [length]."
            ),
        ),
        Param(
            "oriented",
            bool,
            False,
            bounds=Bounds(doc="The picture turns with the agent's heading."),
        ),
        Param(
            "scale",
            float,
            1.0,
            bounds=Bounds(gt=0, le=LEVEL.le, why=LEVEL.why, doc="A factor on the image's values."),
        ),
    ),
    build=_raster_from_table,
)
