"""The bundle's default BTF material set, made by the project's own pipeline (issue 6).

Never hand-set: each weave (kinran, kikko, shusu, cotton) is captured on the virtual
gonioreflectometer (takigi.sim.capture.simulate_capture: 8-bit images of 6 exposures per
light direction under the paper's OGM protocol, with white references, as a real capture
folder), HDR-merged into an observation store (takigi.capture.merge), fitted per texel
(takigi.fit, beckmann), turned into a multi-resolution BTF with K = 2 lobes (takigi.btf,
hierarchical EM) and exported web-ready (float16 textures + btf.json), then listed in a
material set with its tiling scale (takigi.btf.materialset).

The result is cached, keyed by a hash of every parameter, the takigi version and the
source code of the chain's modules (chain_source_hash), under
$TAKIGI_CACHE (default ~/.cache/takigi)/btf-materials/<key>/ (written as <key>.partial and
renamed, so an interrupted build never leaves a half cache). A first build takes about a
few minutes on 2 cores; later builds copy the cache.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from pathlib import Path


from takigi import __version__
from takigi.atomic import commit_dir, partial_dir, write_text_atomic
from takigi.errors import InputError

# weave -> swatch size in texels (a multiple of its weave repeat so the tile wraps) and the
# simulator's thread pitch in texels (mirrors takigi.sim.swatch._layout: kinran twill and
# kikko satin 5 texels per thread, shusu satin 6, cotton plain 8; texel pitch 50 um).
WEAVES = {
    "kinran": {"size": 40, "thread_texels": 5.0},
    "kikko": {"size": 30, "thread_texels": 5.0},
    "shusu": {"size": 30, "thread_texels": 6.0},
    "cotton": {"size": 16, "thread_texels": 8.0},
}
# The paper's OGM protocol (section 3.1): theta 0..87 step 3, phi step 5 (2,089 directions
# here: one at the zenith). A coarser protocol (6 / 10 degrees) leaves narrow gold lobes
# between samples unconstrained and the fit then returns rho_s ~ 1e15 for a few texels
# (measured: kinran 40x40, seed 0), which float16 cannot hold; so the full protocol is used.
PROTOCOL = {"theta_step_deg": 3.0, "phi_step_deg": 5.0, "theta_max_deg": 87.0}
LOBES = 2
MODEL = "beckmann"


def cache_root() -> Path:
    return Path(os.environ.get("TAKIGI_CACHE") or Path.home() / ".cache" / "takigi")


# the code the chain runs: a change in any of these invalidates the cache
CHAIN_PACKAGES = ("sim", "capture", "fit", "models", "btf")
CHAIN_MODULES = ("material.py", "material_io.py", "frames.py")
# modules of those packages the chain never runs (command lines, the Dask drivers, the
# Mitsuba renderer): editing them must not cost a refit of every weave
OFF_CHAIN = ("cli*.py", "distributed.py", "mitsuba_*.py", "weave_geometry.py")


def chain_source_files() -> list[Path]:
    """The source files of every module the BTF chain runs."""
    root = Path(__file__).resolve().parents[1]
    files = sorted(p for pkg in CHAIN_PACKAGES for p in (root / pkg).rglob("*.py")
                   if not any(p.match(pattern) for pattern in OFF_CHAIN))
    return files + [root / m for m in CHAIN_MODULES if (root / m).exists()]


def chain_source_hash() -> str:
    """SHA-1 of the source of every module the BTF chain runs (so the cache follows the code)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha1()
    for f in chain_source_files():
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _key(seed: int) -> tuple[str, dict]:
    params = {"weaves": WEAVES, "protocol": PROTOCOL, "lobes": LOBES, "model": MODEL, "seed": seed,
              "chain": "simulate_capture -> merge -> fit -> pyramid -> web", "takigi": __version__,
              "source_sha1": chain_source_hash()}
    return hashlib.sha1(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16], params


COMPILE_PROCESS = "takigi-compile-chain"     # the build's second process (_build_staged)


