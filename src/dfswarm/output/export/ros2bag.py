"""A ROS 2 bag of the run (rosbag2 layout, MCAP storage, written by ``rosbags``), stamped in
simulated time (t = 0 is stamp 0), every message in the ``map`` frame:

- ``/swarm/poses`` (geometry_msgs/msg/PoseArray): every recorded sample, the agents whose
  position is known, in agent order (their indices in the bag's metadata);
- ``/agent_N/odom`` (nav_msgs/msg/Odometry): each agent while it is in the mission, with its
  velocity from the recorded positions (finite differences, in the agent's own frame);
- ``/swarm/cost`` (std_msgs/msg/Float64): the mission cost J;
- ``/swarm/desired`` and ``/swarm/error`` (nav_msgs/msg/OccupancyGrid, ``/swarm/task_K/...``
  with several tasks): up to 100 frames over the run recomputed from the mission when the
  exporter is given it and they provably are the run's (:func:`field_frames`), else the final
  time only (a run directory keeps its fields at the final time); cell value =
  round(100 · value / scale), E clipped at 0 (the lack of resources), scale in metadata;
- ``/swarm/footprints`` (visualization_msgs/msg/MarkerArray): every recorded sample, a flat
  disk of the footprint's support radius at each present agent (a SPHERE_LIST marker per
  radius).

The ``map`` frame is the mission's metric frame (x east, y north for a mission on a map),
shifted so that its origin is the point stated in the bag's ``custom_data`` (for a mission in
a projected CRS: the domain's lower-left corner, keeping coordinates small for float32
viewers; else the mission frame's own origin).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .run import RunData, need

STORE = "ROS2_JAZZY"
METADATA_VERSION = 8  # rosbag2 metadata of ROS 2 Jazzy (custom_data since version 7)


def map_origin(run: RunData) -> tuple[float, float]:
    """The map frame's origin in the mission frame."""
    if run.geo is not None and run.geo.get("crs") is not None:
        return run.bounds[0][0], run.bounds[1][0]
    return 0.0, 0.0


def origin_statement(run: RunData) -> dict[str, Any]:
    ox, oy = map_origin(run)
    out: dict[str, Any] = {
        "frame_id": "map",
        "origin_in_mission_frame": [ox, oy],
        "mission_frame": (run.geo or {}).get("frame") or "the mission's own frame (no CRS)",
    }
    if run.crs_wkt is not None:
        lon, lat = run.to_lonlat(np.array([ox]), np.array([oy]))
        out["origin_wgs84_lat_lon"] = [float(lat[0]), float(lon[0])]
        out["crs"] = (run.geo or {}).get("crs") or run.crs_wkt  # EPSG code, else the WKT
    return out


def stamp(t: float) -> int:
    return int(round(t * 1e9))


