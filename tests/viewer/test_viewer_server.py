"""The viewer's web server on a real uvicorn (127.0.0.1, a free port): its files only, and a strict socket."""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator

import httpx
import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from mazebot.grid import GridSpec
from mazebot.viewer import ViewerState
from mazebot.viewer.server import STATIC_DIR, ControlCommand, ProtocolError, ViewerServer, parse_control


class FakePlayer:
    def __init__(self) -> None:
        self.calls: list[tuple[str, float | None]] = []

    def play(self) -> None:
        self.calls.append(("play", None))

    def pause(self) -> None:
        self.calls.append(("pause", None))

    def seek(self, t_s: float) -> None:
        self.calls.append(("seek", t_s))


def _state() -> ViewerState:
    st = ViewerState()
    spec = GridSpec(0.0, 0.0, 0.05, 20, 10)
    cells = np.zeros(spec.shape, dtype=np.int8)
    cells[2:8, 2:18] = -60
    st.update_map(spec, cells)
    st.update_slam_pose(0.5, 0.25, 0.0, 1.5)
    return st


@pytest.fixture
def state() -> ViewerState:
    return _state()


# One server per module for the tests that leave the state alone (each start/stop costs ~0.2 s).
@pytest.fixture(scope="module")
def server() -> Iterator[ViewerServer]:
    srv = ViewerServer(_state()).start()
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def _log_server() -> Iterator[tuple[ViewerServer, FakePlayer]]:
    player = FakePlayer()
    srv = ViewerServer(_state(), control=player).start()
    try:
        yield srv, player
    finally:
        srv.stop()


@pytest.fixture
def log_server(_log_server: tuple[ViewerServer, FakePlayer]) -> tuple[ViewerServer, FakePlayer]:
    _log_server[1].calls.clear()
    return _log_server


def _ws_url(srv: ViewerServer) -> str:
    return srv.url.replace("http://", "ws://") + "ws"


def raw_get(srv: ViewerServer, target: str, host: str | None = None) -> tuple[int, bytes]:
    """One HTTP/1.1 GET with the request target sent byte for byte (clients normalise ``..``)."""
    with socket.create_connection((srv.host, srv.port), timeout=5) as s:
        host = host or f"{srv.host}:{srv.port}"
        s.sendall(f"GET {target} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n".encode("latin-1"))
        data = b""
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    return int(head.split(b" ", 2)[1]), body


def test_binds_loopback_on_a_free_port_by_default(server: ViewerServer):
    assert server.host == "127.0.0.1" and server.port > 0
    assert server.url == f"http://127.0.0.1:{server.port}/"
    assert server.running


def test_serves_the_page_and_its_own_static_files(server: ViewerServer):
    r = httpx.get(server.url, timeout=5)
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/html")
    assert '<canvas id="view"' in r.text and "/static/app.js" in r.text
    assert "connect-src 'self'" in r.headers["content-security-policy"]
    assert r.headers["x-content-type-options"] == "nosniff"
    for name, ctype, marker in [("app.js", "text/javascript", "DecompressionStream"),
                                ("style.css", "text/css", "#panel"),
                                ("index.html", "text/html", "<canvas")]:
        r = httpx.get(server.url + "static/" + name, timeout=5)
        assert r.status_code == 200 and r.headers["content-type"].startswith(ctype)
        assert marker in r.text
        assert r.content == (STATIC_DIR / name).read_bytes()
    # Nothing the page loads comes from elsewhere.
    for name in ("index.html", "app.js", "style.css"):
        text = (STATIC_DIR / name).read_text()
        assert "http://" not in text and "https://" not in text and "//cdn" not in text


@pytest.mark.parametrize("target", [
    "/static/../server.py",
    "/static/..%2fserver.py",
    "/static/..%2Fstate.py",
    "/static/%2e%2e/%2e%2e/pyproject.toml",
    "/static/%2e%2e%2f%2e%2e%2fpyproject.toml",
    "/static/....//server.py",
    "/static//etc/passwd",
    "/static/%2Fetc%2Fpasswd",
    "/static/..\\server.py",
    "/static/..%5cserver.py",
    "/static/app.js%00.html",
    "/static/",
    "/static/.",
    "/static/__init__.py",
    "/static/app.js/",
    "/etc/passwd",
    "/../../../../etc/passwd",
    "/server.py",
    "/viewer/static/app.js",
])
def test_path_traversal_and_unknown_paths_are_not_found(server: ViewerServer, target: str):
    status, body = raw_get(server, target)
    assert status in (400, 404), f"{target} -> {status}"
    assert b"import " not in body and b"root:" not in body and b"[project]" not in body


