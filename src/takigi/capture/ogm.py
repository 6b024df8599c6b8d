"""Importer for the OGM folder layout (the paper's gonioreflectometer, METHOD.md section 1).

Layout (docs/formats/capture.md, "OGM folder"):

    <folder>/images/t{theta:02d}_p{phi:03d}_x{k}.{png|tif|tiff|jpg|exr|cr2|nef|dng...}
    <folder>/white/t{theta:02d}_p{phi:03d}_x{k}.{ext}        optional, one per direction
    <folder>/dark/x{k}.{ext}                                  optional, one per exposure

theta, phi: the light's angles in whole degrees; k: the index of the exposure in the
protocol's list (default the OGM's 1/4000 ... 1 s). `import_ogm` writes manifest.json.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from takigi.capture.images import EXTENSIONS
from takigi.capture.manifest import write_manifest
from takigi.capture.protocol import OGM_EXPOSURES_S
from takigi.errors import InputError

NAME = re.compile(r"^t(\d+)_p(\d+)_x(\d+)(\.[A-Za-z0-9]+)$")


def import_ogm(folder: str | os.PathLike, exposures_s=OGM_EXPOSURES_S, camera: dict | None = None,
               sample: dict | None = None, white_reference: dict | None = None) -> Path:
    """Scan an OGM-layout folder and write its manifest.json (module docstring)."""
    folder = Path(folder)
    img_dir = folder / "images"
    if not img_dir.is_dir():
        raise InputError("no images/ folder; the OGM layout keeps images in <folder>/images/", path=folder)
    exposures = [float(e) for e in exposures_s]
    found: dict[tuple[int, int], dict[int, str]] = {}
    for f in sorted(img_dir.iterdir()):
        mt = NAME.match(f.name)
        if not mt or mt.group(4).lower() not in EXTENSIONS:
            continue
        t, p, k = int(mt.group(1)), int(mt.group(2)), int(mt.group(3))
        if k >= len(exposures):
            raise InputError(f"exposure index {k} but the protocol has {len(exposures)} exposures "
                             f"({exposures}); pass the right exposure list", path=f)
        if not (0 <= t < 90 and 0 <= p < 360):
            raise InputError(f"light angles theta {t}, phi {p} out of range (theta 0..89, phi 0..359)", path=f)
        found.setdefault((t, p), {})[k] = f"images/{f.name}"
    if not found:
        raise InputError("no images named t{theta}_p{phi}_x{k}.<ext> in images/", path=img_dir)
    whites: dict[tuple[int, int], tuple[str, int]] = {}
    wdir = folder / "white"
    if wdir.is_dir():
        for f in sorted(wdir.iterdir()):
            mt = NAME.match(f.name)
            if mt:
                key = (int(mt.group(1)), int(mt.group(2)))
                if key in whites:
                    raise InputError(f"two white references for theta {key[0]}, phi {key[1]}: "
                                     f"{whites[key][0]} and white/{f.name}; keep one", path=f)
                whites[key] = (f"white/{f.name}", int(mt.group(3)))
    darks = {}
    ddir = folder / "dark"
    if ddir.is_dir():
        for f in sorted(ddir.iterdir()):
            mt = re.match(r"^x(\d+)\.", f.name)
            if mt:
                darks[int(mt.group(1))] = f"dark/{f.name}"
    images = []
    for (t, p), ks in sorted(found.items()):
        for k, name in sorted(ks.items()):
            im = {"file": name, "light": {"theta_deg": t, "phi_deg": p}, "exposure_s": exposures[k]}
            if (t, p) in whites:
                wf, wk = whites[(t, p)]
                if wk >= len(exposures):
                    raise InputError(f"white reference exposure index {wk} is not in the protocol", path=folder / wf)
                im["white"] = {"file": wf, "exposure_s": exposures[wk]}
                if wk in darks:
                    im["white"]["dark"] = darks[wk]
            if k in darks:
                im["dark"] = darks[k]
            images.append(im)
    return write_manifest(folder, images, camera or {}, sample or {}, white_reference=white_reference,
                          extra={"importer": "ogm"})
