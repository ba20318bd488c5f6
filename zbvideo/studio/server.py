"""The studio's web server: one page, a few JSON/PNG endpoints, nothing else.

Standard library only (:class:`http.server.HTTPServer`, with its own connection
handling, see below). Every request must come to the bound ``host:port`` by that
name (the ``Host`` header is checked, so a DNS name rebound to this machine is
refused) and carry the session's token (``?token=``, the ``X-Studio-Token``
header, or the cookie the page gets when first loaded). The client never names a
file: the routes are a fixed table, unknown parameters are refused, and the only
files written are the ``--save`` and ``--save-preset`` paths the command line gave.
Request bodies are size-limited, JSON nesting is limited to :data:`MAX_DEPTH`. A bad
request gets a 4xx answer and one line on stderr; it never stops the server.

Cross-site requests. A cookie cannot be scoped to a port, so a browser sends the
token cookie along with requests made by any page served from this machine's
address (another local server on another port, a file the user opened). The
cookie therefore authorises only reading (the page's GETs; ``Sec-Fetch-Site``,
when the browser sends it, must then be ``same-origin`` or ``none``). A
state-changing request (any POST) must carry the token in the ``X-Studio-Token``
header (which a page of another origin cannot set without a CORS preflight, which
the studio never grants), an ``Origin`` header equal to the studio's own origin
``http://<Host>`` and, when present, ``Sec-Fetch-Site: same-origin``; otherwise
it is refused with 403. The page reads the token from a ``<meta>`` tag of the
HTML it was served.

Connections. One reader thread waits, with a selector, for each connection's whole
request (header and the body its ``Content-Length`` gives) for at most
:data:`REQUEST_TIMEOUT` seconds, then closes it; at most :data:`MAX_WAITING`
connections wait at once (beyond that the oldest waiting one is closed, so silent or
slow-loris connections cannot keep a new client out, nor exhaust the file
descriptors). Complete requests are answered by :data:`WORKERS` threads, in order;
at most :data:`MAX_QUEUED` wait for one (beyond that: 503 at once). Sending an
answer times out after :data:`SEND_TIMEOUT` seconds.

Routes (all need the token):

=======  ==============  =====================================================
GET      ``/``           the page (sets the token cookie)
GET      ``/app.js``     its script
GET      ``/app.css``    its style sheet
GET      ``/api/info``   the clip and the starting settings (JSON)
GET      ``/api/frame``  one picture (PNG; ``fmt=jpeg``: a quick JPEG), see
                         :func:`~zbvideo.studio.session.parse_view`
POST     ``/api/curves`` λ(φ) ring, λ(t) curve and the equivalent command (JSON)
POST     ``/api/save``   the keys, written to ``--save`` (JSON)
POST     ``/api/preset`` the page's settings, written to ``--save-preset`` (JSON)
GET      ``/api/plan``   the plan's detections (JSON), with ``--plan``
GET      ``/api/plan/timeline``  the plan's keys, shots and cuts (JSON)
=======  ==============  =====================================================
"""

from __future__ import annotations

import errno
import hmac
import io
import ipaddress
import json
import queue
import re
import secrets
import selectors
import socket
import sys
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from http.cookies import CookieError, SimpleCookie
from http.server import BaseHTTPRequestHandler, HTTPServer
from importlib import resources
from typing import Any, TextIO
from urllib.parse import parse_qsl, urlsplit

from zbvideo.errors import InvalidArgumentError, ZbVideoError
from zbvideo.studio.plan import PlanOverlay
from zbvideo.studio.session import (
    StudioSession,
    View,
    json_number,
    parse_keys,
    parse_view,
)

__all__ = ["MAX_BODY", "MAX_DEPTH", "MAX_QUEUED", "MAX_WAITING", "REQUEST_TIMEOUT",
           "SEND_TIMEOUT", "TOKEN_HEADER", "WORKERS", "StudioServer", "json_limited",
           "make_server", "serve"]

