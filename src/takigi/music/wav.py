"""16-bit PCM WAV files with takigi's mark (docs/music.md, "Offline render").

The RIFF layout is the canonical one (Microsoft/IBM, "Multimedia Programming Interface and
Data Specifications 1.0", 1991: RIFF/WAVE, `fmt ` PCM chunk, `data`), with a `LIST`/`INFO`
chunk holding `ISFT` = "takigi render" before the data, so a rerun knows the file is
takigi's own output and may replace it (takigi.atomic.check_output_file)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from takigi.atomic import FileKind, write_bytes_atomic

MARK = b"takigi render"


def _is_ours(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            head = f.read(256)
    except OSError:
        return False
    return head[:4] == b"RIFF" and head[8:12] == b"WAVE" and MARK in head


AUDIO_FILE = FileKind("rendered WAV", _is_ours)


def to_pcm16(samples: np.ndarray) -> np.ndarray:
    """float samples in [-1, 1] (clipped outside) -> int16, round half to even (no dither: deterministic)."""
    return np.round(np.clip(samples, -1.0, 1.0) * 32767.0).astype("<i2")


def wav_bytes(samples: np.ndarray, sample_rate: int) -> bytes:
    """The WAV file of (frames, channels) float samples."""
    samples = np.asarray(samples, dtype=np.float64)
    if samples.ndim == 1:
        samples = samples[:, None]
    ch = samples.shape[1]
    data = to_pcm16(samples).tobytes()
    isft = MARK + b"\0"
    if len(isft) % 2:
        isft += b"\0"
    info = b"INFO" + b"ISFT" + struct.pack("<I", len(isft)) + isft
    fmt = struct.pack("<HHIIHH", 1, ch, sample_rate, sample_rate * ch * 2, ch * 2, 16)
    body = (b"WAVE" + b"fmt " + struct.pack("<I", len(fmt)) + fmt + b"LIST" + struct.pack("<I", len(info)) + info
            + b"data" + struct.pack("<I", len(data)) + data)
    return b"RIFF" + struct.pack("<I", len(body)) + body


def write_wav(path, samples: np.ndarray, sample_rate: int) -> Path:
    """Write the WAV atomically (takigi.atomic)."""
    write_bytes_atomic(path, wav_bytes(samples, sample_rate))
    return Path(path)