def write(run: RunData, directory: Path, scenario: Any = None) -> list[dict[str, Any]]:
    """Write ``bag/`` into ``directory``; with the run's ``scenario`` (optional), the
    OccupancyGrids cover the run (:func:`field_frames`), else its final time."""
    rosbag2 = need("rosbags.rosbag2", "the ROS 2 bag export")
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(getattr(Stores, STORE))
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Pose, Point, Quat = (
        T["geometry_msgs/msg/Pose"],
        T["geometry_msgs/msg/Point"],
        T["geometry_msgs/msg/Quaternion"],
    )
    ox, oy = map_origin(run)
    n, steps = run.n_agents, len(run.time)
    alt = np.zeros((steps, n))
    refs = set()
    for a in range(n):
        alt[:, a], ref = run.elevation(a, np.arange(steps))
        refs.add(ref)
    x, y = run.positions[..., 0] - ox, run.positions[..., 1] - oy
    half = 0.5 * run.headings
    qz, qw = np.sin(half), np.cos(half)
    path = directory / "bag"
    meta = {
        "dfswarm.map_frame": json.dumps(origin_statement(run)),
        "dfswarm.scenario": run.name,
        "dfswarm.time": "stamps are simulated time, t = 0 at stamp 0",
        "dfswarm.altitude": "; ".join(sorted(refs)),
        "dfswarm.poses": "/swarm/poses holds the agents whose position is known, in agent order",
    }
    counts: dict[str, int] = {}

    def header(t: float) -> Any:
        ns = stamp(t)
        return Header(
            stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id="map"
        )

    # everything numeric up front, as Python floats (rosbags' messages are dataclasses)
    xs, ys, zs = x.tolist(), y.tolist(), alt.tolist()
    qzs, qws = qz.tolist(), qw.tolist()
    c, s = np.cos(run.headings), np.sin(run.headings)
    vel = _velocity(run)
    vx, vy = (
        (c * vel[..., 0] + s * vel[..., 1]).tolist(),
        (-s * vel[..., 0] + c * vel[..., 1]).tolist(),
    )
    costs = run.cost.tolist()
    known = ~np.isnan(run.positions[..., 0])
    active = np.zeros((steps, n), bool)
    for a in range(n):
        active[run.present(a), a] = True
    V3 = T["geometry_msgs/msg/Vector3"]
    zero3, cov = V3(x=0.0, y=0.0, z=0.0), np.zeros(36)
    Twist, Odom = T["geometry_msgs/msg/Twist"], T["nav_msgs/msg/Odometry"]
    PoseCov, TwistCov = (
        T["geometry_msgs/msg/PoseWithCovariance"],
        T["geometry_msgs/msg/TwistWithCovariance"],
    )
    PoseArray, Float64 = T["geometry_msgs/msg/PoseArray"], T["std_msgs/msg/Float64"]
    poses_t, odom_t = "geometry_msgs/msg/PoseArray", "nav_msgs/msg/Odometry"
    markers_t = "visualization_msgs/msg/MarkerArray"
    children = [f"agent_{a}/base_link" for a in range(n)]

    with rosbag2.Writer(
        path, version=METADATA_VERSION, storage_plugin=rosbag2.StoragePlugin.MCAP
    ) as w:
        conns: dict[str, Any] = {}

        def put(topic: str, msgtype: str, ns: int, msg: Any) -> None:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], ns, ts.serialize_cdr(msg, msgtype))
            counts[topic] = counts.get(topic, 0) + 1

        for k, t in enumerate(run.time.tolist()):
            h, ns = header(t), stamp(t)
            X, Y, Z, QZ, QW = xs[k], ys[k], zs[k], qzs[k], qws[k]
            agents = np.flatnonzero(known[k])
            poses = {
                a: Pose(position=Point(x=X[a], y=Y[a], z=Z[a]),
                        orientation=Quat(x=0.0, y=0.0, z=QZ[a], w=QW[a]))
                for a in agents.tolist()
            }  # fmt: skip
            put("/swarm/poses", poses_t, ns, PoseArray(header=h, poses=list(poses.values())))
            put("/swarm/cost", "std_msgs/msg/Float64", ns, Float64(data=costs[k]))
            for a in np.flatnonzero(active[k]).tolist():
                twist = Twist(linear=V3(x=vx[k][a], y=vy[k][a], z=0.0), angular=zero3)
                odom = Odom(header=h, child_frame_id=children[a],
                            pose=PoseCov(pose=poses[a], covariance=cov),
                            twist=TwistCov(twist=twist, covariance=cov))  # fmt: skip
                put(f"/agent_{a}/odom", odom_t, ns, odom)
            put("/swarm/footprints", markers_t, ns, _markers(T, h, run, agents, k, x, y, alt))
        scales = _grids(T, put, header, run, ox, oy, scenario)
        meta["dfswarm.fields"] = json.dumps(scales)
        for key, value in meta.items():
            w.set_custom_data(key, value)
    return [
        {
            "file": "bag",
            "storage": "mcap",
            "topics": counts,
            "bytes": sum(f.stat().st_size for f in path.iterdir()),
        }
    ]


def _velocity(run: RunData) -> np.ndarray:
    """(T, N, 2) world-frame velocity from the recorded positions (central differences);
    /agent_N/odom gives it in the agent's frame (x along its heading)."""
    if len(run.time) < 2:
        return np.zeros_like(run.positions)
    with np.errstate(invalid="ignore"):
        v = np.gradient(run.positions, run.time, axis=0)
    return np.nan_to_num(v)


def _markers(
    T: Any,
    h: Any,
    run: RunData,
    agents: np.ndarray,
    k: int,
    x: np.ndarray,
    y: np.ndarray,
    alt: np.ndarray,
) -> Any:
    """The footprints at sample ``k``: one SPHERE_LIST marker per support radius, each present
    agent a flat disk of that radius (one marker of many points: a marker per agent costs
    ~30x more to serialise)."""
    M = T["visualization_msgs/msg/Marker"]
    V3, C = T["geometry_msgs/msg/Vector3"], T["std_msgs/msg/ColorRGBA"]
    Pose, Point = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"]
    Quat = T["geometry_msgs/msg/Quaternion"]
    empty = np.zeros(0, np.uint8)
    radius = np.where(np.isfinite(run.support), run.support, 1.0)
    markers = []
    for i, r in enumerate(np.unique(radius[agents])):
        mine = agents[radius[agents] == r]
        points = [Point(x=float(x[k, a]), y=float(y[k, a]), z=float(alt[k, a])) for a in mine]
        markers.append(
            M(
                header=h, ns="footprints", id=i, type=M.SPHERE_LIST, action=M.ADD,
                pose=Pose(position=Point(x=0.0, y=0.0, z=0.0),
                          orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)),
                scale=V3(x=2 * float(r), y=2 * float(r), z=0.1),
                color=C(r=0.2, g=0.5, b=1.0, a=0.3),
                lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
                frame_locked=False, points=points, colors=[], texture_resource="",
                texture=T["sensor_msgs/msg/CompressedImage"](header=h, format="", data=empty),
                uv_coordinates=[], text="", mesh_resource="",
                mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=empty),
                mesh_use_embedded_materials=False,
            )
        )  # fmt: skip
    return T["visualization_msgs/msg/MarkerArray"](markers=markers)


