"""User-facing errors.

Every error a user can cause by bad input is a TakigiError whose message names the
file / entry / parameter and says what to do (docs/conventions.md, "Errors"). The CLI
prints it as one line and exits with status 2; a traceback means a bug in takigi.
"""

from __future__ import annotations

import os


class TakigiError(Exception):
    """An error the user can fix; the message says how."""


class InputError(TakigiError):
    """Bad input: a file, a manifest entry or a parameter.

    >>> str(InputError("exposure missing; add 'exposure_s' (seconds)", path="m.json", entry="images[3]"))
    "m.json: images[3]: exposure missing; add 'exposure_s' (seconds)"
    """

    def __init__(self, message: str, *, path: str | os.PathLike | None = None, entry: str | None = None):
        self.path = None if path is None else os.fspath(path)
        self.entry = entry
        self.reason = message
        parts = [p for p in (self.path, entry) if p]
        super().__init__(": ".join(parts + [message]))
