"""``dfswarm serve``: the live mission behind a local Starlette app on uvicorn.

One asyncio loop steps the mission (each step in a worker thread, so requests are answered
while it computes) and hands every frame to each WebSocket client's own one-slot mailbox: a
slow client only misses frames, a client that floods or stalls is closed, and neither ever
holds up the simulation or the other clients. Every request needs the session token (query
``token=`` or header ``X-DFSwarm-Token``); Host and Origin must name this server, so another
web page cannot drive the swarm even from the same machine.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import io
import json
import re
import secrets
import socket
import tempfile
import threading
import time
import zipfile
from importlib import resources
from pathlib import Path
from typing import Any

from .session import LiveError, LiveMission

EXTRA = "pip install 'dfswarm[live]'"
MAX_BODY = 256 * 1024  # bytes of one API request
MAX_FPS = 30.0
MAX_WS_MESSAGES = 50  # per second from one client; more closes it (the page sends none)
SEND_TIMEOUT = 2.0  # s a client may take to accept one frame
LOOPBACK = {"127.0.0.1", "localhost", "::1"}
NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")


class LiveUnavailable(RuntimeError):
    """The web packages are not installed."""


def require() -> None:
    """Import the server's packages, or say which extra to install."""
    try:
        import starlette  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError as exc:
        raise LiveUnavailable(
            f"the live interface needs {exc.name}: install it with {EXTRA}"
        ) from None


class _Client:
    """One WebSocket: a mailbox holding only the newest frame."""

    def __init__(self) -> None:
        self.frame: bytes | None = None
        self.ready = asyncio.Event()

    def offer(self, frame: bytes) -> None:
        self.frame = frame  # a frame not yet sent is replaced: the newest wins
        self.ready.set()


class Hub:
    """The mission's loop and its WebSocket clients."""

    def __init__(self, mission: LiveMission) -> None:
        self.mission = mission
        self.clients: set[_Client] = set()
        self.seq = 0
        self.frames = 0
        self.wake: asyncio.Event | None = None
        self.shown_version = -1
        self.last: bytes = b""

    def poke(self) -> None:
        """An edit happened: send a frame now (called from request handlers)."""
        if self.wake is not None:
            self.wake.set()

    def _frame(self) -> bytes:
        from .frames import encode

        with self.mission.lock:
            self.seq += 1
            self.shown_version = self.mission.version
            return encode(self.mission, self.seq)

    async def run(self) -> None:
        """Step at the mission's speed; send at most MAX_FPS frames a second (and one at once
        after every edit)."""
        self.wake = asyncio.Event()
        m = self.mission
        next_step = next_frame = time.perf_counter()
        while True:
            now = time.perf_counter()
            if m.running and now >= next_step:
                period = 1.0 / m.speed
                late = now - next_step
                k = 1 if late < period else min(5, int(late / period) + 1)  # catch up a little
                await asyncio.to_thread(m.advance, k)
                next_step = max(next_step + k * period, time.perf_counter() - period)
            now = time.perf_counter()
            if (now >= next_frame and m.running) or m.version != self.shown_version:
                self.last = await asyncio.to_thread(self._frame)
                self.frames += 1
                for c in list(self.clients):
                    c.offer(self.last)
                next_frame = now + 0.75 / MAX_FPS  # slack: a frame per step at 30 steps/s
            wait = (next_step if m.running else now + 0.5) - time.perf_counter()
            if wait > 0:
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(self.wake.wait(), min(wait, 0.5))
            self.wake.clear()


