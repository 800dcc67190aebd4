"""The live simulator without a browser: the session (messages, live changes, resets, downloads), the frame
format, fuzzed input, the WebSocket app, and the address it listens on."""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shepherding import Scenario, simulate

pytest.importorskip("starlette")

from shepherding.serve import schema
from shepherding.serve.protocol import HEADER, InputError, decode_frame, parse_message
from shepherding.serve.session import MESSAGE_TYPES, LiveSession

SRC = Path(__file__).resolve().parent.parent / "src"
LONG_RUN = Scenario(n_sheep=20, max_steps=100_000).replace(**{"arena.goal_y": 10_000.0})  # no run ends in a test


@pytest.fixture(scope="module")
def session():
    return LiveSession(Scenario(n_sheep=30, max_steps=3000), seed=2)


def fresh(session, seed=2):
    session.handle({"type": "reset", "seed": seed})
    return session


def test_an_undisturbed_session_is_simulate_step_for_step():
    sc = Scenario(n_sheep=40, n_dogs=3, density=0.02, dog_start="box", max_steps=400)
    s = LiveSession(sc, seed=11)
    while s.step(50):
        pass
    ref = simulate(sc, [11], record=True)
    traj, want = s.trajectory(), ref.trajectories[0]
    assert traj.steps == want.steps == int(ref.steps[0]) and traj.success == bool(ref.success[0])
    np.testing.assert_allclose(traj.sheep, want.sheep, atol=1e-5)  # recorded as float32
    np.testing.assert_allclose(traj.dogs, want.dogs, atol=1e-5)
    np.testing.assert_array_equal(traj.modes, want.modes)
    np.testing.assert_array_equal(traj.chased, want.chased)


def test_frames_round_trip_and_send_obstacles_only_when_they_change(session):
    s = fresh(session)
    f = decode_frame(s.frame())
    h = f["header"]
    assert (h["n_sheep"], h["n_dogs"], h["step"]) == (30, 1, 0)
    assert h["n_obstacles"] == 0 and h["flags"] & 8  # the first frame carries the (empty) obstacle set
    np.testing.assert_allclose(f["sheep"], s.core.sheep[0], atol=1e-5)
    assert len(f["circles"]) == 3 and h["in_goal"] == int(s.core.in_goal[0])
    s.step(3)
    f = decode_frame(s.frame())
    assert f["header"]["step"] == 3 and not f["header"]["flags"] & 8
    s.handle({"type": "obstacle", "action": "add", "x": 10.0, "y": 12.5})
    f = decode_frame(s.frame())
    assert f["header"]["flags"] & 8 and f["obstacles"].tolist() == [[10.0, 12.5]]
    assert len(s.frame()) == HEADER.size + 4 * (3 + 2 * 30 + 6)  # no obstacles again until they change
    s.handle({"type": "obstacle", "action": "remove", "x": 10.4, "y": 12.0})
    assert s.core.n_obstacles == 0


def test_live_changes_apply_from_the_next_step_and_keep_the_state(session):
    s = fresh(session)
    s.step(5)
    before = s.core.sheep.copy()
    replies = s.handle({"type": "set", "changes": {"speed_ratio": 3.0, "sheep.w_dog": 1.5}})
    assert replies[0]["values"]["speed_ratio"] == 3.0 and s.step_count == 5
    np.testing.assert_array_equal(s.core.sheep, before)  # nothing moved
    assert s.core.dog_speed == 3.0
    s.handle({"type": "goal", "x": 40.0, "y": 10.0})
    assert s.core.goal == (40.0, 10.0) and s.scenario.arena.goal == (40.0, 10.0)
    s.handle({"type": "set", "changes": {"switches.circular_path": False, "profile": "authors-code"}})
    assert s.step_count == 5 and s.scenario.profile == "authors-code"


def test_changes_of_the_start_or_shape_start_the_run_again(session):
    s = fresh(session)
    s.step(5)
    s.handle({"type": "set", "changes": {"n_sheep": 12}})
    assert s.step_count == 0 and s.core.n_sheep == 12
    s.step(2)
    s.handle({"type": "set", "changes": {"pattern": [0, 4, 20, 24]}})
    assert s.step_count == 0 and s.scenario.pattern == (0, 4, 20, 24)
    s.handle({"type": "set", "changes": {"model": "strombom"}})
    assert s.scenario.strategy == "strombom" and s.step_count == 0
    s.step(3)
    s.handle({"type": "set", "changes": {"model": "elfiqi", "n_sheep": 30}})


