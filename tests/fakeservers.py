"""Servers on 127.0.0.1 that are not dask schedulers, for the tests of ``--scheduler
dask://…`` (dsest.engine's probe): each listens on a free loopback port, serves every
connection in a thread, closes every connection after at most ``hold_s`` seconds (so a
client that would wait forever, as dsest did before it checked the address, is released)
and stops when its ``with`` block ends. Nothing here connects anywhere."""

from __future__ import annotations

import contextlib
import http.server
import socket
import socketserver
import threading
from collections.abc import Iterator

#: What each kind of server does with a connection.
KINDS = ("garbage", "http", "silent", "closes")


class _Handler(socketserver.BaseRequestHandler):
    kind = "garbage"
    hold_s = 4.0

    def handle(self) -> None:
        sock: socket.socket = self.request
        sock.settimeout(self.hold_s)
        with contextlib.suppress(OSError):
            if self.kind == "garbage":  # another protocol's greeting, 8 bytes and more
                sock.sendall(b"SSH-2.0-OpenSSH_9.6\r\n" + b"\xff" * 64)
            if self.kind == "closes":
                return
            while sock.recv(4096):  # hold the connection until the client closes
                pass


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True


class _Quiet(http.server.BaseHTTPRequestHandler):
    """A real HTTP server's handler: it waits for a request line (dask sends none)."""

    timeout = 4.0

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        self.send_response(200)
        self.end_headers()

    def log_message(self, format: str, *args: object) -> None:  # noqa: A002
        pass


@contextlib.contextmanager
def fake_server(kind: str, hold_s: float = 4.0) -> Iterator[str]:
    """A server of ``kind`` (:data:`KINDS`) on 127.0.0.1; yields its ``dask://`` address."""
    if kind == "http":
        _Quiet.timeout = hold_s
        server: socketserver.TCPServer = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Quiet)
    else:
        handler = type("Handler", (_Handler,), {"kind": kind, "hold_s": hold_s})
        server = _Server(("127.0.0.1", 0), handler)
    thread = threading.Thread(
        target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
    )
    thread.start()
    try:
        yield f"dask://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(5)


def closed_port() -> str:
    """A ``dask://`` address on 127.0.0.1 where nothing listens (a port just released)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    return f"dask://127.0.0.1:{port}"