#: Largest request body accepted, bytes.
MAX_BODY = 256 * 1024
#: Largest request header (request line and fields), bytes.
MAX_HEADER = 64 * 1024
#: Deepest JSON nesting accepted (the page's keys need 4).
MAX_DEPTH = 16
#: Seconds a connection has to send its whole request (header and body).
REQUEST_TIMEOUT = 10.0
#: Seconds one answer may take to send.
SEND_TIMEOUT = 10.0
#: Connections waiting for their request at once (beyond: the oldest is closed).
MAX_WAITING = 256
#: Complete requests waiting for a worker (beyond: 503).
MAX_QUEUED = 256
#: Threads answering requests.
WORKERS = 8
#: The header that carries the token (required for a POST).
TOKEN_HEADER = "X-Studio-Token"

#: Static files: route → (package file, content type).
_STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/app.js": ("app.js", "text/javascript; charset=utf-8"),
    "/app.css": ("app.css", "text/css; charset=utf-8"),
}

#: Query parameters each route takes (anything else is refused).
_VIEW_PARAMS = frozenset({"t", "lambda", "lambda_at", "mu", "framing", "interp", "size",
                          "overlay", "original", "smoothing", "keys"})
_PARAMS = {
    ("GET", "/"): frozenset(), ("GET", "/app.js"): frozenset(),
    ("GET", "/app.css"): frozenset(), ("GET", "/api/info"): frozenset(),
    ("GET", "/api/frame"): _VIEW_PARAMS | {"n", "fmt"}, ("GET", "/api/plan"): frozenset({"t"}),
    ("GET", "/api/plan/timeline"): frozenset(),
    ("POST", "/api/curves"): frozenset(), ("POST", "/api/save"): frozenset(),
    ("POST", "/api/preset"): frozenset(),
}

#: Keys the JSON bodies may hold.
_BODY_KEYS = {"/api/curves": frozenset(_VIEW_PARAMS), "/api/save": frozenset({"keys",
                                                                             "smoothing"}),
              "/api/preset": frozenset({"lambda", "lambda_at", "mu", "framing", "interp",
                                        "keys", "smoothing"})}

_CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
        "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'")