def test_reset_keeps_obstacles_on_request(session):
    s = fresh(session)
    s.handle({"type": "obstacle", "action": "add", "x": 5.0, "y": 5.0})
    s.handle({"type": "reset", "seed": "7", "keep_obstacles": True})
    assert s.seed == 7 and s.obstacles.tolist() == [[5.0, 5.0]]
    s.handle({"type": "reset"})
    assert s.core.n_obstacles == 0


def test_a_taken_over_dog_follows_the_keys_or_walks_to_the_pointer(session):
    s = fresh(session)
    s.handle({"type": "control", "dog": 0})
    start = s.core.dogs[0, 0].copy()
    s.handle({"type": "drive", "direction": [0.0, -1.0]})
    s.step(4)
    np.testing.assert_allclose(s.core.dogs[0, 0], start + np.array([0.0, -4 * s.core.dog_speed]), atol=1e-9)
    assert int(s.core.last[0, 0, 2]) == -1
    s.handle({"type": "drive", "target": [start[0] + 2.0, start[1] - 6.0]})
    s.step(5)  # 2 units away at S_beta = 1.5: it arrives and stops
    np.testing.assert_allclose(s.core.dogs[0, 0], start + np.array([2.0, -6.0]), atol=1e-9)
    s.handle({"type": "control", "dog": None})
    s.step(1)
    assert int(s.core.last[0, 0, 2]) != -1  # the strategy has it back


def test_autoreset_starts_the_next_seed_when_a_run_ends():
    s = LiveSession(Scenario(n_sheep=10, max_steps=20), seed=3)
    s.handle({"type": "autoreset", "on": True})
    s.handle({"type": "run"})
    assert s.step(25) == 25 and s.seed == 4 and s.step_count == 5


@pytest.mark.parametrize(
    ("message", "words"),
    [
        ({"type": "teleport"}, "unknown message type 'teleport'"),
        ({"type": "set"}, "'changes' must be an object"),
        ({"type": "set", "changes": {"nope": 1}}, "'nope' is not a parameter"),
        ({"type": "set", "changes": {"speed_ratio": 0}}, "speed_ratio=0 is out of range"),
        ({"type": "set", "changes": {"n_sheep": 2.5}}, "n_sheep=2.5 is not an integer"),
        ({"type": "set", "changes": {"n_sheep": 10**6}}, "n_sheep=1000000 is out of range"),
        ({"type": "set", "changes": {"switches.jitter": "gauss"}}, "choose one of"),
        ({"type": "set", "changes": {"model": "strombom", "n_dogs": 3}}, "herds alone"),
        ({"type": "set", "changes": {"n_dogs": 101}}, "n_dogs=101 is out of range"),
        ({"type": "set", "changes": {"pattern": [30]}}, "cells must be integers 0..24"),
        ({"type": "step", "count": 0}, "'count'=0 is out of range"),
        ({"type": "obstacle", "action": "add", "x": 1.0}, "'y' is missing"),
        ({"type": "obstacle", "action": "add", "x": 1e9, "y": 0}, "out of range"),
        ({"type": "obstacle", "action": "remove", "x": 1.0, "y": 1.0}, "no obstacle to remove"),
        ({"type": "obstacle", "action": "explode"}, "'action' must be"),
        ({"type": "goal", "x": True, "y": 1}, "'x'=True is not a number"),
        ({"type": "control", "dog": 5}, "'dog'=5 is out of range"),
        ({"type": "drive", "direction": [1, 0]}, "take over a dog first"),
        ({"type": "speed", "steps_per_second": "fast"}, "is not a number"),
        ({"type": "reset", "seed": -1}, "is not a seed"),
        ({"type": "autoreset", "on": "yes"}, "must be true or false"),
    ],
)
def test_bad_messages_name_what_is_wrong_and_change_nothing(session, message, words):
    s = fresh(session)
    s.step(2)
    before = (s.scenario, s.seed, s.step_count, s.controlled, s.core.sheep.copy())
    with pytest.raises(InputError, match=re.escape(words)):
        s.handle(message)
    assert (s.scenario, s.seed, s.step_count, s.controlled) == before[:4]
    np.testing.assert_array_equal(s.core.sheep, before[4])


