"""A small scene bundle in the documented format (docs/formats/bundle.md), built in ~3 s with
the other parts' library functions (stage, performer, fabric mask, simulated swatches -> BTF
pyramid -> web export, bonfires and their flicker, a *panorama* light set), without the
default bundle's fit pipeline. The browser tests use the default bundle (`takigi scene
build`); this one is `bench/bench_viewer.py --fixture`'s, and exercises the panorama
(`takigi.lightset`) path the default bundle (a sky series) does not. Uses nothing from shared/.
"""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import numpy as np

from takigi.atomic import commit_dir, partial_dir
from takigi.btf import build_pyramid
from takigi.btf.web import export_web
from takigi.lighting.fire import build_fire
from takigi.lighting.lightset import write_json
from takigi.lighting.panorama import Panorama, pixel_directions, write_exr
from takigi.lighting.sampling import sample_panorama
from takigi.scene.fabric_mask import default_mask, index_to_colors
from takigi.scene.gltf import GltfBuilder, png_bytes
from takigi.scene.mesh import box, ellipsoid
from takigi.scene.performer import build_performer
from takigi.scene.stage import write_stage
from takigi.sim.swatch import simulate_swatch
from takigi.sim.truth import single_lobe_truth

SLOTS = [  # index, name, material, diffuse (bundle.md "fabric")
    (0, "kinran", "kinran", "btf"),
    (1, "kikko", "kikko", "btf"),
    (2, "pattern", "cotton", "pattern"),
    (3, "shusu", "shusu", "btf"),
]
LAYOUT_M = (3.2, 2.4)


def dusk_panorama(h: int = 64) -> np.ndarray:
    """A synthetic dusk sky: deep blue zenith, warm glow low in the west, dark ground."""
    d = pixel_directions(h, 2 * h)
    up = d[..., 1]
    west = np.clip(-d[..., 0], 0, 1)
    sky = np.where(up[..., None] > 0,
                   np.array([0.02, 0.035, 0.08]) * (0.4 + 0.6 * up[..., None])
                   + np.array([0.5, 0.22, 0.06]) * (west[..., None] ** 4) * np.exp(-up[..., None] * 8),
                   np.array([0.004, 0.004, 0.005]))
    return sky.astype(np.float32)


def _material(kind: str, size: int, seed: int):
    m = single_lobe_truth(simulate_swatch(kind, size=size, seed=seed)).as_material()
    bad = m.normal[..., 2] <= 0.05          # texels the simulator leaves without a defined normal
    m.normal[bad] = (0.0, 0.0, 1.0)
    return m


def _bonfires_glb(path: Path, fire_doc: dict) -> list[dict]:
    gb = GltfBuilder()
    iron = gb.material("iron", base_color=(0.05, 0.05, 0.05, 1), metallic=0.6, roughness=0.6)
    wood = gb.material("firewood", base_color=(0.25, 0.15, 0.08, 1), roughness=0.9)
    kids, sites = [], []
    for i, f in enumerate(fire_doc["fires"]):
        x, y, z = f["position_m"]
        rim = float(f.get("stand_height_m", y - 0.2))
        dia = float(f["basket_diameter_m"])
        tripod = gb.node(f"kagaribi_{f['name']}_tripod", gb.mesh("tripod", [(box((0, rim / 2, 0), (0.06, rim, 0.06)), iron)]))
        basket = gb.node(f"kagaribi_{f['name']}_basket", gb.mesh("basket", [(box((0, rim - 0.12, 0), (dia, 0.24, dia)), iron)]))
        logs = gb.node(f"kagaribi_{f['name']}_wood", gb.mesh("wood", [(box((0, rim + 0.02, 0), (dia * 0.7, 0.12, dia * 0.5)), wood)]))
        kids.append(gb.node(f"kagaribi_{f['name']}", children=[tripod, basket, logs], translation=(x, 0.0, z)))
        sites.append({"name": f["name"], "node": f"kagaribi_{f['name']}", "flame_center_m": [x, y, z],
                      "basket_rim_height_m": rim, "basket_diameter_m": dia, "fire_index": i})
    gb.node("bonfires", children=kids, root=True)
    gb.write(path)
    return sites