# --------------------------------------------------------------------------- the app
def create_app(
    mission: LiveMission,
    token: str,
    *,
    host: str = "127.0.0.1",
    save_dir: str | Path = "dfswarm-live",
):
    """The Starlette app of one live mission (``host``: the address it is bound to)."""
    require()
    from starlette.applications import Starlette
    from starlette.requests import Request
    from starlette.responses import FileResponse, JSONResponse, Response
    from starlette.routing import Mount, Route, WebSocketRoute
    from starlette.staticfiles import StaticFiles
    from starlette.websockets import WebSocket, WebSocketDisconnect

    hub = Hub(mission)
    static = Path(str(resources.files("dfswarm").joinpath("apps", "live", "static")))
    out_dir = Path(save_dir)

    def refused(conn) -> str:
        """Why this request may not touch the mission ('' when it may)."""
        hostname = _hostname(conn.headers.get("host", ""))
        if host not in ("0.0.0.0", "::") and hostname not in LOOPBACK | {host}:
            return f"Host {hostname!r} is not this server"
        origin = conn.headers.get("origin")
        if origin is not None and origin != f"http://{conn.headers.get('host', '')}":
            return f"Origin {origin!r} is not this server"
        given = conn.query_params.get("token") or conn.headers.get("x-dfswarm-token", "")
        if not hmac.compare_digest(given.encode(), token.encode()):
            return "missing or wrong session token (use the URL the server printed)"
        return ""

    def error(msg: str, status: int = 400) -> JSONResponse:
        return JSONResponse({"error": " ".join(msg.split())}, status_code=status)

    def endpoint(fn, *, body: bool = True):
        async def handle(request: Request):
            why = refused(request)
            if why:
                return error(why, 403)
            data = None
            if body:
                raw = b""
                async for chunk in request.stream():
                    raw += chunk
                    if len(raw) > MAX_BODY:
                        return error(f"request body larger than {MAX_BODY} bytes", 413)
                try:
                    data = json.loads(raw or b"{}")
                except (ValueError, UnicodeDecodeError) as exc:
                    return error(f"body: not valid JSON ({exc})")
            try:
                out = await asyncio.to_thread(fn, data, request)
            except LiveError as exc:
                return error(str(exc))
            except (ValueError, KeyError, IndexError, TypeError) as exc:  # an edit's own check
                return error(f"{request.url.path.removeprefix('/api/')}: {exc}")
            except OSError as exc:  # the save directory cannot be written
                return error(f"{request.url.path.removeprefix('/api/')}: cannot write: {exc}", 500)
            hub.poke()
            return out if isinstance(out, Response) else JSONResponse(out)

        return handle

    def save_name(data) -> str:
        name = (data or {}).get("name", "mission") if isinstance(data, dict) else None
        if not isinstance(name, str) or not NAME.fullmatch(name):
            raise LiveError("save: name: expected 1-64 letters, digits, '-' or '_'")
        return name

    def download_mission(_, request):
        from .export import mission_files

        files = mission_files(mission, "mission")
        if len(files) == 1:
            return Response(
                files["mission.toml"],
                media_type="application/toml",
                headers=_attachment("mission.toml"),
            )
        return Response(
            _zip(files), media_type="application/zip", headers=_attachment("mission.zip")
        )

    def write_mission(data, request):
        from ...output.io import write_atomic
        from .export import mission_files

        name = save_name(data)
        files = mission_files(mission, name)
        out_dir.mkdir(parents=True, exist_ok=True)
        for fname in sorted(files, key=lambda f: f.endswith(".toml")):  # the TOML last
            write_atomic(out_dir / fname, lambda p, b=files[fname]: p.write_bytes(b))
        return {"path": str((out_dir / f"{name}.toml").resolve()), "files": sorted(files)}

    def download_recording(_, request):
        from ...output.io import save_result

        result = mission.result()
        with tempfile.TemporaryDirectory() as d:
            save_result(result, d, figure=False)
            files = {p.name: p.read_bytes() for p in Path(d).iterdir()}
        return Response(
            _zip(files), media_type="application/zip", headers=_attachment("recording.zip")
        )

    def write_recording(data, request):
        from ...output.io import save_result

        path = save_result(mission.result(), out_dir / save_name(data), figure=False)
        return {"path": str(Path(path).resolve())}

    def probe(_, request):
        try:
            x, y = float(request.query_params["x"]), float(request.query_params["y"])
        except (KeyError, ValueError):
            raise LiveError("probe: x and y: expected two numbers (?x=..&y=..)") from None
        return mission.probe(x, y)

    def stats(_, request):
        return {
            "frames": hub.frames,
            "clients": len(hub.clients),
            "step": mission.state.step,
            "version": mission.version,
        }

    async def page(request: Request):
        return FileResponse(static / "index.html")

    async def ws(websocket: WebSocket):
        why = refused(websocket)
        if why:
            await websocket.close(code=1008, reason=why[:120])
            return
        await websocket.accept()
        client = _Client()
        if hub.last:
            client.offer(hub.last)
        hub.clients.add(client)

        async def sender():
            while True:
                await client.ready.wait()
                client.ready.clear()
                frame, client.frame = client.frame, None
                if frame is not None:
                    await asyncio.wait_for(websocket.send_bytes(frame), SEND_TIMEOUT)

        async def receiver():  # the page sends nothing; a flood ends this connection only
            window, count = time.monotonic(), 0
            while True:
                msg = await websocket.receive()
                if msg["type"] == "websocket.disconnect":
                    return
                count += 1
                if time.monotonic() - window > 1.0:
                    window, count = time.monotonic(), 0
                if count > MAX_WS_MESSAGES:
                    await websocket.close(code=1008, reason="too many messages")
                    return

        tasks = [asyncio.create_task(sender()), asyncio.create_task(receiver())]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            hub.clients.discard(client)
            for t in tasks:
                t.cancel()
            for t in tasks:  # a dead socket's errors end here, not in the loop
                with contextlib.suppress(BaseException):
                    await t
            with contextlib.suppress(Exception, WebSocketDisconnect):
                await websocket.close()

    @contextlib.asynccontextmanager
    async def lifespan(app):
        task = asyncio.create_task(hub.run())
        try:
            yield
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    get: dict[str, Any] = {"methods": ["GET"]}
    post: dict[str, Any] = {"methods": ["POST"]}
    routes = [
        Route("/", page),
        Route("/api/state", endpoint(lambda d, r: mission.describe(), body=False), **get),
        Route("/api/probe", endpoint(probe, body=False), **get),
        Route("/api/stats", endpoint(stats, body=False), **get),
        Route("/api/targets", endpoint(lambda d, r: mission.edit_targets(d)), **post),
        Route("/api/regions", endpoint(lambda d, r: mission.edit_regions(d)), **post),
        Route("/api/agents", endpoint(lambda d, r: mission.edit_agents(d)), **post),
        Route("/api/law", endpoint(lambda d, r: mission.set_law(d)), **post),
        Route("/api/run", endpoint(lambda d, r: mission.run_control(d)), **post),
        Route("/api/undo", endpoint(lambda d, r: mission.undo()), **post),
        Route("/api/save", endpoint(download_mission, body=False), **get),
        Route("/api/save", endpoint(write_mission), **post),
        Route("/api/recording", endpoint(download_recording, body=False), **get),
        Route("/api/recording", endpoint(write_recording), **post),
        WebSocketRoute("/ws", ws),
        Mount("/static", StaticFiles(directory=static), name="static"),
    ]
    app = Starlette(routes=routes, lifespan=lifespan)
    app.state.hub = hub
    return app


