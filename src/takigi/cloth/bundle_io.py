"""The live garment in a scene bundle: the cloth model the viewer steps, and checkpoints
of its state (docs/formats/cloth.md, "Live cloth in the bundle"; docs/cloth.md, "Where it
runs").

`write_cloth(part, clip)` writes into a bundle being built:

- `cloth/garment.json`: the header: the solver's settings, the bones the pins and capsule
  ends ride on, the fixed-step clock (t_start, dt), the checkpoints' steps and times, and
  where each array lies in the binary files;
- `cloth/garment.bin`: every array of the solver's model (`ClothModel` of
  viewer/src/cloth/solver.ts, taken by name from takigi.cloth.session.export_case, so a
  field added there travels without a change here), the pins' and capsules' bone bindings
  (bone index and offset x - B_j from the bone's bind-pose position, so a target is
  R_j (x - B_j) + p_j), and what is drawn: the simulation mesh's triangles and TEXCOORD_0;
- `cloth/checkpoints.bin`: the state (positions, velocities, float64) after steps k_0,
  k_1, ..., from Python's reference run (takigi.cloth.session.Run) of the bundle's clip.

The state at time T is defined as: the last checkpoint at or before T, stepped at the
fixed dt to the step at T. The viewer and Python step the same way (solver.ts is the
Python kernel's operations in the same order), so a time is one state whoever computes
it. Checkpoints cost a Python simulation of the whole performance at build time; it is
cached (like the BTF materials) under $TAKIGI_CACHE/cloth-checkpoints/<key>, keyed by the
source of the modules that build and step the garment, the settings, the clip and the
schedule (a cache hit skips the relaxation too). The tracks (`cloth/tracks.bin`: the pins'
targets and capsules of every step, as the reference computes them) are there because the
cloth is sensitive to its inputs' last bits: a 1e-9 m change of the tracks moves vertices
0.4 mm in 15 steps (contacts switch), so the viewer's own skeleton-derived tracks (float32
glTF keys, three.js's slerp; 1e-7 m from these) cannot reproduce Python's state; stepping on
the same numbers does, to the bit.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from takigi.atomic import write_bytes_atomic, write_text_atomic
from takigi.errors import InputError
from takigi.jsonio import read_json_object

FORMAT = "takigi-cloth-live"
VERSION = 1
HEADER = "cloth/garment.json"
MODEL_BIN = "cloth/garment.bin"
CHECKPOINTS_BIN = "cloth/checkpoints.bin"
TRACKS_BIN = "cloth/tracks.bin"
DEFAULT_EVERY_S = 2.0     # a checkpoint every 2 s of the performance: at most 120 steps to any time
HOLD_S = 4.0              # after the clip's end the cloth runs on this long (the last pose held), then holds
ALIGN = 8


def _pack(arrays: dict[str, np.ndarray]) -> tuple[bytes, dict]:
    """Little-endian arrays one after another, each at a multiple of 8 bytes."""
    out = bytearray()
    index = {}
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        dt = {"f": "float64", "i": "int32", "u": "int32", "b": "uint8"}[a.dtype.kind] if a.dtype != np.float32 \
            else "float32"
        a = a.astype("<" + {"float64": "f8", "float32": "f4", "int32": "i4", "uint8": "u1"}[dt])
        pad = (-len(out)) % ALIGN
        out += b"\0" * pad
        index[name] = {"dtype": dt, "offset": len(out), "length": int(a.size), "shape": list(a.shape)}
        out += a.tobytes()
    return bytes(out), index


def _model_arrays(case_model: dict) -> dict[str, np.ndarray]:
    """export_case's model lists as typed arrays: all-integer lists int32, the rest float64
    (the TypeScript ClothModel's Int32Array / Float64Array)."""
    out = {}
    for name, values in case_model.items():
        ints = bool(values) and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in values)
        out[name] = np.asarray(values, np.int32 if ints else np.float64)
    return out


