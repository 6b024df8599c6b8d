"""Serve the built viewer and one scene bundle on 127.0.0.1 (docs/viewer.md, "Server").

URL layout:
- `/` and `/<file>`: the built viewer (viewer/dist: index.html, parity.html, assets/).
- `/bundle/<path>`: files of the scene bundle directory (bundle.json and its parts).

Only those two directories are served. A request whose path, after URL-decoding and
resolving `..` and symbolic links, lands outside them gets **403** with a message naming
the path; a missing file, or any file or folder whose name starts with `.`, gets **404**
naming the path (the viewer shows that message in the page). The server binds 127.0.0.1
only: a scene bundle is private working data.

Hardening (issue 22, item 7; the limits are `ServerLimits`):
- **Host header**: only `127.0.0.1:PORT`, `localhost:PORT` and `[::1]:PORT` are served;
  anything else gets 421. A DNS-rebinding page (evil.example resolved to 127.0.0.1) sends
  `Host: evil.example:PORT`, so it cannot read the bundle (RFC 9110 section 7.2 makes the
  Host header the name the client meant; RFC 9110 section 15.5.20 defines 421).
- **Timeouts**: an idle keep-alive connection is closed after `idle_timeout_s`; the request
  line and headers must arrive within `request_timeout_s` of their first byte in total (a
  slow-loris client dripping one byte at a time gets 408 and is closed); each chunk of a
  response must be taken by the client within `write_timeout_s`.
- **Bounded pool**: `max_connections` worker threads serve connections; up to `max_queued`
  more wait for a worker; beyond that a connection gets 503 at once and is closed.
- **Streaming**: files go out in `chunk_bytes` pieces, so memory per connection is one chunk
  whatever the file's size. Range requests are not implemented (the viewer fetches whole
  files, viewer/src/fetching.ts); a Range header is ignored and the full file sent with 200,
  as RFC 9110 section 14.2 allows, and `Accept-Ranges: none` says so.
- **Headers**: every response carries an explicit Content-Type and
  `X-Content-Type-Options: nosniff` (errors are text/plain), and `Cache-Control: no-store`.
"""

from __future__ import annotations

import dataclasses
import http.server
import io
import math
import os
import posixpath
import socket
import socketserver
import threading
import time
import urllib.parse
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from takigi.errors import InputError
from takigi.jsonio import read_json_object

HOST = "127.0.0.1"
LINGER_S = 1.0               # lingering close: at most this long ...
LINGER_BYTES = 1 << 20       # ... and this much input dropped after the last reply

# MIME types the viewer needs (module scripts must be served as JavaScript).
_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".mjs": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".gltf": "model/gltf+json",
    ".glb": "model/gltf-binary",
    ".bin": "application/octet-stream",
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".hdr": "image/vnd.radiance",
    ".exr": "image/x-exr",
    ".ktx2": "image/ktx2",
    ".wasm": "application/wasm",
    ".svg": "image/svg+xml",
    ".glsl": "text/plain; charset=utf-8",
    ".bvh": "text/plain; charset=utf-8",
}


def find_viewer_dist(path: str | os.PathLike | None = None) -> Path:
    """The built viewer directory: `path`, $TAKIGI_VIEWER_DIST, the installed package's
    takigi/view/dist (a wheel carries it: setup.py copies viewer/dist there at build time),
    or <repo>/viewer/dist (a source checkout)."""
    cand = path or os.environ.get("TAKIGI_VIEWER_DIST")
    if cand is None:
        packaged = Path(__file__).resolve().parent / "dist"
        repo = Path(__file__).resolve().parents[3] / "viewer" / "dist"
        cand = packaged if (packaged / "index.html").is_file() else repo
    cand = Path(cand)
    if not (cand / "index.html").is_file():
        raise InputError("the viewer is not built (no index.html); run `npm ci && npm run build` "
                         "in viewer/ (`make test` does it) or set TAKIGI_VIEWER_DIST", path=cand)
    return cand.resolve()


def check_bundle_dir(bundle: str | os.PathLike) -> Path:
    """The bundle directory, checked to hold a parseable bundle.json (InputError if not).

    The deeper checks of every part are the viewer's loader's (it reports them in the page);
    this catches the mistakes worth stopping the CLI for.
    """
    bundle = Path(bundle)
    if bundle.is_file() and bundle.name == "bundle.json":
        bundle = bundle.parent
    if not bundle.is_dir():
        raise InputError("no such bundle directory; pass the folder that holds bundle.json "
                         "(`takigi scene build` writes one)", path=bundle)
    manifest = bundle / "bundle.json"
    if not manifest.is_file():
        raise InputError("bundle.json missing; this is not a scene bundle "
                         "(see docs/formats/bundle.md)", path=bundle)
    read_json_object(manifest, "rebuild the bundle")
    return bundle.resolve()


