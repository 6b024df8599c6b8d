"""`takigi export gltf BUNDLE -o scene.glb`: the whole scene bundle as one glTF 2.0 binary.

What goes in (docs/formats/gltf-export.md):
- the bundle's stage, performer (with its skin and every animation its glb holds, e.g. the
  performance) and bonfires glb files, merged into one scene (every index offset; one buffer);
- the costume (the performer's `fabric_meshes`) gets one standard material, the fallback of
  its BTFs (takigi.export.fallback) baked in the garment's UV space at the fabric mask's
  resolution: per mask texel the slot's BTF at the pyramid level whose texel matches the
  mask texel's footprint (usually the coarsest: a mask texel covers whole weave tiles),
  sampled where the tile repeat puts it. Textures: base colour (sRGB), metallic-roughness,
  normal, KHR_materials_anisotropy (direction + strength), KHR_materials_specular (F0);
- every fire as a KHR_lights_punctual point light at its flame centre: colour = the fire's
  mean RGB intensity normalised, intensity in candela = 683 lm/W x its Rec.709 luminance in
  W/sr (an approximation: the RGB channels are treated as photometric weights).

Layout: glTF 2.0 specification (Khronos, 2021) section 4 (GLB); KHR_lights_punctual,
KHR_materials_anisotropy, KHR_materials_specular extension specifications.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pygltflib as g

from takigi.atomic import atomic_file
from takigi.errors import InputError
from takigi.export.fallback import PbrMaps, btf_level_lobe, fallback, specular_color_encoding
from takigi.export.images import png_bytes, srgb_decode

LUMENS_PER_WATT = 683.0
_REF_KEYS = {  # glTF object arrays and the arrays their index fields point into
    "accessors": {"bufferView": "bufferViews"},
    "images": {"bufferView": "bufferViews"},
    "textures": {"source": "images", "sampler": "samplers"},
    "skins": {"inverseBindMatrices": "accessors", "skeleton": "nodes", "joints": "nodes"},
    "nodes": {"mesh": "meshes", "skin": "skins", "children": "nodes", "camera": "cameras"},
}
_ARRAYS = ("accessors", "bufferViews", "images", "samplers", "textures", "materials", "meshes", "nodes",
           "skins", "animations", "cameras")


def _load(path: Path) -> tuple[dict, bytes]:
    try:
        gl = g.GLTF2().load_binary(str(path))
        doc = json.loads(gl.to_json())
        blob = gl.binary_blob() or b""
    except Exception as exc:  # pygltflib raises plain exceptions on damaged files
        raise InputError(f"cannot read glTF binary ({exc}); rebuild the bundle", path=path) from exc
    if len(doc.get("buffers", [])) > 1 or any("uri" in b for b in doc.get("buffers", [])):
        raise InputError("expected one embedded GLB buffer (as takigi writes)", path=path)
    return doc, blob


def _remap_texinfo(obj, off: int) -> None:
    """Add `off` to every textureInfo index inside a material (core and extensions)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k.endswith("Texture") and isinstance(v, dict) and "index" in v:
                v["index"] += off
            else:
                _remap_texinfo(v, off)
    elif isinstance(obj, list):
        for v in obj:
            _remap_texinfo(v, off)


