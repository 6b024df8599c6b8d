"""Render/view options checked against what a bundle has (issue 21 item 8; docs/viewer.md,
"Options that cannot apply").

An option that cannot apply to the bundle is an InputError naming the option and what the
bundle has, raised before the browser starts: `--static panorama` on a bundle with no
panorama light set, `--static sky` / `--sky-time` / `--sky-rate` with no sky series (or with
`--static panorama` chosen), `--camera NAME` not among its presets, `--fire paper_frames`
where the fire light has no panorama frames, `--still` with no performance, `--cloth live` on a
bundle without a live garment (bundle.json `cloth`) or with `--still`. The viewer makes
the same checks on its URL parameters (viewer/src/main.ts, `checkOptions`), so a URL typed by
hand fails the same way.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from takigi.errors import InputError


@dataclass(frozen=True)
class BundleCapabilities:
    """What the options can select in one bundle (from bundle.json and its light files)."""
    panorama: bool            # a takigi.lightset static light (the panorama form)
    sky: bool                 # a takigi.skyseries (lights.static, or lights.sky beside a panorama)
    paper_frames: bool        # lights.fire carries panorama_frames
    cameras: tuple[str, ...]
    performance: bool         # bundle.json names a performer animation
    cloth: bool = False       # bundle.json `cloth`: the live garment (takigi.cloth.bundle_io)

    def statics(self) -> str:
        have = [n for n, ok in (("panorama", self.panorama), ("sky", self.sky)) if ok]
        return " and ".join(have) if have else "no static light"


def _light_format(bundle: Path, entry: dict | None) -> str | None:
    if not isinstance(entry, dict):
        return None
    fmt = entry.get("format")
    if fmt:
        return str(fmt)
    try:
        return str(json.loads((bundle / str(entry.get("path", ""))).read_text()).get("format"))
    except (OSError, ValueError, AttributeError):
        return None


def capabilities(bundle: Path) -> BundleCapabilities:
    """Read bundle.json (and lights.fire's file) of `bundle`; unreadable parts count as absent
    (the viewer's loader reports them with their own message)."""
    from takigi.scene.bundle import read_bundle

    doc = read_bundle(bundle)
    lights = doc.get("lights") if isinstance(doc.get("lights"), dict) else {}
    formats = [_light_format(bundle, lights.get("static")), _light_format(bundle, lights.get("sky"))]
    paper = False
    fire = lights.get("fire")
    if isinstance(fire, dict) and fire.get("path"):
        try:
            fdoc = json.loads((bundle / str(fire["path"])).read_text())
            pf = fdoc.get("panorama_frames")
            paper = isinstance(pf, dict) and bool(pf.get("irradiance"))
        except (OSError, ValueError, AttributeError):
            paper = False
    cams = tuple(str(c.get("name")) for c in doc.get("cameras", []) if isinstance(c, dict))
    perf = doc.get("performance")
    return BundleCapabilities(panorama="takigi.lightset" in formats, sky="takigi.skyseries" in formats,
                              paper_frames=paper, cameras=cams,
                              performance=isinstance(perf, dict) and bool(perf.get("animation")),
                              cloth=isinstance(doc.get("cloth"), dict))


def check_options(bundle, *, camera: str | None = None, fire: str | None = None, static: str | None = None,
                  sky_time: float | None = None, sky_rate: float | None = None, still: bool = False,
                  cloth: str | None = None) -> BundleCapabilities:
    """InputError for the first option that cannot apply to `bundle` (a directory with bundle.json)."""
    bundle = Path(bundle)
    cap = capabilities(bundle)
    if static == "panorama" and not cap.panorama:
        raise InputError(f"the bundle has no panorama light set (it has {cap.statics()}); "
                         "drop --static or use --static sky", path=bundle, entry="--static panorama")
    if static == "sky" and not cap.sky:
        raise InputError(f"the bundle has no sky series (it has {cap.statics()}); drop --static or use "
                         "--static panorama", path=bundle, entry="--static sky")
    for name, val in (("--sky-time", sky_time), ("--sky-rate", sky_rate)):
        if val is None:
            continue
        if not cap.sky:
            raise InputError(f"the bundle has no sky series to set (it has {cap.statics()}); drop {name}",
                             path=bundle, entry=name)
        if static == "panorama" or (static is None and cap.panorama):
            raise InputError("the static light in force is the panorama set, which has no sky time; "
                             f"add --static sky or drop {name}", path=bundle, entry=name)
    if camera is not None and camera not in cap.cameras:
        raise InputError(f"no camera preset {camera!r} in the bundle; presets: {', '.join(cap.cameras) or 'none'}",
                         path=bundle, entry="--camera")
    if fire == "paper_frames" and not cap.paper_frames:
        raise InputError("the bundle's fire light has no panorama frames (lights.fire panorama_frames); "
                         "use --fire near_field or off", path=bundle, entry="--fire paper_frames")
    if still and not cap.performance:
        raise InputError("the bundle has no performance to hold still (bundle.json performance); drop --still",
                         path=bundle, entry="--still")
    if cloth is not None and cloth not in ("live", "off"):
        raise InputError(f"unknown cloth mode {cloth!r}; use live or off", path=bundle, entry="--cloth")
    if cloth == "live" and not cap.cloth:
        raise InputError("the bundle has no live garment (bundle.json cloth); build it with `takigi scene build` "
                         "(the generated performer, with a performance) or drop --cloth", path=bundle, entry="--cloth live")
    if cloth == "live" and still:
        raise InputError("the cloth follows the performance, which --still holds still; drop one of them",
                         path=bundle, entry="--cloth live")
    return cap
