"""The view server: only loopback Host headers served (no DNS rebinding), quiet disconnects, valid ports."""

from __future__ import annotations

import contextlib
import http.client
import logging
import os
import socket
import time
from pathlib import Path

import pytest

from pincal.exceptions import InputError
from pincal.view.server import MeshcatServer, import_meshcat

UPGRADE = (
    "GET / HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
    "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
)


def status(port: int, path: str, host: str) -> int:
    """The HTTP status of a GET with the given Host header."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        connection.putrequest("GET", path, skip_host=True)
        connection.putheader("Host", host)
        connection.endheaders()
        return connection.getresponse().status
    finally:
        connection.close()


def upgrade_status(port: int, host: str) -> str:
    """The status line of a websocket upgrade request with the given Host header."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(UPGRADE.format(host=host).encode())
        return s.recv(4096).decode("latin-1").split("\r\n")[0]


@pytest.fixture(scope="module")
def server():
    """A running view server holding one object."""
    with MeshcatServer() as running:
        geometry = import_meshcat().geometry
        running.visualizer()["box"].set_object(geometry.Box([0.1, 0.1, 0.1]))
        yield running


@pytest.mark.parametrize("host", ["evil.example:{port}", "attacker.test", "127.0.0.1.nip.io:{port}", "127.0.0.1:1"])
def test_foreign_host_headers_are_refused(server, host):
    """A page, a static file and a websocket upgrade with a foreign Host header get 403 (DNS rebinding)."""
    host = host.format(port=server.port)
    assert status(server.port, "/pincal/", host) == 403
    assert status(server.port, "/static/main.min.js", host) == 403
    assert upgrade_status(server.port, host).startswith("HTTP/1.1 403")


@pytest.mark.parametrize("name", ["127.0.0.1", "localhost", "[::1]", "LOCALHOST"])
def test_loopback_host_headers_are_served(server, name):
    """127.0.0.1, localhost and [::1] with the server's port are served, the websocket upgrades."""
    host = f"{name}:{server.port}"
    assert status(server.port, "/pincal/", host) == 200
    assert upgrade_status(server.port, host).startswith("HTTP/1.1 101")


def test_clients_that_leave_early_are_quiet(server, capfd):
    """Clients that close right after the upgrade, while the scene streams, print nothing on stderr."""
    geometry = import_meshcat().geometry
    import zmq

    visualizer = server.visualizer()
    visualizer.window.zmq_socket.setsockopt(zmq.RCVTIMEO, 20000)  # a server that never replies fails, not hangs
    for k in range(20):
        with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")  # reset
            s.sendall(UPGRADE.format(host=f"127.0.0.1:{server.port}").encode())
        visualizer[f"more/{k}"].set_object(geometry.Box([0.1, 0.1, 0.1]))  # streamed to the gone client
    time.sleep(0.5)
    assert status(server.port, "/pincal/", f"127.0.0.1:{server.port}") == 200  # still serving
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Error" not in err, err


@pytest.mark.parametrize("port", [0, -1, 65536, 99999, 1.5, True])
def test_invalid_ports_are_refused(port):
    """A port outside 1..65535 (or not an integer) is refused, not bound as some other port."""
    with pytest.raises(InputError, match="a web port is an integer from 1 to 65535"):
        MeshcatServer(port=port)


def test_paths_outside_the_static_folder_are_refused_without_a_log_line(server, capfd, caplog):
    """`/static/../` and its encodings get 403 and log nothing (tornado printed a line per request)."""
    host = f"127.0.0.1:{server.port}"
    with caplog.at_level(logging.DEBUG, logger="tornado"):
        for path in ("/static/../../etc/passwd", "/static/..%2f..%2fetc/passwd", "/static/%2e%2e/x"):
            assert status(server.port, path, host) == 403
        assert status(server.port, "/static/main.min.js", host) == 200
        time.sleep(0.2)
    assert capfd.readouterr().err == "" and not [r for r in caplog.records if r.levelno >= logging.WARNING]


def listening_tcp_inodes() -> set[int]:
    """Inodes of this process's TCP sockets in the LISTEN state (Linux /proc)."""
    mine = set()
    for fd in Path("/proc/self/fd").iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                mine.add(int(target[8:-1]))
    listening = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with contextlib.suppress(OSError):
            for line in Path(table).read_text().splitlines()[1:]:
                fields = line.split()
                if fields[3] == "0A":  # LISTEN
                    listening.add(int(fields[9]))
    return mine & listening


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs Linux /proc")
def test_the_zeromq_socket_takes_no_commands_from_other_processes():
    """The view opens one TCP port (the web page); its ZeroMQ socket is inproc://, unreachable from outside."""
    before = listening_tcp_inodes()
    with MeshcatServer() as running:
        opened = listening_tcp_inodes() - before
        assert running.zmq_url.startswith("inproc://") and len(opened) == 1
        geometry = import_meshcat().geometry
        running.visualizer()["box"].set_object(geometry.Box([0.1, 0.1, 0.1]))  # this process still draws
        assert "meshcat/box" in running.scene_objects()
