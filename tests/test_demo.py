"""The README's main command end to end: `takigi demo` simulates and merges a capture,
builds the default bundle and serves the viewer on 127.0.0.1."""

import json
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request

import pytest


@pytest.mark.slow
def test_demo_builds_and_serves(tmp_path):
    out = tmp_path / "demo"
    # -X faulthandler: a demo that does not stop on Ctrl-C is made to dump every thread's
    # stack (SIGABRT, below), so that such a failure says where it hung.
    # SIGINT at its default in the child: a test run started as a shell's background job
    # (`make test &`) ignores SIGINT, the child would inherit that, and Python installs its
    # Ctrl-C handler only where SIGINT is at its default when it starts
    old_int = signal.signal(signal.SIGINT, signal.SIG_DFL)
    try:
        proc = subprocess.Popen([sys.executable, "-X", "faulthandler", "-m", "takigi", "demo", "--out", str(out),
                                 "--size", "16", "--port", "0", "--quiet"], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
    finally:
        signal.signal(signal.SIGINT, old_int)
    lines, url = [], None
    deadline = time.monotonic() + 1800     # a hang guard above the suite's 15-minute budget
    try:
        for line in proc.stdout:
            lines.append(line)
            m = re.search(r"open (http://127\.0\.0\.1:\d+/)", line)
            if m:
                url = m.group(1)
                break
            assert time.monotonic() < deadline, "demo took too long"
        text = "".join(lines)
        assert url, f"demo never printed the viewer URL:\n{text}"
        # keep reading what it prints, so that a full pipe can never block it
        drain = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
        drain.start()
        # step 1 printed a merge summary with its error against the noise-free simulation
        err = float(re.search(r"noise-free simulation ([\d.]+)%", text).group(1))
        assert err < 5.0
        assert (out / "capture" / "plots").is_dir() and any((out / "capture" / "plots").iterdir())
        page = urllib.request.urlopen(url, timeout=120).read().decode()
        assert "<canvas" in page or "<script" in page
        bundle = json.loads(urllib.request.urlopen(url + "bundle/bundle.json", timeout=120).read())
        assert bundle["format"] and bundle["stage"]["gltf"]
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(timeout=300)     # a hang guard: a loaded machine is slow to stop
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGABRT)
            proc.wait(timeout=30)
            time.sleep(1)
            pytest.fail("demo did not stop within 300 s of Ctrl-C; its stacks:\n" + "".join(lines)[-6000:])
    assert rc == 0


def test_demo_refuses_a_bad_port_before_any_work(tmp_path, capsys):
    from takigi.cli import main

    assert main(["demo", "--out", str(tmp_path / "demo"), "--port", "70000", "--quiet"]) == 2
    assert "--port" in capsys.readouterr().err
    assert not (tmp_path / "demo").exists()
