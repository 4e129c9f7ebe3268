"""The messages on the wire: ROS 2's own types for the vehicles, a versioned schema for the
swarm's knowledge.

Types carry ROS 2's DDS type names (``geometry_msgs::msg::dds_::Twist_``: package, ``msg``,
``dds_``, name with a trailing underscore) and serialise to the same CDR as ROS 2, so that a
ROS 2 node on the same DDS domain reads and writes them. The vehicles' topics are ROS 2's:
``cmd_vel`` (geometry_msgs/msg/Twist, in the vehicle's body frame: linear.x forward, linear.y
left, angular.z the heading rate) and ``odom`` (nav_msgs/msg/Odometry: the pose in the
mission's frame ``map``, the twist in the body frame ``agent_K/base_link``). The swarm's own
messages are ``dfswarm_msgs/msg/Knowledge`` and ``dfswarm_msgs/msg/WorldStatus``
(:data:`MSG_DEFINITIONS`, in ROS 2's .msg syntax, schema version :data:`SCHEMA_VERSION`).

The classes need ``cyclonedds`` (``pip install "dfswarm[onboard]"``): :func:`types` builds
them on first use.
"""

import math
from dataclasses import dataclass
from functools import cache
from types import SimpleNamespace
from typing import Any

import numpy as np

SCHEMA_VERSION = 1  # of dfswarm_msgs/msg/Knowledge and WorldStatus; bumped on any change
EXTRA = 'pip install "dfswarm[onboard]"'
# samples of the shared knowledge topic a reader keeps per agent between two takes (the topic
# is keyless, as ROS 2's types are: its keep-last history is shared by every sender)
KNOWLEDGE_DEPTH = 10

# The swarm's messages in ROS 2's .msg syntax (what a ROS 2 package dfswarm_msgs would hold;
# tests decode the bytes on the wire with rosbags from exactly these texts).
MSG_DEFINITIONS = {
    "dfswarm_msgs/msg/PoseEntry": """\
# What one agent knows of another: its pose, and when that pose was measured.
int32 agent        # agent index in the mission (0-based, the mission's agent order)
float64 x          # position in the mission frame [length units]
float64 y
float64 heading    # rad, counter-clockwise from +x
float64 stamp      # mission time of the pose [s]
""",
    "dfswarm_msgs/msg/Knowledge": """\
# One agent's broadcast: its own pose first, then (gossip) every entry of its table.
uint16 version                        # schema version (1)
int32 sender                          # the broadcasting agent
int8 mode                             # its law's mode: -1 inactive, 0 gradient, 1 potential
float64 cost                          # the mission cost J on the sender's own estimate
dfswarm_msgs/PoseEntry[] entries
""",
    "dfswarm_msgs/msg/WorldStatus": """\
# The simulated world's state, several times a second.
uint16 version                        # schema version (1)
string world_id                       # host:pid:start of the world process
string mission                        # the mission's name
float64 start_wall                    # wall-clock time (Unix s) of mission time 0; 0 before start
float64 time                          # mission time [s]
bool running                          # false before the start and once finished
bool finished                         # the mission's duration is reached
int8[] status                         # per agent: 0 pending, 1 active, 2 lost
float64 cost                          # the mission cost J (true fields)
""",
}