def resolve_inside(root: Path, rel: str) -> Path | None:
    """`root/rel` resolved (symlinks, `..`), or None if it lands outside `root` or cannot be
    resolved (a symbolic-link loop: RuntimeError in Python < 3.13, OSError after)."""
    try:
        target = (root / rel.lstrip("/")).resolve()
    except (OSError, RuntimeError):
        return None
    try:
        target.relative_to(root)
    except ValueError:
        return None
    return target


def is_hidden(root: Path, rel: str, target: Path) -> bool:
    """True if the request `rel` or its resolved `target` (inside `root`) passes through a
    name starting with `.` (`.git/`, `.env`, a `.partial/` build, a symlink to one)."""
    asked = [seg for seg in rel.split("/") if seg not in ("", ".", "..")]
    return any(seg.startswith(".") for seg in asked + list(target.relative_to(root).parts))


@dataclasses.dataclass(frozen=True)
class ServerLimits:
    """Timeouts (seconds) and sizes of the viewer's server (docs/viewer.md, "Server")."""

    idle_timeout_s: float = 15.0      # a keep-alive connection with no new request is closed
    request_timeout_s: float = 10.0   # request line + headers, in total, from their first byte
    write_timeout_s: float = 30.0     # the client must take each chunk of a response within this
    max_connections: int = 16         # worker threads (a browser opens at most 6 per host)
    max_queued: int = 32              # accepted connections waiting for a worker; beyond: 503
    chunk_bytes: int = 256 * 1024     # file streaming piece (memory per connection)

    def __post_init__(self):
        for f in ("idle_timeout_s", "request_timeout_s", "write_timeout_s"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise InputError(f"must be a positive number of seconds, got {v!r}", entry=f)
        for f, lo in (("max_connections", 1), ("max_queued", 0), ("chunk_bytes", 1024)):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise InputError(f"must be an integer >= {lo}, got {v!r}", entry=f)


class _DeadlineReader(io.RawIOBase):
    """A socket's reading side whose every recv waits at most until `deadline` (monotonic
    seconds; None: the socket's own timeout). A per-recv timeout alone does not stop a
    client that sends one byte just before each timeout; a deadline over the whole request
    head does."""

    def __init__(self, sock: socket.socket):
        self._sock = sock
        self.deadline: float | None = None
        self.per_read_s: float | None = None

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        if self.deadline is not None:
            left = self.deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("the request head did not arrive in time")
            self._sock.settimeout(min(left, self.per_read_s or left))
        return self._sock.recv_into(b)


class _SocketWriter(io.BufferedIOBase):
    """Unbuffered writes with sendall (the socket's timeout bounds each write in total)."""

    def __init__(self, sock: socket.socket):
        self._sock = sock

    def writable(self) -> bool:
        return True

    def write(self, b) -> int:
        self._sock.sendall(b)
        with memoryview(b) as view:
            return view.nbytes

    def fileno(self) -> int:
        return self._sock.fileno()


def _raw_response(code: int, reason: str, text: str) -> bytes:
    """A complete text/plain response (for refusals sent before any handler runs)."""
    body = text.encode("utf-8")
    head = (f"HTTP/1.1 {code} {reason}\r\nContent-Type: text/plain; charset=utf-8\r\n"
            f"X-Content-Type-Options: nosniff\r\nCache-Control: no-store\r\nConnection: close\r\n"
            f"Content-Length: {len(body)}\r\n\r\n")
    return head.encode("ascii") + body


class _Handler(http.server.BaseHTTPRequestHandler):
    server_version = "takigi-view"
    protocol_version = "HTTP/1.1"

    # ----- connection IO: deadline-bounded reads, timed writes -----
    def setup(self):
        self.connection = self.request
        self.limits: ServerLimits = self.server.limits  # type: ignore[attr-defined]
        self.connection.settimeout(self.limits.idle_timeout_s)
        self._reader = _DeadlineReader(self.connection)
        self._reader.per_read_s = self.limits.idle_timeout_s
        self.rfile = io.BufferedReader(self._reader, 64 * 1024)
        self.wfile = _SocketWriter(self.connection)

    def handle_one_request(self):
        # Defaults for a reply sent before the request line is parsed (408, 414).
        self.command, self.requestline, self.request_version = None, "", "HTTP/1.1"
        self.close_connection = True
        self._reader.deadline = None
        self.connection.settimeout(self.limits.idle_timeout_s)
        try:
            if not self.rfile.peek(1):          # the client closed the connection
                return
        except OSError:                         # idle too long (TimeoutError) or reset
            return
        self._reader.deadline = time.monotonic() + self.limits.request_timeout_s
        try:
            self.raw_requestline = self.rfile.readline(65537)
            if len(self.raw_requestline) > 65536:
                self.send_error(414, "Request-URI Too Long")
                return
            if not self.parse_request():        # it has sent its error, if any
                return
        except TimeoutError:                    # slow-loris, or a stalled client: 408, then close
            if self.request_version == "HTTP/0.9":
                self.request_version = "HTTP/1.1"
            self._reader.deadline = None
            self.close_connection = True
            self.connection.settimeout(min(1.0, self.limits.write_timeout_s))
            try:
                self._send_text(408, f"request timed out: the request line and headers must arrive within "
                                     f"{self.limits.request_timeout_s:g} s")
            except OSError:
                pass
            return
        finally:
            self._reader.deadline = None
        self.connection.settimeout(self.limits.write_timeout_s)
        if self.request_version == "HTTP/0.9":  # its replies would carry no headers at all
            self.request_version = "HTTP/1.0"
            self.send_error(400, "HTTP/0.9 requests are not served; use HTTP/1.0 or 1.1")
            return
        if not self._host_ok():
            return
        if not self.path.startswith("/"):       # absolute-form (a proxy request) or '*'
            self.send_error(400, f"bad request target {self.path[:200]!r}; send a path starting with /")
            return
        if self.command not in ("GET", "HEAD"):
            self.send_error(405, f"method {self.command!r} not allowed; the viewer's server only reads files")
            return
        self.do_GET()
        self.wfile.flush()

    def _host_ok(self) -> bool:
        """The Host header must name this server (DNS rebinding: module docstring)."""
        hosts = self.headers.get_all("Host") or []
        if len(hosts) != 1:
            self.send_error(400, f"expected one Host header, got {len(hosts)}")
            return False
        host = hosts[0].strip().lower()
        if host not in self.server.allowed_hosts:  # type: ignore[attr-defined]
            self.send_error(421, f"refused: Host {hosts[0][:100]!r} is not this server; "
                                 f"open {self.server.url} instead")  # type: ignore[attr-defined]
            return False
        return True

    # ----- responses: every one with Content-Type and nosniff -----
    def log_message(self, fmt, *args):  # quiet unless asked
        if self.server.verbose:  # type: ignore[attr-defined]
            super().log_message(fmt, *args)

    def send_response(self, code, message=None):
        super().send_response(code, message)
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Cross-Origin-Resource-Policy", "same-origin")

    def send_error(self, code, message=None, explain=None):
        """Errors as text/plain with a message (http.server's own are HTML); the connection
        is closed after them (a refused request's body, if any, is never read)."""
        try:
            phrase = http.server.HTTPStatus(code).phrase
        except ValueError:
            phrase = "Error"
        text = message or phrase
        if explain:
            text += f" ({explain})"
        self.close_connection = True
        if self.request_version == "HTTP/0.9":  # not yet parsed: a reply with headers
            self.request_version = "HTTP/1.0"
        if self._reader.deadline is not None:   # refused while reading the head
            self._reader.deadline = None
            self.connection.settimeout(self.limits.write_timeout_s)
        self._send_text(int(code), text)

    def _send_text(self, code: int, text: str) -> None:
        body = text.encode("utf-8", "replace")
        self.send_response(code)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        if code == 405:
            self.send_header("Allow", "GET, HEAD")
        if self.close_connection:
            self.send_header("Connection", "close")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    # ----- routing -----
    def _route(self) -> tuple[Path, str] | None:
        raw = urllib.parse.urlsplit(self.path).path
        path = urllib.parse.unquote(raw)
        if "\x00" in path:
            return None
        norm = posixpath.normpath(path)
        srv = self.server
        if path.startswith("/bundle/") or path == "/bundle":
            return srv.bundle_dir, path[len("/bundle"):] or "/"  # type: ignore[attr-defined]
        if norm in ("/", "."):
            return srv.viewer_dir, "index.html"  # type: ignore[attr-defined]
        return srv.viewer_dir, path  # type: ignore[attr-defined]

    def do_HEAD(self):  # noqa: N802
        self.do_GET()

    def do_GET(self):  # noqa: N802
        route = self.server.routes.get(urllib.parse.urlsplit(self.path).path)  # type: ignore[attr-defined]
        if route is not None:            # a dynamic answer (takigi exhibit's clock, layout, reports)
            query = dict(urllib.parse.parse_qsl(urllib.parse.urlsplit(self.path).query))
            code, ctype, body = route(query)
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(body)
            return
        routed = self._route()
        if routed is None:
            self.send_error(400, f"bad path {self.path[:200]!r}")
            return
        root, rel = routed
        target = resolve_inside(root, rel)
        if target is None:
            self._send_text(403, f"refused: {rel!r} is outside the served directory {root.name}/; "
                                 "the viewer serves only the bundle and the built viewer")
            return
        where = "bundle" if root == self.server.bundle_dir else "viewer"  # type: ignore[attr-defined]
        if is_hidden(root, rel, target):
            self._send_text(404, f"not found in the {where}: {rel.lstrip('/')} (names starting with '.' are not served)")
            return
        if target.is_dir():
            target = target / "index.html"
        try:
            f = open(target, "rb") if target.is_file() else None
        except OSError:
            f = None
        if f is None:
            self._send_text(404, f"not found in the {where}: {rel.lstrip('/')}")
            return
        with f:
            self._stream(f, _TYPES.get(target.suffix.lower(), "application/octet-stream"))

    def _stream(self, f, content_type: str) -> None:
        """Send the open file `f` in chunks of `chunk_bytes` (one buffer per connection)."""
        size = os.fstat(f.fileno()).st_size
        self.send_response(200)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(size))
        self.send_header("Accept-Ranges", "none")
        self.end_headers()
        if self.command == "HEAD":
            return
        buf = memoryview(bytearray(min(self.limits.chunk_bytes, max(size, 1))))
        left = size
        while left > 0:
            n = f.readinto(buf[:min(len(buf), left)])
            if not n:                     # the file shrank while being sent: the length is
                self.close_connection = True   # now wrong, so end the connection
                return
            self.wfile.write(buf[:n])     # sendall under write_timeout_s
            left -= n