class Refused(Exception):
    """A request answered with a 4xx status (and logged)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def allowed_hosts(host: str, port: int) -> Callable[[str], bool]:
    """The check of a request's ``Host`` header for a server bound to ``host:port``.

    A loopback bind answers to its address and ``localhost``; a wildcard bind
    (``0.0.0.0``, ``::``) to any IP address literal; another address to itself. Names
    other than ``localhost`` are refused (no DNS rebinding), and so is another port.
    """
    ip = ipaddress.ip_address(host)

    def check(header: str) -> bool:
        name, _, p = header.rpartition(":")
        if not name or p != str(port):
            return False
        name = name[1:-1] if name.startswith("[") and name.endswith("]") else name
        if name == "localhost":
            return ip.is_loopback
        try:
            got = ipaddress.ip_address(name)
        except ValueError:
            return False
        if ip.is_unspecified:
            return True
        return got == ip

    return check


def json_limited(text: str | bytes, what: str = "the body") -> Any:
    """``json.loads`` with the nesting depth limited to :data:`MAX_DEPTH`.

    Raises
    ------
    Refused
        400: not JSON, or nested deeper (checked before parsing, so a deep document
        never reaches the recursive parser).
    """
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise Refused(400, f"{what} is not UTF-8 JSON") from None
    depth = 0
    for m in _BRACKETS.finditer(text):
        c = m.group()
        if c in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                raise Refused(400, f"{what} is JSON nested deeper than {MAX_DEPTH} levels")
        elif c in "]}":
            depth -= 1
    try:
        return json.loads(text)
    except (ValueError, RecursionError):
        raise Refused(400, f"{what} is not JSON") from None


#: JSON strings (skipped) and brackets (counted) by :func:`json_limited`.
_BRACKETS = re.compile(r'"(?:[^"\\]|\\.)*"?|[\[\]{}]')
#: A Content-Length header field in a raw request header (the reader's look-ahead).
_CONTENT_LENGTH = re.compile(rb"^content-length:[ \t]*([0-9]{1,10})[ \t]*\r?$",
                             re.IGNORECASE | re.MULTILINE)


def _limits() -> tuple[int, int]:
    """(waiting, queued) caps that fit the process's file-descriptor limit."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    except (ImportError, OSError, ValueError):  # pragma: no cover - not Unix
        return MAX_WAITING, MAX_QUEUED
    if soft == resource.RLIM_INFINITY:
        return MAX_WAITING, MAX_QUEUED
    room = max(16, (soft - 64 - WORKERS) // 2)
    return min(MAX_WAITING, room), min(MAX_QUEUED, room)


@dataclass
class _Waiting:
    """A connection whose request has not all arrived."""

    sock: socket.socket
    addr: Any
    deadline: float
    buf: bytearray = field(default_factory=bytearray)


@dataclass(frozen=True)
class _Request:
    """A connection with its whole request read (what a handler is given)."""

    sock: socket.socket
    data: bytes


class _Prefixed(io.RawIOBase):
    """The bytes already read, then the socket (with an overall deadline)."""

    def __init__(self, data: bytes, sock: socket.socket, deadline: float) -> None:
        super().__init__()
        self._data = memoryview(data)
        self._sock = sock
        self._deadline = deadline

    def readable(self) -> bool:
        return True

    def readinto(self, b: Any) -> int:
        if self._data.nbytes:
            n = min(len(b), self._data.nbytes)
            b[:n] = self._data[:n]
            self._data = self._data[n:]
            return n
        left = self._deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError("the request took too long to arrive")
        self._sock.settimeout(left)
        return self._sock.recv_into(b)


class _Writer(io.RawIOBase):
    """Writes to the socket in full (``sendall``, :data:`SEND_TIMEOUT` per write)."""

    def __init__(self, sock: socket.socket) -> None:
        super().__init__()
        self._sock = sock

    def writable(self) -> bool:
        return True

    def write(self, b: Any) -> int:
        self._sock.settimeout(SEND_TIMEOUT)
        self._sock.sendall(b)
        return len(b)


class StudioServer(HTTPServer):
    """The HTTP server of one :class:`~zbvideo.studio.session.StudioSession`.

    Parameters
    ----------
    session : StudioSession
        The open clip.
    host : str
        Address to bind (an IP address literal).
    port : int
        Port (0: any free one; see :attr:`port`).
    token : str, optional
        The secret every request carries (default: a new ``secrets.token_urlsafe(24)``).
    plan : bool
        Offer the plan's detections (``--plan``).
    log : text stream
        Where refusals are logged (one line each).
    """

    allow_reuse_address = False  # a port in use is an error, not shared
    request_queue_size = 128     # the listen backlog: bursts of connections are accepted

    def __init__(self, session: StudioSession, host: str, port: int, *,
                 token: str | None = None, plan: bool = False,
                 log: TextIO | None = None) -> None:
        self.session = session
        self.token = token or secrets.token_urlsafe(24)
        self.plan = plan
        self.log = log
        self._log_lock = threading.Lock()
        self._overlay_lock = threading.Lock()
        self._overlay: PlanOverlay | None = None
        self.address_family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.max_waiting, self.max_queued = _limits()
        self._closing = threading.Event()
        self._incoming: queue.SimpleQueue[tuple[socket.socket, Any]] = queue.SimpleQueue()
        self._ready: queue.Queue[_Request | None] = queue.Queue(self.max_queued)
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._threads: list[threading.Thread] = []
        super().__init__((host, port), _Handler)  # on failure: server_close, then raises
        self._threads = [threading.Thread(target=self._read_loop, name="studio-reader",
                                          daemon=True)]
        self._threads += [threading.Thread(target=self._work_loop, name=f"studio-worker-{i}",
                                           daemon=True) for i in range(WORKERS)]
        for th in self._threads:
            th.start()
        self.host = host
        self.port = int(self.server_address[1])
        self.host_ok = allowed_hosts(host, self.port)
        #: True when bound to a loopback address (this machine only).
        self.loopback = ipaddress.ip_address(host).is_loopback
        self.cookie = f"zbvideo_studio_{self.port}"
        self.static = {route: (resources.files("zbvideo.studio").joinpath("static", name)
                               .read_bytes(), ctype)
                       for route, (name, ctype) in _STATIC.items()}
        if plan:  # started now, in the background: ready by the time the page asks
            self.overlay().start()

    @property
    def url(self) -> str:
        """The page's address, with the token."""
        h = f"[{self.host}]" if ":" in self.host else self.host
        if ipaddress.ip_address(self.host).is_unspecified:
            h = "127.0.0.1"
        return f"http://{h}:{self.port}/?token={self.token}"

    def overlay(self) -> PlanOverlay:
        """The session's plan (made once, on first use; thread-safe)."""
        with self._overlay_lock:
            if self._overlay is None:
                sess = self.session
                self._overlay = PlanOverlay(sess.src, sess.correction(View()),
                                            mu=sess.settings.get("mu"), note=self.note)
            return self._overlay

    def note(self, line: str) -> None:
        """Write one line to the log (stderr by default)."""
        out = self.log if self.log is not None else sys.stderr
        with self._log_lock:
            out.write(f"zbvideo studio: {line}\n")
            out.flush()

    # -- connections -----------------------------------------------------------------------
    def get_request(self) -> tuple[socket.socket, Any]:
        """Accept a connection (out of file descriptors: wait a little, then give up)."""
        try:
            return super().get_request()
        except OSError as exc:
            if exc.errno in (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM):
                time.sleep(0.05)  # no busy loop on a listening socket that stays readable
            raise

    def process_request(self, request: Any, client_address: Any) -> None:
        """Hand a new connection to the reader thread (it waits for the request)."""
        if self._closing.is_set():
            self.shutdown_request(request)
            return
        self._incoming.put((request, client_address))
        self._wake()

    def _wake(self) -> None:
        try:
            self._wake_w.send(b"x")
        except OSError:  # full (it is awake anyway) or closed
            pass

    def _read_loop(self) -> None:
        """Wait for whole requests; hand them to the workers (the reader thread)."""
        sel = selectors.DefaultSelector()
        sel.register(self._wake_r, selectors.EVENT_READ, None)
        waiting: OrderedDict[socket.socket, _Waiting] = OrderedDict()

        def drop(w: _Waiting) -> None:
            waiting.pop(w.sock, None)
            try:
                sel.unregister(w.sock)
            except (KeyError, ValueError):
                pass
            self.shutdown_request(w.sock)

        try:
            while not self._closing.is_set():
                timeout = 0.5
                if waiting:
                    first = next(iter(waiting.values()))
                    timeout = min(timeout, max(0.0, first.deadline - time.monotonic()))
                for key, _ in sel.select(timeout):
                    if key.data is None:
                        try:
                            while self._wake_r.recv(4096):
                                pass
                        except OSError:
                            pass
                        self._take_new(sel, waiting, drop)
                        continue
                    w: _Waiting = key.data
                    try:
                        chunk = w.sock.recv(65536)
                    except (BlockingIOError, InterruptedError):
                        continue
                    except OSError:
                        drop(w)
                        continue
                    if not chunk:
                        drop(w)
                        continue
                    w.buf += chunk
                    if _complete(w.buf):
                        waiting.pop(w.sock, None)
                        sel.unregister(w.sock)
                        self._hand_off(w)
                now = time.monotonic()
                while waiting:  # in order of arrival, so of deadline
                    first = next(iter(waiting.values()))
                    if first.deadline > now:
                        break
                    drop(first)
        finally:
            for w in list(waiting.values()):
                drop(w)
            sel.close()

    def _take_new(self, sel: selectors.BaseSelector, waiting: OrderedDict[socket.socket,
                  _Waiting], drop: Callable[[_Waiting], None]) -> None:
        while True:
            try:
                sock, addr = self._incoming.get_nowait()
            except queue.Empty:
                return
            try:
                sock.setblocking(False)
                w = _Waiting(sock, addr, time.monotonic() + REQUEST_TIMEOUT)
                sel.register(sock, selectors.EVENT_READ, w)
            except (OSError, ValueError):
                self.shutdown_request(sock)
                continue
            waiting[sock] = w
            while len(waiting) > self.max_waiting:  # the oldest silent one goes
                drop(next(iter(waiting.values())))

    def _hand_off(self, w: _Waiting) -> None:
        try:
            w.sock.setblocking(True)
            self._ready.put_nowait(_Request(w.sock, bytes(w.buf)))
        except queue.Full:
            body = b'{"error": "the studio is busy: try again", "status": 503}'
            try:
                w.sock.settimeout(1.0)
                w.sock.sendall(b"HTTP/1.0 503 Service Unavailable\r\nContent-Type: "
                               b"application/json\r\nRetry-After: 1\r\nContent-Length: "
                               + str(len(body)).encode() + b"\r\n\r\n" + body)
            except OSError:
                pass
            self.shutdown_request(w.sock)
        except OSError:
            self.shutdown_request(w.sock)

    def _work_loop(self) -> None:
        """Answer complete requests, one at a time (a worker thread)."""
        while not self._closing.is_set():
            try:
                req = self._ready.get(timeout=0.2)
            except queue.Empty:
                continue
            if req is None:
                return
            try:
                self.finish_request(req, req.sock.getpeername())
            except Exception:  # a broken connection ends only itself
                pass
            finally:
                self.shutdown_request(req.sock)

    def server_close(self) -> None:
        """Stop listening, close waiting connections and stop the threads."""
        self._closing.set()
        super().server_close()
        self._wake()
        for th in self._threads:
            th.join(2.0)
        while True:  # requests never answered
            try:
                req = self._ready.get_nowait()
            except queue.Empty:
                break
            if req is not None:
                self.shutdown_request(req.sock)
        self._wake_r.close()
        self._wake_w.close()


def _complete(buf: bytearray) -> bool:
    """Whether a request's header, and the body its Content-Length gives, are all here
    (or the header is already too long: then the handler refuses it)."""
    end = buf.find(b"\r\n\r\n")
    n = 4
    if end < 0:
        end, n = buf.find(b"\n\n"), 2
    if end < 0:
        return len(buf) > MAX_HEADER
    m = _CONTENT_LENGTH.search(buf, 0, end + 2)
    if m is None:
        return True
    length = int(m.group(1))
    return length > MAX_BODY or len(buf) >= end + n + length


class _Handler(BaseHTTPRequestHandler):
    server: StudioServer
    server_version = "zbvideo-studio"
    sys_version = ""

    request: _Request  # type: ignore[assignment]

    def setup(self) -> None:
        """Read from the request already received (then the socket, with a deadline)."""
        sock = self.request.sock
        self.connection = sock
        sock.settimeout(SEND_TIMEOUT)
        self.rfile = io.BufferedReader(_Prefixed(self.request.data, sock,
                                                 time.monotonic() + REQUEST_TIMEOUT))
        self.wfile = _Writer(sock)

    def log_message(self, format: str, *args: Any) -> None:
        """Quiet: only refusals and failures are logged (by :meth:`_refuse`)."""

    def do_GET(self) -> None:
        self._handle("GET")

    def do_POST(self) -> None:
        self._handle("POST")

    def do_PUT(self) -> None:
        self._handle("PUT")

    def do_DELETE(self) -> None:
        self._handle("DELETE")

    # -- checks ----------------------------------------------------------------------------
    def _token_given(self, query: dict[str, str], writes: bool) -> str | None:
        if writes:  # a request that changes something: the header only, never the cookie
            return self.headers.get(TOKEN_HEADER) or None
        if "token" in query:
            return query["token"]
        if self.headers.get(TOKEN_HEADER):
            return self.headers[TOKEN_HEADER]
        try:
            c = SimpleCookie(self.headers.get("Cookie", ""))
        except CookieError:
            return None
        m = c.get(self.server.cookie)
        return None if m is None else m.value

    def _checked(self, method: str) -> tuple[str, dict[str, str], str | None]:
        host = self.headers.get("Host")
        if not host or not self.server.host_ok(host):
            raise Refused(403, f"Host header {host!r} is not this server's address")
        parts = urlsplit(self.path)
        try:
            pairs = parse_qsl(parts.query, keep_blank_values=True, strict_parsing=False,
                              max_num_fields=64)
        except ValueError:
            raise Refused(400, "too many query parameters") from None
        query = dict(pairs)
        if len(query) != len(pairs):
            raise Refused(400, "a query parameter is repeated")
        writes = method != "GET"
        site = self.headers.get("Sec-Fetch-Site")
        if writes:
            origin = self.headers.get("Origin")
            if origin != f"http://{host}":
                raise Refused(403, f"Origin {origin!r} is not the studio's own "
                                   f"(http://{host}): a {method} must come from its page")
            if site is not None and site != "same-origin":
                raise Refused(403, f"Sec-Fetch-Site {site!r}: a {method} must come from the "
                                   "studio's own page")
        elif site not in (None, "same-origin", "none") and parts.path != "/":
            raise Refused(403, f"Sec-Fetch-Site {site!r}: the studio answers only its own page")
        given = self._token_given(query, writes)
        if given is None:
            if writes:
                raise Refused(403, f"no {TOKEN_HEADER} header: a {method} needs the token in "
                                   "it (a cookie is not enough)")
            raise Refused(403, "no token (open the URL the studio printed)")
        if not hmac.compare_digest(given.encode(), self.server.token.encode()):
            raise Refused(403, "wrong token")
        query.pop("token", None)
        path = parts.path
        if "%" in path or ".." in path or "//" in path or "\\" in path:
            raise Refused(400, "the request names a path: the studio reads only its input")
        allowed = _PARAMS.get((method, path))
        if allowed is None:
            if any(p == path for _, p in _PARAMS):
                raise Refused(405, f"{method} is not allowed on {path}")
            raise Refused(404, "no such page: the studio serves / and its API only")
        unknown = sorted(set(query) - allowed)
        if unknown:
            raise Refused(400, f"unknown parameter {unknown[0]!r} (the studio reads only its "
                               "input and writes only its --save path)")
        return path, query, given

    def _body(self, path: str) -> dict[str, Any]:
        n = self.headers.get("Content-Length")
        if n is None:
            raise Refused(411, "a POST needs a Content-Length")
        n = n.strip()
        if not (n.isascii() and n.isdigit() and len(n) <= 10):
            raise Refused(400, f"Content-Length {n[:20]!r} is not a number of bytes")
        if int(n) > MAX_BODY:
            raise Refused(413, f"request body of {n} bytes is larger than {MAX_BODY}")
        raw = self.rfile.read(int(n))
        if len(raw) < int(n):
            raise Refused(400, f"the body ended after {len(raw)} of {n} bytes")
        data = json_limited(raw) if raw else {}
        if not isinstance(data, dict):
            raise Refused(400, "the body must be a JSON object")
        unknown = sorted(set(data) - _BODY_KEYS[path])
        if unknown:
            raise Refused(400, f"unknown field {unknown[0]!r} (the studio reads only its "
                               "input and writes only its --save path)")
        return data

    # -- answers ---------------------------------------------------------------------------
    def _send(self, status: int, body: bytes, ctype: str,
              extra: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header("Content-Security-Policy", _CSP)
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj: Any, status: int = 200) -> None:
        self._send(status, json.dumps(obj, allow_nan=False).encode(), "application/json")

    def _refuse(self, status: int, message: str) -> None:
        where = urlsplit(self.path).path  # never the query: it may hold the token
        self.server.note(f"refused {status} {self.command} {where[:200]!r} from "
                         f"{self.client_address[0]}: {message}")
        try:
            self._json({"error": message, "status": status}, status)
        except OSError:
            pass

    def _handle(self, method: str) -> None:
        try:
            path, query, _ = self._checked(method)
            self._route(method, path, query)
        except Refused as r:
            self._refuse(r.status, str(r))
        except ZbVideoError as exc:
            self._refuse(400, str(exc))
        except (BrokenPipeError, ConnectionResetError):
            pass
        except TimeoutError:
            self._refuse(408, f"the request did not arrive within {REQUEST_TIMEOUT:g} s")
        except RecursionError:
            self._refuse(400, "the request is nested too deeply")
        except Exception as exc:  # one bad request never stops the server
            self._refuse(500, f"internal error ({type(exc).__name__}: {exc})".splitlines()[0])

    def _route(self, method: str, path: str, query: dict[str, str]) -> None:
        s = self.server
        if path in _STATIC:
            body, ctype = s.static[path]
            extra = {}
            if path == "/":  # the page's script sends the token in TOKEN_HEADER
                body = body.replace(b"__ZBVIDEO_TOKEN__", s.token.encode())
                extra["X-Frame-Options"] = "DENY"
                extra["Set-Cookie"] = (f"{s.cookie}={s.token}; Path=/; HttpOnly; "
                                       "SameSite=Strict")
            self._send(200, body, ctype, extra)
        elif path == "/api/info":
            info = s.session.info()
            info["plan"] = s.plan
            self._json(info)
        elif path == "/api/frame":
            keys = _json_param(query.pop("keys", None))
            query.pop("n", None)  # the page's request counter (keeps URLs distinct)
            fmt = query.pop("fmt", "png")
            view = parse_view(query, keys)
            t0 = time.perf_counter()
            data, summary = s.session.render(view, fmt)
            ms = (time.perf_counter() - t0) * 1000.0
            self._send(200, data, f"image/{fmt}", {
                "X-Render-Ms": f"{ms:.1f}",
                "X-Frame-Time": "" if summary["time"] is None else repr(summary["time"]),
                "X-Lambda": "" if summary["correction"] is None else
                str(summary["correction"].get("lambda", ""))})
        elif path == "/api/curves":
            body = self._body(path)
            keys = body.pop("keys", None)
            view = parse_view(_text_fields(body), keys)
            self._json(s.session.curves(view))
        elif path == "/api/save":
            body = self._body(path)
            keys = parse_keys(body.get("keys"))
            sm = json_number(body.get("smoothing") or 0.0, "smoothing", 0.0, 3600.0)
            self._json(s.session.save_keys(keys, sm))
            s.note(f"saved {len(keys)} keys to {s.session.save}")
        elif path == "/api/preset":
            body = self._body(path)
            keys = body.pop("keys", None)
            view = parse_view(_text_fields(body), keys)
            got = s.session.save_preset(view)
            self._json(got)
            s.note(f"saved the preset ({got['lambda']}) to {s.session.preset}")
        elif path == "/api/plan/timeline":
            if not s.plan:
                self._json({"available": False, "message": "start the studio with --plan to "
                                                           "use the plan's keys"})
            else:
                self._json(s.overlay().timeline(s.session.source.rate))
        elif path == "/api/plan":
            if not s.plan:
                self._json({"available": False, "items": [],
                            "message": "start the studio with --plan to see the plan's "
                                       "detections"})
            else:
                view = parse_view({"t": query.get("t", "0")})
                self._json(s.overlay().detections(view.at))
        else:  # pragma: no cover - _checked only lets table routes through
            raise Refused(404, "no such page")


def _text_fields(body: dict[str, Any]) -> dict[str, str]:
    """A JSON body's view fields as the query's text (numbers and strings only).

    Raises
    ------
    Refused
        400: a field that is an object, a list or a boolean.
    """
    out = {}
    for k, v in body.items():
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, int | float | str):
            raise Refused(400, f"{k} must be a number or a string")
        out[k] = str(v)
    return out


