"""Vehicles, the safety filter's settings and keep-out zones, built from a validated spec:
the checks types cannot make (keys per vehicle model and zone shape, safe starts)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..core.params import params_of
from ..core.zones import DiskZone, PolygonZone
from ..sim.altitude import ALTITUDE_KEYS
from ..sim.dynamics import VEHICLES, Vehicle, make_vehicle
from ..sim.safety import SafetyConfig
from ..sim.scenario import AgentGroup, Event
from .plugins import require, validate_params
from .spec import Invalid, Loc, VehicleSpec, _show, given, key_at


class SafetyInputs:
    """Mixed into :class:`dfswarm.mission.build.Builder` (needs ``spec``)."""

    spec: Any

    def _vehicle(self, v: VehicleSpec, group_speed: float | None, loc: Loc) -> Vehicle:
        params = params_of(VEHICLES[v.model])
        what = f"a {v.model!r} vehicle"
        table = {k: x for k, x in v.params().items() if k not in ALTITUDE_KEYS}
        limits = validate_params(params, table, loc, what)
        if group_speed is not None and limits.get("max_speed") is not None:
            raise Invalid((*loc, "max_speed"), "give max_speed here or in the group, not both")
        if group_speed is not None:
            if not any(p.name == "max_speed" for p in params):
                raise Invalid((*loc, "model"), f"{what} has no max_speed (the group gives one)")
            limits["max_speed"] = group_speed
        require(params, limits, loc, what)
        try:
            return make_vehicle(v.model, **limits)
        except ValueError as exc:
            raise Invalid(loc, str(exc)) from None

    def _safety(self, groups: Sequence[AgentGroup], events: Sequence[Event]) -> SafetyConfig | None:
        s = self.spec
        if s.safety is None and not s.obstacles:
            return None
        zones = [self._zone(o, ("obstacles", i)) for i, o in enumerate(s.obstacles)]
        cfg = s.safety
        d = cfg.min_separation if cfg is not None else None
        # every agent must start safe: the filter keeps a safe state safe
        starts: list[tuple[Loc, AgentGroup]] = [
            (("agents", i, "positions"), g) for i, g in enumerate(groups)
        ]
        order = sorted(range(len(s.events)), key=lambda i: s.events[i].time)
        added = [k for k in order if s.events[k].add is not None]
        joined = [e.add for e in events if e.add is not None]
        starts += [(("events", k, "add", "positions"), g)
                   for k, g in zip(added, joined, strict=True)]  # fmt: skip
        for loc, g in starts:
            for z, zone in enumerate(zones):
                inside = np.flatnonzero(zone.contains(g.positions))
                if inside.size:
                    a = int(inside[0])
                    raise Invalid(
                        (*loc, a),
                        f"starts inside obstacles[{z}] (got {_show(list(g.positions[a]))})",
                    )
        hz = cfg.vertical_separation if cfg is not None else None
        if hz is not None:
            if d is None:
                raise Invalid(("safety", "vertical_separation"),
                              "needs safety.min_separation (the horizontal one)")  # fmt: skip
            if all(g.altitudes is None for _, g in starts):
                raise Invalid(("safety", "vertical_separation"),
                              "no group gives altitudes (a planar mission)")  # fmt: skip
            from ..sim.safety_vertical import check_start

            where = [(loc, a) for loc, g in starts[: len(groups)] for a in range(len(g))]
            p = np.concatenate([g.positions for g in groups])
            alt = np.concatenate([np.full(len(g), np.nan) if g.altitudes is None else g.altitudes
                                for g in groups])  # fmt: skip
            bad = check_start(d, hz, p, alt)
            if bad is not None:
                i, j = bad
                (li, ai), (lj, aj) = where[i], where[j]
                raise Invalid(
                    (*lj, aj),
                    f"closer than safety.min_separation = {d:g} horizontally and "
                    f"safety.vertical_separation = {hz:g} vertically to {key_at(li, ai)} "
                    f"(distances {float(np.hypot(*(p[i] - p[j]))):.4g}, "
                    f"{abs(float(alt[i] - alt[j])):.4g})",
                )
        elif d is not None:
            from scipy.spatial import cKDTree

            where = [(loc, a) for loc, g in starts[: len(groups)] for a in range(len(g))]
            p = np.concatenate([g.positions for g in groups])
            pairs = cKDTree(p).query_pairs(d * (1 - 1e-12), output_type="ndarray")
            if len(pairs):
                i, j = sorted(pairs[np.lexsort(pairs.T[::-1])][0])
                (li, ai), (lj, aj) = where[i], where[j]
                dist = float(np.hypot(*(p[i] - p[j])))
                raise Invalid(
                    (*lj, aj),
                    f"closer than safety.min_separation = {d:g} to {key_at(li, ai)} "
                    f"(distance {dist:.4g})",
                )
        try:
            extra = {} if cfg is None else {"decay": cfg.decay, "hold_time": cfg.hold_time,
                                            "filter": cfg.filter,
                                            "vertical_separation": hz}  # fmt: skip
            return SafetyConfig(d, tuple(zones), **extra)
        except ValueError as exc:
            raise Invalid(("safety",), str(exc)) from None

    def _zone(self, o, loc: Loc):
        keys = {"disk": ("center", "radius"), "polygon": ("vertices",)}[o.shape]
        for key in given(o):
            if key != "shape" and key not in keys:
                raise Invalid(
                    (*loc, key), f"unknown key for a {o.shape!r} obstacle (keys: {', '.join(keys)})"
                )
        for key in keys:
            if getattr(o, key) is None:
                raise Invalid((*loc, key), f"missing required key (for a {o.shape!r} obstacle)")
        try:
            if o.shape == "disk":
                return DiskZone((o.center[0], o.center[1]), o.radius)
            return PolygonZone(np.asarray(o.vertices, dtype=float))
        except ValueError as exc:
            key = "vertices" if o.shape == "polygon" else "radius"
            raise Invalid((*loc, key), str(exc)) from None
