"""A takigi mark inside a PNG file: a tEXt chunk (PNG specification, W3C 2003, section
11.3.4: keyword, NUL, Latin-1 text), so that a frame takigi rendered can be told from a
user's PNG of the same name (takigi.atomic.check_output_file, RENDER_FRAME).

`mark_png(path, text)` inserts `Software: <text>` right after IHDR (rewriting the file
atomically); `png_software(path)` reads it back ('' when absent or not a PNG). Only the
chunk headers are walked: no pixel is decoded.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

SIGNATURE = b"\x89PNG\r\n\x1a\n"
KEYWORD = b"Software"


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)


def mark_png(path: str | os.PathLike, text: str) -> None:
    """Insert a tEXt `Software` chunk after IHDR (replacing none: call once per file)."""
    from takigi.atomic import write_bytes_atomic
    data = Path(path).read_bytes()
    if data[:8] != SIGNATURE or data[12:16] != b"IHDR":
        raise ValueError(f"{path}: not a PNG file")
    end = 8 + 12 + int.from_bytes(data[8:12], "big")
    write_bytes_atomic(path, data[:end] + _chunk(b"tEXt", KEYWORD + b"\0" + text.encode("latin-1")) + data[end:])


def png_software(path: str | os.PathLike, max_chunks: int = 64) -> str:
    """The `Software` tEXt of a PNG file, or '' (absent, not a PNG, unreadable)."""
    try:
        with open(path, "rb") as f:
            if f.read(8) != SIGNATURE:
                return ""
            for _ in range(max_chunks):
                head = f.read(8)
                if len(head) < 8:
                    return ""
                n, kind = struct.unpack(">I4s", head)
                if kind in (b"IDAT", b"IEND"):
                    return ""          # text chunks that matter to takigi come before the pixels
                if kind == b"tEXt" and n < 4096:
                    body = f.read(n)
                    key, _, value = body.partition(b"\0")
                    if key == KEYWORD:
                        return value.decode("latin-1")
                    f.seek(4, 1)
                else:
                    f.seek(n + 4, 1)
    except OSError:
        return ""
    return ""
