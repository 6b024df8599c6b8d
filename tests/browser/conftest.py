"""Fixtures of the browser tests: the default scene bundle (built once per session) and
helpers to read the frames headless chromium returns."""

from __future__ import annotations

import io
import shutil

import numpy as np
import pytest

from takigi.view import browser
from tests.conftest import default_bundle_of_the_cli, needs_default_materials

# GL warnings (browser.gl_warnings) of every browser job run since the current test's setup
# began: its module/session fixtures' jobs count for the first test that sets them up.
_gl_seen: list[str] = []


def _record_gl_warnings(job: dict, out: dict) -> None:
    _gl_seen.extend(f"{job.get('url', '?')}: {w}" for w in browser.gl_warnings(out))


# once, although test modules import this file a second time as tests.browser.conftest
if not any(getattr(h, "__name__", "") == "_record_gl_warnings" for h in browser.JOB_OBSERVERS):
    browser.JOB_OBSERVERS.append(_record_gl_warnings)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    _gl_seen.clear()


@pytest.fixture(autouse=True)
def no_gl_warnings():
    """Every browser test fails (at teardown) if any page it drove logged a WebGL / GL warning
    or error, e.g. "Feedback loop formed between Framebuffer and active Texture"."""
    yield
    if _gl_seen:
        seen = list(dict.fromkeys(_gl_seen))
        _gl_seen.clear()
        pytest.fail(f"{len(seen)} distinct WebGL/GL console warning(s) from the browser:\n" + "\n".join(seen[:10]),
                    pytrace=False)


@pytest.fixture()
def expect_gl_warnings():
    """For a test that provokes GL warnings on purpose: the list they were recorded in (the
    check above then passes; it is cleared before no_gl_warnings looks)."""
    yield _gl_seen
    _gl_seen.clear()


@pytest.fixture(scope="session")
@needs_default_materials          # tests/conftest.py: its tests run last and wait for make test's build
def bundle_dir(tmp_path_factory):
    """The default scene bundle, as `takigi scene build` writes it (its BTF materials come
    from the shared cache $TAKIGI_CACHE after the first build; a fresh machine fits them).
    Built once per test run: pytest-xdist's workers share it (the first builds it under a
    file lock in the run's common temporary folder, the others wait and read it; the tests
    only read it -- bundle_copy is the copy a test may break): the same build as
    tests/scene/test_bundle.py's (tests/conftest.py, default_bundle_of_the_cli)."""
    return default_bundle_of_the_cli(tmp_path_factory)


@pytest.fixture()
def bundle_copy(bundle_dir, tmp_path):
    """A private copy of the fixture bundle a test may break."""
    dst = tmp_path / "bundle"
    shutil.copytree(bundle_dir, dst)
    return dst


def png_array(data: bytes | str) -> np.ndarray:
    """(H, W, 3) uint8 of PNG bytes, a data URL or a path."""
    import base64
    from pathlib import Path

    from PIL import Image
    if isinstance(data, str) and data.startswith("data:image/png;base64,"):
        data = base64.b64decode(data.split(",", 1)[1])
    elif isinstance(data, (str, Path)):
        data = Path(data).read_bytes()
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def srgb_to_linear(u8: np.ndarray) -> np.ndarray:
    c = u8.astype(np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def luminance(lin: np.ndarray) -> np.ndarray:
    return lin @ np.array([0.2126, 0.7152, 0.0722])


WAIT_READY = "window.takigi.ready"
WAIT_PARITY = ("new Promise((res, rej) => { const f = () => window.takigiParityReady ? res() : "
               "(window.takigiParityError ? rej(new Error(window.takigiParityError)) : setTimeout(f, 50)); f(); })")
