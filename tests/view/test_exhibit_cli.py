"""`takigi exhibit` / `takigi render --layout` argument checks and the exhibit server's
answers over HTTP (no browser): bad layouts are one-line errors naming the screen."""

from __future__ import annotations

import http.client
import json

import pytest

from takigi.cli import main
from takigi.view.exhibit import exhibit_server, screen_urls
from takigi.view.exhibit_layout import wall_layout


@pytest.fixture()
def bundle(tmp_path):
    b = tmp_path / "bundle"
    b.mkdir()
    (b / "bundle.json").write_text(json.dumps({"format": "takigi.bundle", "version": 1, "cameras": []}))
    return b


def _layout(tmp_path, doc):
    p = tmp_path / "layout.json"
    p.write_text(json.dumps(doc))
    return p


def test_render_layout_refuses_a_bad_layout(tmp_path, bundle, capsys):
    doc = wall_layout(pixels=(96, 54)).to_json()
    doc["screens"][2]["top_left"][0] += 0.1            # r0c2 is no longer a rectangle
    rc = main(["render", str(bundle), "--layout", str(_layout(tmp_path, doc)), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "screen 'r0c2': not a rectangle" in err
    assert not (tmp_path / "out").exists()


def test_render_layout_refuses_options_it_replaces(tmp_path, bundle, capsys):
    p = _layout(tmp_path, wall_layout(pixels=(96, 54)).to_json())
    rc = main(["render", str(bundle), "--layout", str(p), "--camera", "orbit", "--out", str(tmp_path / "o")])
    assert rc == 2 and "--camera: does not apply with --layout" in capsys.readouterr().err


def test_exhibit_refuses_a_missing_layout(tmp_path, bundle, capsys):
    rc = main(["exhibit", str(bundle), "--layout", str(tmp_path / "nope.json"), "--port", "0"])
    assert rc == 2 and "no such layout file" in capsys.readouterr().err


def test_exhibit_server_answers(bundle):
    lay = wall_layout(pixels=(96, 54))
    srv, clock, reports = exhibit_server(bundle, lay, t0=3.0, speed=1.0)
    with srv:
        def get(path, host=f"127.0.0.1:{srv.port}"):
            c = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=10)
            c.request("GET", path, headers={"Host": host})
            r = c.getresponse()
            body = r.read()
            c.close()
            return r.status, r.getheader("Content-Type"), body

        code, ctype, body = get("/exhibit/clock")
        st = json.loads(body)
        assert code == 200 and ctype == "application/json" and st["t0"] == 3.0 and st["epoch_ms"] == clock.epoch_ms
        assert json.loads(get("/exhibit/layout.json")[2])["screens"][5]["name"] == "r1c2"
        assert get("/exhibit/report?screen=r0c0&t=4.5&server_ms=1&hips=0,1,2")[0] == 200
        assert json.loads(get("/exhibit/reports")[2])["r0c0"]["t"] == 4.5
        assert get("/exhibit/clock", host="evil.example:80")[0] == 421      # the Host check still applies
        assert get("/bundle/bundle.json")[0] == 200
    urls = screen_urls(srv.url, lay)
    assert list(urls) == [s.name for s in lay.screens]
    assert "screen=r0c1" in urls["r0c1"] and "clock=exhibit%2Fclock" in urls["r0c1"]
