"""Imported by pytest before any test module: takigi first, so that its numba vector-width
setting (takigi.simd, read by numba once at its import) applies to every test process
whichever test module's `import numba` comes first."""

import os

import takigi  # noqa: F401

# Every headless-browser job's timeouts at least 30 min: above the suite's 15-minute budget,
# so a slow render on a loaded machine waits and only a hang fails (issue 22, item 8;
# takigi.view.browser.run_job).
os.environ.setdefault("TAKIGI_BROWSER_TIMEOUT_FLOOR_S", "1800")