def _schedule(t_start: float, dt: float, duration: float, every_s: float | None, hold_s: float = HOLD_S) -> list[int]:
    """The steps of the checkpoints: the clip's first frame (t = 0), then every `every_s`
    to the end of the clip plus hold_s (None or 0: t = 0 only)."""
    k0 = int(math.ceil(-t_start / dt - 1e-9))
    ks = [k0]
    if every_s:
        n = int(round(every_s / dt))
        end = int(math.ceil((duration + hold_s - t_start) / dt - 1e-9))
        ks += list(range(k0 + n, end + 1, n))
    return ks


def last_step(t_start: float, dt: float, t_end: float) -> int:
    """The first step at or after t_end (the viewer's LiveCloth.stepOf rule): the last step
    the cloth takes, at the clip's end plus the hold."""
    k = max(0, int(math.ceil((t_end - t_start) / dt)) - 1)
    while t_start + k * dt < t_end - 1e-9:
        k += 1
    while k > 0 and t_start + (k - 1) * dt >= t_end - 1e-9:
        k -= 1
    return k


def _source_hash() -> str:
    root = Path(__file__).resolve().parent
    h = hashlib.sha1()
    for f in [root / n for n in ("solver.py", "session.py", "drive.py", "garment.py", "colliders.py", "bundle_io.py")] \
            + [root.parent / "scene" / n for n in ("performer.py", "skeleton.py", "mesh.py")]:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _clip_bytes(clip) -> bytes:
    return b"".join(np.ascontiguousarray(a, np.float64).tobytes()
                    for a in (clip.times, clip.rotations, clip.root_translation, clip.offsets)) \
        + json.dumps([list(clip.joints), list(clip.parents)]).encode()


def _cache_root() -> Path:
    return Path(os.environ.get("TAKIGI_CACHE") or Path.home() / ".cache" / "takigi") / "cloth-checkpoints"


def simulate_checkpoints(run, steps: list[int], log=None) -> np.ndarray:
    """(N, 2, V, 3) float64: positions and velocities of `run` after each of `steps`."""
    V = run.solver.x.shape[0]
    out = np.empty((len(steps), 2, V, 3))
    for i, k in enumerate(steps):
        while run.k < k:
            run.step()
        out[i, 0] = run.solver.x
        out[i, 1] = run.solver.v
        if log and (i % 10 == 0 or i == len(steps) - 1):
            log(f"cloth checkpoint {i + 1}/{len(steps)} (t = {run.time:.2f} s)")
    return out


def _cache_key(settings, clip, every_s, hold_s) -> str:
    """What the files depend on, known before the (seconds-long) relaxation: the source of
    the modules that build and step the garment, the settings, the clip, the schedule."""
    h = hashlib.sha1()
    for part in (_source_hash().encode(), repr(settings).encode(), _clip_bytes(clip),
                 json.dumps([every_s, hold_s, FORMAT, VERSION]).encode()):
        h.update(part)
    return h.hexdigest()[:16]


FILES = (HEADER, MODEL_BIN, CHECKPOINTS_BIN, TRACKS_BIN)


def write_cloth(part: str | os.PathLike, clip, every_s: float | None = DEFAULT_EVERY_S, setup=None,
                log=None, cache: bool = True, hold_s: float = HOLD_S) -> dict:
    """Write the live garment of `clip` (a Clip on the bundle skeleton, the bundle's
    performance) into the bundle directory `part`; returns bundle.json's `cloth` entry.
    With `cache` (and the default setup), the files come from $TAKIGI_CACHE/cloth-checkpoints
    when the same sources, settings, clip and schedule made them before."""
    from takigi.cloth.solver import Settings

    if every_s is not None and not (math.isfinite(every_s) and every_s >= 0):
        raise InputError(f"cloth checkpoint interval {every_s!r} s must be >= 0 (0: only at the start)",
                         entry="--cloth-checkpoints")
    dt = float((setup.settings if setup else Settings()).dt)
    if every_s and abs(every_s / dt - round(every_s / dt)) > 1e-6:
        raise InputError(f"cloth checkpoint interval {every_s!r} s must be a whole number of steps of "
                         f"{dt:.6g} s", entry="--cloth-checkpoints")
    part = Path(part)
    (part / "cloth").mkdir(parents=True, exist_ok=True)
    use_cache = cache and setup is None
    key = _cache_key(Settings(), clip, every_s, hold_s)
    cdir = _cache_root() / key
    if use_cache and all((cdir / Path(f).name).is_file() for f in FILES):
        for f in FILES:
            write_bytes_atomic(part / f, (cdir / Path(f).name).read_bytes())
        if log:
            log(f"live cloth from the cache ({cdir})")
    else:
        _simulate_into(part, clip, every_s, hold_s, setup, log, key)
        if use_cache:
            try:
                tmp = cdir.with_name(cdir.name + ".partial")
                shutil.rmtree(tmp, ignore_errors=True)
                tmp.mkdir(parents=True)
                for f in FILES:
                    shutil.copyfile(part / f, tmp / Path(f).name)
                shutil.rmtree(cdir, ignore_errors=True)
                os.replace(tmp, cdir)
            except OSError:
                pass                        # a read-only cache only costs the next build the simulation
    header = read_json_object(part / HEADER, "rebuild the bundle")
    return {"path": HEADER, "format": FORMAT, "version": VERSION, "source": "generated",
            "checkpoints": len(header["checkpoints"]["steps"]),
            "checkpoint_every_s": header["checkpoints"]["every_s"]}


