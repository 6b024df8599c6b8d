"""A takigi command killed at a known point: the tests' hook (takigi.cluster.test_hook) holds
a worker there, the test SIGKILLs the command's whole process group (its scheduler and
workers too), and the command is then run again to show that it resumes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def kill_when_held(args: list[str], hooks: Path, log: Path, held) -> None:
    """Run `python -m takigi ARGS` with TAKIGI_TEST_HOOKS=hooks, wait until `held()` is true
    (the hook's hold ends by itself in 300 s), assert the command is still running, then
    kill its process group and release the hold. Its output goes to `log`."""
    with open(log, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "takigi", *args], start_new_session=True,
                                env={**os.environ, "TAKIGI_TEST_HOOKS": str(hooks)}, stdout=err, stderr=err)
    try:
        while not held() and proc.poll() is None:
            time.sleep(0.1)
        assert proc.poll() is None, log.read_text()
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        (hooks / "hold.release").touch()
