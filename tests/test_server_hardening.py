"""The viewer's server under hostile or careless clients (issue 22, item 7; docs/viewer.md,
"Server"). Each test reproduces one finding of the issue against the server as it was:
any Host header served, idle and slow sockets kept forever, whole files read into memory,
dotfiles served, no nosniff header. All traffic goes to 127.0.0.1 only.

No test asserts a duration: timeouts are set to ~1 s through ServerLimits, and each test
asserts that the connection is closed (or served) at all, within a generous bound
(`SAFETY_S` socket timeout, or a bounded number of drip bytes), so a loaded machine only
makes them slower.
"""

from __future__ import annotations

import hashlib
import http.client
import json
import os
import select
import socket
import threading
import tracemalloc

import pytest

from takigi.cli import main
from takigi.errors import InputError
from takigi.view.server import HOST, ServerLimits, ViewerServer

SAFETY_S = 120.0   # a socket wait that only guards against a hang; never expected to fire
SECRET = "do-not-serve-this"


@pytest.fixture()
def tree(tmp_path):
    b = tmp_path / "b"
    b.mkdir()
    (b / "bundle.json").write_text(json.dumps({"format": "takigi-bundle", "version": 1}))
    (b / "part.bin").write_bytes(b"\x00\x01\x02")
    (b / ".env").write_text(SECRET)
    (b / ".git").mkdir()
    (b / ".git" / "config").write_text(SECRET)
    (b / "sub").mkdir()
    (b / "sub" / ".hidden").write_text(SECRET)
    (b / "sub" / "ok.txt").write_text("fine")
    os.symlink(b / ".env", b / "visible.txt")          # a plain name leading to a dotfile
    os.symlink(b / "loop_b", b / "loop_a")             # a symbolic-link loop
    os.symlink(b / "loop_a", b / "loop_b")
    dist = tmp_path / "dist"
    dist.mkdir()
    (dist / "index.html").write_text("<html>viewer</html>")
    (dist / ".hidden").write_text(SECRET)
    return b, dist


def _server(tree, **limits) -> ViewerServer:
    b, dist = tree
    return ViewerServer(b, viewer_dir=dist, limits=ServerLimits(**limits)).start()


def _connect(port) -> socket.socket:
    return socket.create_connection((HOST, port), timeout=SAFETY_S)


def _read_all(s: socket.socket) -> bytes:
    out = []
    while True:
        try:
            data = s.recv(65536)
        except ConnectionResetError:
            break
        if not data:
            break
        out.append(data)
    return b"".join(out)


def _parse(resp: bytes) -> tuple[int, dict[str, list[str]], bytes]:
    head, _, body = resp.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    status = int(lines[0].split()[1])
    headers: dict[str, list[str]] = {}
    for line in lines[1:]:
        k, v = line.split(":", 1)
        headers.setdefault(k.strip().lower(), []).append(v.strip())
    return status, headers, body


def _raw(port, data: bytes) -> tuple[int, dict[str, list[str]], bytes]:
    with _connect(port) as s:
        s.sendall(data)
        return _parse(_read_all(s))


def _get(port, path, host: str | None = "default", headers=None):
    c = http.client.HTTPConnection(HOST, port, timeout=SAFETY_S)
    c.putrequest("GET", path, skip_host=True, skip_accept_encoding=True)
    if host == "default":
        host = f"127.0.0.1:{port}"
    if host is not None:
        c.putheader("Host", host)
    for k, v in (headers or {}).items():
        c.putheader(k, v)
    c.endheaders()
    r = c.getresponse()
    body = r.read()
    c.close()
    return r.status, body.decode("utf-8", "replace"), r


# ----- Host header (DNS rebinding) -----

@pytest.mark.parametrize("host", ["127.0.0.1:{p}", "localhost:{p}", "[::1]:{p}", "LOCALHOST:{p}"])
def test_loopback_hosts_served(tree, host):
    srv = _server(tree)
    try:
        st, body, _ = _get(srv.port, "/bundle/bundle.json", host=host.format(p=srv.port))
        assert st == 200 and json.loads(body)["format"] == "takigi-bundle"
    finally:
        srv.close()


@pytest.mark.parametrize("host", ["evil.example", "evil.example:{p}", "127.0.0.1:{other}", "localhost",
                                  "localhost.evil.example:{p}", "127.0.0.1.nip.io:{p}", "0.0.0.0:{p}", ""])