def _simulate_into(part: Path, clip, every_s, hold_s, setup, log, key: str) -> None:
    from takigi.cloth import drive
    from takigi.cloth.session import Run, default_setup, export_case
    from takigi.scene import skeleton as sk
    from takigi.scene.performer import LAYOUT_M

    setup = setup or default_setup()
    run = Run(setup, clip)
    dt = float(setup.settings.dt)
    case = export_case(run, 0)
    model = _model_arrays(case["model"])
    g = setup.garment
    idx, pin_bones = drive.pin_vertices(g)
    bones = sorted(set(pin_bones) | {c.bone_a for c in setup.capsules} | {c.bone_b for c in setup.capsules},
                   key=sk.JOINT_NAMES.index)
    for b in bones:
        run.rig.joint(b)                       # the clip carries every bone the cloth rides on
    bind = lambda names: np.array([sk.POSITIONS[b] for b in names], np.float64).reshape(-1, 3)   # noqa: E731
    caps = setup.capsules
    binding = {
        "pinBone": np.array([bones.index(b) for b in pin_bones], np.int32),
        "pinOffset": (g.positions[idx] - bind(pin_bones)).ravel(),
        "capsuleBoneA": np.array([bones.index(c.bone_a) for c in caps], np.int32),
        "capsuleOffsetA": (np.array([c.a for c in caps], np.float64) - bind([c.bone_a for c in caps])).ravel(),
        "capsuleBoneB": np.array([bones.index(c.bone_b) for c in caps], np.int32),
        "capsuleOffsetB": (np.array([c.b for c in caps], np.float64) - bind([c.bone_b for c in caps])).ravel(),
        "capsuleRadius": np.array([c.radius for c in caps], np.float64),
    }
    drawn = {"faces": np.asarray(g.faces, np.int32).ravel(),
             "uv": (g.fabric_uv_m / np.asarray(LAYOUT_M)).astype(np.float32).ravel()}
    model_bytes, model_index = _pack({**{f"model.{k}": v for k, v in model.items()}, **binding, **drawn})
    steps = _schedule(run.t_start, dt, clip.duration, every_s, hold_s)
    states = simulate_checkpoints(run, steps, log)
    write_bytes_atomic(part / MODEL_BIN, model_bytes)
    write_bytes_atomic(part / CHECKPOINTS_BIN, states.astype("<f8").tobytes())
    # the pins' targets and the capsules at every step from the first checkpoint to the end,
    # as the reference computes them (float64): the viewer steps on these very numbers
    k_first, k_last = steps[0], last_step(run.t_start, dt, clip.duration + hold_s)
    tr = np.concatenate([np.concatenate([a.ravel() for a in run.tracks(k)]) for k in range(k_first, k_last + 1)])
    write_bytes_atomic(part / TRACKS_BIN, tr.astype("<f8").tobytes())
    V = g.n_vertices
    header = {
        "format": FORMAT, "version": VERSION,
        "frame": "performer (metres, Y up, feet on y = 0, facing +Z: the performer node's local frame)",
        "garment": "maiginu", "replaces_mesh": "garment", "vertices": V, "triangles": int(len(g.faces)),
        "pins": int(len(idx)), "capsules": [c.name for c in caps], "bones": bones,
        "settings": case["settings"],
        "clock": {"t_start_s": run.t_start, "dt_s": dt, "clip_duration_s": float(clip.duration), "hold_s": float(hold_s),
                  "rule": "step k is at t_start + k * dt; the state at time T is the last checkpoint at or "
                          "before T stepped to the first step at or after T"},
        "binary": MODEL_BIN, "arrays": model_index,
        "checkpoints": {"path": CHECKPOINTS_BIN, "every_s": float(every_s or 0.0), "steps": steps,
                        "times_s": [run.time_of(k) for k in steps], "layout": "per checkpoint: positions (V, 3) "
                        "then velocities (V, 3), float64 little-endian",
                        "bytes_each": 2 * V * 3 * 8, "cache_key": key},
        "tracks": {"path": TRACKS_BIN, "first_step": k_first, "steps": k_last - k_first + 1,
                   "layout": "per step from first_step to the clip's end plus hold_s: the pins' targets (P, 3) then the capsules (C, 7: end a, "
                             "end b, radius), float64 little-endian, performer frame",
                   "values_each": int(len(idx) * 3 + len(caps) * 7)},
    }
    write_text_atomic(part / HEADER, json.dumps(header, indent=1) + "\n")