class _Server(socketserver.TCPServer):
    """Accepts on one thread; `max_connections` pool threads serve; `max_queued` wait."""

    allow_reuse_address = True
    request_queue_size = 64

    def __init__(self, address, handler, limits: ServerLimits):
        self.limits = limits
        self._slots = threading.BoundedSemaphore(limits.max_connections + limits.max_queued)
        self._open: set[socket.socket] = set()
        self._lock = threading.Lock()
        super().__init__(address, handler)      # binds: the port is known from here
        self._pool = ThreadPoolExecutor(max_workers=limits.max_connections,
                                        thread_name_prefix=f"takigi-view-{self.server_address[1]}")

    def process_request(self, request, client_address):
        if not self._slots.acquire(blocking=False):
            self._refuse(request)
            return
        with self._lock:
            self._open.add(request)
        try:
            self._pool.submit(self._work, request, client_address)
        except RuntimeError:                      # the pool is shut down: closing
            self._done(request)

    def _work(self, request, client_address):
        try:
            self.finish_request(request, client_address)
        except Exception:
            self.handle_error(request, client_address)
        finally:
            self._done(request)

    def _done(self, request):
        try:
            self._linger_close(request)
        finally:
            with self._lock:
                self._open.discard(request)
            self._slots.release()

    def _linger_close(self, request):
        """Half-close, then read and drop what the client still sends for at most
        `LINGER_S` / `LINGER_BYTES` before closing: closing with unread input makes the
        kernel send a reset, which can destroy the error reply the client has not read yet
        (a 414 or 431 sent before the rest of the request was read). Apache's "lingering
        close" does the same (httpd docs, "Connection closing")."""
        try:
            request.shutdown(socket.SHUT_WR)
            end, got = time.monotonic() + LINGER_S, 0
            while got < LINGER_BYTES:
                left = end - time.monotonic()
                if left <= 0:
                    break
                request.settimeout(left)
                data = request.recv(65536)
                if not data:
                    break
                got += len(data)
        except OSError:
            pass
        self.close_request(request)

    def _refuse(self, request):
        """503 for a connection beyond the pool and its queue, sent from the accept thread."""
        try:
            request.settimeout(0.5)
            request.sendall(_raw_response(503, "Service Unavailable",
                                          f"too many connections: {self.limits.max_connections} served and "
                                          f"{self.limits.max_queued} waiting; retry shortly"))
            request.setblocking(False)
            try:
                request.recv(65536)   # drop what the client sent, so close() does not reset the reply
            except OSError:
                pass
        except OSError:
            pass
        socketserver.TCPServer.shutdown_request(self, request)   # no lingering on the accept thread

    def handle_error(self, request, client_address):
        # A browser closing a keep-alive connection, or a client too slow, is not worth a traceback.
        import sys
        if isinstance(sys.exc_info()[1], (ConnectionError, TimeoutError)):
            return
        super().handle_error(request, client_address)

    def server_close(self):
        """Close the listening socket, then end every open connection (their workers see
        EOF at once, so closing does not wait for idle timeouts)."""
        super().server_close()
        if hasattr(self, "_pool"):              # absent when binding failed (TCPServer closes then)
            self._pool.shutdown(wait=False)
        with self._lock:
            socks = list(self._open)
        for s in socks:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