def test_foreign_host_refused(tree, host):
    """A DNS-rebinding page reaches 127.0.0.1 with its own name in Host: refused, bundle unread."""
    srv = _server(tree)
    try:
        st, body, r = _get(srv.port, "/bundle/bundle.json", host=host.format(p=srv.port, other=srv.port + 1))
        assert st == 421, (host, st, body)
        assert "takigi-bundle" not in body and "not this server" in body and srv.url in body
        assert r.getheader("X-Content-Type-Options") == "nosniff"
    finally:
        srv.close()


def test_missing_or_repeated_host_refused(tree):
    srv = _server(tree)
    try:
        assert _get(srv.port, "/bundle/bundle.json", host=None)[0] == 400
        st, body, _ = _get(srv.port, "/bundle/bundle.json", headers={"Host": "evil.example"})
        assert st == 400 and "one Host header" in body
        # absolute-form target naming another host: refused, not served by its path
        st, _, body = _raw(srv.port, b"GET http://evil.example/bundle/bundle.json HTTP/1.1\r\n"
                                     + f"Host: 127.0.0.1:{srv.port}\r\nConnection: close\r\n\r\n".encode())
        assert st == 400 and b"takigi-bundle" not in body
    finally:
        srv.close()


# ----- timeouts: idle, slow-loris, slow reader -----

def test_idle_connection_is_closed(tree):
    """A connection that sends nothing (or nothing more after a reply) is closed by the
    server after idle_timeout_s; before, it held a thread forever. (3 s: the keep-alive
    request below must arrive within it, on a loaded machine too.)"""
    srv = _server(tree, idle_timeout_s=3.0)
    try:
        with _connect(srv.port) as s:
            assert _read_all(s) == b""                  # EOF from the server, no reply
        with _connect(srv.port) as s:                   # keep-alive: served, then closed when idle
            s.sendall(f"GET /bundle/part.bin HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n\r\n".encode())
            st, _, body = _parse(_read_all(s))
            assert st == 200 and body == b"\x00\x01\x02"
    finally:
        srv.close()


@pytest.mark.parametrize("limits,drip_s", [
    (dict(idle_timeout_s=1.0, request_timeout_s=60.0), 2.5),   # a byte every few seconds: per-read timeout
    (dict(idle_timeout_s=60.0, request_timeout_s=1.0), 0.2),   # bytes faster than any per-read timeout: head deadline
])
def test_slow_loris_is_cut_off(tree, limits, drip_s):
    """A client dripping a request head one byte at a time is closed, with 408 when the
    reply gets through. Bound: at most 200 bytes dripped (the head never completes)."""
    srv = _server(tree, **limits)
    head = f"GET /bundle/bundle.json HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\nX-Pad: ".encode() + b"a" * 10_000
    got, closed, sent = b"", False, 0
    try:
        with _connect(srv.port) as s:
            for sent in range(1, 201):
                try:
                    s.sendall(head[sent - 1:sent])
                except (BrokenPipeError, ConnectionResetError):
                    closed = True
                    break
                readable, _, _ = select.select([s], [], [], drip_s)
                if readable:
                    got = _read_all(s)
                    closed = True
                    break
        assert closed, f"still open after {sent} dripped bytes"
        if got:
            st, headers, body = _parse(got)
            assert st == 408 and b"request timed out" in body
            assert headers["x-content-type-options"] == ["nosniff"]
    finally:
        srv.close()


def test_slow_reader_is_cut_off_and_frees_its_worker(tree, tmp_path):
    """A client that asks for a large file and never reads is dropped after
    write_timeout_s, and the one worker then serves the connection queued behind it."""
    big = tree[0] / "big.bin"
    with open(big, "wb") as f:
        f.truncate(64 << 20)                            # sparse: no disk used
    srv = _server(tree, max_connections=1, max_queued=1, write_timeout_s=1.0, idle_timeout_s=60.0)
    try:
        stuck = _connect(srv.port)
        stuck.sendall(f"GET /bundle/big.bin HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n\r\n".encode())
        # queued behind `stuck` (one worker): answered only once the server gave up on it
        st, body, _ = _get(srv.port, "/bundle/part.bin")
        assert st == 200 and body == "\x00\x01\x02"
        received = len(_read_all(stuck))
        stuck.close()
        assert received < (64 << 20), "the stalled client was sent the whole file"
    finally:
        srv.close()


# ----- bounded pool -----

