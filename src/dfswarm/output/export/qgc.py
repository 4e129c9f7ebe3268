"""QGroundControl plans: one ``.plan`` per vehicle, the JSON mission format of QGroundControl's
developer guide ("Plan File Format"): ``fileType``, ``version``, ``groundStation``,
``mission`` (``version`` 2, ``firmwareType``, ``vehicleType``, ``cruiseSpeed``,
``hoverSpeed``, ``plannedHomePosition`` and ``items`` of type ``SimpleItem``), ``geoFence``
and ``rallyPoints``. JSON is the format itself, so :mod:`json` writes it."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from .plans import Plan, plans
from .run import RunData

MAV_AUTOPILOT_GENERIC, MAV_TYPE_QUADROTOR = 0, 2
ALT_RELATIVE, ALT_TERRAIN_FRAME = 1, 4  # QGroundControlQmlGlobal::AltMode


def _number(x: float) -> float | None:
    return None if math.isnan(x) else float(x)  # QGroundControl writes NaN as null


def plan_document(run: RunData, plan: Plan) -> dict[str, Any]:
    # QGroundControl's AltMode: 1 relative to home (frame 3), 4 terrain frame (frame 10)
    mode = ALT_TERRAIN_FRAME if run.above_terrain else ALT_RELATIVE
    items = [
        {
            "type": "SimpleItem",
            "command": it.command,
            "frame": it.frame,
            "params": [_number(p) for p in it.params],
            "autoContinue": True,
            "doJumpId": i + 1,
            "AMSLAltAboveTerrain": None,
            "AltitudeMode": mode,
            "Altitude": _number(it.params[6]),
        }
        for i, it in enumerate(plan.items)
    ]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "dfswarm",
        "mission": {
            "version": 2,
            "firmwareType": MAV_AUTOPILOT_GENERIC,
            "vehicleType": MAV_TYPE_QUADROTOR,
            "cruiseSpeed": plan.speed,
            "hoverSpeed": plan.speed,
            "globalPlanAltitudeMode": mode,
            "plannedHomePosition": list(plan.home),
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
        # not read by QGroundControl (it ignores keys it does not know): how the plan was made
        "dfswarm": {
            "scenario": run.name,
            "agent": plan.agent,
            "track_samples": plan.samples,
            "waypoints": len(plan.kept),
            "tolerance_m": plan.tolerance,
            "reduction": f"Douglas-Peucker (shapely): every recorded position lies within "
            f"{plan.tolerance:g} m (horizontally, and in altitude when the run has its own) of "
            "the waypoint polyline",
            "altitude": plan.altitude_reference,
            "speed_m_s": plan.speed,
            "timing": "the simulated times are not kept: the vehicle flies the waypoints at "
            "the plan's speed",
        },
    }


def write(run: RunData, directory: Path) -> list[dict[str, Any]]:
    directory.mkdir()
    written = []
    for plan in plans(run):
        path = directory / f"agent_{plan.agent}.plan"
        text = json.dumps(plan_document(run, plan), indent=2, allow_nan=False)
        path.write_text(text + "\n", encoding="utf-8")
        written.append(
            {
                "file": f"{directory.name}/{path.name}",
                "agent": plan.agent,
                "items": len(plan.items),
                "tolerance_m": plan.tolerance,
            }
        )
    return written
