"""How responsive ``dfswarm serve`` is: 200 agents on 200 × 200 cells.

Measures, in one run on this machine:

* the bare step rate of the same mission over the same steps (``Simulator.step`` in a loop,
  no server): the reference the server's rate is compared with;
* the server's simulated steps per second at full speed, and the frames per second two
  WebSocket clients receive (each counts its own);
* edit latency: from the POST of a brush stroke to the first frame carrying its edit version,
  as a client sees it (median and maximum of repeated edits);
* whether the two clients saw the same frames (identical bytes for each sequence number both got).

Run: ``python benchmarks/bench_live.py [--seconds 6] [--json]`` (needs ``dfswarm[live]``,
``httpx`` and ``websockets``). The server binds 127.0.0.1 on a free port and stops at the end.
"""

from __future__ import annotations

import argparse
import json
import statistics
import threading
import time

import numpy as np


def mission(radius: float = 0.8, n_agents: int = 200, seed: int = 0):
    from dfswarm.mission.load import scenario_from_dict

    rng = np.random.default_rng(seed)
    return scenario_from_dict(
        {
            "name": "bench-live",
            "domain": {"bounds": [[-10.0, 10.0], [-10.0, 10.0]], "spacing": 0.1},
            "footprints": {"sensor": {"shape": "gaussian", "sigma": radius / 2, "radius": radius}},
            "agents": [
                {
                    "footprint": "sensor",
                    "max_speed": 2.0,
                    "positions": rng.uniform(-9.5, 9.5, (n_agents, 2)).tolist(),
                }
            ],
            "regions": [
                {"shape": "disk", "center": [-4.0, 3.0], "radius": 4.0, "level": 0.6},
                {"shape": "disk", "center": [5.0, -4.0], "radius": 3.0, "level": 0.8},
            ],
            "simulation": {"dt": 0.05, "duration": 1000.0},
        },
        source="<bench-live>",
    )


def bare_rate(radius: float, first: int, last: int) -> float:
    """Steps per second of a plain ``Simulator.step`` loop over the same steps the server
    took (the cost of a step depends on where the agents are: compare like with like)."""
    from dfswarm.sim.simulator import Simulator

    sim = Simulator(mission(radius))
    state = sim.reset()
    for _ in range(first):
        state, _ = sim.step(state)
    t0 = time.perf_counter()
    for _ in range(last - first):
        state, _ = sim.step(state)
    return (last - first) / (time.perf_counter() - t0)


class Listener(threading.Thread):
    """A WebSocket client that counts frames and remembers each frame's bytes by sequence."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.connected = threading.Event()
        self.frames: dict[int, bytes] = {}
        self.arrival: list[tuple[float, int]] = []  # (time, edit version)
        self.stop = False

    def run(self) -> None:
        from websockets.sync.client import connect

        from dfswarm.apps.live.frames import HEADER

        with connect(self.url, open_timeout=10, max_size=None) as ws:
            self.connected.set()
            while not self.stop:
                try:
                    data = ws.recv(timeout=1)
                except TimeoutError:
                    continue
                except Exception:
                    return
                head = HEADER.unpack_from(data, 0)
                self.frames[head[3]] = data
                self.arrival.append((time.perf_counter(), head[4]))

    def first_with(self, version: int, after: float, limit: float = 2.0) -> float | None:
        end = time.perf_counter() + limit
        while time.perf_counter() < end:
            for t, v in list(self.arrival):
                if t >= after and v >= version:
                    return t
            time.sleep(0.0005)
        return None


def served(seconds: float, edits: int, radius: float) -> dict:
    import httpx

    from dfswarm.apps.live.server import LiveServer
    from dfswarm.apps.live.session import LiveMission

    m = LiveMission(mission(radius), speed=1000.0)
    with LiveServer(m) as srv:
        ws_url = srv.url("/ws").replace("http://", "ws://")
        a, b = Listener(ws_url), Listener(ws_url)
        a.start()
        b.start()
        a.connected.wait(10)
        b.connected.wait(10)
        time.sleep(1.0)  # warm-up (JIT, first frames)
        s0, fa0, fb0, t0 = m.state.step, len(a.arrival), len(b.arrival), time.perf_counter()
        time.sleep(seconds)
        dt = time.perf_counter() - t0
        s1 = m.state.step
        steps = (s1 - s0) / dt
        fps_a, fps_b = (len(a.arrival) - fa0) / dt, (len(b.arrival) - fb0) / dt
        client = httpx.Client(timeout=10)
        lat = []
        for i in range(edits):
            x = -8.0 + 16.0 * i / max(1, edits - 1)
            t = time.perf_counter()
            r = client.post(srv.url("/api/regions"),
                            json={"op": "paint", "points": [[x, 8.0]], "radius": 0.5})  # fmt: skip
            got = a.first_with(r.json()["version"], t)
            lat.append(float("inf") if got is None else (got - t) * 1000.0)
            time.sleep(0.05)
        a.stop = b.stop = True
        a.join(3)
        b.join(3)
        common = sorted(set(a.frames) & set(b.frames))
        same = all(a.frames[s] == b.frames[s] for s in common)
    return {
        "timed_steps": [s0, s1],
        "server_steps_per_s": steps,
        "frames_per_s": [fps_a, fps_b],
        "edit_latency_ms_median": statistics.median(lat),
        "edit_latency_ms_max": max(lat),
        "frames_compared": len(common),
        "clients_saw_the_same_frames": same,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--edits", type=int, default=20)
    ap.add_argument("--radius", type=float, default=0.8, help="footprint support radius")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    out = {
        "agents": 200,
        "cells": "200 x 200",
        "radius": args.radius,
    }
    out.update(served(args.seconds, args.edits, args.radius))
    out["bare_steps_per_s"] = bare_rate(args.radius, *out["timed_steps"])
    out["server_over_bare"] = out["server_steps_per_s"] / out["bare_steps_per_s"]
    if args.json:
        print(json.dumps(out, indent=2))
        return
    r = args.radius
    print(f"200 agents, 200 x 200 cells, footprint radius {r:g} (sigma {r / 2:g})")
    print(f"  bare Simulator.step loop   {out['bare_steps_per_s']:8.1f} steps/s")
    print(f"  served (full speed)        {out['server_steps_per_s']:8.1f} steps/s "
          f"({out['server_over_bare']:.2f} of bare)")  # fmt: skip
    fa, fb = out["frames_per_s"]
    print(f"  frames delivered           {fa:8.1f} / {fb:.1f} frames/s (two clients)")
    print(f"  edit -> frame latency      {out['edit_latency_ms_median']:8.1f} ms median, "
          f"{out['edit_latency_ms_max']:.1f} ms max")  # fmt: skip
    print(f"  two clients, same frames   {out['clients_saw_the_same_frames']} "
          f"({out['frames_compared']} compared)")  # fmt: skip


if __name__ == "__main__":
    main()
