"""Descriptor functions that depend on the agent's altitude z (downward sensors, cameras).

An :class:`AltitudeFootprint` is a family of planar footprints: :meth:`~AltitudeFootprint.at`
gives the planar DF of an agent flying at altitude ``z`` (a built-in shape, so the compiled
kernels compute its value and ∂/∂p), and :meth:`~AltitudeFootprint.evaluate_z` gives the
value, the pose derivatives and the analytic ∂D/∂z from the same planar DF. Every member of
a family is the planar shape scaled by ``s(z)`` (ground radius ∝ z) and multiplied by a
quality factor ``m(z)``, so

    ∂D/∂z = (d ln m/dz) · D + (d ln s/dz) · ∂D/∂ln s,

where ∂D/∂ln s, the derivative with respect to the log of the scale, is ``(q − p)·∂D/∂p``
for a shape that is exactly scale-invariant (Gaussian, raster) and ``r/d · (q − p)·∂D/∂p``
for the disk, whose edge ramp keeps its width (:func:`log_scale_derivative`). No finite
differences: tests/test_aerial.py checks ∂J/∂z against them.

Two families are registered in :data:`dfswarm.core.footprints.FOOTPRINTS`: ``camera``
(a field of view ``fov_deg``, ground radius z·tan(fov/2), round or square) and any built-in
shape with ``scale_with_altitude = true`` (radius ∝ z / ref_altitude).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .footprints import (
    FOOTPRINTS,
    DiskFootprint,
    Footprint,
    GaussianFootprint,
    RasterFootprint,
    register_footprint,
)
from .limits import LENGTH, LEVEL
from .params import Bounds, Param, check_params, param

AltDerivatives = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
QUALITY_MODELS = ("inverse_square", "constant", "table")
CAMERA_EDGE_CELLS = 3.0  # a camera's default edge ramp, in grid cells


@dataclass(frozen=True)
class Quality:
    """The amplitude factor m(z) of an altitude-dependent DF and d ln m / dz.

    ``inverse_square``: m = (ref_altitude / z)² (the footprint's ``ref_altitude``);
    ``constant``: m = 1; ``table``: m linear between the rows (altitude, factor) of
    ``table``, constant beyond its ends."""

    model: str = "inverse_square"
    table: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.model not in QUALITY_MODELS:
            raise ValueError(f"quality must be one of {QUALITY_MODELS} (got {self.model!r})")
        if self.model == "table":
            t = np.asarray(self.table, dtype=float)
            if t.ndim != 2 or t.shape[1] != 2 or len(t) < 2:
                raise ValueError("quality_table must hold two or more rows [altitude, factor]")
            if not np.isfinite(t).all() or (t[:, 1] <= 0).any() or (t[:, 0] <= 0).any():
                raise ValueError("quality_table: altitudes and factors must be finite and > 0")
            if (np.diff(t[:, 0]) <= 0).any():
                raise ValueError("quality_table: altitudes must increase from row to row")

    def __call__(self, z: float, ref_altitude: float = 1.0) -> tuple[float, float]:
        """(m(z), d ln m / dz) at altitude ``z`` > 0."""
        if self.model == "inverse_square":
            return (ref_altitude / z) ** 2, -2.0 / z
        if self.model == "constant":
            return 1.0, 0.0
        t = np.asarray(self.table, dtype=float)
        zs, ms = t[:, 0], t[:, 1]
        if z <= zs[0] or z >= zs[-1]:
            return float(ms[0] if z <= zs[0] else ms[-1]), 0.0
        i = int(np.searchsorted(zs, z, side="right")) - 1
        slope = (ms[i + 1] - ms[i]) / (zs[i + 1] - zs[i])
        m = ms[i] + slope * (z - zs[i])
        return float(m), float(slope / m)


def log_scale_derivative(fp: Footprint, ox, oy, dx, dy) -> np.ndarray:
    """∂D/∂ln s of the planar ``fp`` scaled about the agent, from its ∂D/∂p (``dx``, ``dy``)."""
    radial = ox * dx + oy * dy
    if isinstance(fp, DiskFootprint):  # the edge ramp keeps its width: ∂D/∂ln r = r ∂D/∂r
        d = np.hypot(ox, oy)
        return np.where(d > 0, radial * fp.radius / np.where(d > 0, d, 1.0), 0.0)
    if isinstance(fp, SquareFootprint):
        return fp.half_side * (np.sign(ox) * dx + np.sign(oy) * dy)
    return radial  # exactly scale-invariant shapes (Gaussian, raster)


class AltitudeFootprint(Footprint):
    """A DF that depends on the agent's altitude: planar members :meth:`at` each altitude.

    As a plain :class:`Footprint` (a target's DF, a planar mission) it is its member at
    ``ref_altitude``."""

    ref_altitude: float = 1.0
    quality: Quality = Quality()

    def at(self, z: float) -> Footprint:
        """The planar DF of an agent at altitude ``z`` > 0."""
        m, _ = self.quality(z, self.ref_altitude)
        return self._member(z, m)

    def _member(self, z: float, m: float) -> Footprint:
        raise NotImplementedError

    def member(self, z: float, spacing: float) -> Footprint:
        """The planar DF at altitude ``z`` with every grid default fixed for ``spacing``."""
        family = self.resolve(spacing)
        assert isinstance(family, AltitudeFootprint)
        return family.at(z).resolve(spacing)

    def _dlog_scale_dz(self, z: float) -> float:
        return 1.0 / z  # ground radius ∝ z

    @property
    def support(self) -> float:
        """The support of the member at ``ref_altitude``."""
        return self.at(self.ref_altitude).support

    def evaluate(self, ox, oy, heading: float = 0.0):
        """The member at ``ref_altitude`` (value and pose derivatives)."""
        return self.at(self.ref_altitude).evaluate(ox, oy, heading)

    def evaluate_z(
        self, ox, oy, z: float, heading: float = 0.0, spacing: float | None = None
    ) -> AltDerivatives:
        """``(D, ∂D/∂x, ∂D/∂y, ∂D/∂θ, ∂D/∂z)`` of an agent at altitude ``z`` at offsets
        ``(ox, oy) = q − p`` (``spacing``: the grid's, which fixes a disk's edge ramp)."""
        member = self.at(z) if spacing is None else self.member(z, spacing)
        ox, oy = np.asarray(ox, float), np.asarray(oy, float)
        v, dx, dy, dth = member.evaluate(ox, oy, heading)
        return v, dx, dy, dth, self.dz_from(member, z, ox, oy, v, dx, dy)

    def dz_from(self, member: Footprint, z: float, ox, oy, v, dx, dy) -> np.ndarray:
        """∂D/∂z of ``member`` (this family at altitude ``z``) from its value and ∂D/∂p."""
        _, dlnm = self.quality(z, self.ref_altitude)
        return dlnm * v + self._dlog_scale_dz(z) * log_scale_derivative(member, ox, oy, dx, dy)


@dataclass(frozen=True)
class SquareFootprint(Footprint):
    """A uniform square ``a·[|q_x−p_x| < h]·[|q_y−p_y| < h]`` with edge ramps of width
    ``edge`` (a square camera's ground footprint; no compiled kernel)."""

    amplitude: float = param(1.0, gt=0, doc="Value of the DF inside the square.", limit=LEVEL)
    half_side: float = param(1.0, gt=0, doc="Half the square's side [length].", limit=LENGTH)
    edge: float | None = param(None, gt=0, doc="Width of the edge ramps [length].", limit=LENGTH)

    def __post_init__(self) -> None:
        check_params(self)

    def _edge(self) -> float:
        return self.edge if self.edge is not None else self.half_side / 20.0

    def resolve(self, spacing: float) -> SquareFootprint:
        """This square with its edge ramp fixed (``edge`` if given, else ``spacing``)."""
        return self if self.edge is not None else replace(self, edge=float(spacing))

    @property
    def support(self) -> float:
        """Half diagonal of the square plus its ramp."""
        return math.sqrt(2.0) * (self.half_side + 0.5 * self._edge())

    def evaluate(self, ox, oy, heading: float = 0.0):
        """Value and pose derivatives at offsets ``(ox, oy) = q − p``."""
        w, h = self._edge(), self.half_side
        ox, oy = np.asarray(ox, float), np.asarray(oy, float)
        fx = np.clip((h - np.abs(ox)) / w + 0.5, 0.0, 1.0)
        fy = np.clip((h - np.abs(oy)) / w + 0.5, 0.0, 1.0)
        gx = np.where(np.abs(np.abs(ox) - h) < 0.5 * w, np.sign(ox) / w, 0.0)
        gy = np.where(np.abs(np.abs(oy) - h) < 0.5 * w, np.sign(oy) / w, 0.0)
        a = self.amplitude
        return a * fx * fy, a * gx * fy, a * fx * gy, np.zeros_like(fx)

    @property
    def peak(self) -> float:
        """The amplitude."""
        return self.amplitude


_RESOLVED: dict[tuple[Any, float], Any] = {}  # (camera, spacing) -> the resolved camera


@dataclass(frozen=True)
class CameraFootprint(AltitudeFootprint):
    """A downward camera: ground footprint of radius (or half side) z·tan(fov/2), value
    ``amplitude · m(z)`` inside (m: the quality model; ``amplitude`` at ``ref_altitude``)."""

    fov_deg: float = param(60.0, gt=0, lt=180, doc="Field of view (full angle) [deg].")
    view: str = param("round", choices=("round", "square"), doc="The footprint's form.")
    amplitude: float = param(1.0, gt=0, doc="Value at ref_altitude.", limit=LEVEL)
    ref_altitude: float = param(1.0, gt=0, doc="Altitude of `amplitude` [length].", limit=LENGTH)
    quality: Quality = field(default_factory=Quality)
    edge: float | None = param(None, gt=0, doc="Edge ramp width (default: three cells).")

    def __post_init__(self) -> None:
        check_params(self)
        if not (0.0 < self.fov_deg < 180.0):
            raise ValueError(f"fov_deg must lie in (0, 180) (got {self.fov_deg})")

    def resolve(self, spacing: float) -> CameraFootprint:
        """This camera with its edge ramp fixed: ``edge`` if given, else three cells (a
        one-cell ramp makes the discrete J a staircase in z with flat steps)."""
        if self.edge is not None:
            return self
        mine = self.__dict__.get("_resolved_at")  # this instance's last answer: no hashing
        if mine is not None and mine[0] == spacing:
            return mine[1]
        key = (self, spacing)
        if key not in _RESOLVED:
            _RESOLVED[key] = replace(self, edge=CAMERA_EDGE_CELLS * spacing)
        object.__setattr__(self, "_resolved_at", (spacing, _RESOLVED[key]))
        return _RESOLVED[key]

    def ground_radius(self, z: float) -> float:
        """z · tan(fov / 2)."""
        return z * math.tan(math.radians(self.fov_deg) / 2.0)

    def _member(self, z: float, m: float) -> Footprint:
        r, a = self.ground_radius(z), self.amplitude * m
        # the ramp's width does not change with z (unresolved: 1/20 of the radius at ref_altitude)
        edge = self.edge if self.edge is not None else self.ground_radius(self.ref_altitude) / 20
        # built without the parameter checks (once per agent and step): the values come from
        # checked ones, and the loader checks the members at min_altitude and max_altitude
        if self.view == "square":
            return _unchecked(SquareFootprint, amplitude=a, half_side=r, edge=edge)
        return _unchecked(DiskFootprint, amplitude=a, radius=r, edge=edge)


def _unchecked(cls: type, **values: Any) -> Any:
    """An instance of the frozen dataclass ``cls`` with ``values``, without ``__post_init__``."""
    obj: Any = object.__new__(cls)
    for k, v in values.items():
        object.__setattr__(obj, k, v)
    return obj


_LENGTHS = {GaussianFootprint: ("sigma", "radius"), DiskFootprint: ("radius",),
            RasterFootprint: ("cell",)}  # fmt: skip


@dataclass(frozen=True, eq=False)
class ScaledFootprint(AltitudeFootprint):
    """A planar ``base`` (Gaussian, disk or raster) flown at altitude: its lengths scaled by
    z / ref_altitude and its values by the quality factor m(z)."""

    base: Footprint = field(default_factory=GaussianFootprint)
    ref_altitude: float = 1.0
    quality: Quality = field(default_factory=Quality)

    def __post_init__(self) -> None:
        if type(self.base) not in _LENGTHS:
            raise ValueError(f"scale_with_altitude: not for a {type(self.base).__name__}")
        if not (self.ref_altitude > 0 and math.isfinite(self.ref_altitude)):
            raise ValueError(f"ref_altitude must be > 0 (got {self.ref_altitude})")

    def _member(self, z: float, m: float) -> Footprint:
        s = z / self.ref_altitude
        out = copy.copy(self.base)  # no __post_init__: a raster's values stay as stored
        if isinstance(out, DiskFootprint) and out.edge is None:  # the ramp keeps its width
            object.__setattr__(out, "edge", out._edge())
        for name in _LENGTHS[type(self.base)]:
            v = getattr(out, name)
            if v is not None:
                object.__setattr__(out, name, v * s)
        if isinstance(out, RasterFootprint):
            object.__setattr__(out, "values", out.values * m)
        else:
            object.__setattr__(out, "amplitude", out.amplitude * m)  # type: ignore[attr-defined]
        return out


# --------------------------------------------------------------------------- the registry
_Q_PARAMS = (
    Param("quality", str, "inverse_square", bounds=Bounds(
        choices=QUALITY_MODELS,
        doc="Quality model m(z): inverse_square (ref_altitude/z)², constant, or table "
        "(quality_table).")),
    Param("quality_table", list, None, optional=True, bounds=Bounds(
        doc="Rows [altitude, factor] of the quality model 'table' (linear between rows).")),
    Param("ref_altitude", float, 1.0, bounds=Bounds(
        gt=0, le=LENGTH.le, why=LENGTH.why,
        doc="The altitude at which the DF is its planar self (amplitude, radius) [length].")),
)  # fmt: skip


def _quality(values: Mapping[str, Any]) -> Quality:
    table = values.get("quality_table")
    model = values.get("quality", "table" if table is not None else "inverse_square")
    if table is not None and model != "table":
        raise ValueError('quality_table is given: set quality = "table" (or leave it out)')
    if any(len(r) != 2 for r in table or ()):
        raise ValueError("quality_table: each row must be [altitude, factor]")
    rows = tuple((float(r[0]), float(r[1])) for r in (table or ()))
    return Quality(model, rows)


def _camera(values: Mapping[str, Any], files: Any) -> Footprint:
    keep = {k: v for k, v in values.items() if k in ("fov_deg", "view", "amplitude", "edge",
                                                     "ref_altitude")}  # fmt: skip
    return CameraFootprint(quality=_quality(values), **keep)


_CAMERA_PARAMS = (
    Param("fov_deg", float, bounds=Bounds(
        gt=0, lt=180, required=True, doc="Field of view, full angle, 0 < fov < 180 [deg].")),
    Param("view", str, "round", bounds=Bounds(
        choices=("round", "square"), doc="Ground footprint: a disk or a square.")),
    Param("amplitude", float, 1.0, bounds=Bounds(
        gt=0, le=LEVEL.le, why=LEVEL.why, doc="Value inside the footprint at ref_altitude.")),
    Param("edge", float, None, optional=True, bounds=Bounds(
        gt=0, le=LENGTH.le, why=LENGTH.why,
        doc="Width of the edge ramp (default: three cells) [length].")),
    *_Q_PARAMS,
)  # fmt: skip

register_footprint("camera", CameraFootprint, params=_CAMERA_PARAMS, build=_camera)

_SCALE_PARAM = Param("scale_with_altitude", bool, False, bounds=Bounds(
    doc="The DF depends on the agent's altitude: lengths × z/ref_altitude, values × the "
    "quality model."))  # fmt: skip


def _scalable(name: str) -> None:
    """Add ``scale_with_altitude`` (and the quality keys) to the built-in shape ``name``."""
    shape = FOOTPRINTS[name]
    planar = shape.build

    def build(values: Mapping[str, Any], files: Any) -> Footprint:
        extra = {p.name for p in (_SCALE_PARAM, *_Q_PARAMS)}
        own = {k: v for k, v in values.items() if k not in extra}
        base = planar(own, files)
        if not values.get("scale_with_altitude", False):
            if any(k in values for k in extra - {"scale_with_altitude"}):
                raise ValueError("quality and ref_altitude need scale_with_altitude = true")
            return base
        return ScaledFootprint(base, float(values.get("ref_altitude", 1.0)), _quality(values))

    register_footprint(name, shape.cls, params=(*shape.params, _SCALE_PARAM, *_Q_PARAMS),
                       build=build, replace=True)  # fmt: skip


for _name in ("gaussian", "disk", "raster"):
    _scalable(_name)


def is_aerial(fp: Footprint) -> bool:
    """Whether ``fp`` depends on the agent's altitude."""
    return isinstance(fp, AltitudeFootprint)
