"""The suite's order and `make test`'s background material build (tests/conftest.py,
scripts/test-run.sh, scripts/test_materials.py; docs/testing.md): the tests that need the
default materials run last, wait for the build's status, and fail naming its log when the
build failed or died -- never a second, silent build."""

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from tests import conftest as C

ROOT = Path(__file__).resolve().parents[1]


def _item(nodeid, fixtures=None):
    """A stand-in for a pytest item: its fixtures' definitions, each marked or not."""
    fixtures = fixtures or {}
    defs = {name: [SimpleNamespace(func=f)] for name, f in fixtures.items()}
    return SimpleNamespace(nodeid=nodeid, fixturenames=list(fixtures),
                           _fixtureinfo=SimpleNamespace(name2fixturedefs=defs))


def test_tests_needing_the_materials_go_last_in_a_stable_order():
    @C.needs_default_materials
    def marked(tmp_path_factory):
        pass

    def plain(tmp_path_factory):
        pass

    items = [_item("a::1", {"bundle_dir": marked}), _item("b::1", {"bundle_dir": plain}), _item("c::1"),
             _item(C.NEEDS_DEFAULT_MATERIALS[0]), _item("d::1", {"other": plain, "bundle_copy": marked}),
             _item("e::1")]
    C.pytest_collection_modifyitems(None, None, items)
    assert [i.nodeid for i in items] == ["b::1", "c::1", "e::1", "a::1", C.NEEDS_DEFAULT_MATERIALS[0], "d::1"]


def test_tests_running_the_fit_go_after_the_others_and_before_the_materials():
    """A module that names the fit (its source, tests/conftest.py FIT_KERNELS) waits for the
    kernels' first compile on a cold cache: it goes after the modules that do not."""
    @C.needs_default_materials
    def marked(tmp_path_factory):
        pass

    def at(path, fixtures=None):
        item = _item(f"{path}::t", fixtures)
        item.path = ROOT / path
        return item

    items = [at("tests/fit/test_fit.py"), at("tests/browser/test_viewer.py", {"bundle_dir": marked}),
             at("tests/cloth/test_solver.py"), at("tests/capture/test_blocks.py"), at("tests/test_staging.py")]
    C.pytest_collection_modifyitems(None, None, items)
    assert [i.nodeid.split("::")[0] for i in items] == [
        "tests/cloth/test_solver.py", "tests/test_staging.py", "tests/fit/test_fit.py",
        "tests/capture/test_blocks.py", "tests/browser/test_viewer.py"]
    assert C.FIT_KERNELS.search("from takigi.fit import fit") and C.FIT_KERNELS.search('["takigi", "fit", s]')
    assert not C.FIT_KERNELS.search("from takigi.fitting_room import x; benefit = 1")


def test_the_real_suite_marks_the_default_bundle_fixtures():
    """Collected by pytest: the browser tests on the default bundle and the demo move after
    tests of later files; the fuzz suite's small fixture bundle (also named bundle_dir) does not."""
    files = ["tests/browser/test_viewer.py", "tests/fuzz/test_fuzz_readers.py", "tests/test_demo.py",
             "tests/test_simd.py"]
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", *files],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    ids = [line for line in out.stdout.splitlines() if "::" in line]
    files = [i.split("::")[0] for i in ids]
    viewer = [k for k, f in enumerate(files) if f == "tests/browser/test_viewer.py"]
    others = [k for k, f in enumerate(files) if f in ("tests/fuzz/test_fuzz_readers.py", "tests/test_simd.py")]
    assert viewer and others and max(others) < min(viewer), files
    assert ids[-1] == "tests/test_demo.py::test_demo_builds_and_serves"
    assert ids[viewer[-1] + 1:] == ["tests/test_demo.py::test_demo_builds_and_serves"]     # the demo's other test stays


@pytest.fixture
def status_env(tmp_path, monkeypatch):
    C._materials_ready.clear()
    status, log = tmp_path / "materials.status.json", tmp_path / "materials.log"
    log.write_text("[materials] BTF kinran: ...\nTraceback (most recent call last):\nRuntimeError: the disk broke\n")
    monkeypatch.setenv(C.STATUS_ENV, str(status))
    monkeypatch.setenv(C.LOG_ENV, str(log))
    yield status, log
    C._materials_ready.clear()


def test_a_failed_background_build_fails_the_test_naming_its_log(status_env, monkeypatch):
    status, log = status_env
    status.write_text(json.dumps({"state": "failed", "error": "RuntimeError: the disk broke"}))
    monkeypatch.setenv(C.PID_ENV, "0")
    with pytest.raises(pytest.fail.Exception) as e:
        C.wait_for_background_materials()
    msg = str(e.value)
    assert "RuntimeError: the disk broke" in msg and str(log) in msg and "Traceback" in msg


def test_a_build_that_died_without_a_status_fails_the_test(status_env, monkeypatch):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    monkeypatch.setenv(C.PID_ENV, str(dead.pid))
    with pytest.raises(pytest.fail.Exception, match="ended without writing its status"):
        C.wait_for_background_materials()


