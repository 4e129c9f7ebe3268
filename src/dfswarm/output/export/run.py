"""A finished run as the exporters see it: read once from its ``trajectory.nc``.

Everything here comes from the run directory alone (never from the scenario file, which may
have changed since): tracks, statuses, the final fields, the grid, and — for a mission on a
map — the CRS, the keep-out zones and the ``[agents.export]`` settings (the ``geo`` attribute
written by :func:`dfswarm.output.io.to_dataset`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...sim.state import STATUS_NAMES
from ..rundir import TRAJECTORY

EXTRA = 'pip install "dfswarm[geo]"'
LOST = next(c for c, n in STATUS_NAMES.items() if n == "lost")

# [agents.export] defaults (also in docs/guide/geo.md)
DEFAULT_ALTITUDE = 30.0  # m above home
DEFAULT_SPEED = 5.0  # m/s
DEFAULT_TOLERANCE = 1.0  # m
DEFAULT_FINISH = "land"


class ExportError(ValueError):
    """A run that cannot be exported as asked: one line naming the run and the problem."""


def need(module: str, what: str) -> Any:
    """Import an optional geo package, or refuse the export in one line naming the extra."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ExportError(
            f"{what} needs the optional geo packages ({EXTRA}): {module} is missing"
        ) from None


@dataclass
class RunData:
    """The arrays and settings of one run, in the mission's metric frame."""

    path: Path
    name: str
    source: str  # the mission file the run came from (as the run recorded it)
    time: np.ndarray  # (T,) s
    positions: np.ndarray  # (T, N, 2); NaN before an agent joins
    headings: np.ndarray  # (T, N) rad
    status: np.ndarray  # (T, N) STATUS_NAMES codes
    cost: np.ndarray  # (T,)
    target_positions: np.ndarray  # (T, W, 2); NaN while a target does not exist
    target_task: np.ndarray  # (W,)
    desired: np.ndarray  # (K, nx, ny), final time
    error: np.ndarray  # (K, nx, ny), final time
    xs: np.ndarray
    ys: np.ndarray
    bounds: tuple[tuple[float, float], tuple[float, float]]
    task_names: list[str]
    group_of: np.ndarray  # (N,) index into groups
    groups: list[str]
    support: np.ndarray  # (N,) footprint support radius, mission units
    geo: dict[str, Any] | None
    altitude_series: np.ndarray | None  # (T, N) m, when the run has its own altitude
    # (T, N) m, the terrain's elevation under each agent when the run flew over [domain]
    # terrain (its altitudes are then heights above it)
    ground_series: np.ndarray | None = None
    _to_lonlat: Any = field(default=None, repr=False)

    @property
    def n_agents(self) -> int:
        return int(self.positions.shape[1])

    @property
    def dx(self) -> float:
        return float((self.bounds[0][1] - self.bounds[0][0]) / len(self.xs))

    @property
    def dy(self) -> float:
        return float((self.bounds[1][1] - self.bounds[1][0]) / len(self.ys))

    @property
    def crs_wkt(self) -> str | None:
        return None if self.geo is None else self.geo.get("crs_wkt")

    def require_crs(self, what: str) -> None:
        if self.crs_wkt is None:
            raise ExportError(
                f"{self.path}: {what} needs a run on a map, and this mission has no CRS "
                '(give [domain] crs = "EPSG:..." or origin = [lat, lon] in its file)'
            )

    def to_lonlat(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mission metres → WGS 84 longitude and latitude (pyproj, lon first)."""
        self.require_crs("longitude and latitude")
        if self._to_lonlat is None:
            pyproj = need("pyproj", "an export on a map")
            crs = pyproj.CRS.from_wkt(self.crs_wkt)
            self._to_lonlat = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        lon, lat = self._to_lonlat.transform(np.asarray(x, float), np.asarray(y, float))
        return np.asarray(lon, float), np.asarray(lat, float)

    def setting(self, key: str, agent: int) -> Any:
        """An agent's ``[agents.export]`` value, or the default."""
        agents = (self.geo or {}).get("agents") or {}
        values = agents.get(key)
        value = values[agent] if values is not None else None
        default = {
            "altitude": DEFAULT_ALTITUDE,
            "speed": DEFAULT_SPEED,
            "tolerance": DEFAULT_TOLERANCE,
            "finish": DEFAULT_FINISH,
        }[key]
        return default if value is None else value

    @property
    def above_terrain(self) -> bool:
        """Whether the run's altitudes are heights above the terrain (not above take-off)."""
        return self.altitude_series is not None and self.ground_series is not None

    def altitude(self, agent: int, samples: np.ndarray) -> tuple[np.ndarray, str]:
        """The agent's altitude at ``samples`` and what it is: the run's own altitude series
        when it has one, else the constant ``[agents.export] altitude``."""
        if self.above_terrain:
            assert self.altitude_series is not None
            return self.altitude_series[
                samples, agent
            ], "the run's altitude z, m above the terrain under the agent ([domain] terrain)"
        if self.altitude_series is not None:
            return self.altitude_series[
                samples, agent
            ], "the run's altitude z, m above take-off (home)"
        alt = float(self.setting("altitude", agent))
        return np.full(len(samples), alt), "[agents.export] altitude, m above home (constant)"

    def elevation(self, agent: int, samples: np.ndarray) -> tuple[np.ndarray, str]:
        """The agent's altitude as one vertical coordinate for tracks and bags, and what it
        is: above the terrain's datum (ground + height) over terrain, else :meth:`altitude`."""
        if not self.above_terrain:
            return self.altitude(agent, samples)
        assert self.altitude_series is not None and self.ground_series is not None
        z = self.ground_series[samples, agent] + self.altitude_series[samples, agent]
        return z, ("m above the terrain's datum: the ground's elevation ([domain] terrain) "
                   "plus the run's height above it")  # fmt: skip

    def present(self, agent: int) -> np.ndarray:
        """Sample indices of an agent's track: from when it joins to its last active sample."""
        known = ~np.isnan(self.positions[:, agent, 0])
        active = known & (self.status[:, agent] != LOST)
        idx = np.flatnonzero(active)
        if idx.size == 0:
            return idx
        return np.arange(idx[0], idx[-1] + 1)

    def zones(self) -> list[dict[str, Any]]:
        return list((self.geo or {}).get("zones") or [])


def _altitude(ds: Any) -> np.ndarray | None:
    """A per-agent altitude over time, if the run records one: a third position component
    (``positions`` of shape (T, N, 3)) or an ``altitudes`` (dfswarm's aerial runs, above
    take-off) / ``altitude`` / ``z`` variable (T, N)."""
    pos = ds["positions"]
    if pos.ndim == 3 and pos.shape[2] >= 3:
        return np.asarray(pos.values[:, :, 2], float)
    for name in ("altitudes", "altitude", "z"):
        if name in ds and ds[name].dims[:2] == ("time", "agent"):
            return np.asarray(ds[name].values, float)
    return None


def read_run(path: str | Path) -> RunData:
    """Read a finished run directory (its ``trajectory.nc``); ExportError if it is not one."""
    from ..io import load_trajectory

    p = Path(path)
    nc = p / TRAJECTORY if p.is_dir() else p
    if not nc.is_file():
        raise ExportError(f"{p}: not a finished run directory (no {TRAJECTORY})")
    try:
        ds = load_trajectory(nc)
    except Exception as exc:  # a damaged or foreign file: still one line
        raise ExportError(f"{nc}: cannot read it ({' '.join(str(exc).split())})") from None
    a = ds.attrs
    b = np.asarray(a["bounds"], float)
    groups = json.loads(a.get("groups", "[]"))
    sizes = [int(g["n_agents"]) for g in groups]
    n = int(ds.sizes["agent"])
    group_of = np.repeat(np.arange(len(sizes)), sizes)[:n] if sum(sizes) >= n else np.zeros(n, int)
    geo = json.loads(a["geo"]) if "geo" in a else None
    support = np.atleast_1d(np.asarray(a.get("footprint_support", np.full(n, np.nan)), float))
    has_targets = "target_positions" in ds
    pos = np.asarray(ds["positions"].values, float)
    return RunData(
        path=p,
        name=str(a.get("scenario", p.name)),
        source=str(a.get("source", "")),
        time=np.asarray(ds["time"].values, float),
        positions=pos[:, :, :2],
        headings=np.asarray(ds["headings"].values, float),
        status=np.asarray(ds["status"].values, int),
        cost=np.asarray(ds["cost"].values, float),
        target_positions=np.asarray(ds["target_positions"].values, float)
        if has_targets
        else np.empty((len(ds["time"]), 0, 2)),
        target_task=np.asarray(ds["target_task"].values, int) if has_targets else np.empty(0, int),
        desired=np.asarray(ds["final_desired"].values, float),
        error=np.asarray(ds["final_error"].values, float),
        xs=np.asarray(ds["x"].values, float),
        ys=np.asarray(ds["y"].values, float),
        bounds=((float(b[0]), float(b[1])), (float(b[2]), float(b[3]))),
        task_names=list(json.loads(a.get("task_names", "[]"))),
        group_of=group_of,
        groups=[str(g.get("group", f"group {i}")) for i, g in enumerate(groups)],
        support=support,
        geo=geo,
        altitude_series=_altitude(ds),
        ground_series=np.asarray(ds["ground_elevation"].values, float)
        if "ground_elevation" in ds
        else None,
    )