MAX_GRID_FRAMES = 100  # OccupancyGrid frames at most, evenly spread over the recorded samples


def field_frames(run: RunData, scenario: Any) -> dict[int, tuple[list[Any], list[Any]]] | None:
    """D* and E per task at up to MAX_GRID_FRAMES recorded samples, recomputed from the run's
    scenario (``Scenario.fields`` at the recorded positions, headings and times) — or None
    when that cannot be the run's own fields: no scenario, agents lost, added or reassigned
    (their DFs then differ from the first n agents'), or a recomputed final frame that does
    not match ``trajectory.nc``'s (the scenario file changed since the run)."""
    if scenario is None or scenario.events or scenario.random_losses is not None:
        return None
    n, T = run.n_agents, len(run.time)
    if scenario.n_agents != n or tuple(scenario.grid.shape) != run.desired.shape[1:]:
        return None
    frames: dict[int, tuple[list[Any], list[Any]]] = {}
    picks = np.unique(np.linspace(0, T - 1, min(T, MAX_GRID_FRAMES)).round().astype(int))
    for k in picks.tolist():
        fs = scenario.fields(run.positions[k], run.headings[k], float(run.time[k]))
        frames[k] = ([np.array(d) for d in fs.desired], [np.array(e) for e in fs.error])
    last = frames[T - 1]
    tol = 1e-9 * max(1.0, float(np.max(np.abs(run.desired))))
    same = np.allclose(np.array(last[0]), run.desired, rtol=0, atol=tol) and np.allclose(
        np.array(last[1]), run.error, rtol=0, atol=tol
    )
    return frames if same else None


def _grids(
    T: Any, put: Any, header: Any, run: RunData, ox: float, oy: float, scenario: Any = None
) -> dict[str, Any]:
    """D* and max(0, E) of each task as OccupancyGrids (recomputed frames, else the final
    time only); returns what was published and the scales."""
    nx, ny = len(run.xs), len(run.ys)
    (x0, _), (y0, _) = run.bounds
    last = len(run.time) - 1
    frames = field_frames(run, scenario)
    if frames is None:
        frames = {last: (list(run.desired), list(run.error))}
        said = "the final time only (the run keeps its fields at the final time)"
    else:
        said = (f"{len(frames)} of {len(run.time)} recorded samples, evenly spread, recomputed "
                "from the mission (checked: the final one equals trajectory.nc's)")  # fmt: skip

    def info(t: float) -> Any:
        return T["nav_msgs/msg/MapMetaData"](
            map_load_time=header(t).stamp, resolution=float(run.dx), width=nx, height=ny,
            origin=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x0 - ox, y=y0 - oy, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        )  # fmt: skip

    grid_t = "nav_msgs/msg/OccupancyGrid"
    out: dict[str, Any] = {"frames": said, "times_s": [float(run.time[k]) for k in frames],
                           "cell": "round(100 * value / scale), E clipped at 0",
                           "dx_dy": [run.dx, run.dy], "tasks": {}}  # fmt: skip
    for k, name in enumerate(run.task_names):
        scale = max(float(np.max(d[k])) for d, _ in frames.values()) or 1.0
        prefix = "/swarm" if len(run.task_names) == 1 else f"/swarm/task_{k}"
        for j, (desired, error) in frames.items():
            t = float(run.time[j])
            for what, values in (("desired", desired[k]), ("error", np.maximum(error[k], 0.0))):
                cells = np.clip(np.rint(100.0 * values / scale), 0, 100).astype(np.int8)
                data = np.ascontiguousarray(cells.T).ravel()  # row-major, x fastest, from (x0, y0)
                put(f"{prefix}/{what}", grid_t, stamp(t),
                    T[grid_t](header=header(t), info=info(t), data=data))  # fmt: skip
        out["tasks"][name] = {"topics": [f"{prefix}/desired", f"{prefix}/error"], "scale": scale}
    return out
