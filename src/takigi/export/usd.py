"""`takigi export usd BUNDLE -o scene.usda|.usdc|.usdz`: the scene bundle as one USD stage.

What goes in (docs/formats/usd-export.md):
- the bundle's stage, performer and bonfires glb files as UsdGeom Xforms and Meshes (glTF
  node TRS as one matrix xformOp; positions, vertex normals, `st` = (u, 1 - v); one Mesh per
  glTF primitive), their glTF PBR materials as UsdPreviewSurface;
- the performer as UsdSkel: a SkelRoot at the performer node holding a Skeleton whose
  joints are the skin's joint tree (and every node below it, e.g. the fan's ribs, so rigid
  parts follow their node), the skinned meshes bound with jointIndices / jointWeights, and
  the bundle's performance (bundle.json `performance.animation`) as a SkelAnimation with one
  time sample per key, timeCodesPerSecond = the performance's frame rate;
- the costume (`performer.fabric_meshes`): the standard-material fallback of its BTFs
  (takigi.export.gltf.bake_costume + takigi.export.fallback, the same maps as the glTF
  export) as a UsdPreviewSurface (specular workflow) and a MaterialX standard_surface
  network (specular_anisotropy, specular_rotation) on the `mtlx` render context;
- every fire as a UsdLux SphereLight at its flame centre.

Formats: UsdSkel schema ("UsdSkel: Schema Overview", OpenUSD docs), UsdPreviewSurface
specification (OpenUSD docs, "UsdPreviewSurface Specification"), Autodesk Standard Surface
(1.0.1) as defined by MaterialX's stdlib (`mx_roughness_anisotropy`, `tangent_rotate_degree =
360 specular_rotation` turned by `mx_rotate_vector3`, Rodrigues with cross(in, axis)), and
UsdLux (intensity in nits, `inputs:normalize` false). glTF 2.0 specification section 3.7
(node transforms, column-major matrices), 3.7.3 (skins: inverse bind matrices).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pygltflib as g

from takigi.errors import InputError
from takigi.export.fallback import PbrMaps
from takigi.export.images import png_bytes

SUFFIXES = (".usda", ".usdc", ".usdz")
REC709 = np.array([0.2126, 0.7152, 0.0722])
TANGENT_W = "takigi_tangent_w"   # primvar: the glTF TANGENT's w per vertex


def _pxr():
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdShade, UsdSkel, UsdUtils, Vt
    except ImportError as exc:  # pragma: no cover - usd-core is a dependency
        raise InputError("USD export needs usd-core (pip install usd-core, see requirements.lock)") from exc
    return Gf, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdShade, UsdSkel, UsdUtils, Vt


# --------------------------------------------------------------------------- glTF reading
def _load(path: Path) -> g.GLTF2:
    try:
        gl = g.GLTF2().load_binary(str(path))
        blob = gl.binary_blob()
    except Exception as exc:  # pygltflib raises plain exceptions on damaged files
        raise InputError(f"cannot read glTF binary ({exc}); rebuild the bundle", path=path) from exc
    if blob is None:
        raise InputError("the glTF binary has no embedded buffer", path=path)
    return gl


_COMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_DT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}


def accessor(gl: g.GLTF2, index: int, path: Path) -> np.ndarray:
    """(count, components) array of an accessor (byteStride honoured; normalised integer
    weights are left as integers: the caller normalises)."""
    try:
        a = gl.accessors[index]
        v = gl.bufferViews[a.bufferView]
        n, dt = _COMP[a.type], np.dtype(_DT[a.componentType])
        blob = gl.binary_blob()
        start = (v.byteOffset or 0) + (a.byteOffset or 0)
        stride = v.byteStride or n * dt.itemsize
        if start + stride * (a.count - 1) + n * dt.itemsize > len(blob):
            raise ValueError("accessor runs past the buffer")
        rows = np.lib.stride_tricks.as_strided(np.frombuffer(blob, np.uint8, offset=start),
                                               shape=(a.count, n * dt.itemsize), strides=(stride, 1))
        return np.ascontiguousarray(rows).view(dt).reshape(a.count, n)
    except (IndexError, KeyError, ValueError, TypeError) as exc:
        raise InputError(f"accessor {index} is damaged ({exc}); rebuild the bundle", path=path) from exc


def _local_matrix(node: g.Node) -> np.ndarray:
    """The node's local transform, 4 x 4, column-vector convention (M @ p)."""
    if node.matrix:
        return np.asarray(node.matrix, np.float64).reshape(4, 4).T
    t = np.asarray(node.translation or (0, 0, 0), np.float64)
    x, y, z, w = np.asarray(node.rotation or (0, 0, 0, 1), np.float64)
    s = np.asarray(node.scale or (1, 1, 1), np.float64)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = r * s
    m[:3, 3] = t
    return m


def base_color_factor(gl: g.GLTF2, prim: g.Primitive) -> np.ndarray:
    """The primitive's material's baseColorFactor (RGBA; white without a material)."""
    if prim.material is None:
        return np.ones(4)
    pbr = gl.materials[prim.material].pbrMetallicRoughness
    return np.asarray((pbr and pbr.baseColorFactor) or (1.0, 1.0, 1.0, 1.0), np.float64)


def _gf(m: np.ndarray):
    """numpy column-vector 4 x 4 -> Gf.Matrix4d (USD: row vectors, so the transpose)."""
    from pxr import Gf
    return Gf.Matrix4d(*[float(x) for x in np.asarray(m).T.reshape(-1)])


