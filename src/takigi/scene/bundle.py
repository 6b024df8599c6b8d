"""The scene bundle: build, validate, read (docs/formats/bundle.md, version 1).

`build_bundle(out, ...)` assembles every part -- the generated (or the user's) stage,
performer and bonfire glTFs, the fabric mask and pattern colour, the BTF material set
(takigi.scene.materials: the project's own pipeline, cached), the static light (a sky
series for Kyoto by default, takigi.lighting.sky; or the user's panorama sampled by
takigi.lighting.sampling) and the bonfires' lights (takigi.lighting.fire) -- into
`out.partial/`, validates it, and renames it to `out` (takigi.atomic).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import os
import shutil
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from takigi import __version__
from takigi.atomic import BUNDLE, check_output, commit_dir, partial_dir, write_text_atomic
from takigi.errors import InputError
from takigi.scene import fabric_mask as fm
from takigi.scene.performer import LAYOUT_M
from takigi.jsonio import read_json_object

FORMAT = "takigi-bundle"
VERSION = 1
INDEX = "bundle.json"
# written first into every `<out>.partial/` a build starts (_start_partial): only a partial
# holding it is deleted by the next build; removed from the finished bundle
PARTIAL_MARKER = ".takigi-partial.json"
PARTIAL_FORMAT = "takigi-bundle-partial"

STAGE_NODES = ["stage", "shirasu", "butai_floor", "butai_base", "pillar_shite", "pillar_metsuke", "pillar_waki",
               "pillar_fue", "beams", "roof", "atoza", "atoza_roof", "kagami_ita", "jiutai_za", "hashigakari",
               "hashigakari_floor", "hashigakari_railing", "hashigakari_roof", "hashigakari_agemaku", "pines",
               "pine_1", "pine_2", "pine_3", "kizahashi"]
PERFORMER_NODES = ["performer", "body", "under_kimono", "garment", "wig", "mask", "Hips", "Head"]
# where the follow camera stands and looks, relative to the performer's feet in the bind pose
FOLLOW_EYE_M = (1.6, 1.55, 3.4)
FOLLOW_TARGET_M = (0.0, 1.15, 0.0)
FABRIC_MESHES = ["garment", "under_kimono"]

# Kyoto, Nishi Honganji (WGS84, approximate to ~100 m) and a default summer dusk
SITE = {"lat_deg": 34.9916, "lon_deg": 135.7515, "elevation_m": 30.0, "utc_offset_h": 9.0}
# A continuous sky: a frame every minute (the viewer interpolates between two), the full model
# every 10 minutes and where the interpolation needs more keys (takigi.lighting.sky_interp), a
# 128 x 64 panorama per frame (the sky is smooth), and the bright stars (docs/lighting.md)
DEFAULT_SKY = {"date": "2026-08-15", "start": "18:40", "until": "19:20", "step_min": 1.0, "n_lights": 20,
               "height": 64, "key_step_min": 10.0, "stars": True}


@dataclass
class BundleOptions:
    """What `takigi scene build` takes; None = the built-in default of each part."""
    stage_width_m: float = 5.91
    stage: str | None = None          # user stage .glb
    performer: str | None = None      # user performer .glb (garment/under_kimono with UVs + tangents, a skin)
    mask: str | None = None           # user colour-coded fabric mask PNG
    pattern: str | None = None        # user pattern-colour PNG (same size as the mask)
    panorama: str | None = None       # user HDR panorama (.hdr/.exr): static light + background
    panorama_exposure: float = 1.0
    panorama_rotate_deg: float = 0.0
    btf: str | None = None            # user material set (materials.json or its folder)
    motion: str | None = None         # user motion (BVH / HTR / .clip.npz) instead of the default kata
    mapping: str | dict | None = None  # with motion: {bundle joint: source joint} or a JSON file of it
    clip: object | None = None        # a ready takigi.motion Clip on the bundle skeleton (library use, tests)
    cloth: bool = True                # the live garment (takigi.cloth.bundle_io) with the generated performer
    cloth_checkpoint_s: float | None = 2.0   # cloth state checkpoints every S s of the performance (0: start only)
    musicians: bool = True            # the hayashi, jiutai and koken as figures (takigi.scene.musicians)
    score: str | None = None          # user score (docs/formats/score.md) instead of the default one
    seed: int = 0
    fire_seed: int = 7
    sky: dict = field(default_factory=lambda: dict(DEFAULT_SKY))
    quiet: bool = True


def _crc(path: Path) -> str:
    c = 0
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            c = zlib.crc32(chunk, c)
    return f"{c & 0xFFFFFFFF:08x}"


def _png(path: Path, img: np.ndarray) -> None:
    from PIL import Image

    from takigi.atomic import atomic_file

    with atomic_file(path) as tmp:
        Image.fromarray(np.ascontiguousarray(img)).save(tmp, format="PNG")


def cameras(stage: dict, performer_pos) -> list[dict]:
    """Camera presets: the Shiro-shoin audience seat south of the stage (assumption: 13 m
    from the stage centre, eye 1.7 m above the gravel = seated on the raised shoin floor),
    an orbit start around the performer, a view along the bridge, and `follow`: eye and
    target given for the bind pose, carried along by the horizontal motion of
    `follow_joint` (docs/formats/bundle.md "cameras")."""
    p = np.asarray(performer_pos, dtype=float)
    fy = stage.get("floor_height_m", 0.9)
    return [
        {"name": "shiro_shoin", "position_m": [0.0, 1.7, 13.0], "target_m": [0.0, fy + 1.6, 0.0], "fov_deg": 42.0,
         "near_m": 0.05, "far_m": 200.0, "kind": "seat"},
        {"name": "orbit", "position_m": [round(float(p[0] + 2.2), 3), round(float(p[1] + 1.6), 3),
                                         round(float(p[2] + 4.0), 3)],
         "target_m": [float(p[0]), round(float(p[1] + 1.1), 3), float(p[2])], "fov_deg": 45.0,
         "near_m": 0.05, "far_m": 200.0, "kind": "orbit"},
        {"name": "hashigakari", "position_m": [-9.0, 2.2, 9.0], "target_m": [-4.5, fy + 1.2, -3.0], "fov_deg": 50.0,
         "near_m": 0.05, "far_m": 200.0, "kind": "seat"},
        {"name": "follow", "position_m": [round(float(p[k] + FOLLOW_EYE_M[k]), 3) for k in range(3)],
         "target_m": [round(float(p[k] + FOLLOW_TARGET_M[k]), 3) for k in range(3)], "fov_deg": 40.0,
         "near_m": 0.05, "far_m": 200.0, "kind": "follow", "follow_joint": "Hips"},
    ]


def performance_clip(opts: BundleOptions, params: StageParams | None = None):
    """The performer's motion: `opts.clip` as given, else takigi.motion.performance of
    `opts.motion` (a BVH / HTR / clip file read, retargeted onto the bundle skeleton and
    placed on the stage `params`) or, with no file, the default kata on that stage. Its
    errors (a bad file, unknown joints) propagate as they are: no silent fallback."""
    if opts.clip is not None:
        return opts.clip
    from takigi.motion.performance import performance

    return performance(opts.motion, mapping=opts.mapping, params=params)


def _log(opts: BundleOptions, msg: str) -> None:
    if not opts.quiet:
        print(f"[scene] {msg}", flush=True)


def build_bundle(out: str | os.PathLike, options: BundleOptions | None = None, force: bool = False) -> Path:
    """Write a complete bundle to `out` (directory). Returns its path. `out` may replace only
    an older bundle (another takigi output with `force`; never a user's folder, never an
    input: takigi.atomic.check_output)."""
    from takigi.scene.bonfire import build_bonfires, fires_for_stage
    from takigi.scene.materials import copy_material_set, default_material_set
    from takigi.scene.performer import build_performer
    from takigi.scene.stage import HINOKI_FLOOR_ANALYTIC, StageParams, build_stage

    opts = options or BundleOptions()
    if opts.performer and (opts.motion or opts.clip is not None):
        raise InputError("a motion drives the generated performer's skeleton; a performer .glb of your own keeps "
                         "its own animation: give --performer or --motion, not both", entry="--motion")
    if opts.mapping is not None and not opts.motion:
        raise InputError("a joint mapping applies to a motion file; give --motion FILE with it", entry="--mapping")
    from takigi.music import score as scorelib
    from takigi.music.default import default_score

    score = scorelib.load(opts.score) if opts.score else default_score()    # a bad score fails before any work
    out = Path(out)
    check_output(out, BUNDLE, inputs=[p for p in (opts.stage, opts.performer, opts.mask, opts.pattern, opts.panorama,
                                                  opts.btf, opts.motion, opts.mapping, opts.score)
                                      if isinstance(p, (str, Path))],
                 force=force)
    part = _start_partial(out)
    for sub in ("geometry", "textures", "materials", "lights", "environment"):
        (part / sub).mkdir(parents=True, exist_ok=True)
    prov: dict = {}
    doc: dict = {"format": FORMAT, "version": VERSION, "takigi_version": __version__,
                 "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
                 "frame": {"up": "+Y", "units": "m", "front": "+Z", "north": "-Z", "east": "+X"}}

    # ---- stage
    params = StageParams(span_m=float(opts.stage_width_m), seed=opts.seed).validate()
    if opts.stage:
        src = Path(opts.stage)
        check_user_gltf(src, role="stage")
        shutil.copy2(src, part / "geometry" / src.name)
        doc["stage"] = {"gltf": f"geometry/{src.name}", "source": "user", "span_m": params.span_m,
                        "floor_height_m": params.floor_height_m, "front_edge_z_m": params.front_edge_z,
                        "parameters": None}
        prov["stage"] = {"user_path": str(src.resolve())}
        analytic = [HINOKI_FLOOR_ANALYTIC] if _has_material(src, "hinoki_floor") else []
    else:
        gb, dims = build_stage(params)
        gb.write(part / "geometry" / "stage.glb")
        doc["stage"] = {"gltf": "geometry/stage.glb", "source": "generated", "span_m": params.span_m,
                        "floor_height_m": params.floor_height_m, "front_edge_z_m": params.front_edge_z,
                        "parameters": dataclasses.asdict(params), "dimensions": dims}
        prov["stage"] = {"generator": "takigi.scene.stage.build_stage"}
        analytic = [HINOKI_FLOOR_ANALYTIC]
    _log(opts, "stage written")

    # ---- fabric mask and pattern colour
    if opts.mask:
        index = fm.load_mask(opts.mask)
        colour = fm.load_pattern(opts.pattern, index.shape) if opts.pattern else fm.pattern_from_index(index)
        mask_source = "user"
        prov["fabric"] = {"mask": str(Path(opts.mask).resolve()),
                          "pattern": str(Path(opts.pattern).resolve()) if opts.pattern else "slot colours"}
    else:
        if opts.pattern:
            raise InputError("a pattern colour image needs its mask: give --mask too (they share one texture space)",
                             entry="--pattern")
        index, colour = fm.default_mask()
        mask_source = "generated"
        prov["fabric"] = {"generator": "takigi.scene.fabric_mask.default_mask", "hex_radius_m": fm.HEX_RADIUS_M}
    _png(part / "textures" / "fabric_mask.png", fm.index_to_colors(index))
    _png(part / "textures" / "fabric_index.png", index)
    _png(part / "textures" / "pattern_color.png", colour)
    H, W = index.shape

    # ---- BTF material set
    if opts.btf:
        from takigi.scene.materials import check_btf_path

        set_path, entries = copy_material_set(check_btf_path(opts.btf), part / "materials")
        prov["btf"] = {"user_path": str(Path(opts.btf).resolve())}
        btf_source = "user"
    else:
        cached = default_material_set(seed=opts.seed, quiet=opts.quiet, log=lambda m: _log(opts, m))
        set_path, entries = copy_material_set(cached, part / "materials")
        prov["btf"] = json.loads((cached.parent / "provenance.json").read_text())
        prov["btf"]["cache"] = str(cached.parent)
        btf_source = "generated"
    by_name = {e.name: e for e in entries}
    slots = []
    for s in fm.SLOTS:
        if s["material"] not in by_name:
            raise InputError(f"the material set has no material {s['material']!r}, which fabric slot {s['name']!r} "
                             f"uses; it has {sorted(by_name)}. Add it (takigi btf material-set --add ...)",
                             path=opts.btf, entry="--btf")
        tile = by_name[s["material"]].tile_size_m
        slots.append({**s, "btf_uv_scale": [round(LAYOUT_M[0] / tile[0], 4), round(LAYOUT_M[1] / tile[1], 4)]})
    _log(opts, "materials ready")

    # ---- performer
    pos = [0.0, params.floor_height_m, 0.0]
    clip = None if opts.performer else performance_clip(opts, params)
    if opts.performer:
        src = Path(opts.performer)
        check_user_gltf(src, role="performer")
        shutil.copy2(src, part / "geometry" / src.name)
        perf_info = {"height_m": None, "joints": _joint_names(src), "root": None}
        perf_path, perf_source = f"geometry/{src.name}", "user"
        prov["performer"] = {"user_path": str(src.resolve())}
    else:
        gb, perf_info = build_performer(colour, position=pos, clip=clip)
        gb.write(part / "geometry" / "performer.glb")
        perf_path, perf_source = "geometry/performer.glb", "generated"
        prov["performer"] = {"generator": "takigi.scene.performer.build_performer",
                             "vertices": perf_info["vertices"]}
    doc["performer"] = {"gltf": perf_path, "source": perf_source, "position_m": pos, "facing": "+Z",
                        "height_m": perf_info["height_m"],
                        "skeleton": {"root": perf_info.get("root") or "Hips", "joints": perf_info["joints"],
                                     "bind_pose": "kamae"},
                        "fabric_meshes": FABRIC_MESHES}
    if clip is not None:
        from takigi.scene.animation import performance_entry

        source = "user" if (opts.motion or opts.clip is not None) else "generated"
        doc["performance"] = performance_entry(clip, perf_path, source,
                                               str(Path(opts.motion).name) if opts.motion else None)
        prov["performance"] = {"motion": str(Path(opts.motion).resolve()) if opts.motion else None,
                               "clip_source": clip.meta.get("source"), "sources": clip.meta.get("sources")}
        if opts.cloth:   # the maiginu as live cloth (docs/formats/cloth.md "Live cloth in the bundle")
            from takigi.cloth.bundle_io import write_cloth

            doc["cloth"] = write_cloth(part, clip, opts.cloth_checkpoint_s, log=lambda m: _log(opts, m))
    _log(opts, "performer written")

    # ---- bonfires: geometry and their light (one source of truth: takigi.lighting.fire)
    from takigi.lighting.fire import build_fire
    from takigi.lighting.lightset import write_json

    fires = fires_for_stage(params.span_m, params)
    gb, fire_entries = build_bonfires(fires)
    gb.write(part / "geometry" / "bonfires.glb")
    fire_doc = build_fire(seed=opts.fire_seed, fires=fires, stage_width=params.span_m)
    for k in [k for k in fire_doc["panorama_frames"] if k.startswith("_")]:
        del fire_doc["panorama_frames"][k]
    write_json(part / "lights" / "fire.json", fire_doc)
    doc["bonfires"] = {"gltf": "geometry/bonfires.glb", "source": "generated", "fires": fire_entries}
    _log(opts, "bonfires written")

    # ---- static light and background
    if opts.panorama:
        from takigi.lighting.panorama import read_panorama
        from takigi.lighting.sampling import sample_panorama

        pano = read_panorama(opts.panorama, rotate_deg=opts.panorama_rotate_deg, exposure=opts.panorama_exposure)
        ls = sample_panorama(pano, 20)
        write_json(part / "lights" / "static.json", ls)
        src = Path(opts.panorama)
        shutil.copy2(src, part / "environment" / ("background" + src.suffix.lower()))
        static = {"path": "lights/static.json", "format": "takigi.lightset", "source": "user"}
        background = {"path": "environment/background" + src.suffix.lower(),
                      "format": "exr" if src.suffix.lower() == ".exr" else "rgbe", "projection": "equirectangular",
                      "exposure": opts.panorama_exposure, "rotate_deg": opts.panorama_rotate_deg,
                      "units": "relative", "source": "user"}
        prov["lights"] = {"panorama": str(src.resolve()), "method": "lloyd_sh", "n": 20}
    else:
        from takigi.lighting import astro
        from takigi.lighting.panorama import write_exr
        from takigi.lighting.sky import AtmosphereParams, sky_series

        sky = opts.sky
        start = astro.parse_local_time(sky["date"], sky["start"], SITE["utc_offset_h"])
        until = astro.parse_local_time(sky["date"], sky["until"], SITE["utc_offset_h"])
        frames, sky_doc = sky_series(start, until, sky["step_min"], SITE["lat_deg"], SITE["lon_deg"],
                                     AtmosphereParams(site_elevation_m=SITE["elevation_m"]), sky["n_lights"],
                                     sky["height"], key_step_min=sky.get("key_step_min"),
                                     stars=bool(sky.get("stars", False)))
        write_json(part / "lights" / "static.json", sky_doc)
        write_exr(part / "environment" / "background.exr", frames[0].panorama.rgb)
        from takigi.lighting.sky_frames import write_sky_frames

        sky_frames = write_sky_frames(part, frames)
        static = {"path": "lights/static.json", "format": "takigi.skyseries", "source": "generated"}
        background = {"path": "environment/background.exr", "format": "exr", "projection": "equirectangular",
                      "exposure": 1.0, "rotate_deg": 0.0, "units": "W m^-2 sr^-1", "source": "generated",
                      "time_local": sky_doc["frames"][0]["time_local"]}
        prov["lights"] = {"sky": {**sky, "site": SITE, "model": sky_doc["model"]["name"]}}
    doc["lights"] = {"static": static, "fire": {"path": "lights/fire.json", "format": "takigi.fire",
                                                "source": "generated"}}
    doc["environment"] = {"background": background}
    if not opts.panorama:
        doc["environment"]["sky_frames"] = sky_frames
    _log(opts, "lights written")

    # the score the music and the musicians follow (docs/formats/score.md): the viewer, `takigi
    # render --audio/--video` and the musicians' clip all read this file
    write_text_atomic(part / "score.json", json.dumps(score, indent=1) + "\n")
    doc["score"] = {"path": "score.json", "source": "user" if opts.score else "default"}
    if opts.musicians:   # the hayashi, chorus and koken, moving to the bundle's score (docs/music.md)
        from takigi.scene.musicians import bundle_musicians

        doc["musicians"] = bundle_musicians(part, params, seed=opts.seed)
        _log(opts, "musicians written")

    doc["fabric"] = {"uv_set": 0, "layout_size_m": list(LAYOUT_M),
                     "mask": {"colors": "textures/fabric_mask.png", "index": "textures/fabric_index.png",
                              "width": W, "height": H, "source": mask_source},
                     "pattern_color": {"path": "textures/pattern_color.png", "color_space": "srgb",
                                       "width": W, "height": H, "source": mask_source},
                     "material_set": "materials/materials.json", "material_set_source": btf_source,
                     "slots": slots}
    doc["materials"] = {"analytic": analytic}
    doc["cameras"] = cameras(doc["stage"], pos)
    doc["default_camera"] = "shiro_shoin"
    doc["seeds"] = {"stage": opts.seed, "pattern": opts.seed, "btf": opts.seed, "fire": opts.fire_seed}
    doc["provenance"] = prov
    doc["files"] = {str(p.relative_to(part)): {"bytes": p.stat().st_size, "crc32": _crc(p)}
                    for p in sorted(part.rglob("*")) if p.is_file() and p.name != PARTIAL_MARKER}
    write_text_atomic(part / INDEX, json.dumps(doc, indent=1) + "\n")
    for p in part.rglob("*"):
        if p.is_file():
            os.chmod(p, 0o644)
    validate_bundle(part)
    commit_dir(out, BUNDLE, force=force)
    (out / PARTIAL_MARKER).unlink(missing_ok=True)     # the finished bundle needs no mark of being unfinished
    return out


def _start_partial(out: Path) -> Path:
    """A fresh, empty `out.partial/` holding PARTIAL_MARKER (issue 22: never lose a user's
    data). An older `out.partial` is deleted only where takigi wrote it -- it holds the marker
    (every bundle build writes it first) or is empty; a folder of the user's by that name, a
    file or a symlink is refused before anything is written, naming it."""
    part = partial_dir(out)
    if part.is_symlink() or (part.exists() and not part.is_dir()):
        raise InputError("exists and is not an unfinished bundle takigi wrote (a file or a link); takigi does not "
                         "delete what it did not write: move it away or choose another output path", path=part)
    if part.is_dir():
        try:
            empty = next(part.iterdir(), None) is None
        except OSError as exc:
            raise InputError(f"cannot list the unfinished bundle ({exc.strerror})", path=part) from None
        if not empty and not _is_our_partial(part):
            raise InputError(f"is not an unfinished bundle takigi wrote (no {PARTIAL_MARKER} marker) and takigi "
                             "does not delete folders it did not write: move it away (or, if it is an interrupted "
                             "build of an older takigi, delete it), or choose another output path", path=part)
        shutil.rmtree(part)
    part.mkdir(parents=True)
    write_text_atomic(part / PARTIAL_MARKER, json.dumps({"format": PARTIAL_FORMAT, "output": out.name}) + "\n")
    return part


def _is_our_partial(part: Path) -> bool:
    """`part` holds the marker of an unfinished bundle build (its JSON format tag)."""
    f = part / PARTIAL_MARKER
    try:
        return f.is_file() and f.stat().st_size < 4096 and json.loads(f.read_text()).get("format") == PARTIAL_FORMAT
    except (OSError, ValueError, AttributeError):     # unreadable, not JSON, not an object: not takigi's mark
        return False


# ---------------------------------------------------------------------- reading, validation

def read_bundle(path: str | os.PathLike) -> dict:
    """bundle.json of a bundle directory, format and version checked."""
    path = Path(path)
    idx = path / INDEX if path.is_dir() else path
    doc = read_json_object(idx, "not a complete scene bundle; build one with `takigi scene build -o DIR`")
    if doc.get("format") != FORMAT:
        raise InputError(f"'format' must be {FORMAT!r}", path=idx, entry="format")
    if not isinstance(doc.get("version"), int) or doc["version"] > VERSION:
        raise InputError(f"bundle version {doc.get('version')!r} is newer than this takigi reads ({VERSION}); "
                         "update takigi", path=idx, entry="version")
    return doc


def _load_gltf(path: Path):
    import pygltflib

    if not path.exists():
        raise InputError("no such file; give the path of a glTF 2.0 binary (.glb)", path=path)
    try:
        g = pygltflib.GLTF2().load(str(path))
    except Exception as exc:  # pygltflib raises assorted errors on bad files
        raise InputError(f"cannot be read as glTF 2.0 ({type(exc).__name__}: {exc}); export it as .glb",
                         path=path) from None
    if g is None:
        raise InputError("cannot be read as glTF 2.0; export it as .glb", path=path)
    return g


def _has_material(path: Path, name: str) -> bool:
    g = _load_gltf(path)
    return any(m.name == name for m in g.materials)


def _joint_names(path: Path) -> list[str]:
    g = _load_gltf(path)
    if not g.skins:
        return []
    return [g.nodes[j].name for j in g.skins[0].joints]


def _mesh_needs(g, path: Path, mesh_names: list[str], why: str) -> None:
    """Every primitive of the nodes' meshes named `mesh_names` has TEXCOORD_0 and TANGENT."""
    for node in g.nodes:
        if node.name not in mesh_names or node.mesh is None:
            continue
        mesh = g.meshes[node.mesh]
        for i, prim in enumerate(mesh.primitives):
            a = prim.attributes
            if a.TEXCOORD_0 is None:
                raise InputError(f"no TEXCOORD_0 (UVs); {why} needs UVs with u = weft, v = warp: unwrap the "
                                 "mesh and export with UVs", path=path, entry=f"mesh {node.name!r} primitive {i}")
            if a.TANGENT is None:
                raise InputError(f"no TANGENT attribute; {why} needs tangents along u (the weft): export with "
                                 "tangents (Blender: glTF exporter > Data > Mesh > Tangents)", path=path,
                                 entry=f"mesh {node.name!r} primitive {i}")