def _json_param(text: str | None) -> Any:
    if text is None or text == "":
        return None
    return json_limited(text, "keys")


def make_server(session: StudioSession, host: str = "127.0.0.1", port: int = 0, *,
                token: str | None = None, plan: bool = False,
                log: TextIO | None = None) -> StudioServer:
    """Bind the server (before anything is served).

    Raises
    ------
    InvalidArgumentError
        The address is not an IP address of this machine, or the port is in use.
    """
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise InvalidArgumentError(f"--bind {host!r} is not an IP address (e.g. 127.0.0.1)") \
            from None
    try:
        return StudioServer(session, host, port, token=token, plan=plan, log=log)
    except OSError as exc:
        if exc.errno == 98 or "in use" in str(exc).lower():
            raise InvalidArgumentError(f"port {port} on {host} is in use: give another "
                                       "--port (or --port 0 for any free one)") from None
        raise InvalidArgumentError(f"cannot listen on {host}:{port} "
                                   f"({exc.strerror or exc})") from None


def serve(server: StudioServer, out: TextIO | None = None) -> None:
    """Print the URL and serve until interrupted (Ctrl-C); then close everything.

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C, after the server and the clip are closed (its ``message``
        says so, for the command line's one line).
    """
    out = out if out is not None else sys.stdout
    out.write(f"zbvideo studio: open {server.url}\n")
    out.write("zbvideo studio: Ctrl-C stops it\n")
    out.flush()
    try:
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt as exc:
        exc.message = "studio stopped"  # type: ignore[attr-defined]
        raise
    finally:
        server.server_close()
        server.session.close()
