"""Path-traced reflectance factors of a woven swatch (Mitsuba 3, `scalar_rgb`), the
independent virtual gonioreflectometer (docs/capture.md, "The path-traced
gonioreflectometer").

Scene (units: texels, sample frame, takigi.sim.weave_geometry):

- the swatch's meshes, one Mitsuba mesh per (BSDF, region class), with their smooth
  vertex normals; a backing plane below them;
- one **directional emitter** per light direction l (propagating along -l, irradiance
  E = 1 on a plane facing it); moved between renders, the scene is built once;
- an **orthographic camera** looking down -z at the swatch: film `size` x `size` pixels
  over [0, size]^2, one pixel per texel, box pixel filter (each pixel the mean radiance
  over its texel's footprint), stratified (jittered) pixel samples;
- the `path` integrator (unidirectional path tracing with next-event estimation, Veach
  1997 ch. 10; Pharr, Jakob & Humphreys, *PBRT* 4th ed. ch. 13): shadowing, masking and
  inter-reflection between yarns up to `max_depth` bounces, no Russian roulette
  (rr_depth = max_depth, so the estimate's noise is the pixel footprint's and the
  bounces' sampling only).

Reflectance factor (docs/conventions.md): R = pi L / E, the radiance towards the camera
over that of a white Lambertian diffuser lit at normal incidence by the same source
(L_white = E / pi). A white Lambertian plane therefore reads cos(theta_i) exactly;
`lambert_plane` builds that check scene.

BSDFs (`BSDFS`): gold leaf a rough conductor (Mitsuba `roughconductor`, gold's complex
index of refraction 'Au', Beckmann alpha 0.10); silk a rough dielectric-coated diffuse
(`roughplastic`, Beckmann alpha 0.25, ior 1.55; Weidlich & Wilkie 2007 as implemented by
Mitsuba) with coloured diffuse reflectance; the backing `diffuse`.
"""

from __future__ import annotations

import numpy as np

from takigi.errors import InputError

VARIANT = "scalar_rgb"

_SILK = {"silk_red": (0.42, 0.05, 0.06), "silk_green": (0.05, 0.24, 0.12), "silk_ivory": (0.62, 0.58, 0.46)}
BSDFS: dict[str, dict] = {
    "gold": {"type": "roughconductor", "material": "Au", "distribution": "beckmann", "alpha": 0.10},
    **{k: {"type": "roughplastic", "distribution": "beckmann", "alpha": 0.25, "int_ior": 1.55,
           "diffuse_reflectance": {"type": "rgb", "value": list(c)}} for k, c in _SILK.items()},
    **{"backing_" + k[5:]: {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5 * x for x in c]}}
       for k, c in _SILK.items()},
    "white": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}},
}


def mitsuba():
    """The mitsuba module with the scalar_rgb variant set (an InputError if it is missing)."""
    try:
        import mitsuba as mi
    except ImportError:
        raise InputError("the path-traced renderer needs Mitsuba 3: pip install mitsuba (pinned in "
                         "requirements.lock)", entry="--renderer") from None
    if mi.variant() != VARIANT:
        mi.set_variant(VARIANT)
    return mi


def _mesh(mi, name, vertices, faces, normals, texcoords, bsdf):
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    m = mi.Mesh(name, len(vertices), len(faces), props, has_vertex_normals=normals is not None,
                has_vertex_texcoords=texcoords is not None)
    p = mi.traverse(m)
    fl, ui = type(p["vertex_positions"]), type(p["faces"])
    p["vertex_positions"] = fl(np.ascontiguousarray(vertices, np.float32).ravel())
    p["faces"] = ui(np.ascontiguousarray(faces, np.uint32).ravel())
    if normals is not None:
        p["vertex_normals"] = fl(np.ascontiguousarray(normals, np.float32).ravel())
    if texcoords is not None:
        p["vertex_texcoords"] = fl(np.ascontiguousarray(texcoords, np.float32).ravel())
    p.update()
    return m


