"""Imported by pytest before any test module: the fit's numba vector-width setting
(takigi.simd, which numba reads when it creates its CPU target) first, so that it applies
to every test process whichever test module compiles a numba kernel first.

Also the suite's order (docs/testing.md): the tests that need the default bundle's BTF
materials (takigi.scene.materials.default_material_set, ~500 s of one core when the cache is
cold) run last, so that under `make test` -- which builds those materials in a background
process from its first second (scripts/test-run.sh, scripts/test_materials.py) -- both
workers run everything else meanwhile and no core waits on the build's lock. Those tests
then wait for the background build's status file and fail, naming its log, if it failed:
never a silent second build."""

import json
import os
import re
import time
from pathlib import Path

import pytest

from takigi import simd

simd.configure()

# one compile per numba kernel across the run's processes (tests/compile_lock.py; found
# beside this file also when a bench imports it as tests.conftest)
try:
    import compile_lock  # noqa: E402
except ImportError:
    from tests import compile_lock  # noqa: E402

compile_lock.install()

# Every headless-browser job's timeouts at least 30 min: above the suite's 15-minute budget,
# so a slow render on a loaded machine waits and only a hang fails (issue 22, item 8;
# takigi.view.browser.run_job).
os.environ.setdefault("TAKIGI_BROWSER_TIMEOUT_FLOOR_S", "1800")

# Tests that need the default material set without a fixture marked below (a subprocess
# builds the default bundle): node ids.
NEEDS_DEFAULT_MATERIALS = ("tests/test_demo.py::test_demo_builds_and_serves",)
STATUS_ENV, LOG_ENV, PID_ENV = "TAKIGI_TEST_MATERIALS_STATUS", "TAKIGI_TEST_MATERIALS_LOG", "TAKIGI_TEST_MATERIALS_PID"


def needs_default_materials(fixture_function):
    """Mark a fixture function (under @pytest.fixture) as building the default bundle's
    materials: every test using it, directly or through another fixture, runs last and,
    under `make test`, waits for the background build."""
    fixture_function.needs_default_materials = True
    return fixture_function


def built_once_per_run(tmp_path_factory, name: str, is_built, build) -> Path:
    """The folder `name` in the test run's common temporary folder, built by `build(folder)`
    unless `is_built(folder)`: pytest-xdist's workers share it (the first builds it under a
    file lock, the others wait and read it)."""
    import fcntl

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent                  # the run's folder, above each worker's own
    target = root / name
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not is_built(target):
            build(target)
    return target


def default_bundle_of_the_cli(tmp_path_factory) -> Path:
    """`takigi scene build` with no arguments (its out/bundle), run once per test run and
    shared by the xdist workers (built_once_per_run): the browser tests' default bundle and
    tests/scene/test_bundle.py's read the same one (one build of ~20-45 s instead of two)."""
    from takigi.cli import main

    def build(d):
        d.mkdir(exist_ok=True)
        cwd = os.getcwd()
        os.chdir(d)
        try:
            rc = main(["scene", "build"])          # no arguments: out/bundle
        finally:
            os.chdir(cwd)
        assert rc == 0

    d = built_once_per_run(tmp_path_factory, "scene_build", lambda d: (d / "out" / "bundle" / "bundle.json").is_file(),
                           build)
    return d / "out" / "bundle"


def uses_default_materials(item) -> bool:
    """Whether the test `item` needs the default material set (a marked fixture in its
    closure, the fixture actually used for each name, or a node id listed above)."""
    if item.nodeid in NEEDS_DEFAULT_MATERIALS:
        return True
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    for name in item.fixturenames:
        defs = info.name2fixturedefs.get(name)
        if defs and getattr(defs[-1].func, "needs_default_materials", False):
            return True
    return False


# A test module that runs the fit's numba kernels (takigi.fit, directly, through the cluster
# drivers or through `takigi fit`): read from its source. On a cold cache the kernels'
# first compile (~170-230 s of one core) is done by the background material build, whose
# first weave fits within its first minute or two; a worker reaching such a test meanwhile
# waits on the compile's lock (tests/compile_lock.py) with its core idle.
FIT_KERNELS = re.compile(r"takigi\.fit\b|takigi\.cluster\b|from takigi import [^\n]*\bfit\b|[\"']fit[\"']")
_fit_modules: dict[str, bool] = {}