class Merger:
    """Several glTF documents (dict form) + blobs into one, index spaces concatenated."""

    def __init__(self):
        self.doc = {"asset": {"version": "2.0", "generator": "takigi.export.gltf"}, "scene": 0,
                    "scenes": [{"name": "takigi", "nodes": []}], "buffers": [{"byteLength": 0}]}
        for a in _ARRAYS:
            self.doc[a] = []
        self.blob = bytearray()
        self.used: set[str] = set()

    def view(self, data: bytes) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)})
        self.blob.extend(data)
        return len(self.doc["bufferViews"]) - 1

    def add(self, doc: dict, blob: bytes) -> dict[str, int]:
        """Append a document; returns the offset of each array (to find its nodes)."""
        off = {a: len(self.doc[a]) for a in _ARRAYS}
        while len(self.blob) % 8:
            self.blob.append(0)
        base = len(self.blob)
        self.blob.extend(blob)
        for bv in doc.get("bufferViews", []):
            bv = dict(bv)
            bv["buffer"] = 0
            bv["byteOffset"] = bv.get("byteOffset", 0) + base
            self.doc["bufferViews"].append(bv)
        for arr, refs in _REF_KEYS.items():
            for item in doc.get(arr, []):
                item = json.loads(json.dumps(item))
                for k, target in refs.items():
                    if k in item:
                        item[k] = [i + off[target] for i in item[k]] if isinstance(item[k], list) else item[k] + off[target]
                self.doc[arr].append(item)
        for arr in ("samplers", "cameras"):
            self.doc[arr].extend(json.loads(json.dumps(doc.get(arr, []))))
        for m in doc.get("materials", []):
            m = json.loads(json.dumps(m))
            _remap_texinfo(m, off["textures"])
            self.doc["materials"].append(m)
        for mesh in doc.get("meshes", []):
            mesh = json.loads(json.dumps(mesh))
            for p in mesh["primitives"]:
                p["attributes"] = {k: v + off["accessors"] for k, v in p["attributes"].items()}
                if "indices" in p:
                    p["indices"] += off["accessors"]
                if "material" in p:
                    p["material"] += off["materials"]
                for t in p.get("targets", []):
                    for k in t:
                        t[k] += off["accessors"]
            self.doc["meshes"].append(mesh)
        for an in doc.get("animations", []):
            an = json.loads(json.dumps(an))
            for s in an["samplers"]:
                s["input"] += off["accessors"]
                s["output"] += off["accessors"]
            for c in an["channels"]:
                if "node" in c["target"]:
                    c["target"]["node"] += off["nodes"]
            self.doc["animations"].append(an)
        scene = doc.get("scenes", [{}])[doc.get("scene", 0)]
        self.doc["scenes"][0]["nodes"].extend(n + off["nodes"] for n in scene.get("nodes", []))
        self.used.update(doc.get("extensionsUsed", []))
        return off

    def image_texture(self, name: str, png: bytes, sampler: int) -> int:
        self.doc["images"].append({"name": name, "bufferView": self.view(png), "mimeType": "image/png"})
        self.doc["textures"].append({"name": name, "source": len(self.doc["images"]) - 1, "sampler": sampler})
        return len(self.doc["textures"]) - 1

    def to_bytes(self) -> bytes:
        d = {k: v for k, v in self.doc.items() if v != [] or k in ("scenes", "buffers")}
        d["buffers"] = [{"byteLength": len(self.blob)}]
        if self.used:
            d["extensionsUsed"] = sorted(self.used)
        gl = g.GLTF2().from_json(json.dumps(d))
        gl.set_binary_blob(bytes(self.blob))
        return b"".join(gl.save_to_bytes())


# --------------------------------------------------------------------------- the costume
def _read_png(path: Path, mode: str | None = None) -> np.ndarray:
    from PIL import Image
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert(mode) if mode else im)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read PNG ({exc}); rebuild the bundle", path=path) from exc


def choose_level(btf, uv_scale: float, mask_width: int) -> int:
    """The pyramid level whose texel is closest (in log) to one mask texel's footprint."""
    widths = np.array([lv.shape[1] for lv in btf.levels], np.float64)
    return int(np.argmin(np.abs(np.log(widths * uv_scale / mask_width))))