class SwatchRenderer:
    """A Mitsuba scene of a WeaveScene, rendered light by light (module docstring).

    spp: pixel samples per texel (rounded up to a square: stratified sampling);
    max_depth: longest path (bounces + 1)."""

    def __init__(self, weave, spp: int = 64, max_depth: int = 6):
        mi = mitsuba()
        if int(spp) != spp or spp < 1:
            raise InputError(f"must be a whole number >= 1, got {spp}", entry="spp")
        if int(max_depth) != max_depth or max_depth < 1:
            raise InputError(f"must be a whole number >= 1, got {max_depth}", entry="max_depth")
        self.mi = mi
        self.weave = weave
        self.size = n = int(weave.size)
        self.spp = int(np.ceil(np.sqrt(spp))) ** 2
        t4 = mi.ScalarTransform4f
        c = n / 2.0
        top = 20.0
        scene = {"type": "scene",
                 "integrator": {"type": "path", "max_depth": int(max_depth), "rr_depth": int(max_depth)},
                 "sensor": {"type": "orthographic",
                            "to_world": t4().look_at(origin=[c, c, top], target=[c, c, 0.0], up=[0.0, 1.0, 0.0])
                            @ t4().scale([c, c, 1.0]),
                            "film": {"type": "hdrfilm", "width": n, "height": n, "rfilter": {"type": "box"},
                                     "pixel_format": "rgb", "component_format": "float32"},
                            "sampler": {"type": "stratified", "sample_count": self.spp, "jitter": True}},
                 "light": {"type": "directional", "direction": [0.0, 0.0, -1.0],
                           "irradiance": {"type": "rgb", "value": 1.0}}}
        self.classes: dict[str, int] = {}
        groups: dict[tuple[str, int], list] = {}
        for p in weave.parts:
            groups.setdefault((p.material, p.region_class), []).append(p)
        for gi, ((material, rc), parts) in enumerate(sorted(groups.items())):
            offs = np.cumsum([0] + [len(p.vertices) for p in parts])[:-1]
            name = f"g{gi}_{material}_{rc}"
            scene[name] = _mesh(mi, name, np.concatenate([p.vertices for p in parts]),
                                np.concatenate([p.faces + o for p, o in zip(parts, offs)]),
                                np.concatenate([p.normals for p in parts]),
                                np.concatenate([p.texcoords for p in parts]), self._bsdf(material))
            self.classes[name] = rc
        far = n + 4 * weave.margin + 100.0
        z = weave.backing_z
        scene["backing"] = _mesh(mi, "backing",
                                 np.array([[-far, -far, z], [far, -far, z], [far, far, z], [-far, far, z]]),
                                 np.array([[0, 1, 2], [0, 2, 3]]), None, None, self._bsdf(weave.backing_material))
        self.classes["backing"] = 0
        self.scene = mi.load_dict(scene)
        self.params = mi.traverse(self.scene)

    def _bsdf(self, name: str) -> dict:
        if name in self.weave.bsdfs:
            return self.weave.bsdfs[name]
        if name not in BSDFS:
            raise InputError(f"no BSDF {name!r}; known: {', '.join(sorted(BSDFS))}", entry="material")
        return BSDFS[name]

    def _set_light(self, light_dir) -> None:
        d = -np.asarray(light_dir, np.float64)
        up = [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0]
        self.params["light.to_world"] = self.mi.ScalarTransform4f().look_at(
            origin=[0.0, 0.0, 0.0], target=d.tolist(), up=up)
        self.params.update()

    def render(self, light_dir, seed: int = 0, spp: int | None = None) -> np.ndarray:
        """(size, size, 3) float32 reflectance factors R = pi L / E under one light
        (row i = sample y in [i, i + 1), column j = x in [j, j + 1)); spp: this render's
        samples per texel (default the renderer's; a square)."""
        light_dir = np.asarray(light_dir, np.float64)
        if light_dir.shape != (3,) or not np.all(np.isfinite(light_dir)) or light_dir[2] <= 0:
            raise InputError(f"a light direction must be a finite 3-vector above the swatch, got {light_dir}",
                             entry="light_dirs")
        self._set_light(light_dir / np.linalg.norm(light_dir))
        spp = self.spp if spp is None else int(spp)
        img = np.array(self.mi.render(self.scene, seed=int(seed), spp=spp), dtype=np.float32)
        # Mitsuba's film row 0 is the image top, +y for an up = +y camera: flip to row = y
        return (np.pi * img[::-1, :, :3]).astype(np.float32)

    def render_many(self, light_dirs, seed: int = 0):
        """Yields (index, R) per light; identical directions (the OGM's 72 azimuths at
        theta = 0) are rendered once, each distinct direction with its own seed."""
        ld = np.asarray(light_dirs, np.float64)
        keys = np.round(ld, 9)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        last = {int(u): i for i, u in enumerate(inverse)}
        cache: dict[int, np.ndarray] = {}
        for i in range(len(ld)):
            u = int(inverse[i])
            if u not in cache:
                cache[u] = self.render(ld[first[u]], seed=_seed(seed, u))
            yield i, cache[u]
            if last[u] == i:
                del cache[u]

    def region_map(self, per_side: int = 4) -> tuple[np.ndarray, np.ndarray]:
        """(region (H, W) int16 into weave.regions, feature fraction (H, W) float32), from
        rays cast straight down at per_side x per_side points of each texel: the fraction
        of them that hit a feature part (gold strip, satin float). Region 0 (ground) where
        none does, 1 (the feature) where all do, 2 (border) where the footprint is mixed:
        the texels where the two meet, see each other's shadows and inter-reflections."""
        mi = self.mi
        n, k = self.size, int(per_side)
        offs = (np.arange(k) + 0.5) / k
        frac = np.zeros((n, n), np.float32)
        d = mi.ScalarVector3f(0.0, 0.0, -1.0)
        for i in range(n):
            for j in range(n):
                hits = 0
                for oy in offs:
                    for ox in offs:
                        si = self.scene.ray_intersect(mi.Ray3f(mi.ScalarPoint3f(j + ox, i + oy, 50.0), d))
                        if si.is_valid() and self.classes.get(si.shape.id(), 0) == 1:
                            hits += 1
                frac[i, j] = hits / (k * k)
        region = np.full((n, n), 2, np.int16)
        region[frac == 0.0] = 0
        region[frac == 1.0] = 1
        return region, frac


def _seed(seed: int, index: int) -> int:
    """A render seed per (capture seed, distinct light): Mitsuba takes a 32-bit seed."""
    return int((int(seed) * 1_000_003 + int(index) * 7_919 + 1) % (2 ** 31 - 1))


def lambert_plane(size: int = 8, albedo: float = 1.0):
    """A WeaveScene of one flat Lambertian plane of `albedo` at z = 0 (the energy check:
    R = albedo cos(theta_i) for every texel)."""
    from takigi.sim.weave_geometry import Part, WeaveScene
    lambert = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [float(albedo)] * 3}}
    far = size + 50.0
    v = np.array([[-far, -far, 0.0], [far, -far, 0.0], [far, far, 0.0], [-far, far, 0.0]], np.float32)
    plane = Part("plane", v, np.array([[0, 1, 2], [0, 2, 3]], np.uint32), np.tile([0, 0, 1], (4, 1)).astype(np.float32),
                 v[:, :2].copy(), "lambert", 0)
    return WeaveScene("lambert", int(size), 0, 0.0, parts=[plane], backing_material="white", backing_z=-1.0,
                      bsdfs={"lambert": lambert})
