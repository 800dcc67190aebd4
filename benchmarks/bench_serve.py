"""Frames per second the live simulator delivers to real WebSocket clients (docs/serve.md#performance).

Starts ``shepherding serve`` in its own process (N = 100, M = 10, density 0.1 = 250 obstacles by default),
connects clients from this process (the ``websockets`` library, the page's protocol: every frame decoded and
acknowledged), runs each session at ``--speed`` steps a second with the next seed started when a run ends, and
counts the frames each client receives over ``--seconds`` after a warm-up. Prints one session alone, then
``--sessions`` at once (medians and the slowest session), and the steps per second of one session set to
"as fast as it goes".

    python benchmarks/bench_serve.py [--sheep 100 --dogs 10 --density 0.1 --sessions 8 --seconds 10]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import websockets

from shepherding.serve.protocol import decode_frame

SRC = Path(__file__).resolve().parent.parent / "src"


def start_server(args: argparse.Namespace) -> tuple[subprocess.Popen, str]:
    env = {**os.environ, "PYTHONPATH": str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "shepherding", "serve", "--no-browser", "--port", "0", "--sheep", str(args.sheep),
           "--dogs", str(args.dogs), "--density", str(args.density), "--max-steps", "8000"]  # fmt: skip
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=env)
    for line in proc.stderr:
        m = re.search(r"at (http://\S+/) ", line)
        if m:
            return proc, m.group(1).replace("http://", "ws://") + "ws"
    raise RuntimeError("the server did not start: " + " ".join(cmd))


async def client(url: str, speed: float | str, warmup: float, seconds: float) -> dict[str, float]:
    """One session: configure, run, and count frames (and steps) received in the timed window."""
    async with websockets.connect(url, max_size=None) as ws:
        await ws.recv(), await ws.recv()  # hello, config
        for msg in ({"type": "speed", "steps_per_second": speed, "fps": 60}, {"type": "autoreset", "on": True},
                    {"type": "run"}):  # fmt: skip
            await ws.send(json.dumps(msg))
        t0 = time.perf_counter()
        frames = 0
        steps = 0
        size = 0
        last_step = None
        timed = False
        while True:
            data = await ws.recv()
            now = time.perf_counter()
            if isinstance(data, str):
                if json.loads(data)["type"] == "error":
                    raise RuntimeError(data)
                continue
            f = decode_frame(data)
            await ws.send(json.dumps({"type": "ack", "frame": f["header"]["frame"]}))
            step = f["header"]["step"]
            if not timed and now - t0 >= warmup:
                timed, start, frames, steps = True, now, 0, 0
            elif timed:
                frames += 1
                steps += step - last_step if step >= last_step else step  # a new run starts at 0
                size = len(data)
                if now - start >= seconds:
                    return {"fps": frames / (now - start), "steps_per_second": steps / (now - start), "bytes": size}
            last_step = step


async def many(url: str, n: int, speed: float | str, warmup: float, seconds: float) -> list[dict[str, float]]:
    return list(await asyncio.gather(*(client(url, speed, warmup, seconds) for _ in range(n))))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sheep", type=int, default=100)
    p.add_argument("--dogs", type=int, default=10)
    p.add_argument("--density", type=float, default=0.1)
    p.add_argument("--sessions", type=int, default=8)
    p.add_argument("--speed", type=float, default=60.0, help="steps per second of each session (default 2x)")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--warmup", type=float, default=2.0)
    args = p.parse_args()
    proc, url = start_server(args)
    try:
        print(f"live simulator: N = {args.sheep}, M = {args.dogs}, density {args.density:g}, each session at "
              f"{args.speed:g} steps/s, frames capped at 60/s, {os.cpu_count()} cores")  # fmt: skip
        (one,) = asyncio.run(many(url, 1, args.speed, args.warmup, args.seconds))
        print(f"  1 session : {one['fps']:5.1f} frames/s ({one['steps_per_second']:.0f} steps/s, "
              f"{one['bytes']:,} bytes a frame)")  # fmt: skip
        rows = asyncio.run(many(url, args.sessions, args.speed, args.warmup, args.seconds))
        fps = [r["fps"] for r in rows]
        print(f"  {args.sessions} sessions: {statistics.median(fps):5.1f} frames/s median, {min(fps):.1f} the slowest "
              f"({statistics.median(r['steps_per_second'] for r in rows):.0f} steps/s median)")  # fmt: skip
        (fast,) = asyncio.run(many(url, 1, "max", args.warmup, args.seconds))
        print(f"  1 session as fast as it goes: {fast['steps_per_second']:,.0f} steps/s, {fast['fps']:.1f} frames/s")
    finally:
        proc.terminate()
        proc.wait(timeout=20)


if __name__ == "__main__":
    main()