@cache
def types() -> SimpleNamespace:
    """The message classes (cyclonedds IdlStructs with ROS 2's DDS type names)."""
    try:
        from cyclonedds.idl import IdlStruct
        from cyclonedds.idl import types as T
    except ImportError:
        raise ImportError(f"onboard execution needs cyclonedds: {EXTRA}") from None

    @dataclass
    class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
        sec: T.int32
        nanosec: T.uint32

    @dataclass
    class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
        stamp: Time
        frame_id: str

    @dataclass
    class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
        x: T.float64
        y: T.float64
        z: T.float64

    @dataclass
    class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
        x: T.float64
        y: T.float64
        z: T.float64

    @dataclass
    class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
        x: T.float64
        y: T.float64
        z: T.float64
        w: T.float64

    @dataclass
    class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
        position: Point
        orientation: Quaternion

    @dataclass
    class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
        pose: Pose
        covariance: T.array[T.float64, 36]  # type: ignore[type-arg, valid-type]

    @dataclass
    class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
        linear: Vector3
        angular: Vector3

    @dataclass
    class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
        twist: Twist
        covariance: T.array[T.float64, 36]  # type: ignore[type-arg, valid-type]

    @dataclass
    class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
        header: Header
        child_frame_id: str
        pose: PoseWithCovariance
        twist: TwistWithCovariance

    @dataclass
    class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
        clock: Time

    @dataclass
    class PoseEntry(IdlStruct, typename="dfswarm_msgs::msg::dds_::PoseEntry_"):
        agent: T.int32
        x: T.float64
        y: T.float64
        heading: T.float64
        stamp: T.float64

    @dataclass
    class Knowledge(IdlStruct, typename="dfswarm_msgs::msg::dds_::Knowledge_"):
        version: T.uint16
        sender: T.int32
        mode: T.int8
        cost: T.float64
        entries: T.sequence[PoseEntry]  # type: ignore[type-arg]

    @dataclass
    class WorldStatus(IdlStruct, typename="dfswarm_msgs::msg::dds_::WorldStatus_"):
        version: T.uint16
        world_id: str
        mission: str
        start_wall: T.float64
        time: T.float64
        running: bool
        finished: bool
        status: T.sequence[T.int8]  # type: ignore[type-arg]
        cost: T.float64

    # (cyclonedds' array[...] and sequence[...] are IDL annotations mypy cannot read)
    return SimpleNamespace(
        **{
            c.__name__: c
            for c in (
                Time,
                Header,
                Vector3,
                Point,
                Quaternion,
                Pose,
                PoseWithCovariance,
                Twist,
                TwistWithCovariance,
                Odometry,
                Clock,
                PoseEntry,
                Knowledge,
                WorldStatus,
            )
        }
    )


# ------------------------------------------------------------------ conversions
def stamp(seconds: float) -> Any:
    """builtin_interfaces/Time of a time in seconds (≥ 0)."""
    s = max(0.0, float(seconds))
    sec = int(math.floor(s))
    return types().Time(sec, min(int(round((s - sec) * 1e9)), 999_999_999))


def seconds(t: Any) -> float:
    return float(t.sec) + 1e-9 * float(t.nanosec)


def twist(velocity: tuple[float, float], heading: float, turn: float) -> Any:
    """cmd_vel: a mission-frame velocity as ROS's body-frame Twist (x forward, y left)."""
    m = types()
    c, s = math.cos(heading), math.sin(heading)
    vx, vy = velocity
    return m.Twist(m.Vector3(c * vx + s * vy, -s * vx + c * vy, 0.0), m.Vector3(0.0, 0.0, turn))


def velocity_of(tw: Any, heading: float) -> tuple[float, float, float]:
    """(vx, vy, turn) in the mission frame from a body-frame Twist; ValueError if not finite."""
    bx, by, w = float(tw.linear.x), float(tw.linear.y), float(tw.angular.z)
    if not all(math.isfinite(v) for v in (bx, by, w)):
        raise ValueError("cmd_vel: a value is not finite")
    c, s = math.cos(heading), math.sin(heading)
    return c * bx - s * by, s * bx + c * by, w


def odometry(
    agent: int,
    time: float,
    pose: tuple[float, float, float],
    velocity: tuple[float, float],
    turn: float = 0.0,
) -> Any:
    """nav_msgs/Odometry of one vehicle at mission time ``time`` (header.stamp)."""
    m = types()
    x, y, th = pose
    q = m.Quaternion(0.0, 0.0, math.sin(th / 2), math.cos(th / 2))
    body = twist(velocity, th, turn)
    zero = [0.0] * 36
    return m.Odometry(
        m.Header(stamp(time), "map"),
        f"agent_{agent}/base_link",
        m.PoseWithCovariance(m.Pose(m.Point(x, y, 0.0), q), zero),
        m.TwistWithCovariance(body, zero),
    )


