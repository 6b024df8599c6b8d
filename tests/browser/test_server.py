"""The viewer's HTTP server: 127.0.0.1 only, the bundle and the viewer only, clear errors."""

from __future__ import annotations

import http.client
import json
import os

import pytest

from takigi.cli import main
from takigi.errors import InputError
from takigi.view.server import HOST, ViewerServer, check_bundle_dir


@pytest.fixture()
def tiny(tmp_path):
    b = tmp_path / "b"
    b.mkdir()
    (b / "bundle.json").write_text(json.dumps({"format": "takigi-bundle", "version": 1}))
    (b / "part.bin").write_bytes(b"\x00\x01\x02")
    (tmp_path / "secret.txt").write_text("outside")
    dist = tmp_path / "dist"
    dist.mkdir()
    (dist / "index.html").write_text("<html>viewer</html>")
    return b, dist, tmp_path


def _get(port, path):
    c = http.client.HTTPConnection(HOST, port, timeout=120)    # a hang guard only, never expected to fire
    c.request("GET", path)   # raw path: no client-side normalisation of '..'
    r = c.getresponse()
    # every answer, 200 or error, says what it is and forbids sniffing (tests/test_server_hardening.py)
    assert r.getheader("X-Content-Type-Options") == "nosniff" and r.getheader("Content-Type")
    return r.status, r.read().decode("utf-8", "replace"), r.getheader("Content-Type")


def test_serves_viewer_and_bundle(tiny):
    b, dist, _ = tiny
    with ViewerServer(b, viewer_dir=dist) as srv:
        assert srv.httpd.server_address[0] == "127.0.0.1"
        assert srv.url.startswith("http://127.0.0.1:")
        assert _get(srv.port, "/")[:2] == (200, "<html>viewer</html>")
        st, body, ct = _get(srv.port, "/bundle/bundle.json")
        assert st == 200 and json.loads(body)["format"] == "takigi-bundle" and ct == "application/json"
        assert _get(srv.port, "/bundle/part.bin")[0] == 200


@pytest.mark.parametrize("path", ["/bundle/../secret.txt", "/bundle/%2e%2e/secret.txt", "/bundle/..%2fsecret.txt",
                                  "/../secret.txt", "/bundle/../../../../etc/passwd", "/%2e%2e/secret.txt"])
def test_refuses_paths_outside(tiny, path):
    b, dist, _ = tiny
    with ViewerServer(b, viewer_dir=dist) as srv:
        st, body, _ = _get(srv.port, path)
        assert st == 403, (path, st, body)
        assert "outside" in body and "outside" != body.strip()


def test_refuses_symlink_out_of_bundle(tiny):
    b, dist, root = tiny
    os.symlink(root / "secret.txt", b / "link.txt")
    with ViewerServer(b, viewer_dir=dist) as srv:
        st, body, _ = _get(srv.port, "/bundle/link.txt")
        assert st == 403 and "refused" in body


def test_missing_file_names_it(tiny):
    b, dist, _ = tiny
    with ViewerServer(b, viewer_dir=dist) as srv:
        st, body, _ = _get(srv.port, "/bundle/lights/fire.json")
        assert st == 404 and "lights/fire.json" in body and "bundle" in body


def test_bad_bundle_dirs(tmp_path):
    with pytest.raises(InputError, match="no such bundle directory"):
        check_bundle_dir(tmp_path / "nope")
    with pytest.raises(InputError, match="bundle.json missing"):
        check_bundle_dir(tmp_path)
    (tmp_path / "bundle.json").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        check_bundle_dir(tmp_path)


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["render", str(tmp_path / "nope"), "--out", str(tmp_path / "f.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("takigi: error: ") and "no such bundle directory" in err
    assert main(["view", str(tmp_path / "nope")]) == 2


def test_missing_viewer_build_is_explained(tiny, tmp_path):
    b, _, _ = tiny
    with pytest.raises(InputError, match="npm run build"):
        ViewerServer(b, viewer_dir=tmp_path / "no_dist")


def test_render_sequence_resumes(tmp_path, monkeypatch):
    """A sequence renders only the frames missing from <out>.partial/ and is then renamed."""
    import takigi.view.render as R
    b = tmp_path / "b"
    b.mkdir()
    (b / "bundle.json").write_text("{}")
    asked = []

    def fake(bundle, times, paths, **kw):
        asked.append(list(times))
        for p in paths:
            p.write_bytes(b"png")
        return paths
    monkeypatch.setattr(R, "render_frames", fake)
    out = tmp_path / "seq"
    part = tmp_path / "seq.partial"
    part.mkdir()
    (part / "frame_00001.png").write_bytes(b"done before")
    got = R.render_sequence(b, out, start=2.0, frames=3, fps=4.0)
    assert got == out and not part.exists()
    assert asked == [[2.0, 2.5]]                         # frame 1 (t = 2.25) was kept
    assert sorted(p.name for p in out.glob("*.png")) == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    assert json.loads((out / "frames.json").read_text())["format"] == "takigi-frames"    # its takigi mark
    assert (out / "frame_00001.png").read_bytes() == b"done before"
    with pytest.raises(InputError, match="--fps"):
        R.render_sequence(b, tmp_path / "x", start=0.0, frames=2, fps=0.0)