def check_user_gltf(path: Path, role: str) -> None:
    """Validate a user's stage or performer glTF before it goes into the bundle."""
    g = _load_gltf(Path(path))
    names = {n.name for n in g.nodes}
    if role == "performer":
        missing = [n for n in FABRIC_MESHES if n not in names]
        if missing:
            raise InputError(f"no node named {missing[0]!r}; the viewer draws the fabric meshes "
                             f"{FABRIC_MESHES} with the BTF: name the outer robe 'garment' and the under-kimono "
                             "'under_kimono'", path=path)
        _mesh_needs(g, Path(path), FABRIC_MESHES, "the BTF fabric")
        if not g.skins:
            raise InputError("no skin; the performer needs a skeleton (glTF skin) so motion can drive it",
                             path=path)
    else:
        if not g.meshes:
            raise InputError("has no meshes", path=path)
        floor_nodes = []
        for node in g.nodes:
            if node.mesh is not None and any(p.material is not None and g.materials[p.material].name == "hinoki_floor"
                                             for p in g.meshes[node.mesh].primitives):
                floor_nodes.append(node.name)
        _mesh_needs(g, Path(path), floor_nodes, "the anisotropic 'hinoki_floor' material")


def _gltf_node_check(path: Path, required: list[str]) -> None:
    g = _load_gltf(path)
    names = {n.name for n in g.nodes}
    missing = [n for n in required if n not in names]
    if missing:
        raise InputError(f"node(s) {missing} missing; docs/formats/bundle.md lists the named parts", path=path)