def _slerp(q0: np.ndarray, q1: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of (N, 4) unit quaternions (glTF 2.0 Appendix C)."""
    d = np.sum(q0 * q1, -1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    th = np.arccos(np.clip(d, -1, 1))
    s = np.sin(th)
    small = s < 1e-6
    a = np.where(small, 1 - f, np.sin((1 - f) * th) / np.where(small, 1, s))
    b = np.where(small, f, np.sin(f * th) / np.where(small, 1, s))
    q = a * q0 + b * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def sample_channel(times: np.ndarray, values: np.ndarray, interp: str, at: np.ndarray, rotation: bool) -> np.ndarray:
    """A glTF sampler's value at times `at` (LINEAR: lerp / slerp, STEP), clamped at the ends."""
    k = np.clip(np.searchsorted(times, at, side="right") - 1, 0, len(times) - 1)
    k1 = np.minimum(k + 1, len(times) - 1)
    dt = np.where(k1 > k, times[k1] - times[k], 1.0)
    f = np.clip((at - times[k]) / dt, 0.0, 1.0)[:, None]
    if interp == "STEP":
        return values[k]
    if rotation:
        return _slerp(values[k], values[k1], f)
    return values[k] * (1 - f) + values[k1] * f


# --------------------------------------------------------------------------- the writer
class _Writer:
    def __init__(self, stage, tex_dir: Path, tex_rel: str):
        self.stage = stage
        self.tex_dir = tex_dir
        self.tex_rel = tex_rel
        self.textures: dict[str, str] = {}
        pxr = _pxr()
        self.Gf, self.Sdf, self.Tf, self.Usd, self.UsdGeom, self.UsdLux, self.UsdShade, self.UsdSkel, _, self.Vt = pxr

    def name(self, s: str | None, fallback: str) -> str:
        return self.Tf.MakeValidIdentifier(s or fallback)

    def unique(self, parent: str, name: str) -> str:
        base, k = name, 1
        while self.stage.GetPrimAtPath(f"{parent}/{name}"):
            name = f"{base}_{k}"
            k += 1
        return f"{parent}/{name}"

    def texture_file(self, key: str, png: bytes) -> str:
        """Write a PNG into the texture folder once per key; returns its asset path."""
        if key not in self.textures:
            fname = f"{self.Tf.MakeValidIdentifier(key)}.png"
            (self.tex_dir / fname).write_bytes(png)
            self.textures[key] = f"./{self.tex_rel}/{fname}"
        return self.textures[key]

    # ---- geometry
    def mesh(self, path: str, gl: g.GLTF2, prim: g.Primitive, src: Path, double_sided: bool):
        Vt, UsdGeom = self.Vt, self.UsdGeom
        if prim.mode not in (None, 4):
            raise InputError(f"primitive mode {prim.mode} (only triangles are exported)", path=src)
        at = prim.attributes
        pos = accessor(gl, at.POSITION, src).astype(np.float32)
        idx = (accessor(gl, prim.indices, src)[:, 0].astype(np.int32) if prim.indices is not None
               else np.arange(len(pos), dtype=np.int32))
        if len(idx) % 3 or (len(idx) and (idx.min() < 0 or idx.max() >= len(pos))):
            raise InputError("triangle indices out of range", path=src)
        m = UsdGeom.Mesh.Define(self.stage, path)
        m.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pos))
        m.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(idx) // 3, 3, np.int32)))
        m.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx))
        m.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([pos.min(0), pos.max(0)]).astype(np.float32)))
        m.CreateDoubleSidedAttr(bool(double_sided))
        if at.NORMAL is not None:
            m.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(accessor(gl, at.NORMAL, src).astype(np.float32)))
            m.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        if at.TANGENT is not None:               # the handedness w: B = w N x T = dP/dv (glTF 3.7.2.1)
            tw = np.sign(accessor(gl, at.TANGENT, src)[:, 3]).astype(np.float32)
            UsdGeom.PrimvarsAPI(m).CreatePrimvar(TANGENT_W, self.Sdf.ValueTypeNames.FloatArray,
                                                 UsdGeom.Tokens.vertex).Set(Vt.FloatArray.FromNumpy(np.where(tw == 0, 1, tw)))
        if at.COLOR_0 is not None:               # glTF 3.9.2: base colour = factor x COLOR_0 (x texture)
            c = accessor(gl, at.COLOR_0, src).astype(np.float64)[:, :3]
            ct = gl.accessors[at.COLOR_0].componentType
            if ct != 5126:
                c = c / {5121: 255.0, 5123: 65535.0}[ct]
            m.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex).Set(
                Vt.Vec3fArray.FromNumpy((c * base_color_factor(gl, prim)[:3]).astype(np.float32)))
        if at.TEXCOORD_0 is not None:
            uv = accessor(gl, at.TEXCOORD_0, src).astype(np.float32)
            st = np.stack([uv[:, 0], 1.0 - uv[:, 1]], -1).astype(np.float32)
            UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", self.Sdf.ValueTypeNames.TexCoord2fArray,
                                                 UsdGeom.Tokens.vertex).Set(Vt.Vec2fArray.FromNumpy(st))
        return m

    # ---- materials
    def _reader(self, mat_path: str):
        s = self.UsdShade.Shader.Define(self.stage, f"{mat_path}/st_reader")
        s.CreateIdAttr("UsdPrimvarReader_float2")
        s.CreateInput("varname", self.Sdf.ValueTypeNames.String).Set("st")
        return s.CreateOutput("result", self.Sdf.ValueTypeNames.Float2)

    def _uvtex(self, mat_path: str, name: str, asset: str, st, srgb: bool, scale=None, bias=None):
        T = self.Sdf.ValueTypeNames
        s = self.UsdShade.Shader.Define(self.stage, f"{mat_path}/{name}")
        s.CreateIdAttr("UsdUVTexture")
        s.CreateInput("file", T.Asset).Set(self.Sdf.AssetPath(asset))
        s.CreateInput("st", T.Float2).ConnectToSource(st)
        s.CreateInput("wrapS", T.Token).Set("repeat")
        s.CreateInput("wrapT", T.Token).Set("repeat")
        s.CreateInput("sourceColorSpace", T.Token).Set("sRGB" if srgb else "raw")
        if scale is not None:
            s.CreateInput("scale", T.Float4).Set(self.Gf.Vec4f(*scale))
        if bias is not None:
            s.CreateInput("bias", T.Float4).Set(self.Gf.Vec4f(*bias))
        return s

    def gltf_material(self, path: str, gl: g.GLTF2, mat: g.Material, part: str, vertex_colors: bool = False):
        """A glTF metallic-roughness material as UsdPreviewSurface (base colour factor and
        texture, metallic, roughness, normal texture; the rest is dropped). `vertex_colors`
        (the material is drawn on primitives with COLOR_0): the diffuse colour reads the
        meshes' displayColor (COLOR_0 x factor, Writer.mesh), the factor where a mesh has none."""
        T = self.Sdf.ValueTypeNames
        material = self.UsdShade.Material.Define(self.stage, path)
        ps = self.UsdShade.Shader.Define(self.stage, f"{path}/PreviewSurface")
        ps.CreateIdAttr("UsdPreviewSurface")
        pbr = mat.pbrMetallicRoughness or g.PbrMetallicRoughness()
        f = [float(x) for x in (pbr.baseColorFactor or (1, 1, 1, 1))]
        metal = 1.0 if pbr.metallicFactor is None else float(pbr.metallicFactor)
        rough = 1.0 if pbr.roughnessFactor is None else float(pbr.roughnessFactor)
        ps.CreateInput("metallic", T.Float).Set(metal)
        ps.CreateInput("roughness", T.Float).Set(rough)
        st = None
        if pbr.baseColorTexture is not None:
            st = self._reader(path)
            tex = self._uvtex(path, "base_color", self._image(gl, pbr.baseColorTexture.index, part), st, True,
                              scale=f)
            ps.CreateInput("diffuseColor", T.Color3f).ConnectToSource(tex.ConnectableAPI(), "rgb")
        elif vertex_colors:
            rd = self.UsdShade.Shader.Define(self.stage, f"{path}/display_color")
            rd.CreateIdAttr("UsdPrimvarReader_float3")
            rd.CreateInput("varname", T.String).Set("displayColor")
            rd.CreateInput("fallback", T.Float3).Set(self.Gf.Vec3f(*f[:3]))
            ps.CreateInput("diffuseColor", T.Color3f).ConnectToSource(rd.CreateOutput("result", T.Float3))
        else:
            ps.CreateInput("diffuseColor", T.Color3f).Set(self.Gf.Vec3f(*f[:3]))
        if mat.normalTexture is not None:
            st = st or self._reader(path)
            tex = self._uvtex(path, "normal", self._image(gl, mat.normalTexture.index, part), st, False,
                              scale=(2, 2, 2, 1), bias=(-1, -1, -1, 0))
            ps.CreateInput("normal", T.Normal3f).ConnectToSource(tex.ConnectableAPI(), "rgb")
        material.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
        return material

    def _image(self, gl: g.GLTF2, tex_index: int, part: str) -> str:
        src = Path(part)
        try:
            img = gl.images[gl.textures[tex_index].source]
            v = gl.bufferViews[img.bufferView]
            data = gl.binary_blob()[(v.byteOffset or 0):(v.byteOffset or 0) + v.byteLength]
        except (IndexError, TypeError) as exc:
            raise InputError(f"texture {tex_index} is damaged ({exc}); rebuild the bundle", path=src) from exc
        if not data.startswith(b"\x89PNG"):
            raise InputError(f"texture {tex_index} is not a PNG (takigi writes PNG)", path=src)
        return self.texture_file(f"{src.stem}_{img.name or 'image'}_{tex_index}", data)