def _keepalive_request(port) -> socket.socket:
    s = _connect(port)
    s.sendall(f"GET /bundle/part.bin HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
    buf = b""
    while not buf.endswith(b"\x00\x01\x02"):
        buf += s.recv(4096)
    return s                                            # served, now idle on a worker


def test_connections_beyond_pool_and_queue_get_503(tree):
    srv = _server(tree, max_connections=2, max_queued=1, idle_timeout_s=60.0)
    try:
        a, b = _keepalive_request(srv.port), _keepalive_request(srv.port)    # both workers held
        queued = _connect(srv.port)                                          # waits for a worker
        queued.sendall(f"GET /bundle/part.bin HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n"
                       "Connection: close\r\n\r\n".encode())
        st, headers, body = _raw(srv.port, f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\n\r\n".encode())
        assert st == 503 and b"too many connections" in body
        assert headers["x-content-type-options"] == ["nosniff"] and headers["content-type"][0].startswith("text/plain")
        a.close()                                       # frees a worker: the queued one is served
        st, _, body = _parse(_read_all(queued))
        assert st == 200 and body == b"\x00\x01\x02"
        queued.close()
        b.close()
    finally:
        srv.close()


def test_close_ends_open_connections(tree):
    """close() does not wait for idle keep-alive connections to time out."""
    srv = _server(tree, idle_timeout_s=600.0)
    s = _keepalive_request(srv.port)
    srv.close()
    assert _read_all(s) == b""
    s.close()


# ----- streaming: memory bounded whatever the file size -----

def test_large_file_streamed_in_bounded_memory(tree):
    """Four concurrent GETs of a 48 MiB file: traced Python memory stays under 1/8 of one
    file (the server read whole files before: 4 x 48 MiB). Bytes checked by SHA-256."""
    size = 48 << 20
    path = tree[0] / "large.bin"
    ref = hashlib.sha256()
    with open(path, "wb") as f:
        for i in range(48):
            block = hashlib.sha256(str(i).encode()).digest() * (1 << 15)   # 1 MiB, distinct per block
            f.write(block)
            ref.update(block)
    srv = _server(tree)
    results = []

    def fetch():
        c = http.client.HTTPConnection(HOST, srv.port, timeout=SAFETY_S)
        c.request("GET", "/bundle/large.bin")
        r = c.getresponse()
        h, n = hashlib.sha256(), 0
        while chunk := r.read(64 * 1024):
            h.update(chunk)
            n += len(chunk)
        c.close()
        results.append((r.status, n, h.hexdigest()))

    try:
        tracemalloc.start()
        tracemalloc.reset_peak()
        threads = [threading.Thread(target=fetch) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        srv.close()
    assert results == [(200, size, ref.hexdigest())] * 4
    assert peak < size / 8, f"peak traced memory {peak / 2**20:.1f} MiB"


def test_range_is_ignored_with_full_body(tree):
    """The viewer fetches whole files (viewer/src/fetching.ts); Range is not implemented and
    says so (Accept-Ranges: none), so a client gets the complete file, never a wrong slice."""
    srv = _server(tree)
    try:
        st, body, r = _get(srv.port, "/bundle/part.bin", headers={"Range": "bytes=1-1"})
        assert st == 200 and body == "\x00\x01\x02" and r.getheader("Accept-Ranges") == "none"
    finally:
        srv.close()


# ----- dotfiles -----

@pytest.mark.parametrize("path", ["/bundle/.env", "/bundle/.git/config", "/bundle/.git/", "/bundle/sub/.hidden",
                                  "/bundle/%2eenv", "/bundle/sub/../.env", "/bundle/visible.txt", "/.hidden",
                                  "/bundle/./.env"])
def test_dotfiles_are_404(tree, path):
    srv = _server(tree)
    try:
        st, body, _ = _get(srv.port, path)
        assert st == 404 and SECRET not in body and "not found" in body, (path, st, body)
        assert _get(srv.port, "/bundle/sub/ok.txt")[:2] == (200, "fine")
    finally:
        srv.close()


# ----- every response: nosniff and an explicit Content-Type -----

def _requests(port):
    h = f"Host: 127.0.0.1:{port}\r\nConnection: close\r\n"
    return {
        200: f"GET /bundle/bundle.json HTTP/1.1\r\n{h}\r\n",
        "head": f"HEAD /bundle/part.bin HTTP/1.1\r\n{h}\r\n",
        "index": f"GET / HTTP/1.1\r\n{h}\r\n",
        "unknown type": f"GET /bundle/sub/ok.txt HTTP/1.1\r\n{h}\r\n",
        404: f"GET /bundle/nope.json HTTP/1.1\r\n{h}\r\n",
        "dotfile": f"GET /bundle/.env HTTP/1.1\r\n{h}\r\n",
        403: f"GET /bundle/../x HTTP/1.1\r\n{h}\r\n",
        "symlink loop": f"GET /bundle/loop_a HTTP/1.1\r\n{h}\r\n",
        "nul": f"GET /bundle/a%00b HTTP/1.1\r\n{h}\r\n",
        405: f"POST /bundle/bundle.json HTTP/1.1\r\n{h}Content-Length: 2\r\n\r\nhi",
        421: f"GET / HTTP/1.1\r\nHost: evil.example\r\nConnection: close\r\n\r\n",
        "no host": "GET / HTTP/1.1\r\nConnection: close\r\n\r\n",
        "http/1.0": "GET / HTTP/1.0\r\n\r\n",
        "http/0.9": "GET /\r\n\r\n",
        "bad version": f"GET / HTTP/x\r\n{h}\r\n",
        505: f"GET / HTTP/2.0\r\n{h}\r\n",
        "bad syntax": f"GET / HTTP/1.1 extra\r\n{h}\r\n",
        414: "GET /" + "a" * 70_000 + f" HTTP/1.1\r\n{h}\r\n",
        431: f"GET / HTTP/1.1\r\n{h}X-Big: " + "b" * 70_000 + "\r\n\r\n",
    }


def test_every_response_has_nosniff_and_content_type(tree):
    srv = _server(tree)
    seen = {}
    try:
        for what, req in _requests(srv.port).items():
            st, headers, body = _raw(srv.port, req.encode("latin-1"))
            seen[what] = st
            assert headers.get("x-content-type-options") == ["nosniff"], (what, st, headers)
            assert len(headers.get("content-type", [])) == 1 and headers["content-type"][0], (what, headers)
            if what != "head":
                assert int(headers["content-length"][0]) == len(body), (what, headers, body[:200])
            if st >= 400:
                assert headers["content-type"][0] == "text/plain; charset=utf-8" and body, (what, body)
    finally:
        srv.close()
    assert seen[200] == 200 and seen["head"] == 200 and seen["index"] == 200 and seen[404] == 404
    assert seen["dotfile"] == 404 and seen[403] == 403 and seen["symlink loop"] == 403 and seen[405] == 405 and seen[421] == 421
    assert seen["no host"] == 400 and seen["http/0.9"] == 400 and seen[414] == 414 and seen[431] == 431
    assert seen[505] == 505 and seen["bad version"] == 400 and seen["bad syntax"] == 400 and seen["nul"] == 400


# ----- configuration errors -----

def test_bad_limits_and_port_are_input_errors(tree, capsys):
    with pytest.raises(InputError, match="idle_timeout_s"):
        ServerLimits(idle_timeout_s=0)
    with pytest.raises(InputError, match="max_connections"):
        ServerLimits(max_connections=0)
    with pytest.raises(InputError, match="request_timeout_s"):
        ServerLimits(request_timeout_s=float("nan"))
    with socket.socket() as taken:                     # a port in use: the message, not a traceback
        taken.bind((HOST, 0))
        taken.listen()
        with pytest.raises(InputError, match="cannot listen on .*choose another --port"):
            ViewerServer(tree[0], viewer_dir=tree[1], port=taken.getsockname()[1])
    assert main(["view", str(tree[0]), "--port", "70000"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--port" in err and "0..65535" in err and "70000" in err


def test_no_thread_left_per_abandoned_connection(tree):
    """Four clients that connect and vanish without a word leave no worker behind: the pool
    (two workers) still serves afterwards, and its threads number at most two."""
    srv = _server(tree, max_connections=2, max_queued=20, idle_timeout_s=1.0)
    try:
        socks = [_connect(srv.port) for _ in range(4)]
        st, body, _ = _get(srv.port, "/bundle/part.bin")     # queued behind the four, served once they time out
        assert st == 200 and body == "\x00\x01\x02"
        workers = [t for t in threading.enumerate() if t.name.startswith(f"takigi-view-{srv.port}_")]
        assert 1 <= len(workers) <= 2
        for s in socks:
            s.close()
    finally:
        srv.close()