def _hostname(host_header: str) -> str:
    if host_header.startswith("["):  # [::1]:8050
        return host_header[1:].split("]")[0]
    return host_header.rsplit(":", 1)[0] if host_header.count(":") == 1 else host_header


def _attachment(name: str) -> dict[str, str]:
    return {"Content-Disposition": f'attachment; filename="{name}"'}


def _zip(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            z.writestr(name, data)
    return buf.getvalue()


# --------------------------------------------------------------------------- running it
def bind(host: str, port: int) -> socket.socket:
    """A listening socket (``port`` 0: a free one); OSError names the address."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise OSError(f"cannot listen on {host}:{port} ({exc.strerror or exc})") from None
    sock.listen(64)
    return sock


class LiveServer:
    """A live mission served from a background thread (tests, benchmarks, notebooks)::

    with LiveServer(mission) as srv:
        httpx.get(srv.url("/api/state"))
    """

    def __init__(
        self,
        mission: LiveMission,
        host: str = "127.0.0.1",
        port: int = 0,
        token: str | None = None,
        save_dir: str | Path = "dfswarm-live",
    ) -> None:
        require()
        import uvicorn

        self.mission = mission
        self.token = token or secrets.token_urlsafe(24)
        self.sock = bind(host, port)
        self.host, self.port = host, self.sock.getsockname()[1]
        self.app = create_app(mission, self.token, host=host, save_dir=save_dir)
        config = uvicorn.Config(
            self.app,
            log_level="warning",
            ws_max_size=64 * 1024,
            lifespan="on",
            timeout_graceful_shutdown=2,
        )
        self.server = uvicorn.Server(config)
        self.thread: threading.Thread | None = None

    @property
    def base(self) -> str:
        h = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{h}:{self.port}"

    def url(self, path: str = "/") -> str:
        sep = "&" if "?" in path else "?"
        return f"{self.base}{path}{sep}token={self.token}"

    @property
    def hub(self) -> Hub:
        return self.app.state.hub

    def start(self) -> LiveServer:
        self.thread = threading.Thread(
            target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True
        )
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started and time.monotonic() < deadline and self.thread.is_alive():
            time.sleep(0.02)
        if not self.server.started:
            raise RuntimeError("the live server did not start")
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        if self.thread is not None:
            self.thread.join(10)
        self.sock.close()

    def __enter__(self) -> LiveServer:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()


def host_warning(host: str) -> str | None:
    """The warning printed when the server listens beyond this machine."""
    if host in LOOPBACK:
        return None
    return (
        f"warning: listening on {host}: anyone who can reach this machine and has the URL "
        "(with its token) can drive the mission"
    )


def serve(
    scenario,
    *,
    host: str = "127.0.0.1",
    port: int = 8050,
    open_browser: bool = True,
    save_dir: str | Path = "dfswarm-live",
    echo=print,
) -> None:
    """Serve ``scenario`` live until Ctrl-C (uvicorn ends the loop and closes the sockets)."""
    require()
    import uvicorn

    warning = host_warning(host)
    if warning:
        echo(warning)
    mission = LiveMission(scenario)
    token = secrets.token_urlsafe(24)
    sock = bind(host, port)
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    shown = f"[{shown}]" if ":" in shown else shown
    url = f"http://{shown}:{sock.getsockname()[1]}/?token={token}"
    echo(f"dfswarm live: {scenario.name} at {url}  (Ctrl-C to stop)")
    app = create_app(mission, token, host=host, save_dir=save_dir)
    config = uvicorn.Config(
        app, log_level="warning", ws_max_size=64 * 1024, timeout_graceful_shutdown=2
    )
    server = uvicorn.Server(config)
    if open_browser:
        import webbrowser

        threading.Timer(1.0, webbrowser.open, (url,)).start()
    try:
        server.run(sockets=[sock])
    finally:
        sock.close()