class ViewerServer:
    """Serve `bundle_dir` under /bundle/ and the built viewer at / on 127.0.0.1.

    >>> # with ViewerServer("out/demo/bundle") as srv: print(srv.url)
    Use as a context manager (serves in a background thread) or call `serve_forever()`.
    `port=0` picks a free port. `limits` (ServerLimits) sets the timeouts and pool sizes.
    """

    def __init__(self, bundle_dir, viewer_dir=None, port: int = 0, verbose: bool = False,
                 require_bundle: bool = True, limits: ServerLimits | None = None,
                 routes: dict | None = None, host: str = HOST):
        # routes: {path: fn(query dict) -> (status, content type, bytes)}, answered before files
        # (takigi.view.exhibit). host: the address to bind; only `takigi exhibit --host` (a LAN
        # of screen machines) passes another than 127.0.0.1 (docs/exhibit.md, "Security").
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise InputError(f"must be a TCP port 0..65535 (0 = any free port), got {port!r}", entry="--port")
        # require_bundle=False serves any directory under /bundle/ (the shader parity test
        # serves a bare BTF web export); the viewer page itself always needs bundle.json.
        if require_bundle:
            self.bundle_dir = check_bundle_dir(bundle_dir)
        else:
            if not Path(bundle_dir).is_dir():
                raise InputError("no such directory", path=bundle_dir)
            self.bundle_dir = Path(bundle_dir).resolve()
        self.viewer_dir = find_viewer_dist(viewer_dir)
        self.limits = limits or ServerLimits()
        self.host = host
        try:
            self.httpd = _Server((host, port), _Handler, self.limits)
        except OSError as exc:
            raise InputError(f"cannot listen on {host}:{port} ({exc.strerror}); "
                             "choose another --port or 0 for a free one", entry="--port") from None
        self.httpd.bundle_dir = self.bundle_dir  # type: ignore[attr-defined]
        self.httpd.viewer_dir = self.viewer_dir  # type: ignore[attr-defined]
        self.httpd.verbose = verbose  # type: ignore[attr-defined]
        self.httpd.url = self.url  # type: ignore[attr-defined]
        self.httpd.allowed_hosts = allowed_hosts(self.port) | ({f"{host}:{self.port}"} if host != HOST else set())  # type: ignore[attr-defined]
        self.httpd.routes = dict(routes or {})  # type: ignore[attr-defined]
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return self.httpd.server_address[1]

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def serve_forever(self) -> None:
        self.httpd.serve_forever()

    def start(self) -> "ViewerServer":
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        if self._thread is not None:
            self.httpd.shutdown()
            self._thread.join(timeout=5)
            self._thread = None
        self.httpd.server_close()

    def __enter__(self) -> "ViewerServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


def allowed_hosts(port: int) -> frozenset[str]:
    """Host header values naming this server: the loopback names with `port` (and without
    it for port 80, where browsers omit the default port)."""
    names = ("127.0.0.1", "localhost", "[::1]")
    hosts = {f"{n}:{port}" for n in names}
    if port == 80:
        hosts |= set(names)
    return frozenset(hosts)