def test_the_tests_wait_for_a_running_build_then_go_on(status_env, monkeypatch):
    """A live build process: the wait lasts until its status appears (here: once this test
    lets the stand-in build finish, through a pipe), then the test goes on."""
    status, _ = status_env
    code = ("import sys, json, pathlib; sys.stdin.read(); "
            f"pathlib.Path({str(status)!r}).write_text(json.dumps({{'state': 'ok', 'path': 'p'}}))")
    build = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, text=True)
    monkeypatch.setenv(C.PID_ENV, str(build.pid))
    assert C._alive(build.pid) and not status.exists()
    build.stdin.close()                 # the build finishes: writes its status and exits
    C.wait_for_background_materials()
    build.wait()
    assert C._materials_ready == ["p"]
    status.unlink()
    C.wait_for_background_materials()   # once ready in a process, not read again


def test_without_make_test_nothing_is_waited_for(monkeypatch):
    monkeypatch.delenv(C.STATUS_ENV, raising=False)
    C._materials_ready.clear()
    C.wait_for_background_materials()
    assert C._materials_ready == []


def test_the_background_build_reports_a_failure_in_its_status(tmp_path):
    """scripts/test_materials.py on a cache it cannot write: exit 1, status 'failed' with the error."""
    blocked = tmp_path / "file_not_dir"
    blocked.write_text("x")
    status = tmp_path / "status.json"
    env = {**os.environ, "TAKIGI_CACHE": str(blocked)}
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "test_materials.py"), str(status)],
                         env=env, capture_output=True, text=True)
    assert out.returncode == 1, out.stdout + out.stderr
    doc = json.loads(status.read_text())
    assert doc["state"] == "failed" and "Error" in doc["error"]
    assert "[materials] FAILED" in out.stdout


def test_make_tests_timeline_is_written_and_summarised(tmp_path):
    """Under make test every test appends a timeline line (tests/conftest.py), which
    scripts/test_timeline.py sums by worker and by file."""
    # a plain pytest: not one of this run's xdist workers (whose name would name the file)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_XDIST")}
    env[C.TIMELINE_ENV] = str(tmp_path)
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider",
                          "tests/test_staging.py"], cwd=ROOT, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    rows = (tmp_path / "timeline-main.tsv").read_text().splitlines()
    passed = int(out.stdout.split(" passed")[0].split()[-1])
    assert len(rows) == passed and all(r.split("\t")[4].startswith("tests/test_staging.py::") for r in rows)
    summary = subprocess.run([sys.executable, "scripts/test_timeline.py", str(tmp_path)], cwd=ROOT,
                             capture_output=True, text=True)
    assert summary.returncode == 0, summary.stderr
    assert f"main: {passed} tests" in summary.stdout and "tests/test_staging.py" in summary.stdout


def test_real_time_tests_go_after_the_fit_and_before_the_materials_and_wait_for_the_build(monkeypatch, tmp_path):
    """A `realtime` test (the live-audio clock) runs after the fit's tests and before the
    default-material ones, and under make test waits for the background build (it does not
    fail when the build failed: that is the material tests' to report)."""
    @C.needs_default_materials
    def marked(tmp_path_factory):
        pass

    def at(path, fixtures=None, realtime=False):
        item = _item(f"{path}::t", fixtures)
        item.path = ROOT / path
        item.get_closest_marker = lambda name: object() if realtime and name == "realtime" else None
        return item

    items = [at("tests/browser/test_viewer.py", {"bundle_dir": marked}), at("tests/browser/test_audio_live.py", realtime=True),
             at("tests/fit/test_fit.py"), at("tests/test_staging.py")]
    C.pytest_collection_modifyitems(None, None, items)
    assert [i.nodeid.split("::")[0] for i in items] == [
        "tests/test_staging.py", "tests/fit/test_fit.py", "tests/browser/test_audio_live.py", "tests/browser/test_viewer.py"]
    # collected for real, the module is marked
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m", "realtime",
                          "tests/browser/test_audio_live.py"], cwd=ROOT, capture_output=True, text=True,
                         env={k: v for k, v in os.environ.items() if k != "PYTEST_XDIST_WORKER"})
    assert "test_sound_starts_on_a_click_and_the_picture_follows_it" in out.stdout, out.stdout + out.stderr
    # the wait: until the build's status appears or its process is gone
    status = tmp_path / "status.json"
    monkeypatch.setenv(C.STATUS_ENV, str(status))
    monkeypatch.setenv(C.PID_ENV, str(os.getpid()))                 # alive: the wait goes on until the status
    timer = threading.Timer(1.5, lambda: status.write_text('{"state": "failed", "error": "x"}'))
    timer.start()
    t0 = time.monotonic()
    C.wait_for_background_build()
    assert status.exists() and time.monotonic() - t0 >= 1.0
    timer.join()