def bake_costume(root: Path, doc: dict) -> PbrMaps:
    """The costume fallback in the garment's UV space, one texel per fabric-mask texel."""
    from takigi.btf.web import read_web
    fab = doc["fabric"]
    index = _read_png(root / fab["mask"]["index"], "L").astype(np.int64)
    H, W = index.shape
    pattern = None
    if "pattern_color" in fab:
        pattern = srgb_decode(_read_png(root / fab["pattern_color"]["path"], "RGB") / 255.0)
        if pattern.shape[:2] != (H, W):
            raise InputError(f"pattern colour is {pattern.shape[1]} x {pattern.shape[0]}, the mask {W} x {H}",
                             path=root / fab["pattern_color"]["path"])
    mset = json.loads((root / fab["material_set"]).read_text())
    btf_paths = {m["name"]: root / Path(fab["material_set"]).parent / m["btf"] for m in mset["materials"]}
    fields = ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y")
    out = {"rho_d": np.full((H, W, 3), 0.5), "rho_s": np.zeros((H, W, 3)), "normal": np.tile([0.0, 0.0, 1.0], (H, W, 1)),
           "psi": np.zeros((H, W)), "sigma_x": np.full((H, W), 1.0), "sigma_y": np.full((H, W), 1.0)}
    v, u = np.mgrid[0:H, 0:W]
    u = (u + 0.5) / W
    v = (v + 0.5) / H
    cache = {}
    for slot in fab["slots"]:
        sel = index == int(slot["index"])
        if not np.any(sel):
            continue
        name = slot["material"]
        if name not in btf_paths:
            raise InputError(f"slot {slot['name']!r} names material {name!r}, not in the material set",
                             path=root / fab["material_set"], entry=f"fabric.slots[{slot['index']}]")
        if name not in cache:
            cache[name] = read_web(btf_paths[name])
        btf = cache[name]
        su, sv = (float(x) for x in slot["btf_uv_scale"])
        lv = btf.levels[choose_level(btf, su, W)]
        h, w = lv.shape
        ti = np.floor(np.mod(v[sel] * sv, 1.0) * h).astype(np.int64) % h
        tj = np.floor(np.mod(u[sel] * su, 1.0) * w).astype(np.int64) % w
        p = btf_level_lobe(lv)
        for k in fields:
            out[k][sel] = p[k][ti, tj]
        if slot.get("diffuse") == "pattern" and pattern is not None:
            out["rho_d"][sel] = pattern[sel]
    return fallback(out["rho_d"], out["rho_s"], out["normal"], out["psi"], out["sigma_x"], out["sigma_y"])


def costume_material(m: Merger, p: PbrMaps, name: str = "takigi_costume") -> int:
    """Add the fallback textures and the material; returns the material index."""
    m.doc["samplers"].append({"magFilter": g.LINEAR, "minFilter": g.LINEAR_MIPMAP_LINEAR,
                              "wrapS": g.CLAMP_TO_EDGE, "wrapT": g.CLAMP_TO_EDGE})
    s = len(m.doc["samplers"]) - 1
    H, W = p.roughness.shape
    mr = np.stack([np.zeros((H, W)), p.roughness, np.zeros((H, W))], -1)
    aniso = np.stack([0.5 + 0.5 * np.cos(p.direction), 0.5 + 0.5 * np.sin(p.direction), p.anisotropy], -1)
    spec, spec_factor = specular_color_encoding(p.specular_color.astype(np.float64))
    t_base = m.image_texture(name + "_basecolor", png_bytes(p.base_color, 8, srgb=True), s)
    t_mr = m.image_texture(name + "_metallic_roughness", png_bytes(mr, 8), s)
    t_n = m.image_texture(name + "_normal", png_bytes(p.normal * 0.5 + 0.5, 8), s)
    t_a = m.image_texture(name + "_anisotropy", png_bytes(aniso, 8), s)
    t_s = m.image_texture(name + "_specular_color", png_bytes(spec, 8, srgb=True), s)
    mat = {"name": name, "doubleSided": True,
           "pbrMetallicRoughness": {"baseColorTexture": {"index": t_base}, "metallicFactor": 1.0,
                                    "roughnessFactor": 1.0, "metallicRoughnessTexture": {"index": t_mr}},
           "normalTexture": {"index": t_n},
           "extensions": {"KHR_materials_anisotropy": {"anisotropyStrength": 1.0, "anisotropyRotation": 0.0,
                                                       "anisotropyTexture": {"index": t_a}},
                          "KHR_materials_specular": {"specularFactor": 1.0,
                                                     "specularColorFactor": [spec_factor] * 3,
                                                     "specularColorTexture": {"index": t_s}}},
           "extras": {"takigi": "standard-material fallback of the costume BTFs (docs/formats/gltf-export.md)"}}
    m.doc["materials"].append(mat)
    m.used.update(("KHR_materials_anisotropy", "KHR_materials_specular"))
    return len(m.doc["materials"]) - 1