# --------------------------------------------------------------------------- the costume
def usd_roughness(p: PbrMaps) -> dict[str, np.ndarray]:
    """The fallback's GGX alphas (KHR_materials_anisotropy: alpha_b = roughness^2 across,
    alpha_t = mix(alpha_b, 1, strength^2) along the direction) as
    - UsdPreviewSurface's isotropic roughness r_iso = (alpha_b alpha_t)^(1/4) (same peak
      height 1 / (pi alpha_b alpha_t) of D),
    - standard_surface's specular_roughness r and specular_anisotropy a, inverting MaterialX's
      mx_roughness_anisotropy (alpha_x = r^2 / sqrt(1 - a), alpha_y = r^2 sqrt(1 - a)):
      r = (alpha_b alpha_t)^(1/4), a = 1 - alpha_b / alpha_t;
    - specular_rotation = (-direction mod pi) / 2 pi: standard_surface turns the tangent
      about N by -360 x rotation degrees (mx_rotate_vector3 is Rodrigues with cross(in, axis),
      i.e. clockwise), the fallback's direction runs from T towards N x T."""
    ab = np.clip(p.roughness.astype(np.float64) ** 2, 1e-8, 1.0)
    s2 = p.anisotropy.astype(np.float64) ** 2
    at = ab + (1.0 - ab) * s2
    r = (ab * at) ** 0.25
    return {"roughness": r, "anisotropy": np.clip(1.0 - ab / at, 0.0, 1.0),
            "rotation": np.mod(-p.direction.astype(np.float64), np.pi) / (2 * np.pi)}