@pytest.mark.parametrize(
    ("data", "words"),
    [
        ("{not json", "not JSON"),
        ("[1, 2]", "JSON object"),
        ('{"kind": 1}', "string 'type'"),
        (b"\x01\x02", "binary messages"),
        ('{"type": "step", "count": NaN}', "not JSON"),
        ("x" * 70_000, "the limit is"),
    ],
)
def test_malformed_text_is_refused_with_one_line(data, words):
    with pytest.raises(InputError, match=words):
        parse_message(data)


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=10), inner, max_size=3),
    max_leaves=8,
)
FIELDS = st.sampled_from(["count", "seed", "x", "y", "dog", "action", "direction", "target", "on",
                          "steps_per_second", "fps", "changes", "keep_obstacles", "frame"])  # fmt: skip


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(MESSAGE_TYPES), body=st.dictionaries(FIELDS, JSON_VALUES, max_size=4))
def test_fuzzed_messages_either_work_or_raise_input_error(session, kind, body):
    s = session
    msg = {**body, "type": kind}
    if kind == "step" and isinstance(msg.get("count"), int):
        msg["count"] = min(max(msg["count"], -1), 20)  # keep the fuzz fast
    with contextlib.suppress(InputError):
        s.handle(parse_message(json.dumps(msg)))
    s.frame()  # the session still draws
    if s.scenario.n_sheep > 200:
        s.handle({"type": "set", "changes": {"n_sheep": 30}})


def test_controls_cover_every_parameter_with_its_range():
    sc = Scenario()
    names = {c.name: c for c in schema.controls(sc)}
    assert names["speed_ratio"].applies == "live" and names["n_sheep"].applies == "reset"
    assert names["switches.circular_path"].kind == "bool"
    assert names["switches.jitter"].choices == ("box", "unit")
    assert names["sheep.w_dog"].kind == "float" and names["dispersion.n_quadrats"].kind == "int"
    for group in schema.GROUPS:
        for field in getattr(sc, group).__dataclass_fields__:
            assert f"{group}.{field}" in names
    values = schema.values(sc)
    assert set(values) == set(names)
    json.dumps(values)


def test_the_websocket_app_streams_frames_and_answers_bad_input():
    from starlette.testclient import TestClient

    from shepherding.serve.app import LiveApp

    live = LiveApp(LONG_RUN)
    with TestClient(live.app) as client:
        assert "shepherding live" in client.get("/").text
        with client.websocket_connect("/ws") as ws:
            hello = ws.receive_json()
            assert hello["type"] == "hello" and ws.receive_json()["type"] == "config"
            first = decode_frame(ws.receive_bytes())
            ws.send_text("][")
            assert ws.receive_json()["message"].startswith("message is not JSON")
            ws.send_json({"type": "ack", "frame": first["header"]["frame"]})
            ws.send_json({"type": "speed", "steps_per_second": "max"})
            ws.send_json({"type": "run"})
            steps = []
            while len(steps) < 5:
                m = ws.receive()
                if m.get("bytes"):
                    f = decode_frame(m["bytes"])
                    steps.append(f["header"]["step"])
                    ws.send_json({"type": "ack", "frame": f["header"]["frame"]})
            assert steps == sorted(steps) and steps[-1] > 0
            ws.send_json({"type": "pause"})
            token = hello["token"]
            r = client.get(f"/download/{token}/trajectory.parquet")
            assert r.status_code == 200 and r.content[:4] == b"PAR1"
            assert client.get(f"/download/{token}/replay.html").text.startswith("<!DOCTYPE html>")
            assert client.get(f"/download/{token}/passwords.txt").status_code == 404
        assert client.get(f"/download/{token}/replay.html").status_code == 404  # the session closed with its tab


def test_frames_are_dropped_not_queued_for_a_page_that_does_not_acknowledge():
    from starlette.testclient import TestClient

    from shepherding.serve.app import MAX_INFLIGHT, LiveApp

    live = LiveApp(LONG_RUN)
    with TestClient(live.app) as client, client.websocket_connect("/ws") as ws:
        ws.receive_json(), ws.receive_json()
        ws.send_json({"type": "speed", "steps_per_second": "max"})
        ws.send_json({"type": "run"})
        got = [decode_frame(ws.receive_bytes()) for _ in range(MAX_INFLIGHT)]
        time.sleep(1.0)
        (conn,) = live.connections.values()
        assert conn.sent - conn.acked == MAX_INFLIGHT and conn.frames_dropped > 10
        assert conn.session.step_count > got[-1]["header"]["step"] + 50  # the simulation went on
        ws.send_json({"type": "ack", "frame": got[-1]["header"]["frame"]})
        newer = decode_frame(ws.receive_bytes())
        assert newer["header"]["step"] > got[-1]["header"]["step"] + 50  # the latest state, not a stale one