def default_material_set(seed: int = 0, quiet: bool = True, log=None) -> Path:
    """Path of the cached materials.json (building it first if needed)."""
    import fcntl
    import multiprocessing as mp

    if mp.current_process().name == COMPILE_PROCESS:
        # the build's second process re-imports the caller's main module (multiprocessing's
        # spawn); a script calling this at its top level would wait here on the build's lock
        raise RuntimeError("default_material_set ran while its build's compile process imported the main "
                           "module: put the script's top level under `if __name__ == '__main__':`")

    key, params = _key(seed)
    out = cache_root() / "btf-materials" / key
    if (out / "materials.json").exists():
        return out / "materials.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    # one builder at a time (parallel test workers, two shells): the others wait, then reuse it
    with open(out.parent / f".{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if (out / "materials.json").exists():
            return out / "materials.json"
        return _build_set(out, seed, params, quiet, log)


def _build_set(out: Path, seed: int, params: dict, quiet: bool, log) -> Path:
    from takigi.btf.materialset import make_entry, write_material_set

    part = partial_dir(out)
    part.mkdir(parents=True, exist_ok=True)
    entries, chain = [], {}
    done = {name for name in WEAVES if (part / name / "btf.json").exists() and (part / name / "chain.json").exists()}
    todo = [name for name in WEAVES if name not in done]          # resume: weaves already exported are kept
    jobs = max(1, min(int(os.environ.get("TAKIGI_JOBS", "1")), len(todo)))
    if jobs > 1:
        # several weaves at a time (TAKIGI_JOBS=N; default 1): for machines with spare cores.
        # On the shared 2-core machine two chains at once were not faster (docs/scene.md)
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
            futures = {name: pool.submit(_one_weave, part, name, WEAVES[name], seed, True) for name in todo}
            for name, fut in futures.items():
                info = fut.result()
                if log:
                    log(_describe(name, info))
    elif todo:
        _build_staged(part, todo, seed, quiet, log)
    for name, w in WEAVES.items():
        info = json.loads((part / name / "chain.json").read_text())
        texel_m = info["texel_m"]
        tpc = 1.0 / (w["thread_texels"] * texel_m * 100.0)
        tile_threads = w["size"] / w["thread_texels"]
        entries.append(make_entry(name, f"{name}/btf.json", (tpc, tpc), (tile_threads, tile_threads)))
        chain[name] = info
    for leftover in part.glob("*.work"):     # from an interrupted run whose weave was already exported
        shutil.rmtree(leftover, ignore_errors=True)
    write_material_set(entries, part / "materials.json")
    write_text_atomic(part / "provenance.json", json.dumps({"parameters": params, "chain": chain}, indent=1))
    commit_dir(out)
    return out / "materials.json"


def _build_staged(part: Path, todo: list[str], seed: int, quiet: bool, log) -> None:
    """The weaves of `todo` stage by stage in this process: every capture and its store first,
    then every fit and pyramid. Meanwhile a second process (`_compile_chain_kernels`) runs
    the chain on a small capture, which compiles the fit's and the pyramid's numba kernels
    (~4 minutes on a cold cache, most of a cold build) into numba's cache; the fits here wait
    for it and load them. On one core that is the same work in another order; on two the
    compile overlaps the captures (docs/scene.md, "Default materials")."""
    import multiprocessing as mp
    import threading

    warm = mp.get_context("spawn").Process(target=_compile_chain_kernels, args=(str(part / "kernels.work"), seed),
                                           name=COMPILE_PROCESS, daemon=True)
    warm.start()
    try:
        stores = {name: _capture_weave(part, name, WEAVES[name], seed, quiet) for name in todo}
        warm.join()
        if warm.exitcode != 0 and log:
            log(f"compiling the chain's kernels beforehand failed (exit {warm.exitcode}); the fits compile them")
        cleaners = []
        for name in todo:
            info = _fit_weave(part, name, stores[name], quiet)
            if log:
                log(_describe(name, info))
            # deleting the ~15,000 files of a capture folder takes ~45 s on a slow filesystem:
            # do it in the background while the next weave runs
            t = threading.Thread(target=shutil.rmtree, args=(part / f"{name}.work",), kwargs={"ignore_errors": True})
            t.start()
            cleaners.append(t)
        for t in cleaners:
            t.join()
    finally:
        if warm.is_alive():
            warm.terminate()
            warm.join()
        shutil.rmtree(part / "kernels.work", ignore_errors=True)


def _compile_chain_kernels(work: str, seed: int) -> None:
    """The chain's path on a small kinran capture (10 x 10 texels, 6 / 10 degree protocol:
    its gold needs the extra lobes, so the K-lobe kernels run too): simulate, merge, fit and
    pyramid with the default set's options, for the numba kernels they compile. Nothing of
    it is kept."""
    from takigi.fit import fit  # (first: takigi.fit.linkage)
    from takigi.btf import build_pyramid
    from takigi.capture.merge import merge_capture
    from takigi.capture.protocol import ogm_protocol
    from takigi.capture.store import open_store
    from takigi.sim.capture import simulate_capture

    work = Path(work)
    shutil.rmtree(work, ignore_errors=True)            # an interrupted build's: its own
    cap = simulate_capture(work / "capture", kind="kinran", size=10, seed=seed,
                           protocol=ogm_protocol(6.0, 10.0, PROTOCOL["theta_max_deg"]), quiet=True)
    store = merge_capture(cap, work / "observations.zarr", quiet=True)
    build_pyramid(fit(open_store(store), model=MODEL, quiet=True, source=str(store)), lobes=LOBES, refine=True)


def _describe(name: str, info: dict) -> str:
    return (f"BTF {name}: simulate capture {info['simulate_s']} s, HDR merge {info['merge_s']} s, "
            f"fit {info['fit_s']} s, pyramid {info['pyramid_s']} s")


def _one_weave(part: Path, name: str, w: dict, seed: int, quiet: bool) -> dict:
    """simulate a capture folder -> HDR merge -> observation store -> fit -> pyramid -> web
    export (`_capture_weave`, `_fit_weave`), its work folder deleted at the end."""
    info = _fit_weave(part, name, _capture_weave(part, name, w, seed, quiet), quiet)
    shutil.rmtree(part / f"{name}.work", ignore_errors=True)
    return info


def _capture_weave(part: Path, name: str, w: dict, seed: int, quiet: bool) -> dict:
    """A weave's capture folder and observation store, in <part>/<name>.work/ (each resumes
    itself if interrupted: takigi.sim.capture, takigi.capture.merge)."""
    import takigi.fit  # noqa: F401  (before the first kernel compiles: takigi.fit.linkage)
    from takigi.capture.merge import merge_capture
    from takigi.capture.protocol import ogm_protocol
    from takigi.sim.capture import simulate_capture

    work = part / f"{name}.work"
    work.mkdir(parents=True, exist_ok=True)
    protocol = ogm_protocol(PROTOCOL["theta_step_deg"], PROTOCOL["phi_step_deg"], PROTOCOL["theta_max_deg"])
    t0 = time.perf_counter()
    cap = simulate_capture(work / "capture", kind=name, size=w["size"], seed=seed, protocol=protocol, quiet=quiet)
    t1 = time.perf_counter()
    store = merge_capture(cap, work / "observations.zarr", quiet=quiet)
    t2 = time.perf_counter()
    return {"capture": Path(cap), "store": store, "swatch_texels": w["size"],
            "simulate_s": round(t1 - t0, 2), "merge_s": round(t2 - t1, 2)}


def _fit_weave(part: Path, name: str, captured: dict, quiet: bool) -> dict:
    """Fit -> pyramid -> web export of a weave's store (`_capture_weave`); writes
    <part>/<name>/ and its chain.json, the weave's record in the set's provenance."""
    from takigi.btf import build_pyramid
    from takigi.btf.web import export_web
    from takigi.capture.store import open_store
    from takigi.fit import fit

    store = captured["store"]
    t2 = time.perf_counter()
    mat = fit(open_store(store), model=MODEL, quiet=quiet, source=str(store))
    t3 = time.perf_counter()
    btf = build_pyramid(mat, lobes=LOBES, refine=True)   # issue 21: coarse levels fitted to the footprint
    t4 = time.perf_counter()
    sim = json.loads((captured["capture"] / "simulation.json").read_text())
    export_web(btf, part / name, source={"weave": name, "chain": "simulate_capture -> merge -> fit -> pyramid"})
    info = {"path": "takigi.sim.capture.simulate_capture -> takigi.capture.merge.merge_capture -> "
                    "takigi.capture.store.open_store -> takigi.fit.fit(beckmann) -> "
                    "takigi.btf.build_pyramid(K=2) -> takigi.btf.web.export_web",
            "swatch_texels": captured["swatch_texels"], "texel_m": float(sim["texel_m"]),
            "lights": int(sim["n_lights"]), "exposures_s": sim["exposures_s"], "simulate_s": captured["simulate_s"],
            "merge_s": captured["merge_s"], "fit_s": round(t3 - t2, 2), "pyramid_s": round(t4 - t3, 2),
            "levels": len(btf.levels), "fit_summary": mat.metadata.get("summary")}
    write_text_atomic(part / name / "chain.json", json.dumps(info, indent=1, default=str))
    return info


def copy_material_set(src: Path, dest_dir: Path, path_for_errors=None) -> tuple[Path, list]:
    """Copy a material set and every web BTF it names into dest_dir (materials.json +
    <name>/...). Validates the set (takigi.btf.materialset) and each descriptor (read_web)."""
    from takigi.btf.materialset import read_material_set, write_material_set
    from takigi.btf.web import read_web

    src = Path(src)
    if src.is_dir():
        src = src / "materials.json"
    entries = read_material_set(src, check_files=True)
    dest_dir.mkdir(parents=True, exist_ok=True)
    out_entries = []
    for e in entries:
        web_dir = (src.parent / e.btf).parent
        read_web(web_dir)          # sizes and CRCs: a broken BTF fails here, naming its file
        target = dest_dir / e.name
        if target.exists():
            shutil.rmtree(target)
        shutil.copytree(web_dir, target)
        e.btf = f"{e.name}/{Path(e.btf).name}"
        out_entries.append(e)
    write_material_set(out_entries, dest_dir / "materials.json")
    prov = src.parent / "provenance.json"
    if prov.exists():
        shutil.copy2(prov, dest_dir / "provenance.json")
    return dest_dir / "materials.json", out_entries


def check_btf_path(path) -> Path:
    p = Path(path)
    if not p.exists():
        raise InputError("no such material set; give a materials.json (takigi btf material-set) or its folder",
                         path=p, entry="--btf")
    return p
