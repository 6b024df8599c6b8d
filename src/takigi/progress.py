"""Progress bars for long work (rich), quiet when asked or when not on a terminal."""

from __future__ import annotations

import contextlib
import os
import sys

from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)


def _enabled(quiet: bool) -> bool:
    if quiet or os.environ.get("TAKIGI_QUIET"):
        return False
    return sys.stderr.isatty() or bool(os.environ.get("TAKIGI_PROGRESS"))


@contextlib.contextmanager
def progress(description: str, total: int, quiet: bool = False):
    """Yield an `advance(n=1)` callable that moves a bar with ETA.

    Usage::

        with progress("merging", total=n_lights) as advance:
            for ...: ...; advance()
    """
    if not _enabled(quiet):
        yield lambda n=1: None
        return
    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, transient=False) as bar:
        task = bar.add_task(description, total=total)
        yield lambda n=1: bar.advance(task, n)
