"""The live simulator's web app (Starlette): the page, one WebSocket session per browser tab, and downloads.

Each tab's session runs on the server, on the Numba stepping core. A per-connection task steps it at the
page's speed and sends the state as binary frames (:mod:`shepherding.serve.protocol`) at up to ``fps`` frames
a second; a frame is sent only once the page has acknowledged all but one of those before it, so a slow page
or network gets fewer frames, never a queue of stale ones (the simulation keeps its speed either way).

Every message from the page is validated (:meth:`LiveSession.handle`); one that is malformed or cannot be
done gets an ``error`` reply that the page shows, and the session goes on. Nothing a page sends can stop
the server: any other exception in handling is reported to the page and logged.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import secrets
import tempfile
import time
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import HTMLResponse, PlainTextResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from shepherding.scenario import Scenario
from shepherding.serve.protocol import InputError, parse_message
from shepherding.serve.session import LiveSession
from shepherding.viz.replay import replay_html

log = logging.getLogger("shepherding.serve")

MAX_INFLIGHT = 2  # frames sent and not yet acknowledged; beyond this frames are dropped
TICK = 0.004  # seconds between looks at a session
MAX_SESSIONS = 32
SLOW_MESSAGES = ("set", "reset")  # may build a core (and compile a kernel on first use): off the event loop


@dataclass
class Connection:
    session: LiveSession
    token: str
    sent: int = 0  # frame number of the last frame sent
    acked: int = 0
    busy: bool = False  # a slow message is being carried out in a worker thread
    dirty: bool = True  # something changed since the last frame
    frames_dropped: int = 0
    carry: float = 0.0  # steps owed at the session's speed
    started: float = field(default_factory=time.perf_counter)


class LiveApp:
    """The sessions of one server, and the Starlette app that serves them.

    Args:
        scenario: every new session's start (default ``Scenario()``).
        seed: every new session's seed.
        max_sessions: open tabs at once; another gets an error and is closed.
    """

    def __init__(self, scenario: Scenario | None = None, seed: int = 0, *, max_sessions: int = MAX_SESSIONS) -> None:
        self.scenario = Scenario() if scenario is None else scenario
        self.seed = seed
        self.max_sessions = max_sessions
        self.connections: dict[str, Connection] = {}
        self.page = files("shepherding.serve").joinpath("live.html").read_text(encoding="utf-8")
        self.app = Starlette(
            routes=[
                Route("/", self.index),
                WebSocketRoute("/ws", self.websocket),
                Route("/download/{token}/{name}", self.download),
            ]
        )

    def prepare(self) -> None:
        """Load (or compile, on first use) the start scenario's kernel before the first tab connects."""
        LiveSession(self.scenario, self.seed)

    async def index(self, request: Request) -> Response:
        return HTMLResponse(self.page)

    async def download(self, request: Request) -> Response:
        conn = self.connections.get(request.path_params["token"])
        if conn is None:
            return PlainTextResponse("no such session (it closed with its tab)", status_code=404)
        name = request.path_params["name"]
        if name not in ("trajectory.parquet", "replay.html"):
            return PlainTextResponse("downloads: trajectory.parquet or replay.html", status_code=404)
        s = conn.session
        if not s.recorder.last:
            return PlainTextResponse("nothing recorded yet: step the run first", status_code=409)
        traj = s.trajectory()
        stem = f"shepherding-live-seed{s.seed}-step{traj.steps}"
        if name == "replay.html":
            body = replay_html(traj).encode("utf-8")
            kind, filename = "text/html; charset=utf-8", stem + ".html"
        else:
            with tempfile.TemporaryDirectory() as tmp:
                body = traj.save(Path(tmp) / "run.parquet").read_bytes()
            kind, filename = "application/vnd.apache.parquet", stem + ".parquet"
        return Response(body, media_type=kind, headers={"Content-Disposition": f'attachment; filename="{filename}"'})

    async def websocket(self, ws: WebSocket) -> None:
        await ws.accept()
        if len(self.connections) >= self.max_sessions:
            await ws.send_json({"type": "error", "message": f"the server holds {self.max_sessions} sessions already"})
            await ws.close()
            return
        token = secrets.token_urlsafe(12)
        try:
            session = await asyncio.to_thread(LiveSession, self.scenario, self.seed)
        except Exception as e:  # the start scenario was checked when the server started: report, do not crash
            log.exception("could not start a session")
            await ws.send_json({"type": "error", "message": f"could not start a session: {e}"})
            await ws.close()
            return
        conn = Connection(session, token)
        self.connections[token] = conn
        try:
            await ws.send_json({"type": "hello", "token": token, "server": "shepherding serve"})
            await ws.send_json(session.config())
            runner = asyncio.create_task(self._run(ws, conn))
            receiver = asyncio.create_task(self._receive(ws, conn))
            done, pending = await asyncio.wait({runner, receiver}, return_when=asyncio.FIRST_COMPLETED)
            for task in pending:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task
            for task in done:
                if not task.cancelled() and task.exception() is not None:
                    exc = task.exception()
                    if not isinstance(exc, (WebSocketDisconnect, RuntimeError)):
                        log.error("session %s ended by %r", token, exc)
        finally:
            self.connections.pop(token, None)

    async def _receive(self, ws: WebSocket, conn: Connection) -> None:
        while True:
            message = await ws.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("text")
            if data is None:
                data = message.get("bytes") or None
            replies: list[dict[str, Any]] = []
            try:
                msg = parse_message(data)
                if msg["type"] == "ack":
                    conn.session.handle(msg)
                    conn.acked = max(conn.acked, min(int(msg["frame"]), conn.sent))
                    continue
                if msg["type"] in SLOW_MESSAGES:
                    conn.busy = True
                    try:
                        replies = await asyncio.to_thread(conn.session.handle, msg)
                    finally:
                        conn.busy = False
                else:
                    replies = conn.session.handle(msg)
            except InputError as e:
                replies = [{"type": "error", "message": str(e)}]
            except Exception as e:  # a bug, not bad input: the page hears of it and the session goes on
                log.exception("message %r", data if isinstance(data, str) else "(binary)")
                replies = [{"type": "error", "message": f"internal error: {type(e).__name__}: {e}"}]
            conn.dirty = True
            for reply in replies:
                await ws.send_json(reply)

    def running_sessions(self) -> int:
        return sum(1 for c in self.connections.values() if c.session.running)

    def _advance(self, conn: Connection, now: float, elapsed: float) -> int:
        """Step a running session for one tick: ``elapsed`` seconds' worth at its speed, or as many steps as
        fit in its share of the tick at "as fast as it goes"; returns the steps taken."""
        s = conn.session
        if not s.running or (s.ended and not s.autoreset):
            conn.carry = 0.0
            return 0
        # each tick's stepping is bounded, and shared between the running sessions
        deadline = now + 0.5 / s.fps / max(1, self.running_sessions())
        taken = 0
        if s.steps_per_second is None:
            while s.running and time.perf_counter() < deadline and s.step(1):
                taken += 1
            return taken
        conn.carry += elapsed * s.steps_per_second
        due = int(conn.carry)
        conn.carry -= due
        while due > 0 and s.running and s.step(1):
            due -= 1
            taken += 1
            if time.perf_counter() > deadline:
                conn.carry = 0.0  # too slow for this speed: go as fast as it goes, owe nothing
                break
        return taken

    async def _run(self, ws: WebSocket, conn: Connection) -> None:
        s = conn.session
        last = time.perf_counter()
        last_frame = 0.0
        while True:
            now = time.perf_counter()
            if not conn.busy:
                was_running = s.running
                taken = 0
                try:
                    taken = self._advance(conn, now, now - last)
                except InputError as e:  # the run stopped (a non-finite state, a plug-in's error): say so
                    await ws.send_json({"type": "error", "message": str(e)})
                if taken or s.running != was_running:
                    conn.dirty = True
                interval = 1.0 / s.fps
                if conn.dirty and now - last_frame >= interval:
                    if conn.sent - conn.acked < MAX_INFLIGHT:
                        await ws.send_bytes(s.frame())
                        conn.sent = s.frame_number
                        conn.dirty = False
                        # on the frame clock, not the tick's: ticks would round every interval up
                        last_frame = max(last_frame + interval, now - interval)
                    elif s.running:
                        conn.frames_dropped += 1
            last = now
            await asyncio.sleep(TICK)
