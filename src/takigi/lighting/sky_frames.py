"""Every frame's sky panorama in one image: the background of a continuous sky.

The scene bundle's `environment.sky_frames` (docs/formats/bundle.md, docs/formats/lights.md
section 2): the frames of the sky series stacked top to bottom in one equirectangular OpenEXR
(float32: the night sky, ~2.5e-7 W m^-2 sr^-1, is below float16's normal range), frame k in
rows k h .. (k + 1) h - 1, each in the panorama convention of lights.md. The viewer shows the
two frames around the sky time mixed with the light sets' weights, so the background and the
light come from the same sky state.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

REL_PATH = "environment/sky_frames.exr"


def stack_frames(frames) -> np.ndarray:
    """(n h, w, 3) float32: the frames' panoramas one below the other."""
    return np.concatenate([np.asarray(f.panorama.rgb, dtype=np.float32) for f in frames], axis=0)


def write_sky_frames(bundle_dir: str | Path, frames, rel: str = REL_PATH) -> dict:
    """Write the stacked panoramas under `bundle_dir`; return the bundle.json entry."""
    from takigi.lighting.panorama import write_exr

    img = stack_frames(frames)
    h, w = frames[0].panorama.rgb.shape[:2]
    write_exr(Path(bundle_dir) / rel, img)
    return {"path": rel, "format": "exr", "projection": "equirectangular", "frames": len(frames),
            "frame_width": int(w), "frame_height": int(h), "layout": "frames stacked top to bottom",
            "units": "W m^-2 sr^-1", "series": "lights/static.json"}


def read_frame(path: str | Path, k: int, frame_height: int) -> np.ndarray:
    """Frame k of a stacked file, (h, w, 3) float32 (for tests and tools)."""
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        rgb = ch["RGB"].pixels if "RGB" in ch else np.stack([ch[c].pixels for c in "RGB"], axis=-1)
    return np.asarray(rgb[k * frame_height:(k + 1) * frame_height], dtype=np.float32)
