"""Running the live simulator: bind the address (localhost unless told otherwise), start Uvicorn, open the page."""

from __future__ import annotations

import ipaddress
import socket
import sys
import threading
import time
import webbrowser
from collections.abc import Callable

import uvicorn

from shepherding.scenario import Scenario
from shepherding.serve.app import LiveApp
from shepherding.serve.protocol import InputError
from shepherding.serve.session import check_live

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def bind(host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> socket.socket:
    """A listening TCP socket on ``host:port`` (port 0: any free port); ValueError saying why not."""
    if not 0 <= port <= 65535:
        raise ValueError(f"port={port} is not a TCP port (0..65535; 0 picks a free one)")
    try:
        info = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except socket.gaierror as e:
        raise ValueError(f"host={host!r} does not resolve: {e.strerror}") from None
    family, kind, proto, _, address = info
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(address)
    except OSError as e:
        sock.close()
        hint = " (give --port another number, or 0 for any free port)" if e.errno == 98 else ""
        raise ValueError(f"cannot listen on {host}:{port}: {e.strerror}{hint}") from None
    sock.listen(128)
    return sock


def serve(
    scenario: Scenario | None = None,
    seed: int = 0,
    *,
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    open_browser: bool = True,
    log_level: str = "warning",
    announce: Callable[[str], None] | None = None,
) -> None:
    """Serve the live simulator until interrupted (Ctrl-C or SIGTERM).

    Args:
        scenario: every new tab's start (default ``Scenario()``); any model, strategy, profile or switch.
        seed: every new tab's seed.
        host: the address to listen on: 127.0.0.1 (only this machine) unless told otherwise. The server has
            no authentication: listening on another address lets anyone who can reach it run simulations.
        port: TCP port (0: any free one).
        open_browser: open the page in the default browser once the server listens.
        log_level: Uvicorn's log level.
        announce: where the startup lines go (default: stderr).
    """
    say = announce or (lambda text: print(text, file=sys.stderr, flush=True))
    scenario = Scenario() if scenario is None else scenario
    try:
        check_live(scenario)
    except InputError as e:
        raise ValueError(str(e)) from None
    live = LiveApp(scenario, seed)
    sock = bind(host, port)
    bound_host, bound_port = sock.getsockname()[:2]
    shown = f"[{bound_host}]" if ":" in bound_host else bound_host
    url = f"http://{shown}:{bound_port}/"
    say("shepherding serve: preparing the kernel (the first use of a model compiles it: a few minutes)")
    live.prepare()
    if is_loopback(bound_host):
        say(f"shepherding serve: live simulator at {url} (listening on {bound_host} only: this machine)")
    else:
        say(f"shepherding serve: live simulator at {url} (listening on {bound_host}: other machines can reach it; "
            "it has no authentication)")  # fmt: skip
    say("shepherding serve: Ctrl-C stops it")
    server = uvicorn.Server(uvicorn.Config(live.app, log_level=log_level, lifespan="off"))
    if open_browser:
        page = url if not bound_host.startswith("0.0.0.0") else f"http://127.0.0.1:{bound_port}/"

        def open_when_ready() -> None:
            for _ in range(200):
                if server.started:
                    webbrowser.open(page)
                    return
                time.sleep(0.05)

        threading.Thread(target=open_when_ready, daemon=True).start()
    server.run(sockets=[sock])
