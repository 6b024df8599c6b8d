"""Atomic outputs: nothing half-written is ever left looking complete.

Files are written to a temporary sibling and moved into place with os.replace (atomic on
POSIX within one filesystem). Directory outputs (zarr stores, bundles) are built in
`<name>.partial/` and renamed when complete; a job that resumes finds the `.partial`
directory and continues from what it holds (each stage documents how).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, suffix: str | None = None):
    """Yield a temporary path beside `path`; on success move it onto `path`.

    The temporary keeps `path`'s extension (or `suffix`) so format-sniffing writers work.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or "".join(path.suffixes) or ".tmp",
                               dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    with atomic_file(path) as tmp:
        Path(tmp).write_bytes(data)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def partial_dir(path: str | os.PathLike) -> Path:
    """The in-progress directory for a directory output `path`."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


def commit_dir(path: str | os.PathLike) -> Path:
    """Move `<path>.partial` onto `path` (replacing an older complete `path`)."""
    path = Path(path)
    part = partial_dir(path)
    if path.exists():
        old = path.with_name(path.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(path, old)
        os.replace(part, path)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(part, path)
    return path