def build_fixture_bundle(out: str | Path, mask_size=(320, 240), swatch: int = 32, seed: int = 0) -> Path:
    """Write a complete small bundle to `out` (atomically) and return its path."""
    out = Path(out)
    part = partial_dir(out)
    for sub in ("geometry", "textures", "materials", "lights", "environment"):
        (part / sub).mkdir(parents=True, exist_ok=True)
    dims = write_stage(part / "geometry/stage.glb")
    index, colour = default_mask(mask_size)
    from PIL import Image
    Image.fromarray(index_to_colors(index).astype(np.uint8)).save(part / "textures/fabric_mask.png")
    Image.fromarray(index.astype(np.uint8), mode="L").save(part / "textures/fabric_index.png")
    Image.fromarray(colour).save(part / "textures/pattern_color.png")
    gb, pinfo = build_performer(colour, position=(0.0, dims["floor_height_m"], 0.0))
    gb.write(part / "geometry/performer.glb")
    mats = []
    tiles = {"kinran": 0.01333, "kikko": 0.01333, "cotton": 0.01, "shusu": 0.008}
    for k, (name, _kind) in enumerate([("kinran", "kinran"), ("kikko", "kikko"), ("cotton", "cotton"), ("shusu", "shusu")]):
        btf = build_pyramid(_material(_kind, swatch, seed + k), lobes=2)
        export_web(btf, part / "materials" / name)
        t = tiles[name]
        mats.append({"name": name, "btf": f"{name}/btf.json", "threads_per_cm": [24.0, 24.0],
                     "tile_threads": [32, 32], "tile_size_m": [t, t]})
    (part / "materials/materials.json").write_text(json.dumps(
        {"format": "takigi-material-set", "version": 1, "materials": mats}, indent=1))
    pano = dusk_panorama()
    write_exr(part / "environment/background.exr", pano)
    ls = sample_panorama(Panorama(rgb=pano), n=20)
    write_json(part / "lights/static.json", ls)
    fire = build_fire(seed=7)
    for k in [k for k in fire["panorama_frames"] if k.startswith("_")]:
        del fire["panorama_frames"][k]
    write_json(part / "lights/fire.json", fire)
    sites = _bonfires_glb(part / "geometry/bonfires.glb", fire)
    fh = dims["floor_height_m"]
    doc = {
        "format": "takigi-bundle", "version": 1, "takigi_version": "0.1.0", "created_utc": "2026-12-14T00:00:00Z",
        "frame": {"up": "+Y", "units": "m", "front": "+Z", "north": "-Z", "east": "+X"},
        "stage": {"gltf": "geometry/stage.glb", "source": "generated", "span_m": dims["span_m"],
                  "floor_height_m": fh, "front_edge_z_m": dims["front_edge_z_m"], "parameters": None},
        "performer": {"gltf": "geometry/performer.glb", "source": "generated", "position_m": [0.0, fh, 0.0],
                      "facing": "+Z", "height_m": pinfo.get("height_m", 1.62),
                      "skeleton": {"root": pinfo.get("root", "Hips"), "joints": list(pinfo.get("joints", [])), "bind_pose": "kamae"},
                      "fabric_meshes": ["garment", "under_kimono"]},
        "bonfires": {"gltf": "geometry/bonfires.glb", "source": "generated", "fires": sites},
        "fabric": {"uv_set": 0, "layout_size_m": list(LAYOUT_M),
                   "mask": {"colors": "textures/fabric_mask.png", "index": "textures/fabric_index.png",
                            "width": mask_size[0], "height": mask_size[1], "source": "generated"},
                   "pattern_color": {"path": "textures/pattern_color.png", "color_space": "srgb",
                                     "width": mask_size[0], "height": mask_size[1], "source": "generated"},
                   "material_set": "materials/materials.json",
                   "slots": [{"index": i, "name": n, "mask_color": [int(c) for c in index_to_colors(np.array([i]))[0]],
                              "material": m, "diffuse": d,
                              "btf_uv_scale": [LAYOUT_M[0] / tiles[m], LAYOUT_M[1] / tiles[m]]} for i, n, m, d in SLOTS]},
        "materials": {"analytic": [{"gltf_material": "hinoki_floor", "model": "beckmann", "model_options": {},
                                    "rho_d": "baseColorTexture", "rho_s": [0.04, 0.04, 0.04],
                                    "sigma_x": 0.08, "sigma_y": 0.30, "psi_deg": 0.0,
                                    "tangent": "TANGENT attribute: u = along the board"}]},
        "lights": {"static": {"path": "lights/static.json", "format": "takigi.lightset", "source": "generated"},
                   "fire": {"path": "lights/fire.json", "format": "takigi.fire", "source": "generated"}},
        "environment": {"background": {"path": "environment/background.exr", "format": "exr",
                                       "projection": "equirectangular", "exposure": 1.0, "rotate_deg": 0.0,
                                       "units": "relative", "source": "generated"}},
        "cameras": [
            {"name": "shiro_shoin", "position_m": [0.0, 1.75, 15.0], "target_m": [0.0, 1.9, 0.0],
             "fov_deg": 40.0, "near_m": 0.05, "far_m": 200.0, "kind": "seat"},
            {"name": "orbit", "position_m": [4.0, 2.6, 7.0], "target_m": [0.0, 1.7, 0.0],
             "fov_deg": 45.0, "near_m": 0.05, "far_m": 200.0, "kind": "orbit"},
            {"name": "closeup", "position_m": [0.0, 2.0, 2.6], "target_m": [0.0, 1.75, 0.0],
             "fov_deg": 40.0, "near_m": 0.05, "far_m": 200.0, "kind": "orbit"}],
        "default_camera": "shiro_shoin",
        "seeds": {"pattern": seed, "stage": 0, "fire": 7},
        "provenance": {"note": "tests/browser/fixture_bundle.py"},
    }
    files = {}
    for p in sorted(part.rglob("*")):
        if p.is_file():
            data = p.read_bytes()
            files[str(p.relative_to(part))] = {"bytes": len(data), "crc32": f"{zlib.crc32(data) & 0xFFFFFFFF:08x}"}
    doc["files"] = files
    (part / "bundle.json").write_text(json.dumps(doc, indent=1))
    return commit_dir(out)