def pose_of(odom: Any) -> tuple[float, float, float]:
    """(x, y, heading) from an Odometry (the yaw of its quaternion); ValueError if not finite
    or the quaternion is not a rotation."""
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    vals = (p.x, p.y, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in vals):
        raise ValueError("odom: a value is not finite")
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if not 0.5 < norm < 1.5:
        raise ValueError(f"odom: the orientation is not a unit quaternion (norm {norm:.3g})")
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
    return float(p.x), float(p.y), yaw


def knowledge(sender: int, mode: int, cost: float, entries: np.ndarray) -> Any:
    m = types()
    rows = [
        m.PoseEntry(int(r[0]), float(r[1]), float(r[2]), float(r[3]), float(r[4])) for r in entries
    ]
    return m.Knowledge(SCHEMA_VERSION, int(sender), int(mode), float(cost), rows)


def entries_of(msg: Any) -> np.ndarray:
    """A Knowledge message's entries as rows (agent, x, y, heading, stamp); ValueError for a
    schema version this code does not read."""
    if int(msg.version) != SCHEMA_VERSION:
        raise ValueError(
            f"knowledge: schema version {msg.version} (this dfswarm reads {SCHEMA_VERSION})"
        )
    rows = [(e.agent, e.x, e.y, e.heading, e.stamp) for e in msg.entries]
    return np.array(rows, dtype=float).reshape(-1, 5)


# ------------------------------------------------------------------ topic names
@dataclass(frozen=True)
class Topics:
    """ROS 2 topic names (``/ns/agent_3/cmd_vel``) and their DDS names (``rt/ns/...``).
    ``cmd_vel`` and ``odom`` are patterns with ``{k}`` for the agent; a pattern starting with
    ``/`` is absolute (the namespace is not prefixed), e.g. ``/robot{k}/cmd_vel``."""

    namespace: str = "swarm"
    cmd_vel: str = "agent_{k}/cmd_vel"
    odom: str = "agent_{k}/odom"

    def __post_init__(self) -> None:
        ns = self.namespace.strip("/")
        for part in ns.split("/") if ns else []:
            if (
                not part
                or not (part[0].isalpha() or part[0] == "_")
                or not all(c.isalnum() or c == "_" for c in part)
            ):
                raise ValueError(
                    f"namespace: {self.namespace!r} is not a ROS 2 namespace "
                    "(letters, digits and _, parts starting with a letter)"
                )
        object.__setattr__(self, "namespace", ns)
        for name in ("cmd_vel", "odom"):
            pat = getattr(self, name)
            if "{k}" not in pat:
                raise ValueError(f"{name}: the pattern {pat!r} must contain {{k}} (the agent)")
            try:
                pat.format(k=0)
            except (KeyError, IndexError, ValueError) as exc:
                raise ValueError(f"{name}: bad pattern {pat!r} ({exc})") from None

    def ros(self, relative: str) -> str:
        if relative.startswith("/"):
            return relative
        return f"/{self.namespace}/{relative}" if self.namespace else f"/{relative}"

    @staticmethod
    def dds(ros_name: str) -> str:
        """ROS 2's mapping of a topic name to its DDS topic: ``/a/b`` → ``rt/a/b``."""
        return "rt" + ros_name

    def cmd_vel_of(self, k: int) -> str:
        return self.dds(self.ros(self.cmd_vel.format(k=k)))

    def odom_of(self, k: int) -> str:
        return self.dds(self.ros(self.odom.format(k=k)))

    @property
    def knowledge(self) -> str:
        return self.dds(self.ros("dfswarm/knowledge"))

    @property
    def world(self) -> str:
        return self.dds(self.ros("dfswarm/world"))

    @property
    def clock(self) -> str:
        return self.dds(self.ros("clock"))
