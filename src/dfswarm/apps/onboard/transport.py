"""How the processes talk: a small interface (publish, subscribe, clock) and its transports.

* :class:`DdsTransport` — Eclipse Cyclone DDS (``cyclonedds``), ROS 2's default middleware.
  By default it is configured for this machine only (:func:`loopback_config`): the loopback
  interface, no multicast, unicast discovery of the peers on 127.0.0.1; leaving the machine
  takes an explicit Cyclone DDS configuration file (``--dds-config``).
* :class:`MemoryTransport` — an in-process bus with the same encoding (the CDR bytes are
  made and read back), for tests that run agents and a world in one process.
* :class:`Delayed` — the test hook that holds every received message for a fixed time.
  This machine's kernel has no ``netem`` (no delay in the network itself), so added delay
  lives here; packet loss is done for real, by iptables in a network namespace (tests).

QoS, as ROS 2 accepts it: writers are reliable, volatile, keep-last 10 (ROS 2's default
profile); every reader here is best-effort, keep-last, which matches both ROS 2's default and
its sensor-data (best-effort) publishers, never turns a lost pose into a late one, and never
makes a writer wait for a slow reader's acknowledgements. Every message here is sent again at
the next period, so none needs a retransmission.

A message that cannot be decoded, or whose content is invalid (checked by the caller), is
dropped and counted (:attr:`Subscription.malformed`), never raised.
"""

from __future__ import annotations

import os
import socket
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

LOOPBACK = "127.0.0.1"
MAX_PARTICIPANTS = 100  # per domain on one machine (Cyclone's auto participant index range)


def loopback_config(interface: str = "lo", peers: tuple[str, ...] = (LOOPBACK,)) -> str:
    """A Cyclone DDS configuration that keeps every packet on this machine: the loopback
    interface, no multicast, unicast discovery of the peers on 127.0.0.1 (one port pair per
    participant: up to :data:`MAX_PARTICIPANTS` on a domain), discovery re-announced every
    second (so a lost announcement costs a second, not Cyclone's default 30)."""
    peer_xml = "".join(f'<Peer address="{p}"/>' for p in peers)
    return (
        "<CycloneDDS><Domain>"
        f'<General><Interfaces><NetworkInterface name="{interface}"/></Interfaces>'
        "<AllowMulticast>false</AllowMulticast></General>"
        "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
        f"<MaxAutoParticipantIndex>{MAX_PARTICIPANTS - 1}</MaxAutoParticipantIndex>"
        f"<Peers>{peer_xml}</Peers><SPDPInterval>1s</SPDPInterval></Discovery>"
        "</Domain></CycloneDDS>"
    )


class Subscription(Protocol):
    @property
    def malformed(self) -> int:
        """Messages dropped: undecodable bytes."""
        ...

    def take(self) -> list[Any]:
        """The messages received since the last call, oldest first (decoded)."""
        ...

    def publishers(self) -> int:
        """How many writers of other participants this reader is matched with."""
        ...


class Transport(Protocol):
    def publish(self, topic: str, msg: Any) -> None: ...

    def subscribe(
        self, topic: str, kind: type, *, reliable: bool = False, depth: int = 10
    ) -> Subscription:
        """A reader of ``topic``; ``depth``: how many samples it keeps between two takes
        (keep-last; a topic that several writers share needs one per writer and period)."""
        ...

    def clock(self) -> float:
        """Wall-clock time, s (Unix epoch)."""
        ...

    def close(self) -> None: ...


def decode(kind: Any, raw: bytes) -> Any:
    """A message from its CDR bytes (with the 4-byte encapsulation header); ValueError if
    they are not one."""
    try:
        return kind.deserialize(bytes(raw))
    except Exception as exc:  # struct.error, IndexError, UnicodeDecodeError, ...
        raise ValueError(f"undecodable {kind.__name__} ({type(exc).__name__}: {exc})") from None


