"""A meshcat server bound to 127.0.0.1 only, with pincal's page around meshcat's viewer.

meshcat's own bridge (``meshcat.servers.zmqserver.ZMQWebSocketBridge``) takes scene commands on a
ZeroMQ TCP socket, which any local process can connect to, and opens its web port with
``app.listen(port)``, which listens on every interface. :class:`MeshcatServer` runs the same
bridge in a background thread with its ZeroMQ socket *in the process* (``inproc://``: no other
process can send it scene commands, pincal's own :class:`meshcat.Visualizer` shares its ZeroMQ
context) and its web port on the loopback address, serves only requests whose ``Host`` header is
``127.0.0.1``, ``localhost`` or ``[::1]`` with its port (a web page elsewhere cannot reach it by
DNS rebinding), stays quiet when a client leaves early or asks for a path outside the static
folder (a 403 without a log line), and adds the page ``/pincal/``:
meshcat's viewer with a title, a legend, a caption and stepping controls (:mod:`pincal.view.page`
builds it). The page loads three.js from
meshcat's bundled ``main.min.js``, so it works without internet.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import logging
import threading
import uuid
from typing import Any

from pincal.exceptions import InputError
from pincal.view.page import page_html, view_routes


class MeshcatServer:
    """meshcat's web/ZeroMQ bridge on 127.0.0.1 only, run in a background thread.

    ``with MeshcatServer() as server:`` starts it; :attr:`url` is the page to open. The web
    port is ``port`` (default: a free one), bound to the loopback address, so the view is not
    reachable from other machines; the ZeroMQ socket is an ``inproc://`` one, reachable from
    this process only (:meth:`visualizer` gives a client).

    Args:
        port: web port, or None for a free one.
    """

    HOST = "127.0.0.1"

    def __init__(self, port: int | None = None) -> None:
        if port is not None and (isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535):
            raise InputError(f"port {port!r}: a web port is an integer from 1 to 65535 (or None for a free one)")
        self._requested_port = port
        self._thread: threading.Thread | None = None
        self._bridge: Any = None
        self._error: BaseException | None = None
        self._ready = threading.Event()
        self._clients: list[Any] = []
        self.page_title = "pincal"
        self.legend_html = ""
        #: Camera and stepping set-up of the page (:func:`pincal.view.page.page_html`).
        self.page_options: dict[str, Any] = {}
        #: What answers the page's pose requests (:func:`pincal.view.page.view_routes`), or None.
        self.controller: Any = None

    # ------------------------------------------------------------------ life cycle
    def start(self) -> MeshcatServer:
        """Start the server thread and wait until both sockets listen."""
        if self._thread is not None:
            return self
        self._thread = threading.Thread(target=self._run, name="pincal-meshcat", daemon=True)
        self._thread.start()
        self._ready.wait(timeout=30)
        if self._error is not None:
            error, self._error = self._error, None
            self._thread.join(timeout=5)
            self._thread = None
            if isinstance(error, OSError):
                raise InputError(f"cannot start the view on port {self._requested_port}: {error.strerror or error}")
            raise error
        if self._bridge is None:  # pragma: no cover - the thread hung
            raise RuntimeError("the meshcat server did not start within 30 s")
        return self

    def close(self) -> None:
        """Stop the server and free its ports."""
        thread, bridge = self._thread, self._bridge
        if thread is None or bridge is None:
            return
        for client in self._clients:
            client.window.zmq_socket.close(linger=0)
        self._clients.clear()
        bridge.ioloop.add_callback(bridge.ioloop.stop)
        thread.join(timeout=10)
        self._thread = self._bridge = None

    def __enter__(self) -> MeshcatServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ addresses
    @property
    def port(self) -> int:
        """The web port."""
        return int(self._require().fileserver_port)

    @property
    def url(self) -> str:
        """The pincal page (title, legend and meshcat's viewer)."""
        return f"http://{self.HOST}:{self.port}/pincal/"

    @property
    def meshcat_url(self) -> str:
        """Meshcat's own page (the viewer without pincal's title and legend)."""
        return f"http://{self.HOST}:{self.port}/static/"

    @property
    def zmq_url(self) -> str:
        """The ZeroMQ address (``inproc://...``) that :class:`meshcat.Visualizer` clients of this process connect to."""
        return str(self._require().zmq_url)

    def visualizer(self) -> Any:
        """A :class:`meshcat.Visualizer` connected to this server (meshcat's URL print suppressed)."""
        meshcat = import_meshcat()
        with contextlib.redirect_stdout(io.StringIO()):
            client = meshcat.Visualizer(zmq_url=self.zmq_url)
        self._clients.append(client)
        return client

    # ------------------------------------------------------------------ inspection
    def scene_objects(self) -> dict[str, dict[str, Any]]:
        """Every object the server holds, by path (``"pincal/nominal/visuals/..."``), decoded.

        Each value is meshcat's ``set_object`` message (``object``, ``geometries``,
        ``materials``), so tests can check colours, opacities and vertex counts without a browser.
        """
        import umsgpack

        out: dict[str, dict[str, Any]] = {}

        def walk(node: Any, path: str) -> None:
            if node.object is not None:
                out[path] = umsgpack.unpackb(node.object)["object"]
            for name, child in list(node.items()):
                walk(child, f"{path}/{name}" if path else name)

        walk(self._require().tree, "")
        return out

    def scene_properties(self, path: str) -> dict[str, Any]:
        """The properties set on a path (e.g. ``{"visible": False}``), last value of each."""
        import umsgpack

        node: Any = self._require().tree
        for part in path.strip("/").split("/"):
            if part not in node:
                return {}
            node = node[part]
        props: dict[str, Any] = {}
        for raw in node.properties:
            message = umsgpack.unpackb(raw)
            props[message["property"]] = message["value"]
        return props

    # ------------------------------------------------------------------ internals
    def _require(self) -> Any:
        if self._bridge is None:
            raise RuntimeError("the meshcat server is not running; call start()")
        return self._bridge

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            bridge = _local_bridge(self, self._requested_port or 0)
        except BaseException as exc:  # reported by start()
            self._error = exc
            self._ready.set()
            loop.close()
            return
        self._bridge = bridge
        self._ready.set()
        try:
            bridge.run()
        finally:
            bridge.http_server.stop()
            bridge.zmq_stream.close()
            bridge.zmq_socket.close(linger=0)
            loop.close()


def import_meshcat() -> Any:
    """Import meshcat (and its server) without its DeprecationWarning about pyzmq's old event loop."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"meshcat\..*")
        warnings.filterwarnings("ignore", message=r".*zmq\.eventloop\.ioloop is deprecated.*")
        import meshcat
        import meshcat.servers.zmqserver  # noqa: F401
    return meshcat


def _local_bridge(server: MeshcatServer, port: int) -> Any:
    """Meshcat's ``ZMQWebSocketBridge`` with both sockets on 127.0.0.1 and the ``/pincal/`` page."""
    import tornado.httpserver
    import tornado.netutil
    import tornado.web
    import tornado.websocket
    import zmq

    zmqserver: Any = import_meshcat().servers.zmqserver
    bound: dict[str, int] = {}  # the web port, once listening

    class LocalOnly(tornado.web.RequestHandler):
        """Serves only requests whose ``Host`` is this machine's loopback name and port (no DNS rebinding)."""

        def prepare(self) -> None:
            hosts = allowed_hosts(bound.get("port", -1))
            origin = self.request.headers.get("Origin")
            foreign_post = (
                self.request.method != "GET"
                and origin is not None
                and origin.lower() not in {f"http://{host}" for host in hosts}
            )
            if self.request.host.lower() not in hosts or foreign_post:
                self.set_status(403)
                self.finish("pincal view: this server answers only to 127.0.0.1, localhost and [::1]\n")

        def log_exception(self, typ: Any, value: BaseException | None, tb: Any) -> None:
            """No log line for a refusal (403 ``/static/../``, 404, 400): the client has its status; others as usual."""
            if not isinstance(value, tornado.web.HTTPError):
                super().log_exception(typ, value, tb)

    def local(route: tuple) -> tuple:
        """A route whose handler also checks the Host header."""
        pattern, handler, *rest = route
        return (pattern, type(handler.__name__, (LocalOnly, handler), {}), *rest)

    class StaticFiles(LocalOnly, zmqserver.StaticFileHandlerNoCache):
        pass

    class PageHandler(LocalOnly):
        def get(self) -> None:
            self.set_header("Cache-Control", "no-store")
            self.write(page_html(server.page_title, server.legend_html, server.page_options))

    class QuietWebSocket(LocalOnly, zmqserver.WebSocketHandler):
        """meshcat's handler without its "opened:"/"closed:" lines, quiet when a client leaves early."""

        def write_message(self, message: Any, binary: bool = False) -> Any:
            try:
                future = super().write_message(message, binary=binary)
            except tornado.websocket.WebSocketClosedError:
                return None  # on_close takes it out of the pool (not here: the pool may be being iterated)
            future.add_done_callback(_retrieve)  # a client gone meanwhile: no "never retrieved" log
            return future

        def open(self) -> None:
            self.bridge.websocket_pool.add(self)
            self.bridge.send_scene(self)

        def on_close(self) -> None:
            self.bridge.websocket_pool.discard(self)

    class LocalBridge(zmqserver.ZMQWebSocketBridge):
        context = import_meshcat().visualizer.ViewerWindow.context  # inproc:// needs the clients' context

        def make_app(self) -> Any:
            static = {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}
            app = tornado.web.Application(
                [
                    (r"/static/(.*)", StaticFiles, static),
                    (r"/pincal/?", PageHandler),
                    *(local(route) for route in view_routes(server)),
                    (r"/", QuietWebSocket, {"bridge": self}),
                ],
                log_function=lambda handler: None,  # no access log on stderr
            )

            # meshcat calls app.listen(port), which binds every interface: bind loopback only.
            def listen(port: int, **kwargs: Any) -> Any:
                sockets = tornado.netutil.bind_sockets(port, address=MeshcatServer.HOST)
                http_server = tornado.httpserver.HTTPServer(app, **kwargs)
                http_server.add_sockets(sockets)
                self.http_server = http_server
                self.bound_port = bound["port"] = sockets[0].getsockname()[1]
                return http_server

            app.listen = listen  # type: ignore[method-assign,assignment]
            return app

        def forward_to_websockets(self, frames: Any) -> None:
            # meshcat iterates the pool itself, which a client closing meanwhile changes: iterate a copy,
            # so that the ZeroMQ request always gets its reply (else the Visualizer waits forever).
            _, _, data = frames
            for websocket in list(self.websocket_pool):
                websocket.write_message(data, binary=True)

        def setup_zmq(self, url: str) -> Any:
            socket, stream, _ = super().setup_zmq(url)
            return socket, stream, socket.getsockopt(zmq.LAST_ENDPOINT).decode()

    _quiet_disconnects()
    zmq_url = f"inproc://pincal-view-{uuid.uuid4().hex}"  # in this process only: no other can send commands
    bridge = LocalBridge(zmq_url=zmq_url, host=MeshcatServer.HOST, port=port)
    bridge.fileserver_port = bridge.bound_port
    bridge.web_url = f"http://{MeshcatServer.HOST}:{bridge.bound_port}/static/"
    return bridge


def allowed_hosts(port: int) -> frozenset[str]:
    """The ``Host`` header values the view serves: the loopback names with the port."""
    return frozenset(f"{host}:{port}" for host in ("127.0.0.1", "localhost", "[::1]"))


def _retrieve(future: Any) -> None:
    """Mark a write's failure (a client that left) as seen."""
    if not future.cancelled():
        future.exception()


class _DisconnectFilter(logging.Filter):
    """Drops tornado's and asyncio's tracebacks for clients that closed their connection."""

    def filter(self, record: logging.LogRecord) -> bool:
        import tornado.iostream
        import tornado.websocket

        error = record.exc_info[1] if record.exc_info else None
        if error is None and record.args and isinstance(record.args, dict):
            error = record.args.get("exception")
        quiet = (
            tornado.iostream.StreamClosedError,
            tornado.websocket.WebSocketClosedError,
            ConnectionResetError,
            BrokenPipeError,
        )
        return not isinstance(error, quiet)


def _quiet_disconnects() -> None:
    """Install :class:`_DisconnectFilter` on the loggers that would print a client's early disconnect."""
    for name in ("tornado.application", "tornado.general", "asyncio"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, _DisconnectFilter) for f in logger.filters):
            logger.addFilter(_DisconnectFilter())