def validate_bundle(path: str | os.PathLike) -> dict:
    """Check a bundle (docs/formats/bundle.md "Validation"); returns bundle.json. Raises
    InputError naming the file and entry at the first problem."""
    root = Path(path)
    doc = read_bundle(root)
    idx = root / INDEX
    files = doc.get("files")
    if not isinstance(files, dict) or not files or not all(isinstance(m, dict) for m in files.values()):
        raise InputError("'files' must list every file of the bundle with its 'bytes' and 'crc32' (the check of "
                         "a truncated or changed file); bundle.json is damaged: rebuild the bundle", path=idx,
                         entry="files")
    try:
        return _validate(root, doc, idx, files)
    except (KeyError, TypeError, AttributeError, IndexError, ValueError, IsADirectoryError) as exc:
        # bundle.json holds an entry of the wrong shape (the checks below read it as documented)
        raise InputError(f"an entry is missing or of the wrong type ({type(exc).__name__}: {exc}); bundle.json "
                         "is damaged or not takigi's (docs/formats/bundle.md): rebuild the bundle",
                         path=idx) from None


def _validate(root: Path, doc: dict, idx: Path, files: dict) -> dict:
    for rel, meta in files.items():
        p = root / rel
        if not p.exists():
            raise InputError("missing referenced file; rebuild the bundle or restore the file", path=p,
                             entry=f"files[{rel!r}]")
        if p.stat().st_size != meta.get("bytes") or _crc(p) != meta.get("crc32"):
            raise InputError(f"size or CRC-32 differs from bundle.json (expected {meta.get('bytes')} bytes, "
                             f"crc {meta.get('crc32')}); the file is truncated or changed: rebuild the bundle",
                             path=p, entry=f"files[{rel!r}]")

    def ref(entry: str, rel) -> Path:
        if not isinstance(rel, str):
            raise InputError("path missing", path=idx, entry=entry)
        p = root / rel
        if not p.exists():
            raise InputError(f"missing referenced file {rel!r}; rebuild the bundle or restore the file",
                             path=idx, entry=entry)
        return p

    for key in ("stage", "performer", "bonfires", "fabric", "lights", "environment", "cameras", "materials"):
        if key not in doc:
            raise InputError(f"section {key!r} missing", path=idx, entry=key)

    stage = ref("stage.gltf", doc["stage"].get("gltf"))
    if doc["stage"].get("source") == "generated":
        _gltf_node_check(stage, STAGE_NODES)
    check_user_gltf(stage, role="stage")
    perf = ref("performer.gltf", doc["performer"].get("gltf"))
    check_user_gltf(perf, role="performer")
    if doc["performer"].get("source") == "generated":
        _gltf_node_check(perf, PERFORMER_NODES)
    if doc.get("performance") is not None:
        from takigi.scene.animation import check_animation

        pe = doc["performance"]
        anim_path = ref("performance.gltf", pe.get("gltf"))
        if anim_path != perf:
            raise InputError("performance.gltf must be the performer's glTF (the animation drives its skin)",
                             path=idx, entry="performance.gltf")
        check_animation(_load_gltf(anim_path), anim_path, pe)
    if doc.get("musicians") is not None:
        from takigi.scene.musicians import check_entry

        check_entry(root, doc["musicians"], idx)
    fires = ref("bonfires.gltf", doc["bonfires"].get("gltf"))
    _gltf_node_check(fires, ["bonfires"] + [f["node"] for f in doc["bonfires"].get("fires", [])])

    # fabric
    fab = doc["fabric"]
    from PIL import Image

    mask_p = ref("fabric.mask.colors", fab["mask"].get("colors"))
    index_p = ref("fabric.mask.index", fab["mask"].get("index"))
    pat_p = ref("fabric.pattern_color.path", fab["pattern_color"].get("path"))
    rgb = np.asarray(Image.open(mask_p).convert("RGB"))
    if rgb.shape[:2] != (fab["mask"]["height"], fab["mask"]["width"]):
        raise InputError(f"is {rgb.shape[1]} x {rgb.shape[0]}, bundle.json says {fab['mask']['width']} x "
                         f"{fab['mask']['height']}", path=mask_p, entry="fabric.mask")
    fm.check_size(rgb.shape, mask_p, "the fabric mask")
    slot_rgb = {tuple(s["mask_color"]): s["index"] for s in fab["slots"]}
    known = fm.mask_index_from_colors(rgb, mask_p) if [tuple(c["mask_color"]) for c in fab["slots"]] == \
        [tuple(c["mask_color"]) for c in fm.SLOTS] else None
    idx_img = np.asarray(Image.open(index_p))
    if idx_img.shape != rgb.shape[:2]:
        raise InputError("the index mask and the colour mask differ in size; rebuild the bundle", path=index_p)
    if known is not None and not np.array_equal(known, idx_img):
        raise InputError("the index mask does not match the colour mask; rebuild the bundle", path=index_p)
    if int(idx_img.max()) >= len(fab["slots"]):
        raise InputError(f"index {int(idx_img.max())} names no slot (there are {len(fab['slots'])})", path=index_p)
    if len(slot_rgb) != len(fab["slots"]):
        raise InputError("two slots share a mask colour", path=idx, entry="fabric.slots")
    pat = Image.open(pat_p)
    if (pat.height, pat.width) != rgb.shape[:2]:
        raise InputError("the pattern colour has a different size from the mask; they share one texture space",
                         path=pat_p, entry="fabric.pattern_color")
    from takigi.btf.materialset import read_material_set

    set_path = ref("fabric.material_set", fab.get("material_set"))
    names = {e.name for e in read_material_set(set_path, check_files=True)}
    for s in fab["slots"]:
        if s.get("material") not in names:
            raise InputError(f"slot {s.get('name')!r} uses material {s.get('material')!r}, which the material set "
                             f"does not have ({sorted(names)})", path=idx, entry=f"fabric.slots[{s.get('index')}]")

    # lights
    for key, fmt in (("static", None), ("fire", "takigi.fire")):
        entry = doc["lights"].get(key, {})
        p = ref(f"lights.{key}.path", entry.get("path"))
        ld = read_json_object(p, "build the bundle again")
        want = fmt or entry.get("format")
        if ld.get("format") != want or want not in ("takigi.lightset", "takigi.skyseries", "takigi.fire"):
            raise InputError(f"format is {ld.get('format')!r}, bundle.json says {want!r} (docs/formats/lights.md)",
                             path=p, entry=f"lights.{key}")
        if want == "takigi.lightset":
            from takigi.lighting.lightset import read_json

            read_json(p)
    ref("environment.background.path", doc["environment"]["background"].get("path"))
    if doc.get("cloth") is not None:      # the live garment: header, arrays and state sizes (docs/formats/cloth.md)
        from takigi.cloth.bundle_io import read_cloth

        ref("cloth.path", doc["cloth"].get("path"))
        read_cloth(root)
    cams = {c.get("name") for c in doc["cameras"]}
    if doc.get("default_camera") not in cams:
        raise InputError(f"default_camera {doc.get('default_camera')!r} is not one of the cameras {sorted(cams)}",
                         path=idx, entry="default_camera")
    return doc
