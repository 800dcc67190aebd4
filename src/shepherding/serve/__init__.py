"""The live simulator in the browser: ``shepherding serve`` (docs/serve.md).

- :class:`~shepherding.serve.session.LiveSession`: one live run on the stepping core, changed by messages
  (no web dependency).
- :class:`~shepherding.serve.app.LiveApp`: the Starlette app (the page, one WebSocket session per tab,
  downloads); :func:`~shepherding.serve.server.serve` runs it with Uvicorn.

The web stack is the optional extra ``serve`` (``pip install 'shepherding[serve]'``).
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "LiveSession": "shepherding.serve.session",
    "LiveApp": "shepherding.serve.app",
    "serve": "shepherding.serve.server",
}


def __getattr__(name: str) -> Any:  # the web stack is optional: import it only when asked for
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'shepherding.serve' has no attribute {name!r}")


__all__ = list(_LAZY)