def costume_material(w: _Writer, path: str, p: PbrMaps, mtlx: bool = True):
    """UsdPreviewSurface (outputs:surface) + MaterialX standard_surface (outputs:mtlx:surface,
    unless `mtlx` is False)."""
    from takigi.export.fallback import specular_color_encoding
    T = w.Sdf.ValueTypeNames
    rr = usd_roughness(p)
    spec, spec_factor = specular_color_encoding(p.specular_color.astype(np.float64))
    f0_max = float(spec_factor) * 0.04
    files = {
        "base_color": w.texture_file("takigi_costume_basecolor", png_bytes(p.base_color, 8, srgb=True)),
        "specular_color": w.texture_file("takigi_costume_specular_color", png_bytes(spec, 8, srgb=True)),
        "roughness": w.texture_file("takigi_costume_roughness", png_bytes(rr["roughness"], 8)),
        "anisotropy": w.texture_file("takigi_costume_anisotropy", png_bytes(rr["anisotropy"], 8)),
        "rotation": w.texture_file("takigi_costume_rotation", png_bytes(rr["rotation"] * 2.0, 8)),
        # USD's tangent frame is (dP/ds, dP/dt) with t = 1 - v: the fallback's y (along dP/dv) flips
        "normal": w.texture_file("takigi_costume_normal", png_bytes(p.normal * (0.5, -0.5, 0.5) + 0.5, 8)),
    }
    material = w.UsdShade.Material.Define(w.stage, path)
    # UsdPreviewSurface, specular workflow: specularColor = F0 (texture F0 / max F0, scale max F0)
    ps = w.UsdShade.Shader.Define(w.stage, f"{path}/PreviewSurface")
    ps.CreateIdAttr("UsdPreviewSurface")
    ps.CreateInput("useSpecularWorkflow", T.Int).Set(1)
    st = w._reader(path)
    bc = w._uvtex(path, "base_color", files["base_color"], st, True)
    sc = w._uvtex(path, "specular_color", files["specular_color"], st, True, scale=(f0_max, f0_max, f0_max, 1))
    ro = w._uvtex(path, "roughness", files["roughness"], st, False)
    nm = w._uvtex(path, "normal", files["normal"], st, False, scale=(2, 2, 2, 1), bias=(-1, -1, -1, 0))
    ps.CreateInput("diffuseColor", T.Color3f).ConnectToSource(bc.ConnectableAPI(), "rgb")
    ps.CreateInput("specularColor", T.Color3f).ConnectToSource(sc.ConnectableAPI(), "rgb")
    ps.CreateInput("roughness", T.Float).ConnectToSource(ro.ConnectableAPI(), "r")
    ps.CreateInput("normal", T.Normal3f).ConnectToSource(nm.ConnectableAPI(), "rgb")
    material.CreateSurfaceOutput().ConnectToSource(ps.ConnectableAPI(), "surface")
    if not mtlx:
        return material
    # MaterialX standard_surface; specular_IOR such that ((n - 1) / (n + 1))^2 = max F0 and
    # specular_color = F0 / max F0, so the normal-incidence reflectance is F0 per channel
    g = w.UsdShade.NodeGraph.Define(w.stage, f"{path}/mtlx")
    gp = f"{path}/mtlx"

    def image(name, key, kind, colorspace):
        s = w.UsdShade.Shader.Define(w.stage, f"{gp}/{name}")
        s.CreateIdAttr(f"ND_image_{kind}")
        fi = s.CreateInput("file", T.Asset)
        fi.Set(w.Sdf.AssetPath(files[key]))
        if colorspace:
            fi.GetAttr().SetColorSpace(colorspace)
        return s.CreateOutput("out", {"color3": T.Color3f, "float": T.Float, "vector3": T.Float3}[kind])

    ss = w.UsdShade.Shader.Define(w.stage, f"{gp}/standard_surface")
    ss.CreateIdAttr("ND_standard_surface_surfaceshader")
    sq = np.sqrt(min(max(f0_max, 1e-6), 0.99))
    ss.CreateInput("base", T.Float).Set(1.0)
    ss.CreateInput("metalness", T.Float).Set(0.0)
    ss.CreateInput("specular", T.Float).Set(1.0)
    ss.CreateInput("specular_IOR", T.Float).Set(float((1 + sq) / (1 - sq)))
    ss.CreateInput("base_color", T.Color3f).ConnectToSource(image("base_color", "base_color", "color3", "srgb_texture"))
    ss.CreateInput("specular_color", T.Color3f).ConnectToSource(
        image("specular_color", "specular_color", "color3", "srgb_texture"))
    ss.CreateInput("specular_roughness", T.Float).ConnectToSource(image("roughness", "roughness", "float", None))
    ss.CreateInput("specular_anisotropy", T.Float).ConnectToSource(image("anisotropy", "anisotropy", "float", None))
    # the rotation texture holds 2 x rotation0 (rotation0 < 0.5: the direction is an axis),
    # rotation0 for a right-handed tangent frame (w = +1); where the mesh's frame is mirrored
    # (w = -1: N x T = -dP/dv) the angle from T changes sign: rotation = (w x rotation0) mod 0.5
    def node(name, kind, **inputs):
        s = w.UsdShade.Shader.Define(w.stage, f"{gp}/{name}")
        s.CreateIdAttr(kind)
        for k, v in inputs.items():
            typ = T.String if isinstance(v, str) else T.Float
            if isinstance(v, (int, float, str)):
                s.CreateInput(k, typ).Set(v)
            else:
                s.CreateInput(k, T.Float).ConnectToSource(v)
        return s.CreateOutput("out", T.Float)
    rot0 = node("rotation0", "ND_multiply_float", in1=image("rotation_x2", "rotation", "float", None), in2=0.5)
    hand = node("tangent_w", "ND_geompropvalue_float", geomprop=TANGENT_W, default=1.0)
    signed = node("rotation_signed", "ND_multiply_float", in1=rot0, in2=hand)
    rot = node("rotation", "ND_modulo_float", in1=signed, in2=0.5)
    ss.CreateInput("specular_rotation", T.Float).ConnectToSource(rot)
    nimg = image("normal_tex", "normal", "vector3", None)
    nmap = w.UsdShade.Shader.Define(w.stage, f"{gp}/normalmap")
    nmap.CreateIdAttr("ND_normalmap_float")
    nmap.CreateInput("in", T.Float3).ConnectToSource(nimg)
    ss.CreateInput("normal", T.Float3).ConnectToSource(nmap.CreateOutput("out", T.Float3))
    out = g.CreateOutput("surface", T.Token)
    out.ConnectToSource(ss.CreateOutput("out", T.Token))
    material.CreateSurfaceOutput("mtlx").ConnectToSource(out)
    return material


# --------------------------------------------------------------------------- the parts
def _children_of(gl: g.GLTF2) -> dict[int, int]:
    parent = {}
    for i, n in enumerate(gl.nodes):
        for c in n.children or []:
            parent[c] = i
    return parent


