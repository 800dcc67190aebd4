"""The live simulator's wire format: JSON text messages from the page, compact binary frames to it.

A frame is one little-endian binary WebSocket message: a fixed header (:data:`HEADER`), then float32 and int32
arrays, every one 4-byte aligned so the page reads them as typed-array views without copying::

    header            see HEADER_FIELDS
    circles  f32[C]   radii round the flock centre (the strategy's circles: R1, R1+R2, outer)
    sheep    f32[2N]  x0, y0, x1, y1, ...
    dogs     f32[2M]
    targets  f32[2M]  each dog's target of the last step (NaN before the first)
    modes    i32[M]   0 collect, 1 + m formation member m (C, CL, CR, ...), -1 driven from the page
    chased   i32[M]   the sheep each dog collects, or -1
    obstacle f32[2K]  only when FLAG_OBSTACLES is set (the first frame, and after the obstacles change)

At N = 100, M = 10 a frame is 1.1 kB. Messages from the page are JSON objects with a ``type``
(docs/serve.md#messages); :func:`parse_message` checks their form, the session their content.
"""

from __future__ import annotations

import json
import math
import struct
from typing import Any

import numpy as np

FRAME = 1  # the first byte of every binary message
MAX_MESSAGE_BYTES = 65_536

HEADER_FIELDS = (
    ("kind", "B"),
    ("flags", "B"),
    ("n_circles", "H"),
    ("frame", "I"),  # frame number in this session
    ("step", "I"),  # the episode's step
    ("n_sheep", "I"),
    ("n_dogs", "I"),
    ("n_obstacles", "I"),  # obstacles in this frame (0 unless FLAG_OBSTACLES)
    ("in_goal", "I"),  # sheep within the goal radius
    ("max_steps", "I"),
    ("obstacle_version", "I"),  # changes whenever the obstacles do
    ("controlled", "i"),  # the dog driven from the page, or -1
    ("dispersion", "f"),  # index of dispersion of the flock now (NaN: every quadrat empty)
    ("dog_step", "f"),  # mean length of the dogs' last step
    ("goal_x", "f"),
    ("goal_y", "f"),
    ("goal_radius", "f"),
    ("centre_x", "f"),  # flock centre Gamma
    ("centre_y", "f"),
    ("steps_per_second", "f"),  # simulation speed measured over the last second
)
HEADER = struct.Struct("<" + "".join(code for _, code in HEADER_FIELDS))
assert HEADER.size % 4 == 0

FLAG_RUNNING = 1
FLAG_ENDED = 2
FLAG_SUCCESS = 4
FLAG_OBSTACLES = 8
FLAG_RECORDING_FULL = 16  # the session stopped recording (its limit): downloads end there


class InputError(ValueError):
    """A message from the page that cannot be carried out; its text is shown on the page."""


def parse_message(data: Any) -> dict[str, Any]:
    """A message from the page as a dict with a string ``type``; InputError for anything else."""
    if isinstance(data, (bytes, bytearray)):
        raise InputError("binary messages are not accepted: send JSON text")
    if not isinstance(data, str):
        raise InputError("empty message")
    if len(data) > MAX_MESSAGE_BYTES:
        raise InputError(f"message of {len(data):,} characters; the limit is {MAX_MESSAGE_BYTES:,}")
    try:
        msg = json.loads(data, parse_constant=_no_constant)
    except (ValueError, RecursionError) as e:
        raise InputError(f"message is not JSON: {str(e)[:120]}") from None
    if not isinstance(msg, dict):
        raise InputError(f"a message must be a JSON object with a 'type', got {type(msg).__name__}")
    kind = msg.get("type")
    if not isinstance(kind, str):
        raise InputError("a message needs a string 'type'")
    return msg


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows")


def number(msg: dict[str, Any], key: str, lo: float, hi: float, *, integer: bool = False) -> Any:
    """``msg[key]`` as a finite number in [lo, hi] (an int if ``integer``), else InputError naming it."""
    if key not in msg:
        raise InputError(f"{msg['type']}: '{key}' is missing")
    v = msg[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{msg['type']}: '{key}'={v!r} is not a number")
    if integer and v != int(v):
        raise InputError(f"{msg['type']}: '{key}'={v!r} is not an integer")
    if not lo <= v <= hi:
        raise InputError(f"{msg['type']}: '{key}'={v!r} is out of range [{lo:g}, {hi:g}]")
    return int(v) if integer else float(v)


def point(msg: dict[str, Any], key: str, lo: float, hi: float) -> tuple[float, float] | None:
    """``msg[key]`` as an (x, y) pair of finite numbers in [lo, hi], None if null; InputError otherwise."""
    v = msg.get(key)
    if v is None:
        return None
    if not isinstance(v, list) or len(v) != 2:
        raise InputError(f"{msg['type']}: '{key}' must be [x, y]")
    xy = {"type": msg["type"], "x": v[0], "y": v[1]}
    return number(xy, "x", lo, hi), number(xy, "y", lo, hi)


def encode_frame(header: dict[str, Any], circles: np.ndarray, arrays: list[np.ndarray]) -> bytes:
    """One binary frame: the header, the circles' radii, then ``arrays`` (float32 or int32) in order."""
    head = HEADER.pack(*(header[name] for name, _ in HEADER_FIELDS))
    parts = [head, np.asarray(circles, dtype="<f4").tobytes()]
    for a in arrays:
        a = np.asarray(a)
        parts.append(a.astype("<i4" if a.dtype.kind in "iub" else "<f4", copy=False).tobytes())
    return b"".join(parts)


def decode_frame(data: bytes) -> dict[str, Any]:
    """The inverse of :func:`encode_frame` for a live frame (tests and ``benchmarks/bench_serve.py``)."""
    h = dict(zip((name for name, _ in HEADER_FIELDS), HEADER.unpack_from(data), strict=True))
    if h["kind"] != FRAME:
        raise ValueError(f"not a frame (first byte {h['kind']})")
    off = HEADER.size
    out: dict[str, Any] = {"header": h}
    n, m = h["n_sheep"], h["n_dogs"]
    for name, count, dtype in (
        ("circles", h["n_circles"], "<f4"),
        ("sheep", 2 * n, "<f4"),
        ("dogs", 2 * m, "<f4"),
        ("targets", 2 * m, "<f4"),
        ("modes", m, "<i4"),
        ("chased", m, "<i4"),
        ("obstacles", 2 * h["n_obstacles"], "<f4"),
    ):
        out[name] = np.frombuffer(data, dtype=dtype, count=count, offset=off)
        off += 4 * count
    if off != len(data):
        raise ValueError(f"frame of {len(data)} bytes; its header describes {off}")
    for name in ("sheep", "dogs", "targets", "obstacles"):
        out[name] = out[name].reshape(-1, 2)
    return out