# --------------------------------------------------------------------------- lights
def fire_lights(root: Path, doc: dict) -> list[tuple[str, list[float], dict]]:
    """(name, position, KHR_lights_punctual light) of every fire."""
    fire_path = root / doc["lights"]["fire"]["path"]
    try:
        fire = json.loads(fire_path.read_text())
        inten = {f["name"]: np.asarray(f["intensity_w_sr"], np.float64) for f in fire["fires"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"cannot read the fires' intensities ({exc})", path=fire_path) from exc
    out = []
    for i, f in enumerate(doc["bonfires"]["fires"]):
        rgb = inten.get(f["name"])
        if rgb is None or rgb.shape != (3,) or not np.all(np.isfinite(rgb)) or rgb.max() <= 0:
            raise InputError(f"fire {f['name']!r} has no usable intensity_w_sr", path=fire_path,
                             entry=f"fires[{i}]")
        lum = float(rgb @ np.array([0.2126, 0.7152, 0.0722]))
        out.append((f["name"], [float(x) for x in f["flame_center_m"]],
                    {"name": f["name"], "type": "point", "color": [float(c) for c in rgb / rgb.max()],
                     "intensity": LUMENS_PER_WATT * lum}))
    return out


# --------------------------------------------------------------------------- export
def export_gltf(bundle: str | os.PathLike, out: str | os.PathLike) -> Path:
    """Write the bundle as one .glb at `out` (atomic); InputError on a bad bundle."""
    from takigi.scene.bundle import validate_bundle
    root = Path(bundle)
    if root.is_file() and root.name == "bundle.json":
        root = root.parent
    doc = validate_bundle(root)
    out = Path(out)
    if out.suffix.lower() != ".glb":
        raise InputError("the output must be a .glb file", path=out, entry="-o")
    if out.resolve().is_relative_to(root.resolve()):
        raise InputError("the output must not lie inside the bundle", path=out, entry="-o")
    m = Merger()
    parts = {}
    for key in ("stage", "performer", "bonfires"):
        rel = doc[key]["gltf"]
        parts[key] = m.add(*_load(root / rel))
    if doc.get("musicians"):   # the hayashi, chorus and koken with their animation (takigi.scene.musicians)
        parts["musicians"] = m.add(*_load(root / doc["musicians"]["gltf"]))
    perf_doc, _ = _load(root / doc["performer"]["gltf"])
    costume = costume_material(m, bake_costume(root, doc))
    fabric = set(doc["performer"].get("fabric_meshes", []))
    found = set()
    for i, mesh in enumerate(perf_doc.get("meshes", [])):
        if mesh.get("name") in fabric:
            found.add(mesh["name"])
            for p in m.doc["meshes"][i + parts["performer"]["meshes"]]["primitives"]:
                p["material"] = costume
    if fabric - found:
        raise InputError(f"fabric meshes {sorted(fabric - found)} are not in {doc['performer']['gltf']}",
                         path=root / "bundle.json", entry="performer.fabric_meshes")
    lights = fire_lights(root, doc)
    m.doc.setdefault("extensions", {})["KHR_lights_punctual"] = {"lights": [li for _n, _p, li in lights]}
    kids = []
    for k, (name, pos, _li) in enumerate(lights):
        m.doc["nodes"].append({"name": f"light_{name}", "translation": pos,
                               "extensions": {"KHR_lights_punctual": {"light": k}}})
        kids.append(len(m.doc["nodes"]) - 1)
    m.doc["nodes"].append({"name": "fire_lights", "children": kids})
    m.doc["scenes"][0]["nodes"].append(len(m.doc["nodes"]) - 1)
    m.used.add("KHR_lights_punctual")
    data = m.to_bytes()
    with atomic_file(out, suffix=".glb") as tmp:
        Path(tmp).write_bytes(data)
    return out
