"""MAVLink plain-text missions (``QGC WPL 110``), written by pymavlink's own
``MAVWPLoader.save`` (ArduPilot's, the format's maintained writer): item 0 is the home
position, then the plan's items. The file name states the tolerance of the track reduction
(``agent_3.tol1m.waypoints``): the format has no room for metadata."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .plans import FRAME_GLOBAL, NAV_WAYPOINT, Plan, plans
from .run import RunData, need


def file_name(plan: Plan) -> str:
    return f"agent_{plan.agent}.tol{plan.tolerance:g}m.waypoints"


def save(plan: Plan, path: Path) -> None:
    need("pymavlink", "the WPL export")
    from pymavlink import mavutil, mavwp

    wp = mavwp.MAVWPLoader()
    make = mavutil.mavlink.MAVLink_mission_item_message
    lat, lon, alt = plan.home
    rows = [(FRAME_GLOBAL, NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0, lat, lon, alt))]
    rows += [(it.frame, it.command, it.params) for it in plan.items]
    for seq, (frame, command, p) in enumerate(rows):
        q = [0.0 if math.isnan(v) else float(v) for v in p]  # WPL readers expect numbers
        # (target system, component, seq, frame, command, current, autocontinue, params)
        wp.add(make(0, 0, seq, frame, command, int(seq == 0), 1, *q))
    wp.save(str(path))


def write(run: RunData, directory: Path) -> list[dict[str, Any]]:
    directory.mkdir()
    written = []
    for plan in plans(run):
        path = directory / file_name(plan)
        save(plan, path)
        written.append(
            {
                "file": f"{directory.name}/{path.name}",
                "agent": plan.agent,
                "items": len(plan.items) + 1,
                "tolerance_m": plan.tolerance,
            }
        )
    return written