def _listening(port: int) -> list[str]:
    """Local addresses of the TCP sockets listening on ``port`` (from /proc/net/tcp and tcp6)."""
    out = []
    for name in ("tcp", "tcp6"):
        path = Path("/proc/net") / name
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if state == "0A" and int(p, 16) == port:  # 0A: LISTEN
                raw = bytes.fromhex(addr)
                if name == "tcp":
                    out.append(socket.inet_ntop(socket.AF_INET, raw[::-1]))
                else:
                    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                    out.append(socket.inet_ntop(socket.AF_INET6, words))
    return out


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads the listening sockets from /proc/net/tcp")
def test_serve_listens_on_localhost_only_by_default():
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "shepherding", "serve", "--no-browser", "--port", "0", "--sheep", "20"],
        stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        url = None
        deadline = time.time() + 600
        for line in proc.stderr:
            m = re.search(r"at http://127\.0\.0\.1:(\d+)/ \(listening on 127\.0\.0\.1 only", line)
            if m:
                url = int(m.group(1))
                break
            assert time.time() < deadline
        assert url is not None, "no startup line"
        port = url
        for _ in range(100):
            if _listening(port):
                break
            time.sleep(0.1)
        assert _listening(port) == ["127.0.0.1"]
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_serve_reports_a_busy_port_and_a_missing_extra_in_one_line():
    from shepherding.serve.server import bind

    taken = bind("127.0.0.1", 0)
    port = taken.getsockname()[1]
    try:
        with pytest.raises(ValueError, match=rf"cannot listen on 127.0.0.1:{port}: .*--port another number"):
            bind("127.0.0.1", port)
    finally:
        taken.close()
    code = (
        "import sys, builtins\n"
        "real = builtins.__import__\n"
        "def fake(name, *a, **k):\n"
        "    if name.startswith('uvicorn'): raise ImportError('no uvicorn', name='uvicorn')\n"
        "    return real(name, *a, **k)\n"
        "builtins.__import__ = fake\n"
        "from shepherding.cli import main\n"
        "sys.exit(main(['serve', '--no-browser']))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(SRC)})  # fmt: skip
    assert r.returncode == 2
    assert r.stderr.strip() == (
        "shepherding: error: the live simulator needs the web stack (uvicorn is missing): "
        "pip install 'shepherding[serve]' (in a clone: pip install '.[serve]')"
    )


def test_the_dispersion_index_in_the_frame_is_the_flock_s():
    """Eq. 16 on the flock as it is, with quadrats drawn from the run's own dispersion stream (as simulate does)."""
    from shepherding.engine.dispersion import dispersion_index
    from shepherding.engine.rng import seed_states

    s = LiveSession(Scenario(n_sheep=60), seed=5)
    s.step(7)
    got = decode_frame(s.frame())["header"]["dispersion"]
    state = seed_states(5)[2].copy()
    q = np.empty(100)
    want = dispersion_index(s.core.x[0], s.core.y[0], 100, 3.0, state, q, q.copy())
    assert math.isfinite(want) and got == pytest.approx(want, rel=1e-6)


def test_a_run_that_cannot_go_on_stops_with_a_message_and_reset_recovers(monkeypatch):
    s = LiveSession(Scenario(n_sheep=10), seed=1)
    s.handle({"type": "run"})

    def broken(*args, **kwargs):
        raise FloatingPointError("environment 0 (seed 1): positions turned non-finite at step 3")

    monkeypatch.setattr(s.core, "step", broken)
    with pytest.raises(InputError, match=r"the run stopped: .*non-finite.*; reset to start again"):
        s.step(5)
    assert not s.running
    with pytest.raises(InputError, match="the run stopped"):
        s.handle({"type": "step"})
    monkeypatch.undo()
    s.handle({"type": "reset"})
    assert s.step(3) == 3
