"""A live-simulator server in a background thread, on a free localhost port (shared by the serve tests)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from shepherding import Scenario


@contextmanager
def running_server(scenario: Scenario | None = None, seed: int = 0) -> Iterator[tuple[str, object]]:
    """(base URL, LiveApp) of a server that stops when the block ends."""
    import uvicorn

    from shepherding.serve.app import LiveApp
    from shepherding.serve.server import bind

    live = LiveApp(scenario, seed)
    live.prepare()
    sock = bind("127.0.0.1", 0)
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(live.app, log_level="warning", lifespan="off"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.time() + 30
    while not server.started:
        if time.time() > deadline or not thread.is_alive():
            raise RuntimeError("the live server did not start")
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}/", live
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        sock.close()