# ------------------------------------------------------------------ Cyclone DDS
class _DdsSubscription:
    def __init__(self, reader: Any, kind: Any) -> None:
        self.reader = reader
        self.kind = kind
        self.malformed = 0
        self.raw: list[bytes] | None = None  # set to a list to keep every sample's bytes

    def take(self) -> list[Any]:
        from cyclonedds._clayer import ddspy_take
        from cyclonedds.core import InstanceState, SampleState, ViewState

        mask = SampleState.Any | ViewState.Any | InstanceState.Any
        out = []
        while True:
            got = ddspy_take(self.reader._ref, mask, 64)
            if isinstance(got, int) or not got:
                break
            for data, info in got:
                if not info.valid_data:
                    continue
                if self.raw is not None:
                    self.raw.append(bytes(data))
                try:
                    out.append(decode(self.kind, data))
                except ValueError:
                    self.malformed += 1
        return out

    def publishers(self) -> int:
        return len(self.reader.get_matched_publications())


class DdsTransport:
    """Cyclone DDS on ``domain`` (0–232). ``config``: a Cyclone DDS XML configuration (None:
    :func:`loopback_config`). The configuration is read when the first participant of the
    process is made, so one process uses one configuration."""

    def __init__(self, domain: int, config: str | None = None) -> None:
        if not 0 <= int(domain) <= 232:
            raise ValueError(f"domain: must be in 0 … 232 (got {domain})")
        os.environ["CYCLONEDDS_URI"] = config if config is not None else loopback_config()
        try:
            from cyclonedds.domain import DomainParticipant
        except ImportError:
            from .wire import EXTRA

            raise ImportError(f"onboard execution needs cyclonedds: {EXTRA}") from None
        self.domain = int(domain)
        self.participant: Any = DomainParticipant(self.domain)
        self._topics: dict[str, Any] = {}
        self._writers: dict[str, Any] = {}
        self._readers: list[Any] = []

    def _topic(self, name: str, kind: Any) -> Any:
        from cyclonedds.topic import Topic

        if name not in self._topics:
            self._topics[name] = Topic(self.participant, name, kind)
        return self._topics[name]

    def publish(self, topic: str, msg: Any) -> None:
        w = self._writers.get(topic)
        if w is None:
            from cyclonedds.core import Policy, Qos
            from cyclonedds.pub import DataWriter
            from cyclonedds.util import duration

            qos = Qos(
                Policy.Reliability.Reliable(duration(milliseconds=100)),
                Policy.History.KeepLast(10),
                Policy.Durability.Volatile,
            )
            w = self._writers[topic] = DataWriter(
                self.participant, self._topic(topic, type(msg)), qos=qos
            )
        w.write(msg)

    def subscribe(
        self, topic: str, kind: type, *, reliable: bool = False, depth: int = 10
    ) -> _DdsSubscription:
        from cyclonedds.core import Policy, Qos
        from cyclonedds.sub import DataReader
        from cyclonedds.util import duration

        rel = (
            Policy.Reliability.Reliable(duration(milliseconds=100))
            if reliable
            else Policy.Reliability.BestEffort
        )
        qos = Qos(
            rel,
            Policy.History.KeepLast(depth),
            Policy.Durability.Volatile,
            Policy.IgnoreLocal.Participant,
        )
        r = DataReader(self.participant, self._topic(topic, kind), qos=qos)
        self._readers.append(r)
        return _DdsSubscription(r, kind)

    def clock(self) -> float:
        return time.time()

    def close(self) -> None:
        self._writers.clear()
        self._readers.clear()
        self._topics.clear()
        self.participant = None  # the participant is deleted with its last reference


# ------------------------------------------------------------------ in memory
@dataclass
class _Bus:
    queues: dict[str, list[tuple[object, deque[bytes]]]] = field(default_factory=dict)
    writers: dict[str, set[int]] = field(default_factory=dict)