def _write_part(w: _Writer, gl: g.GLTF2, src: Path, parent_path: str, part: str, looks: str,
                override: dict[int, object], anim: dict | None, fps: float, node_anim: dict | None = None) -> dict:
    """One glb's scene under `parent_path`. `anim`: the skeleton's animation (a SkelAnimation);
    `node_anim`: an animation of plain nodes (their xformOps time-sampled, write_node_ops).
    Returns {'skeleton': path or None, 'meshes': {name: [paths]}}."""
    UsdGeom, UsdSkel, Vt = w.UsdGeom, w.UsdSkel, w.Vt
    animated = node_channels(node_anim, gl, src) if node_anim is not None else {}
    mats = {}

    coloured = {pr.material for m in gl.meshes for pr in m.primitives if pr.attributes.COLOR_0 is not None}

    def material(i):
        if i in override:
            return override[i]
        if i not in mats:
            m = gl.materials[i]
            mats[i] = w.gltf_material(w.unique(looks, w.name(f"{part}_{m.name}", f"{part}_material_{i}")), gl, m,
                                      str(src), vertex_colors=i in coloured)
        return mats[i]

    skin = gl.skins[0] if gl.skins else None
    if gl.skins and len(gl.skins) > 1:
        raise InputError("more than one skin (takigi writes one)", path=src)
    parent = _children_of(gl)
    joint_set: list[int] = []
    skel_root_node = None
    if skin is not None:
        root_joint = skin.skeleton if skin.skeleton is not None else skin.joints[0]
        skel_root_node = parent.get(root_joint)
        order = [root_joint]                       # depth first: parents before children
        k = 0
        while k < len(order):
            order[k + 1:k + 1] = [c for c in (gl.nodes[order[k]].children or []) if gl.nodes[c].skin is None]
            k += 1
        joint_set = order
        skinned = [i for i, n in enumerate(gl.nodes) if n.skin is not None]
        if skel_root_node is None or any(parent.get(i) != skel_root_node for i in skinned):
            raise InputError("the skinned meshes and the skeleton root must be children of one node "
                             "(the performer node, as takigi writes)", path=src)
        missing = set(skin.joints) - set(joint_set)
        if missing:
            raise InputError(f"skin joints {sorted(missing)} are not below the skeleton root", path=src)
    jidx = {n: i for i, n in enumerate(joint_set)}
    names = {}
    for n in joint_set:
        p = parent.get(n)
        tok = w.name(gl.nodes[n].name, f"joint_{n}")
        names[n] = tok if p not in jidx else f"{names[p]}/{tok}"
    out = {"skeleton": None, "meshes": {}}

    def node_prim(i, ppath, xform=True):
        nd = gl.nodes[i]
        path = w.unique(ppath, w.name(nd.name, f"node_{i}"))
        is_skel_root = skin is not None and i == skel_root_node
        # a Mesh prim only for a leaf: a Gprim may not have Gprim descendants (UsdGeom encapsulation)
        if (nd.mesh is not None and len(gl.meshes[nd.mesh].primitives) == 1 and not is_skel_root and nd.skin is None
                and not nd.children):
            prim = write_mesh(gl.meshes[nd.mesh], path, single=True)
        else:
            prim = (UsdSkel.Root if is_skel_root else UsdGeom.Xform).Define(w.stage, path)
            if nd.mesh is not None:
                write_mesh(gl.meshes[nd.mesh], path, single=False)
        if xform and nd.skin is None and i in animated:
            write_node_ops(w, UsdGeom.Xformable(prim), nd, animated[i], fps)
        elif xform and nd.skin is None:
            UsdGeom.Xformable(prim).AddTransformOp().Set(_gf(_local_matrix(nd)))
        if is_skel_root:
            write_skeleton(path)
        for c in nd.children or []:
            if c in jidx or gl.nodes[c].skin is not None:
                continue                           # joints and skinned meshes: write_skeleton
            node_prim(c, path)
        return prim

    def write_mesh(mesh, path, single):
        paths = []
        for k, pr in enumerate(mesh.primitives):
            mpath = path if single else w.unique(path, w.name(f"{mesh.name}_{k}" if len(mesh.primitives) > 1 else mesh.name, "mesh"))
            ds = pr.material is not None and bool(gl.materials[pr.material].doubleSided)
            m = w.mesh(mpath, gl, pr, src, ds or (pr.material in override))
            if pr.material is not None:
                w.UsdShade.MaterialBindingAPI.Apply(m.GetPrim()).Bind(material(pr.material))
            paths.append((m, pr))
        out["meshes"].setdefault(mesh.name, []).extend(p for p, _ in paths)
        return paths[0][0] if single else None

    def write_skeleton(root_path):
        local = np.stack([_local_matrix(gl.nodes[n]) for n in joint_set])
        world = np.empty_like(local)
        for k, n in enumerate(joint_set):
            p = parent.get(n)
            world[k] = local[k] if p not in jidx else world[jidx[p]] @ local[k]
        bind = world.copy()
        ibm = accessor(gl, skin.inverseBindMatrices, src).reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)
        for k, n in enumerate(skin.joints):
            bind[jidx[n]] = np.linalg.inv(ibm[k])
        skel = UsdSkel.Skeleton.Define(w.stage, f"{root_path}/Skeleton")
        tokens = [names[n] for n in joint_set]
        skel.CreateJointsAttr(tokens)
        skel.CreateJointNamesAttr([gl.nodes[n].name or f"joint_{n}" for n in joint_set])
        skel.CreateBindTransformsAttr(w.Vt.Matrix4dArray([_gf(m) for m in bind]))
        skel.CreateRestTransformsAttr(w.Vt.Matrix4dArray([_gf(m) for m in local]))
        binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
        out["skeleton"] = skel.GetPath()
        if anim is not None:
            a = write_animation(f"{root_path}/Skeleton/{w.name(anim['name'], 'animation')}", tokens, local)
            binding.CreateAnimationSourceRel().SetTargets([a.GetPath()])
        rb = UsdSkel.BindingAPI.Apply(w.stage.GetPrimAtPath(root_path))
        rb.CreateSkeletonRel().SetTargets([skel.GetPath()])
        # skinned meshes: children of the skeleton's parent node that carry the skin
        remap = np.array([jidx[n] for n in skin.joints], np.int32)
        for c in gl.nodes[skel_root_node].children or []:
            nd = gl.nodes[c]
            if nd.skin is None or nd.mesh is None:
                continue
            for m, pr in _mesh_prims(nd, c, root_path):
                if pr.attributes.JOINTS_0 is None or pr.attributes.WEIGHTS_0 is None:
                    raise InputError(f"skinned mesh {nd.name!r} has no JOINTS_0 / WEIGHTS_0", path=src)
                j = accessor(gl, pr.attributes.JOINTS_0, src).astype(np.int64)
                wt = accessor(gl, pr.attributes.WEIGHTS_0, src).astype(np.float64)
                ct = gl.accessors[pr.attributes.WEIGHTS_0].componentType
                if ct != 5126:
                    wt = wt / {5121: 255.0, 5123: 65535.0}[ct]
                if j.max() >= len(remap):
                    raise InputError("JOINTS_0 names a joint the skin does not have", path=src)
                wt = wt / np.maximum(wt.sum(1, keepdims=True), 1e-12)
                bapi = UsdSkel.BindingAPI.Apply(m.GetPrim())
                bapi.CreateJointIndicesPrimvar(False, 4).Set(Vt.IntArray.FromNumpy(remap[j].reshape(-1).astype(np.int32)))
                bapi.CreateJointWeightsPrimvar(False, 4).Set(Vt.FloatArray.FromNumpy(wt.reshape(-1).astype(np.float32)))
                bapi.CreateGeomBindTransformAttr(w.Gf.Matrix4d(1.0))
                bapi.CreateSkeletonRel().SetTargets([skel.GetPath()])
        # rigid meshes on joint nodes (the fan's ribs): bound whole to their own joint
        for n in joint_set:
            nd = gl.nodes[n]
            if nd.mesh is None:
                continue
            for m, _pr in _mesh_prims(nd, n, root_path):
                bapi = UsdSkel.BindingAPI.Apply(m.GetPrim())
                bapi.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([jidx[n]]))
                bapi.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
                bapi.CreateGeomBindTransformAttr(_gf(world[jidx[n]]))
                bapi.CreateSkeletonRel().SetTargets([skel.GetPath()])

    def _mesh_prims(nd, i, root_path):
        return write_mesh_all(gl.meshes[nd.mesh], w.unique(root_path, w.name(nd.name, f"node_{i}")))

    def write_mesh_all(mesh, path):
        if len(mesh.primitives) == 1:
            write_mesh(mesh, path, single=True)
            return [(w.UsdGeom.Mesh(w.stage.GetPrimAtPath(path)), mesh.primitives[0])]
        w.UsdGeom.Xform.Define(w.stage, path)
        res = []
        for k, pr in enumerate(mesh.primitives):
            sub = g.Mesh(name=f"{mesh.name}_{k}", primitives=[pr])
            p2 = w.unique(path, w.name(sub.name, "mesh"))
            write_mesh(sub, p2, single=True)
            res.append((w.UsdGeom.Mesh(w.stage.GetPrimAtPath(p2)), pr))
        return res

    def write_animation(path, tokens, local):
        a = UsdSkel.Animation.Define(w.stage, path)
        a.CreateJointsAttr(tokens)
        keys = anim["times"]
        J = len(tokens)
        rest_t = local[:, :3, 3]
        rest_r = np.stack([_mat_quat(m[:3, :3] / np.linalg.norm(m[:3, :3], axis=0)) for m in local])
        rest_s = np.linalg.norm(local[:, :3, :3], axis=1)
        tr = np.broadcast_to(rest_t, (len(keys), J, 3)).copy()
        ro = np.broadcast_to(rest_r, (len(keys), J, 4)).copy()
        sc = np.broadcast_to(rest_s, (len(keys), J, 3)).copy()
        for node, pathname, times, values, interp in anim["channels"]:
            if node not in jidx:
                raise InputError(f"animation {anim['name']!r} moves node {gl.nodes[node].name!r}, not a joint "
                                 "(only skeleton animation is exported)", path=src)
            v = sample_channel(times, values, interp, keys, pathname == "rotation")
            {"translation": tr, "rotation": ro, "scale": sc}[pathname][:, jidx[node]] = v
        ta, ra, sa = a.CreateTranslationsAttr(), a.CreateRotationsAttr(), a.CreateScalesAttr()
        for f, t in enumerate(keys):
            tc = w.Usd.TimeCode(time_code(t, fps))
            ta.Set(Vt.Vec3fArray.FromNumpy(tr[f].astype(np.float32)), tc)
            ra.Set(Vt.QuatfArray.FromNumpy(ro[f].astype(np.float32)), tc)   # Gf.Quatf memory: x y z w
            sa.Set(Vt.Vec3hArray.FromNumpy(sc[f].astype(np.float16)), tc)
        return a

    scene = gl.scenes[gl.scene or 0] if gl.scenes else g.Scene(nodes=[])
    for i in scene.nodes or []:
        node_prim(i, parent_path)
    return out