def test_other_methods_and_foreign_hosts_are_refused(server: ViewerServer):
    assert httpx.post(server.url, content=b"x", timeout=5).status_code == 405
    assert httpx.put(server.url + "static/app.js", content=b"x", timeout=5).status_code == 405
    status, _ = raw_get(server, "/", host="evil.example")  # DNS rebinding: a foreign name for our address
    assert status == 400
    assert raw_get(server, "/", host=f"localhost:{server.port}")[0] == 200


def _recv_json(ws, timeout_s: float = 5.0) -> dict:
    return json.loads(ws.recv(timeout=timeout_s))


def test_websocket_pushes_frames_with_the_map_once(state: ViewerState):
    with ViewerServer(state) as server, connect(_ws_url(server), open_timeout=5) as ws:
        hello = _recv_json(ws)
        assert hello == {"type": "hello", "mode": "live", "frame_hz": 10.0, "control": False}
        first = _recv_json(ws)
        assert first["type"] == "frame" and first["map"]["full"]
        assert (first["map"]["width"], first["map"]["height"]) == (20, 10)
        assert first["slam_pose"] == [0.5, 0.25, 0.0]
        t0 = time.monotonic()
        later = [_recv_json(ws) for _ in range(3)]
        assert time.monotonic() - t0 < 3.0  # about 10 Hz
        assert all("map" not in f and "slam_pose" not in f for f in later)  # unchanged: not resent
        assert [f["seq"] for f in later] == sorted(f["seq"] for f in later)
        server.state.update_slam_pose(0.75, 0.25, 0.0, 2.0)
        for _ in range(20):
            f = _recv_json(ws)
            if "slam_pose" in f:
                break
        assert f["slam_pose"] == [0.75, 0.25, 0.0] and f["t"] == 2.0


def _expect_close(ws, code: int) -> None:
    deadline = time.monotonic() + 5
    with pytest.raises(ConnectionClosed) as exc:  # noqa: PT012 - drain frames until the close
        while time.monotonic() < deadline:
            ws.recv(timeout=5)
    assert exc.value.rcvd is not None and exc.value.rcvd.code == code


@pytest.mark.parametrize("message", [
    b"\x00\x01binary",
    "not json",
    "[1, 2]",
    '"play"',
    '{"cmd": "rm -rf /"}',
    '{"cmd": "play", "x": 1}',
    '{"cmd": "seek"}',
    '{"cmd": "seek", "t": "3"}',
    '{"cmd": "seek", "t": NaN}',
    '{"cmd": "seek", "t": Infinity}',
    '{"cmd": "seek", "t": -1}',
    '{"cmd": "seek", "t": true}',
    '{"cmd": "seek", "t": 1e999}',
    '{"cmd": "pause", "cmd2": "play"}',
    '{"cmd": "play", "pad": "' + "x" * 300 + '"}',
])
def test_unexpected_client_messages_close_the_socket(log_server, message):
    srv, player = log_server
    with connect(_ws_url(srv), open_timeout=5) as ws:
        _recv_json(ws)
        ws.send(message)
        _expect_close(ws, 1008)
    assert player.calls == []


def test_oversized_messages_are_refused_by_the_transport(log_server):
    srv, player = log_server
    with connect(_ws_url(srv), open_timeout=5, max_size=None) as ws:
        _recv_json(ws)
        ws.send("x" * 100_000)
        _expect_close(ws, 1009)  # message too big: uvicorn's ws_max_size
    assert player.calls == []


def test_control_commands_reach_the_player(log_server):
    srv, player = log_server
    with connect(_ws_url(srv), open_timeout=5) as ws:
        assert _recv_json(ws)["mode"] == "log"
        for msg in ({"cmd": "pause"}, {"cmd": "seek", "t": 3.5}, {"cmd": "seek", "t": 0}, {"cmd": "play"}):
            ws.send(json.dumps(msg))
        deadline = time.monotonic() + 5
        while len(player.calls) < 4 and time.monotonic() < deadline:
            _recv_json(ws)
    assert player.calls == [("pause", None), ("seek", 3.5), ("seek", 0.0), ("play", None)]


