"""The panel's web server: the standard library's threading HTTP server, no framework.

:class:`PanelServer` serves the page (``static/``), a Server-Sent Events stream of the
backend's frames (``/api/stream``), one frame (``/api/state``) and the orders
(``POST /api/<action>``, JSON). It trusts only this machine by default (loopback, ``Host``
checked, JSON orders only, a Content-Security-Policy). The routes and why each guard:
``doc/operator.md`` (The panel's web server).
"""

from __future__ import annotations

import json
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import TYPE_CHECKING, Any, Protocol
from urllib.parse import parse_qs, urlsplit

if TYPE_CHECKING:
    from collections.abc import Callable

STATIC = {  # path -> (file in static/, content type)
    '/': ('index.html', 'text/html; charset=utf-8'),
    '/index.html': ('index.html', 'text/html; charset=utf-8'),
    '/panel.js': ('panel.js', 'text/javascript; charset=utf-8'),
    '/panel.css': ('panel.css', 'text/css; charset=utf-8'),
}
CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self';"
    " img-src 'self' data:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)
MAX_BODY = 64 * 1024  # bytes of an order
LOOPBACK = ('127.0.0.1', 'localhost', '::1', '[::1]')


class PanelBackend(Protocol):
    """What the server needs from the panel node (or from a test's stand-in)."""

    def wait_tick(self, last: int, timeout: float) -> int:
        """Block until the frame counter passes ``last`` or ``timeout`` (s); return it."""
        ...

    def frame(self, cursor: int, params_version: int) -> dict[str, Any]:
        """The current frame for a client that has the rows up to ``cursor``.

        ``params_version`` is the version of the parameters the client has; the frame
        carries the new ``cursor`` and ``params_version`` (and the parameters if changed).
        """
        ...

    def act(self, action: str, body: dict[str, Any]) -> dict[str, Any]:
        """Carry out an order; return ``{'ok': bool, 'message': str, ...}``.

        Raises:
            KeyError: no such action.
        """
        ...


def load_static() -> dict[str, tuple[bytes, str]]:
    """The page's files by path, read from the package (``h4_control/operator/panel/static``)."""
    folder = resources.files('h4_control.operator.panel') / 'static'
    return {path: ((folder / name).read_bytes(), kind) for path, (name, kind) in STATIC.items()}