def time_code(t: float, fps: float) -> float:
    """t seconds as a USD time code t x fps, snapped to the whole frame when within 1e-3 of
    one (the glb stores key times as float32 seconds: k / 30 comes back as k - 3e-5 frames)."""
    x = float(t) * fps
    return float(round(x)) if abs(x - round(x)) < 1e-3 else x


def _mat_quat(r: np.ndarray) -> np.ndarray:
    """Rotation matrix -> unit quaternion (x, y, z, w) (Shepperd's method)."""
    tr = np.trace(r)
    if tr > 0:
        s = 2 * np.sqrt(tr + 1)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * np.sqrt(1 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0] * 4
        q[i] = s / 4
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def _animation(gl: g.GLTF2, name: str, src: Path) -> dict:
    anims = [a for a in gl.animations if a.name == name]
    if not anims:
        raise InputError(f"has no animation named {name!r} (bundle.json performance.animation)", path=src)
    an = anims[0]
    chans, times_all = [], []
    for c in an.channels:
        s = an.samplers[c.sampler]
        interp = s.interpolation or "LINEAR"
        if interp not in ("LINEAR", "STEP"):
            raise InputError(f"animation {name!r}: {interp} samplers are not exported (takigi writes LINEAR)", path=src)
        if c.target.path not in ("translation", "rotation", "scale"):
            raise InputError(f"animation {name!r}: {c.target.path} channels are not exported", path=src)
        t = accessor(gl, s.input, src)[:, 0].astype(np.float64)
        v = accessor(gl, s.output, src).astype(np.float64)
        if len(t) != len(v) or not np.all(np.isfinite(t)) or not np.all(np.isfinite(v)) or np.any(np.diff(t) < 0):
            raise InputError(f"animation {name!r}: a sampler's keys are damaged", path=src)
        chans.append((c.target.node, c.target.path, t, v, interp))
        times_all.append(t)
    keys = np.unique(np.concatenate(times_all)) if times_all else np.zeros(1)
    return {"name": name, "channels": chans, "times": keys}


def node_channels(anim: dict, gl: g.GLTF2, src: Path) -> dict[int, dict[str, tuple]]:
    """_animation's channels by node: {node: {path: (times, values, interp)}}. glTF 2.0 section
    3.7.2.1: an animated node has TRS properties, never a matrix."""
    out: dict[int, dict[str, tuple]] = {}
    for node, path, times, values, interp in anim["channels"]:
        if gl.nodes[node].matrix:
            raise InputError(f"animation {anim['name']!r} moves node {gl.nodes[node].name!r}, which has a matrix "
                             "(glTF 2.0 3.7.2.1: animated nodes use TRS)", path=src)
        out.setdefault(node, {})[path] = (times, values, interp)
    return out