def uses_fit_kernels(item) -> bool:
    """Whether the test `item`'s module mentions the fit (FIT_KERNELS); a guess that only
    orders the suite, so a wrong one costs time, never a result."""
    path = str(getattr(item, "path", "") or item.nodeid.split("::")[0])
    if path not in _fit_modules:
        try:
            _fit_modules[path] = bool(FIT_KERNELS.search(Path(path).read_text(errors="replace")))
        except OSError:
            _fit_modules[path] = False
    return _fit_modules[path]


def runs_in_real_time(item) -> bool:
    """Whether the test measures against real time (marked `realtime`: a sound device's
    clock against the page's). Under `make test` it waits for the background build, which
    in a cold run's first minutes holds both cores at a higher priority than the tests (its
    captures, and the chain's compile beside them: docs/scene.md), and starves the device."""
    marker = getattr(item, "get_closest_marker", None)
    return bool(marker and marker("realtime"))


def suite_order(item) -> int:
    """Sort key of the suite: tests that use neither the fit kernels nor the default
    materials first (0), then those that run the fit (1), then the real-time ones (2), then
    those that need the materials (3; the build's status; they also load the compiled
    kernels' cache by then)."""
    if uses_default_materials(item):
        return 3
    if runs_in_real_time(item):
        return 2
    return 1 if uses_fit_kernels(item) else 0


def pytest_collection_modifyitems(session, config, items):
    # stable: the collection order otherwise (identical in every xdist worker, as xdist requires)
    items.sort(key=suite_order)


_materials_ready: list[str] = []


def wait_for_background_build() -> None:
    """Under `make test` (STATUS_ENV set by scripts/test-run.sh): wait until the background
    build of the default materials has written its status or its process is gone, with no
    deadline. Without STATUS_ENV: nothing."""
    status = os.environ.get(STATUS_ENV)
    if not status:
        return
    pid = int(os.environ.get(PID_ENV) or 0)
    while not Path(status).exists() and _alive(pid):
        time.sleep(1.0)


def wait_for_background_materials() -> None:
    """Under `make test` (STATUS_ENV set by scripts/test-run.sh): wait until the background
    build of the default materials has written its status, then go on if it succeeded, or
    fail the test naming the build's log. The wait has no deadline: it ends when the build
    reports or its process is gone (killed: failed too). Without STATUS_ENV: nothing (a
    plain pytest run builds the set in the fixture, behind the set's own file lock)."""
    status = os.environ.get(STATUS_ENV)
    if not status or _materials_ready:
        return
    status, log = Path(status), os.environ.get(LOG_ENV, "(no log named)")
    wait_for_background_build()
    try:
        doc = json.loads(status.read_text())
    except (OSError, ValueError):
        doc = {"state": "died", "error": "the build's process ended without writing its status (killed?)"}
    if doc.get("state") != "ok":
        tail = ""
        try:
            tail = "\n".join(Path(log).read_text(errors="replace").splitlines()[-25:])
        except OSError:
            pass
        pytest.fail(f"the background build of the default materials failed ({doc.get('error')}); its output: "
                    f"{log}\n{tail}", pytrace=False)
    _materials_ready.append(doc.get("path", ""))


def _alive(pid: int) -> bool:
    """Whether process `pid` runs (a zombie, exited but not yet reaped, does not)."""
    if pid <= 0:
        return False
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        pass
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    if uses_default_materials(item):
        wait_for_background_materials()
    elif runs_in_real_time(item):
        wait_for_background_build()


# Under `make test` (scripts/test-run.sh sets it to out/test-logs): each test process appends
# one line per test to timeline-<worker>.tsv -- start (epoch s), wall s, this process's CPU s,
# its waited-for children's CPU s (browsers, CLI subprocesses), node id; summarised by
# scripts/test_timeline.py (docs/testing.md).
TIMELINE_ENV = "TAKIGI_TEST_TIMELINE"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    folder = os.environ.get(TIMELINE_ENV)
    if not folder:
        yield
        return
    t0, c0 = time.time(), os.times()
    yield
    c1 = os.times()
    own = (c1.user - c0.user) + (c1.system - c0.system)
    children = (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    line = f"{t0:.3f}\t{time.time() - t0:.3f}\t{own:.3f}\t{children:.3f}\t{item.nodeid}\n"
    with open(Path(folder) / f"timeline-{worker}.tsv", "a") as f:
        f.write(line)