class PanelServer(ThreadingHTTPServer):
    """The HTTP server of the panel: one thread per connection, stopped by :meth:`close`.

    Args:
        address: IP address to listen on (127.0.0.1: this machine only).
        port: TCP port, 0 for any free one (then see :attr:`port`).
        backend: the source of frames and the executor of orders.
        log: where to report a failed request (one line), or None.
    """

    daemon_threads = True
    allow_reuse_address = True
    block_on_close = False

    def __init__(
        self,
        address: str,
        port: int,
        backend: PanelBackend,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.backend = backend
        self.static = load_static()
        self.closing = threading.Event()
        self.log = log
        super().__init__((address, port), _Handler)
        self.port = int(self.server_address[1])
        self.loopback_only = address in LOOPBACK or address.startswith('127.')
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        """The address to open in a browser."""
        address = self.server_address[0]
        host = address.decode() if isinstance(address, bytes) else address
        host = '127.0.0.1' if host in ('0.0.0.0', '') else host
        return f'http://{host}:{self.port}/'

    def start(self) -> PanelServer:
        """Serve in a thread of its own."""
        self._thread = threading.Thread(
            target=self.serve_forever, kwargs={'poll_interval': 0.2}, name='panel-http', daemon=True
        )
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving: end the event streams, the accept loop and the socket."""
        self.closing.set()
        if self._thread is not None:
            self.shutdown()
            self._thread.join(timeout=2.0)
        self.server_close()

    def host_allowed(self, host: str | None) -> bool:
        """Whether a request's ``Host`` header names this server (always, off loopback)."""
        if not self.loopback_only:
            return True
        if not host:
            return False
        name = host.rsplit(':', 1)[0] if not host.endswith(']') else host
        return name in LOOPBACK or name.startswith('127.')


class _Handler(BaseHTTPRequestHandler):
    server: PanelServer
    protocol_version = 'HTTP/1.1'
    server_version = 'h4-panel'
    disable_nagle_algorithm = True  # a frame is one small write: send it now, not in 40 ms

    def log_message(self, format: str, *args: Any) -> None:
        """Quiet: a panel polled 20 times a second would flood the log."""

    # --- helpers ---------------------------------------------------------------------------
    def _send(
        self,
        status: int,
        body: bytes,
        kind: str,
        extra: dict[str, str] | None = None,
    ) -> None:
        self.send_response(status)
        self.send_header('Content-Type', kind)
        self.send_header('Content-Length', str(len(body)))
        self.send_header('Cache-Control', 'no-store')
        self.send_header('Content-Security-Policy', CSP)
        self.send_header('X-Content-Type-Options', 'nosniff')
        for key, value in (extra or {}).items():
            self.send_header(key, value)
        self.end_headers()
        if self.command != 'HEAD':
            self.wfile.write(body)

    def _json(self, status: int, data: dict[str, Any]) -> None:
        self._send(status, json.dumps(data, allow_nan=False).encode(), 'application/json')

    def _refuse(self, status: HTTPStatus, message: str) -> None:
        self._json(status, {'ok': False, 'message': message})

    def _checked(self) -> bool:
        if self.server.host_allowed(self.headers.get('Host')):
            return True
        self._refuse(HTTPStatus.FORBIDDEN, 'this panel answers requests for 127.0.0.1 only')
        return False

    # --- GET -------------------------------------------------------------------------------
    def do_GET(self) -> None:
        """The page's files, one frame, or the event stream."""
        if not self._checked():
            return
        url = urlsplit(self.path)
        if url.path in self.server.static:
            body, kind = self.server.static[url.path]
            self._send(HTTPStatus.OK, body, kind)
        elif url.path == '/api/state':
            query = parse_qs(url.query)
            cursor = _int(query.get('cursor', ['0'])[0])
            version = _int(query.get('params', ['-1'])[0])
            self._json(HTTPStatus.OK, self.server.backend.frame(cursor, version))
        elif url.path == '/api/stream':
            self._stream()
        else:
            self._refuse(HTTPStatus.NOT_FOUND, f'no such page: {url.path}')

    def _stream(self) -> None:
        """Server-Sent Events: a frame each tick until the page goes away or the panel stops."""
        self.send_response(HTTPStatus.OK)
        self.send_header('Content-Type', 'text/event-stream')
        self.send_header('Cache-Control', 'no-store')
        self.send_header('Connection', 'close')
        self.end_headers()
        self.close_connection = True
        backend = self.server.backend
        tick, cursor, version = 0, 0, -1
        try:
            self.wfile.write(b'retry: 500\n\n')
            while not self.server.closing.is_set():
                new_tick = backend.wait_tick(tick, timeout=1.0)
                if new_tick == tick:
                    self.wfile.write(b': waiting\n\n')  # keeps the connection checked
                    self.wfile.flush()
                    continue
                tick = new_tick
                frame = backend.frame(cursor, version)
                cursor, version = frame['cursor'], frame['params_version']
                self.wfile.write(b'data: ' + json.dumps(frame, allow_nan=False).encode() + b'\n\n')
                self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            pass  # the page was closed

    # --- POST ------------------------------------------------------------------------------
    def do_POST(self) -> None:
        """An order: ``/api/<action>`` with a JSON object."""
        if not self._checked():
            return
        url = urlsplit(self.path)
        if not url.path.startswith('/api/'):
            self._refuse(HTTPStatus.NOT_FOUND, f'no such order: {url.path}')
            return
        kind = self.headers.get('Content-Type', '').split(';')[0].strip().lower()
        if kind != 'application/json':
            self._refuse(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, 'orders are application/json')
            return
        length = _int(self.headers.get('Content-Length', '0'))
        if not 0 <= length <= MAX_BODY:
            self._refuse(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f'an order is <= {MAX_BODY} bytes')
            return
        try:
            body = json.loads(self.rfile.read(length) or b'{}')
        except ValueError as err:
            self._refuse(HTTPStatus.BAD_REQUEST, f'not JSON: {err}')
            return
        if not isinstance(body, dict):
            self._refuse(HTTPStatus.BAD_REQUEST, 'an order is a JSON object')
            return
        action = url.path.removeprefix('/api/')
        try:
            result = self.server.backend.act(action, body)
        except KeyError:
            self._refuse(HTTPStatus.NOT_FOUND, f'no such order: {action}')
            return
        except Exception as err:  # a bug must not kill the server thread silently
            if self.server.log is not None:
                self.server.log(f'order {action} failed: {type(err).__name__}: {err}')
            self._refuse(HTTPStatus.INTERNAL_SERVER_ERROR, f'{type(err).__name__}: {err}')
            return
        self._json(HTTPStatus.OK, result)


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        return -1
