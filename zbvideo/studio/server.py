"""The studio's web server: one page, a few JSON/PNG endpoints, nothing else.

Standard library only (:class:`http.server.ThreadingHTTPServer`). Every request
must come to the bound ``host:port`` by that name (the ``Host`` header is
checked, so a DNS name rebound to this machine is refused) and carry the
session's token (``?token=``, the ``X-Studio-Token`` header, or the cookie the
page gets when first loaded). The client never names a file: the routes are a
fixed table, unknown parameters are refused, and the only file written is the
``--save`` path the command line gave. Request bodies are size-limited. A bad
request gets a 4xx answer and one line on stderr; it never stops the server.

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
GET      ``/api/plan``   the plan's detections (JSON), with ``--plan``
=======  ==============  =====================================================
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
import socket
import sys
import threading
import time
from collections.abc import Callable
from http.cookies import CookieError, SimpleCookie
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any, TextIO
from urllib.parse import parse_qsl, urlsplit

from zbvideo.errors import InvalidArgumentError, ZbVideoError
from zbvideo.studio.plan import PlanOverlay
from zbvideo.studio.session import StudioSession, View, parse_keys, parse_view

__all__ = ["MAX_BODY", "StudioServer", "make_server", "serve"]

#: Largest request body accepted, bytes.
MAX_BODY = 256 * 1024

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
    ("POST", "/api/curves"): frozenset(), ("POST", "/api/save"): frozenset(),
}

#: Keys the JSON bodies may hold.
_BODY_KEYS = {"/api/curves": frozenset(_VIEW_PARAMS), "/api/save": frozenset({"keys",
                                                                             "smoothing"})}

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


class StudioServer(ThreadingHTTPServer):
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

    daemon_threads = True
    allow_reuse_address = False  # a port in use is an error, not shared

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
        super().__init__((host, port), _Handler)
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


class _Handler(BaseHTTPRequestHandler):
    server: StudioServer
    server_version = "zbvideo-studio"
    sys_version = ""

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
    def _token_given(self, query: dict[str, str]) -> str | None:
        if "token" in query:
            return query["token"]
        if self.headers.get("X-Studio-Token"):
            return self.headers["X-Studio-Token"]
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
        given = self._token_given(query)
        if given is None:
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
        if n is None or not n.isdigit():
            raise Refused(411, "a POST needs a Content-Length")
        if int(n) > MAX_BODY:
            raise Refused(413, f"request body of {n} bytes is larger than {MAX_BODY}")
        raw = self.rfile.read(int(n))
        try:
            data = json.loads(raw.decode("utf-8")) if raw else {}
        except (UnicodeDecodeError, ValueError):
            raise Refused(400, "the body is not JSON") from None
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
        except Exception as exc:  # one bad request never stops the server
            self._refuse(500, f"internal error ({type(exc).__name__}: {exc})".splitlines()[0])

    def _route(self, method: str, path: str, query: dict[str, str]) -> None:
        s = self.server
        if path in _STATIC:
            body, ctype = s.static[path]
            extra = {}
            if path == "/":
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
            view = parse_view({k: str(v) for k, v in body.items() if v is not None}, keys)
            self._json(s.session.curves(view))
        elif path == "/api/save":
            body = self._body(path)
            keys = parse_keys(body.get("keys"))
            sm = body.get("smoothing") or 0.0
            if isinstance(sm, bool) or not isinstance(sm, int | float):
                raise InvalidArgumentError("smoothing must be a number of seconds")
            self._json(s.session.save_keys(keys, float(sm)))
            s.note(f"saved {len(keys)} keys to {s.session.save}")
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


def _json_param(text: str | None) -> Any:
    if text is None or text == "":
        return None
    try:
        return json.loads(text)
    except ValueError:
        raise Refused(400, "keys is not JSON") from None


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