def well_conditioned_quat(q: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w) normalised in float64, the real part of the small
    rotations recomputed from the imaginary part: USD's orient op takes the angle from the real
    part (2 acos w), which a float32 w near 1 leaves coarse (w = 0.99999994 reads as 6.9e-4
    rad where the rotation is 6.4e-4; glTF's matrix, built from x y z, has it right)."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    v2 = np.sum(q[:, :3] ** 2, axis=-1)
    small = np.abs(q[:, 3]) > 0.5
    q[small, 3] = np.sign(q[small, 3]) * np.sqrt(1.0 - v2[small])
    return q


def write_node_ops(w: _Writer, xf, nd: g.Node, channels: dict[str, tuple], fps: float) -> None:
    """An animated glTF node as USD's translate, orient, scale ops (xformOpOrder T R S: p' =
    T R S p, glTF 2.0 section 3.7.2.1). A channel's keys become the op's time samples (time
    code = t x fps; USD interpolates linearly between samples, glTF LINEAR lerps; rotations
    are quaternions, which USD slerps); a property without a channel keeps the node's value."""
    Gf, Usd = w.Gf, w.Usd
    rest = {"translation": nd.translation or [0.0, 0.0, 0.0], "rotation": nd.rotation or [0.0, 0.0, 0.0, 1.0],
            "scale": nd.scale or [1.0, 1.0, 1.0]}
    P = w.UsdGeom.XformOp.PrecisionDouble
    ops = {"translation": xf.AddTranslateOp(P), "rotation": xf.AddOrientOp(P), "scale": xf.AddScaleOp(P)}

    def value(path, v):
        v = [float(x) for x in v]
        return Gf.Quatd(v[3], v[0], v[1], v[2]) if path == "rotation" else Gf.Vec3d(*v)   # Quatd(real, i, j, k)

    for path, op in ops.items():
        if path not in channels:
            op.Set(value(path, rest[path]))
            continue
        times, values, interp = channels[path]
        if path == "rotation":
            values = well_conditioned_quat(values)
        if interp == "STEP":
            raise InputError(f"node {nd.name!r}: STEP channels are not exported as node animation")
        for t, v in zip(times, values):
            op.Set(value(path, v), Usd.TimeCode(time_code(t, fps)))


# --------------------------------------------------------------------------- lights
def flicker(fire: dict, f: dict, t: np.ndarray) -> np.ndarray:
    """The fire's flicker s(t) (docs/formats/lights.md section 3, "signal(t)": periodic with
    loop_s, linear between samples at sample_rate_hz)."""
    sig = np.asarray(f["signal"], np.float64)
    x = np.mod(t, float(fire["loop_s"])) * float(fire["sample_rate_hz"])
    i = np.floor(x).astype(np.int64) % len(sig)
    fr = x - np.floor(x)
    return (1 - fr) * sig[i] + fr * sig[(i + 1) % len(sig)]


def write_lights(w: _Writer, root: Path, doc: dict, parent: str, span_s: tuple[float, float] | None = None,
                 fps: float = 24.0) -> list[str]:
    """One UsdLux SphereLight per fire at its flame centre: radius = the fire's
    `sphere_radius_m` (lights/fire.json), colour = mean intensity_w_sr normalised to its
    largest channel, intensity (nits) such that the luminous intensity pi r^2 L matches the
    glTF export's candela (683 lm/W x Rec.709 luminance of intensity_w_sr). With `span_s`
    (seconds), the flicker as intensity time samples, one at each of the signal's samples
    in the span (USD's linear interpolation between them is the signal's own), time code =
    t x fps; the default value stays the mean."""
    import json
    from takigi.export.gltf import fire_lights
    lights = fire_lights(root, doc)
    fire = json.loads((root / doc["lights"]["fire"]["path"]).read_text())
    radius = {f["name"]: float(f.get("sphere_radius_m") or 0.25) for f in fire["fires"]}
    w.UsdGeom.Scope.Define(w.stage, parent)
    paths = []
    for name, pos, li in lights:
        r = radius.get(name, 0.25)
        light = w.UsdLux.SphereLight.Define(w.stage, f"{parent}/{w.name('light_' + name, 'light')}")
        color = np.asarray(li["color"], np.float64)
        light.CreateColorAttr(w.Gf.Vec3f(*[float(c) for c in color]))
        mean = float(li["intensity"] / (float(color @ REC709) * np.pi * r * r))
        ia = light.CreateIntensityAttr(mean)
        src = next((f for f in fire["fires"] if f["name"] == name), None)
        if span_s is not None and src is not None and src.get("signal"):
            rate = float(fire["sample_rate_hz"])
            t = np.arange(np.floor(span_s[0] * rate), np.ceil(span_s[1] * rate) + 1) / rate
            for tk, sk in zip(t, flicker(fire, src, t)):
                ia.Set(mean * float(sk), w.Usd.TimeCode(float(tk) * fps))
        light.CreateRadiusAttr(r)
        light.CreateNormalizeAttr(False)
        light.AddTranslateOp().Set(w.Gf.Vec3d(*pos))
        paths.append(str(light.GetPath()))
    return paths


# --------------------------------------------------------------------------- export
def _check_out(out: Path, root: Path) -> None:
    if out.suffix.lower() not in SUFFIXES:
        raise InputError("the output must end in .usda, .usdc or .usdz", path=out, entry="-o")
    if out.resolve().is_relative_to(root.resolve()):
        raise InputError("the output must not lie inside the bundle", path=out, entry="-o")
    if out.is_dir():
        raise InputError("the output is a directory", path=out, entry="-o")
    tdir = texture_dir(out)
    if out.suffix.lower() != ".usdz" and tdir.exists() and (
            not tdir.is_dir() or any(p.suffix != ".png" or p.is_dir() for p in tdir.iterdir())):
        raise InputError("the texture folder beside the output holds other files than an earlier export's "
                         "PNGs; move it or choose another -o", path=tdir, entry="-o")


def texture_dir(out: Path) -> Path:
    """Where a .usda / .usdc's textures go: `<stem>_textures/` beside it (a .usdz packs them)."""
    return out.with_name(out.stem + "_textures")


def export_usd(bundle: str | os.PathLike, out: str | os.PathLike, mtlx: bool = True) -> Path:
    """Write the bundle as a USD stage at `out` (.usda, .usdc or .usdz). Everything is built
    in a temporary folder beside `out` and moved into place at the end (the texture folder
    first, then the layer), so a bad bundle writes nothing: InputError. `mtlx=False` leaves
    out the MaterialX network (a usd-core stage without it passes every validator)."""
    import json
    from takigi.export.gltf import bake_costume
    from takigi.scene.bundle import validate_bundle
    _Gf, Sdf, _Tf, Usd, UsdGeom, _UsdLux, _UsdShade, _UsdSkel, UsdUtils, _Vt = _pxr()
    root = Path(bundle)
    if root.is_file() and root.name == "bundle.json":
        root = root.parent
    out = Path(out)
    _check_out(out, root)
    doc = validate_bundle(root)
    perf = doc.get("performance")
    fps = float(perf["frame_rate_hz"]) if perf else 24.0
    parts = {k: _load(root / doc[k]["gltf"]) for k in ("stage", "performer", "bonfires")}
    costume_maps = bake_costume(root, doc)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        usdz = out.suffix.lower() == ".usdz"
        tex_rel = "textures" if usdz else texture_dir(out).name
        (work / tex_rel).mkdir()
        layer_path = work / (out.stem + (".usdc" if usdz else out.suffix.lower()))
        stage = Usd.Stage.CreateNew(str(layer_path))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        w = _Writer(stage, work / tex_rel, tex_rel)
        top = UsdGeom.Xform.Define(stage, "/takigi")
        stage.SetDefaultPrim(top.GetPrim())
        stage.GetRootLayer().documentation = ("takigi scene bundle " + root.name +
                                              " (takigi export usd, docs/formats/usd-export.md)")
        looks = "/takigi/Looks"
        UsdGeom.Scope.Define(stage, looks)
        costume = costume_material(w, f"{looks}/takigi_costume", costume_maps, mtlx=mtlx)
        perf_gl = parts["performer"]
        fabric = set(doc["performer"].get("fabric_meshes", []))
        mesh_names = {m.name for m in perf_gl.meshes}
        if fabric - mesh_names:
            raise InputError(f"fabric meshes {sorted(fabric - mesh_names)} are not in {doc['performer']['gltf']}",
                             path=root / "bundle.json", entry="performer.fabric_meshes")
        override = {pr.material: None for m in perf_gl.meshes if m.name in fabric for pr in m.primitives}
        shared = {pr.material for m in perf_gl.meshes if m.name not in fabric for pr in m.primitives}
        if set(override) & shared:
            raise InputError("a fabric mesh shares its material with a non-fabric mesh", path=root / doc["performer"]["gltf"])
        override = {k: costume for k in override}
        anim = None
        if perf:
            anim = _animation(perf_gl, perf["animation"], root / doc["performer"]["gltf"])
            stage.SetTimeCodesPerSecond(fps)
            stage.SetFramesPerSecond(fps)
            stage.SetStartTimeCode(time_code(anim["times"][0], fps))
            stage.SetEndTimeCode(time_code(anim["times"][-1], fps))
        for key in ("stage", "performer", "bonfires"):
            UsdGeom.Xform.Define(stage, f"/takigi/{key}")
            _write_part(w, parts[key], root / doc[key]["gltf"], f"/takigi/{key}", key, looks,
                        override if key == "performer" else {}, anim if key == "performer" else None, fps)
        if doc.get("musicians"):   # the hayashi, chorus and koken: rigid parts on animated nodes
            src = root / doc["musicians"]["gltf"]
            mus_gl = _load(src)
            mus_anim = _animation(mus_gl, doc["musicians"]["animation"], src)
            UsdGeom.Xform.Define(stage, "/takigi/musicians")
            _write_part(w, mus_gl, src, "/takigi/musicians", "musicians", looks, {}, None, fps, node_anim=mus_anim)
            end = time_code(mus_anim["times"][-1], fps)
            if not perf:
                stage.SetTimeCodesPerSecond(fps)
                stage.SetFramesPerSecond(fps)
                stage.SetStartTimeCode(time_code(mus_anim["times"][0], fps))
            stage.SetEndTimeCode(max(end, stage.GetEndTimeCode()) if perf else end)
        span = (float(anim["times"][0]), float(anim["times"][-1])) if anim is not None else None
        write_lights(w, root, doc, "/takigi/fire_lights", span, fps)
        stage.GetRootLayer().customLayerData = {"takigi": {"bundle": root.name, "format": "takigi-usd-export",
                                                           "version": 1, "provenance": json.dumps(
                                                               doc.get("provenance") or {})[:500]}}
        stage.GetRootLayer().Save()
        del stage
        if usdz:
            pkg = work / out.name
            if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(layer_path)), str(pkg)):
                raise RuntimeError("UsdUtils.CreateNewUsdzPackage failed")
            os.replace(pkg, out)
        else:
            tdir = texture_dir(out)
            if tdir.exists():
                shutil.rmtree(tdir)
            os.replace(work / tex_rel, tdir)
            os.replace(layer_path, out)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out


# --------------------------------------------------------------------------- checking
def check_usd(path: str | os.PathLike) -> list[tuple[str, str]]:
    """usdchecker's default run (OpenUSD pxr/usdValidation/bin/usdchecker: every registered
    validator but RootPackageValidator, no variants) on the stage at `path`, as
    [(severity, message)] with severity 'error', 'warning' or 'info'. usd-core's wheel has
    the validators but not the usdchecker binary."""
    from pxr import Usd, UsdValidation
    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise InputError("USD cannot open the file", path=path)
    reg = UsdValidation.ValidationRegistry()
    names = [m.name for m in reg.GetAllValidatorMetadata() if m.name != "usdUtilsValidators:RootPackageValidator"]
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadValidatorsByName(names))
    kinds = {UsdValidation.ValidationErrorType.Error: "error", UsdValidation.ValidationErrorType.Warn: "warning"}
    return [(kinds.get(e.GetType(), "info"), e.GetErrorAsString()) for e in ctx.Validate(stage)]