def test_controls_in_a_live_view_are_ignored_with_an_error(server: ViewerServer):
    with connect(_ws_url(server), open_timeout=5) as ws:
        _recv_json(ws)
        ws.send('{"cmd": "play"}')
        for _ in range(30):
            f = _recv_json(ws)
            if f["type"] == "error":
                break
        assert f == {"type": "error", "error": "nothing to play: this is a live view"}
        assert _recv_json(ws)["type"] == "frame"  # still served


def test_websocket_from_another_origin_is_refused(server: ViewerServer):
    with pytest.raises(InvalidStatus) as exc:
        connect(_ws_url(server), open_timeout=5, origin="http://evil.example")  # type: ignore[arg-type]
    assert exc.value.response.status_code == 403
    with connect(_ws_url(server), open_timeout=5, origin=f"http://127.0.0.1:{server.port}") as ws:  # type: ignore[arg-type]
        assert _recv_json(ws)["type"] == "hello"


def test_message_flood_closes_the_socket(log_server):
    srv, _ = log_server
    with connect(_ws_url(srv), open_timeout=5) as ws:
        _recv_json(ws)
        try:
            for _ in range(80):
                ws.send('{"cmd": "pause"}')
        except ConnectionClosed as closed:  # the server's close can arrive before the client stops sending
            assert closed.rcvd is not None and closed.rcvd.code == 1008
            return
        _expect_close(ws, 1008)


@pytest.mark.parametrize(("text", "expected"), [
    ('{"cmd": "play"}', ControlCommand("play")),
    ('{"cmd":"pause"}', ControlCommand("pause")),
    ('{"cmd": "seek", "t": 12}', ControlCommand("seek", 12.0)),
    ('{"t": 0.25, "cmd": "seek"}', ControlCommand("seek", 0.25)),
])
def test_parse_control_accepts_the_protocol(text, expected):
    assert parse_control(text) == expected


@pytest.mark.parametrize(("text", "match"), [
    ("{", "not JSON"),
    ("null", "object"),
    ('{"cmd": 1}', "unknown command"),
    ('{"cmd": "stop"}', "unknown command"),
    ('{"cmd": "seek", "t": NaN}', "non-finite"),
    ('{"cmd": "seek", "t": -0.5}', "finite number >= 0"),
    ('{"cmd": "seek", "t": null}', "finite number >= 0"),
    ('{"cmd": "play", "t": 1}', "expected keys"),
    ("x" * 257, "too long"),
])
def test_parse_control_rejects_everything_else(text, match):
    with pytest.raises(ProtocolError, match=match):
        parse_control(text)


def test_stop_is_prompt_with_a_client_connected(state: ViewerState):
    srv = ViewerServer(state).start()
    with connect(_ws_url(srv), open_timeout=5) as ws:
        _recv_json(ws)
        t0 = time.monotonic()
        srv.stop()
        assert time.monotonic() - t0 < 4.0
        assert not srv.running
        _expect_close(ws, 1012)  # uvicorn's "service restart" on shutdown
    with pytest.raises(OSError):
        socket.create_connection((srv.host, srv.port), timeout=1).close()


def test_a_port_in_use_fails_at_start(state: ViewerState):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        with pytest.raises(OSError):
            ViewerServer(state, port=busy.getsockname()[1]).start()
    with pytest.raises(ValueError, match="port"):
        ViewerServer(state, port=70000)


class BrokenState(ViewerState):
    def frame(self, since_map_version: int = -1, cursor=None) -> dict:
        return {"type": "frame", "t": float("nan")}  # cannot be sent as JSON


def test_a_frame_that_cannot_be_sent_ends_the_client_with_an_internal_error(caplog):
    with ViewerServer(BrokenState()) as srv, connect(_ws_url(srv), open_timeout=5) as ws:
        assert _recv_json(ws)["type"] == "hello"
        _expect_close(ws, 1011)
    assert "cannot send a frame" in caplog.text
