"""The WebSocket's binary frames: poses and down-sampled D* and max(0, E) maps of one instant.

Layout (little-endian, no padding), format version 1::

    offset  type        field
    0       4 bytes     magic b"DFSW"
    4       u16         format version (1)
    6       u16         number of tasks M
    8       u32         frame sequence number (per server)
    12      u32         edit version (GET /api/state's "version"; an edit is visible once a
                        frame carries its version or a later one)
    16      u32         step
    20      f64         time [s]
    28      f64         mission cost J
    36      u32         number of agents n
    40      u32         number of targets W
    44      u16         map width mw (cells along x)
    46      u16         map height mh (cells along y)
    48      f32         D* scale: map byte 255 = this value
    52      f32         E scale: map byte 255 = this value
    56      u8          flags: bit 0 running; bit 1 altitudes (the block at the end)
    57      3 bytes     reserved
    60      M × f64     per-task cost J_k
    ...     n × 16      agents: f32 x, f32 y, f32 heading, i8 status, i8 mode, u16 group
    ...     W × 12      targets: f32 x, f32 y, u16 task, u16 reserved
    ...     mw × mh u8  D* (summed over tasks), image rows from the top (+y) down, x left→right
    ...     mw × mh u8  max(0, E) (summed over tasks), same layout
    ...     n × 8       altitude missions only (flags bit 1): f32 z above take-off (NaN for an
                        agent that flies at no altitude), f32 ground support of its footprint
                        at z (the radius the page draws; 0 for inactive agents)

Maps are block maxima of the grid, down-sampled to at most ``MAP_CELLS`` cells per side.
Planar missions' frames have no altitude block (bit 1 clear).
"""

from __future__ import annotations

import math
import struct

import numpy as np

MAGIC = b"DFSW"
FORMAT = 1
MAP_CELLS = 128
HEADER = struct.Struct("<4sHHIIIddIIHHffB3x")
AGENT = np.dtype(
    [
        ("x", "<f4"),
        ("y", "<f4"),
        ("heading", "<f4"),
        ("status", "i1"),
        ("mode", "i1"),
        ("group", "<u2"),
    ]
)
TARGET = np.dtype([("x", "<f4"), ("y", "<f4"), ("task", "<u2"), ("reserved", "<u2")])
ALTITUDE = np.dtype([("z", "<f4"), ("ground", "<f4")])
ALTITUDES_FLAG = 2


def downsample(field: np.ndarray, cells: int = MAP_CELLS) -> np.ndarray:
    """Block maximum of an ``(nx, ny)`` field, as an image ``(mh, mw)`` with row 0 at +y."""
    nx, ny = field.shape
    f = max(1, math.ceil(max(nx, ny) / cells))
    mw, mh = math.ceil(nx / f), math.ceil(ny / f)
    pad = np.zeros((mw * f, mh * f))
    pad[:nx, :ny] = field
    return pad.reshape(mw, f, mh, f).max(axis=(1, 3)).T[::-1]


def _quantise(img: np.ndarray) -> tuple[bytes, float]:
    top = float(img.max()) if img.size else 0.0
    if not (top > 0 and math.isfinite(top)):
        return bytes(img.size), 0.0
    q = np.clip(np.rint(img * (255.0 / top)), 0, 255).astype(np.uint8)
    return q.tobytes(), top


def altitude_block(sim, s) -> np.ndarray:
    """(n,) ALTITUDE rows of state ``s``: z and the ground support of each active agent's
    footprints at z (the largest over its tasks; an altitude-dependent DF's member at z)."""
    from ...core.altitude import AltitudeFootprint

    out = np.zeros(s.n_agents, ALTITUDE)
    z = s.altitudes
    out["z"] = z
    h = min(sim.grid.dx, sim.grid.dy)
    for a in np.flatnonzero(s.active & np.isfinite(z)):
        fps = s.taskmaps[a].values()
        out["ground"][a] = max((float(fp.member(float(z[a]), h).support)
                                if isinstance(fp, AltitudeFootprint) else float(fp.support)
                                for fp in fps), default=0.0)  # fmt: skip
    return out


def encode(mission, seq: int) -> bytes:
    """One frame of ``mission`` (a :class:`LiveMission`; the caller holds its lock)."""
    sim, s, ev = mission.sim, mission.state, mission.evaluation
    fs = ev.fields
    dstar = downsample(np.sum(fs.desired, axis=0))
    err = downsample(np.sum([np.maximum(e, 0.0) for e in fs.error], axis=0))
    dbytes, dmax = _quantise(dstar)
    ebytes, emax = _quantise(err)
    mh, mw = dstar.shape
    agents = np.zeros(s.n_agents, AGENT)
    agents["x"], agents["y"] = s.positions[:, 0], s.positions[:, 1]
    agents["heading"], agents["status"], agents["mode"] = s.headings, s.status, ev.mode
    agents["group"] = s.group
    tg = [
        (k, tgt.position_at(s.time)) for _, k, tgt in sim.targets() if tgt.schedule.active(s.time)
    ]
    targets = np.zeros(len(tg), TARGET)
    for r, (k, p) in enumerate(tg):
        targets[r] = (p[0], p[1], k, 0)
    head = HEADER.pack(
        MAGIC,
        FORMAT,
        len(sim.tasks),
        seq & 0xFFFFFFFF,
        mission.version,
        s.step,
        s.time,
        ev.cost,
        s.n_agents,
        len(tg),
        mw,
        mh,
        dmax,
        emax,
        int(mission.running) | (ALTITUDES_FLAG if s.altitudes is not None else 0),
    )
    costs = np.asarray(ev.task_cost, "<f8").tobytes()
    parts = [head, costs, agents.tobytes(), targets.tobytes(), dbytes, ebytes]
    if s.altitudes is not None:
        parts.append(altitude_block(sim, s).tobytes())
    return b"".join(parts)


def decode(frame: bytes) -> dict:
    """The inverse of :func:`encode` (tests and scripts read frames with it)."""
    (magic, fmt, m, seq, version, step, t, cost, n, w, mw, mh, dmax, emax, flags) = (
        HEADER.unpack_from(frame, 0)
    )
    if magic != MAGIC or fmt != FORMAT:
        raise ValueError("not a dfswarm live frame")
    o = HEADER.size
    costs = np.frombuffer(frame, "<f8", m, o)
    o += 8 * m
    agents = np.frombuffer(frame, AGENT, n, o)
    o += AGENT.itemsize * n
    targets = np.frombuffer(frame, TARGET, w, o)
    o += TARGET.itemsize * w
    dstar = np.frombuffer(frame, np.uint8, mw * mh, o).reshape(mh, mw) * (dmax / 255.0)
    o += mw * mh
    err = np.frombuffer(frame, np.uint8, mw * mh, o).reshape(mh, mw) * (emax / 255.0)
    o += mw * mh
    alt = np.frombuffer(frame, ALTITUDE, n, o) if flags & ALTITUDES_FLAG else None
    return {
        "seq": seq,
        "version": version,
        "step": step,
        "time": t,
        "cost": cost,
        "task_cost": costs,
        "agents": agents,
        "targets": targets,
        "dstar": dstar,
        "error": err,
        "running": bool(flags & 1),
        "altitudes": None if alt is None else alt["z"],
        "ground": None if alt is None else alt["ground"],
    }