# ---------------------------------------------------------------------- reading

def read_cloth(bundle: str | os.PathLike) -> dict:
    """bundle.json `cloth` of a bundle, read back: {"header", "arrays": {name: ndarray},
    "checkpoints": (N, 2, V, 3), "tracks": (steps, P * 3 + C * 7)}. InputError if the bundle has no cloth or a part is
    damaged."""
    bundle = Path(bundle)
    doc = read_json_object(bundle / "bundle.json", "build the bundle with `takigi scene build`")
    entry = doc.get("cloth")
    if not isinstance(entry, dict):
        raise InputError("the bundle has no live garment (bundle.json cloth); build it with `takigi scene build` "
                         "(the generated performer)", path=bundle / "bundle.json", entry="cloth")
    hp = bundle / str(entry.get("path"))
    header = read_json_object(hp, "rebuild the bundle")
    if header.get("format") != FORMAT or header.get("version") != VERSION:
        raise InputError(f"format must be {FORMAT!r} version {VERSION}", path=hp, entry="format")
    raw = (bundle / header["binary"]).read_bytes()
    arrays = {}
    for name, a in header["arrays"].items():
        dt = np.dtype("<" + {"float64": "f8", "float32": "f4", "int32": "i4", "uint8": "u1"}[a["dtype"]])
        end = a["offset"] + a["length"] * dt.itemsize
        if end > len(raw):
            raise InputError(f"array {name!r} runs past the end of the file", path=bundle / header["binary"])
        arrays[name] = np.frombuffer(raw, dt, a["length"], a["offset"]).reshape(a["shape"])
    ck = header["checkpoints"]
    data = np.frombuffer((bundle / ck["path"]).read_bytes(), "<f8")
    V = int(header["vertices"])
    if data.size != len(ck["steps"]) * 2 * V * 3:
        raise InputError(f"holds {data.size * 8} bytes, {len(ck['steps'])} checkpoints need "
                         f"{len(ck['steps']) * ck['bytes_each']}", path=bundle / ck["path"])
    tr = header["tracks"]
    tracks = np.frombuffer((bundle / tr["path"]).read_bytes(), "<f8")
    if tracks.size != tr["steps"] * tr["values_each"]:
        raise InputError(f"holds {tracks.size} values, {tr['steps']} steps need {tr['steps'] * tr['values_each']}",
                         path=bundle / tr["path"])
    return {"header": header, "arrays": arrays, "checkpoints": data.reshape(len(ck["steps"]), 2, V, 3),
            "tracks": tracks.reshape(tr["steps"], tr["values_each"])}