class _MemorySubscription:
    def __init__(self, kind: Any, queue: deque[bytes], bus: _Bus, topic: str, owner: int):
        self.kind, self.queue, self.malformed = kind, queue, 0
        self._bus, self._topic, self._owner = bus, topic, owner

    def take(self) -> list[Any]:
        out = []
        while self.queue:
            try:
                out.append(decode(self.kind, self.queue.popleft()))
            except ValueError:
                self.malformed += 1
        return out

    def publishers(self) -> int:
        return len(self._bus.writers.get(self._topic, set()) - {self._owner})


class MemoryTransport:
    """One process's bus: every :class:`MemoryTransport` made with the same ``bus`` hears
    the others (each message serialised to CDR and decoded by each reader)."""

    def __init__(self, bus: _Bus | None = None, clock: Callable[[], float] = time.time) -> None:
        self.bus = bus if bus is not None else _Bus()
        self._clock = clock

    def publish(self, topic: str, msg: Any) -> None:
        self.publish_raw(topic, msg.serialize())
        self.bus.writers.setdefault(topic, set()).add(id(self))

    def publish_raw(self, topic: str, raw: bytes) -> None:
        for owner, q in self.bus.queues.get(topic, []):
            if owner is not self:  # a participant does not hear itself (as IgnoreLocal)
                q.append(bytes(raw))

    def subscribe(
        self, topic: str, kind: type, *, reliable: bool = False, depth: int = 10
    ) -> _MemorySubscription:
        q: deque[bytes] = deque(maxlen=depth)  # keep-last, as the DDS readers
        self.bus.queues.setdefault(topic, []).append((self, q))
        return _MemorySubscription(kind, q, self.bus, topic, id(self))

    def clock(self) -> float:
        return self._clock()

    def close(self) -> None:
        for subs in self.bus.queues.values():
            subs[:] = [(o, q) for o, q in subs if o is not self]
        for w in self.bus.writers.values():
            w.discard(id(self))


# ------------------------------------------------------------------ the delay hook
class _DelayedSubscription:
    def __init__(self, inner: Subscription, delay: float, clock: Callable[[], float]) -> None:
        self.inner, self.delay, self._clock = inner, delay, clock
        self.held: deque[tuple[float, Any]] = deque()

    @property
    def malformed(self) -> int:
        return self.inner.malformed

    def take(self) -> list[Any]:
        now = self._clock()
        for m in self.inner.take():
            self.held.append((now + self.delay, m))
        out = []
        while self.held and self.held[0][0] <= now:
            out.append(self.held.popleft()[1])
        return out

    def publishers(self) -> int:
        return self.inner.publishers()


class Delayed:
    """A transport whose every received message is handed over ``delay`` s after it arrived
    (a test hook: this machine's kernel has no netem to delay packets)."""

    def __init__(self, inner: Transport, delay: float) -> None:
        if not delay >= 0:
            raise ValueError(f"delay: must be >= 0 (got {delay})")
        self.inner, self.delay = inner, float(delay)

    def publish(self, topic: str, msg: Any) -> None:
        self.inner.publish(topic, msg)

    def subscribe(
        self, topic: str, kind: type, *, reliable: bool = False, depth: int = 10
    ) -> Subscription:
        sub = self.inner.subscribe(topic, kind, reliable=reliable, depth=depth)
        return sub if self.delay == 0 else _DelayedSubscription(sub, self.delay, self.clock)

    def clock(self) -> float:
        return self.inner.clock()

    def close(self) -> None:
        self.inner.close()


def open_transport(domain: int, config_file: str | None = None, delay: float = 0.0) -> Transport:
    """The processes' transport: DDS on ``domain`` (loopback only unless ``config_file``
    names a Cyclone DDS configuration), with the test hook's added ``delay`` (s)."""
    config = None
    if config_file is not None:
        with open(config_file, encoding="utf-8") as f:
            config = f.read()
    t: Transport = DdsTransport(domain, config)
    return Delayed(t, delay) if delay > 0 else t


def host_id() -> str:
    """host:pid:start — who a world is."""
    return f"{socket.gethostname()}:{os.getpid()}:{time.time():.6f}"
