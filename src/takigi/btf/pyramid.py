"""The multi-resolution BTF: levels of K lobe slots per texel (issue 4, item 2).

Paper section 3.2 (METHOD.md section 3, after Takeda and Tanaka 2008): each coarser level
is built so that a coarse texel keeps several specular directions. Level 0 is the fitted
material (one lobe per texel). Level l+1 gathers the K slots of each 2 x 2 group of level-l
texels (wrapping at the borders: swatches tile) and reduces them to K slots by
hierarchical EM in slope space (takigi.btf.reduce, takigi.btf.lobes).

Diffuse part of a coarse texel: the mean colour rho_d of its children (reflectance
averages linearly over area) and the rho_d-luminance-weighted mean n_bar of the children's
shortened diffuse normals t_i n_i; the texel stores n_hat = n_bar / |n_bar| and its length
t = |n_bar| (Toksvig, "Mipmapping normal maps", JGT 2005). Where no child normal faces away
from the light, rho_d t max(l.n_hat, 0) is the exact footprint mean (for grey rho_d).

The in-memory form (`BTF`, `BTFLevel`) mirrors the on-disk store (docs/formats/btf.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from takigi.btf import lobes as lb
from takigi.btf.reduce import EMPTY_VAR, reduce_level
from takigi.errors import InputError
from takigi.material import Material

MAX_LOBES = 4


@dataclass
class BTFLevel:
    """One level: (H, W) texels with K lobe slots each (docs/formats/btf.md)."""
    rho_d: np.ndarray            # (H, W, 3)
    diffuse_normal: np.ndarray   # (H, W, 3) unit
    diffuse_length: np.ndarray   # (H, W) Toksvig length t <= 1 (refined levels: a fitted gain <= 4)
    weight: np.ndarray           # (H, W, K) mass share, 0 = empty slot
    slope_mean: np.ndarray       # (H, W, K, 2) slope of the lobe normal
    sigma: np.ndarray            # (H, W, K, 2) sigma_x, sigma_y (lobe frame)
    psi: np.ndarray              # (H, W, K) radians, [0, pi)
    rho_s: np.ndarray            # (H, W, K, 3) the model's rho_s for the slot

    ARRAYS = ("rho_d", "diffuse_normal", "diffuse_length", "weight", "slope_mean", "sigma", "psi", "rho_s")

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.rho_d.shape[:2])  # type: ignore[return-value]

    @property
    def lobes(self) -> int:
        return int(self.weight.shape[2])

    def lobe_normals(self) -> np.ndarray:
        """(H, W, K, 3) unit lobe normals N_k = normalize(m_x, m_y, 1)."""
        m = self.slope_mean.astype(np.float64)
        n = np.concatenate([m, np.ones(m.shape[:-1] + (1,))], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def astype(self, dtype) -> "BTFLevel":
        return BTFLevel(**{k: getattr(self, k).astype(dtype) for k in self.ARRAYS})


@dataclass
class BTF:
    levels: list[BTFLevel]
    model: str
    model_options: dict = field(default_factory=dict)
    wrap: bool = True
    source: dict = field(default_factory=dict)

    @property
    def lobes(self) -> int:
        return self.levels[0].lobes

    @property
    def sizes(self) -> list[tuple[int, int]]:
        return [lv.shape for lv in self.levels]


# --------------------------------------------------------------------------- helpers
def level_sizes(height: int, width: int) -> list[tuple[int, int]]:
    """Sizes of all levels, halving (rounded up) down to 1 x 1."""
    sizes = [(height, width)]
    while sizes[-1] != (1, 1):
        h, w = sizes[-1]
        sizes.append(((h + 1) // 2, (w + 1) // 2))
    return sizes


def box_reduce(a: np.ndarray) -> np.ndarray:
    """Mean of each 2 x 2 group over the first two axes, wrapping at the borders.

    Output texel (y, x) averages inputs ((2y + dy) mod H, (2x + dx) mod W), dy, dx in {0, 1}
    -- the same grouping as reduce.reduce_level."""
    H, W = a.shape[:2]
    ys = np.arange((H + 1) // 2) * 2
    xs = np.arange((W + 1) // 2) * 2
    y0, y1 = ys % H, (ys + 1) % H
    x0, x1 = xs % W, (xs + 1) % W
    return 0.25 * (a[y0][:, x0] + a[y0][:, x1] + a[y1][:, x0] + a[y1][:, x1])


def _pack(cov):
    return np.stack([cov[..., 0, 0], cov[..., 0, 1], cov[..., 1, 1]], axis=-1)


def _unpack(c):
    out = np.empty(c.shape[:-1] + (2, 2))
    out[..., 0, 0] = c[..., 0]
    out[..., 0, 1] = out[..., 1, 0] = c[..., 1]
    out[..., 1, 1] = c[..., 2]
    return out


def _check_material(material: Material):
    from takigi.models import get_model
    model = get_model(material.model)
    H, W = material.shape
    expect = {"rho_d": (H, W, 3), "rho_s": (H, W, 3), "normal": (H, W, 3), "psi": (H, W),
              "sigma_x": (H, W), "sigma_y": (H, W)}
    for name, shape in expect.items():
        a = np.asarray(getattr(material, name))
        if a.shape != shape:
            raise InputError(f"has shape {a.shape}, expected {shape} (all maps share the size of psi)",
                             entry=f"material.{name}")
        if not np.all(np.isfinite(a)):
            raise InputError("contains NaN or infinite values; refit or mask those texels", entry=f"material.{name}")
    if np.any(np.asarray(material.normal)[..., 2] <= 0):
        raise InputError("has normals with z <= 0; normals must point out of the sample", entry="material.normal")
    if np.any(np.asarray(material.sigma_x) <= 0) or np.any(np.asarray(material.sigma_y) <= 0):
        raise InputError("sigma must be > 0", entry="material.sigma_x/sigma_y")
    if material.extra_lobes is not None:
        material.extra_lobes.check((H, W), strict=True)
        if material.extra_lobes.slots + 1 > MAX_LOBES:
            raise InputError(f"has {material.extra_lobes.slots} slots; a texel holds at most {MAX_LOBES} lobes "
                             f"(the primary + {MAX_LOBES - 1})", entry="material.extra_lobes")
    return model


# --------------------------------------------------------------------------- level 0
def _stacked_lobes(material: Material):
    """All lobes of each texel, (H, W, n, ...) float64: rho_s, normal (unit), psi, sigma_x,
    sigma_y; n = 1 + extra slots; lobe 0 is the primary lobe."""
    lobes = material.lobes()
    st = lambda i: np.stack([np.asarray(lo[i], np.float64) for lo in lobes], axis=2)  # noqa: E731
    n = st(1)
    return st(0), n / np.linalg.norm(n, axis=-1, keepdims=True), st(2), st(3), st(4)


def filled_lobes(material: Material) -> np.ndarray:
    """(H, W) int: lobes of each texel with rho_s luminance > 0 (the primary one counted only
    if filled) -- what level 0 must hold; texels with more than K are merged."""
    return sum((lb.luminance(lo[0]) > 0).astype(np.int64) for lo in material.lobes())


def _level0_single(material: Material, K: int) -> BTFLevel:
    """level0_from_material of a single-lobe material (the fast path: its one lobe in slot 0,
    weight 1 where filled, slots 1..K-1 empty)."""
    H, W = material.shape
    weight = np.zeros((H, W, K), np.float32)
    slope = np.zeros((H, W, K, 2), np.float32)
    sigma = np.ones((H, W, K, 2), np.float32)
    psi = np.zeros((H, W, K), np.float32)
    rho_s = np.zeros((H, W, K, 3), np.float32)
    n = np.asarray(material.normal, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    weight[..., 0] = lb.luminance(material.rho_s) > 0
    slope[..., 0, :] = n[..., :2] / n[..., 2:3]
    sigma[..., 0, 0] = material.sigma_x
    sigma[..., 0, 1] = material.sigma_y
    psi[..., 0] = np.mod(material.psi, np.pi)
    rho_s[..., 0, :] = material.rho_s
    return BTFLevel(rho_d=np.asarray(material.rho_d, np.float32), diffuse_normal=n.astype(np.float32),
                    diffuse_length=np.ones((H, W), np.float32), weight=weight, slope_mean=slope,
                    sigma=sigma, psi=psi, rho_s=rho_s)


def level0_from_material(material: Material, lobes: int, iterations: int = 20,
                         weighting: str | None = None) -> BTFLevel:
    """Level 0 of a BTF with K = `lobes` slots: every lobe of the fitted material.

    A lobe is filled where its rho_s luminance is > 0. Slot weight = the lobe's share of
    the texel's slope-space mass luminance (as the reduced levels define it, so a one-lobe
    texel has weight 1). Placement, per texel:
    - its lobes fit with the primary in slot 0 (filled extra slots <= K - 1): slot 0 holds
      the primary lobe (weight 0 if its rho_s is 0, geometry kept), slots 1.. the filled
      extra lobes in slot order -- exactly the material's parameters;
    - else, if it has at most K filled lobes (an empty primary and K extras): those lobes in
      slots 0.., exact as well;
    - else (more lobes than K): its lobes reduced to K by the pyramid's own slope-space
      machinery (takigi.btf.reduce: Runnalls merge then hierarchical EM, `iterations` cap,
      `weighting` "mass" or "peak", default as build_pyramid's: "mass" for K = 1, else
      "peak"), slots sorted by weight. APPROXIMATION:
      only there does level 0 differ from the material (the merge's, docs/btf.md).
    Diffuse: rho_d, the primary normal, length 1."""
    from takigi.btf.reduce import reduce_texel_lobes
    from takigi.models import get_model
    if material.extra_lobes is None or material.extra_lobes.slots == 0:
        return _level0_single(material, lobes)
    model = get_model(material.model)
    H, W = material.shape
    K = lobes
    if weighting is None:
        weighting = "mass" if K == 1 else "peak"
    rs, nn, ps, sx, sy = _stacked_lobes(material)
    filled = lb.luminance(rs) > 0
    mlum = np.where(filled, lb.luminance(lb.slope_mass(model, nn, sx, sy, rs)), 0.0)   # (H, W, n)
    tot = mlum.sum(axis=-1)
    share = np.where(filled, mlum / np.where(tot > 0, tot, 1.0)[..., None], 0.0)
    # which lobe goes to which slot: a stable sort of the lobes, kept (primary reserved) first
    reserve = filled[..., 1:].sum(axis=-1) <= K - 1
    keep = filled.copy()
    keep[..., 0] |= reserve
    direct = keep.sum(axis=-1) <= K
    order = np.argsort(~keep, axis=-1, kind="stable")[..., :K]                 # (H, W, min(n, K))
    take = lambda a: np.take_along_axis(a, order.reshape(order.shape + (1,) * (a.ndim - 3)), axis=2)  # noqa: E731
    used = take(keep) & direct[..., None]
    Kd = order.shape[-1]
    weight = np.zeros((H, W, K), np.float32)
    slope = np.zeros((H, W, K, 2), np.float32)
    sigma = np.ones((H, W, K, 2), np.float32)
    psi = np.zeros((H, W, K), np.float32)
    rho_s = np.zeros((H, W, K, 3), np.float32)
    weight[..., :Kd] = np.where(used, take(share), 0.0)
    nsl = nn[..., :2] / nn[..., 2:3]
    slope[..., :Kd, :] = np.where(used[..., None], take(nsl), 0.0)
    sigma[..., :Kd, :] = np.where(used[..., None], np.stack([take(sx), take(sy)], -1), 1.0)
    psi[..., :Kd] = np.where(used, np.mod(take(ps), np.pi), 0.0)
    rho_s[..., :Kd, :] = np.where(used[..., None], take(rs), 0.0)
    over = ~direct
    if np.any(over):
        N = int(over.sum())
        mean, cov, mass = lb.to_slope(model, nn[over], ps[over], sx[over], sy[over], rs[over])   # (N, n, ...)
        pc = _pack(cov)
        om, oc, oms, ow = np.zeros((N, K, 2)), np.zeros((N, K, 3)), np.zeros((N, K, 3)), np.zeros((N, K))
        reduce_texel_lobes(np.ascontiguousarray(mean), np.ascontiguousarray(pc),
                           np.ascontiguousarray(np.where(filled[over][..., None], mass, 0.0)),
                           K, int(iterations), om, oc, oms, ow, weighting == "peak")
        red = _level_from_slope(model, np.zeros((N, 1, 3)), np.tile([0.0, 0.0, 1.0], (N, 1, 1)), np.ones((N, 1)),
                                om[:, None], oc[:, None], oms[:, None], ow[:, None])
        weight[over] = red.weight[:, 0]
        slope[over] = red.slope_mean[:, 0]
        sigma[over] = red.sigma[:, 0]
        psi[over] = red.psi[:, 0]
        rho_s[over] = red.rho_s[:, 0]
    n0 = nn[..., 0, :]
    return BTFLevel(rho_d=np.asarray(material.rho_d, np.float32), diffuse_normal=n0.astype(np.float32),
                    diffuse_length=np.ones((H, W), np.float32), weight=weight, slope_mean=slope,
                    sigma=sigma, psi=psi, rho_s=rho_s)


def reduce_diffuse(rho_d, normal, length):
    """Diffuse part of the next level (module docstring): (rho_d, n_hat, t)."""
    nbar = normal.astype(np.float64) * length[..., None]
    wgt = np.maximum(lb.luminance(rho_d), 0.0)
    num = box_reduce(nbar * wgt[..., None])
    den = box_reduce(wgt)
    plain = box_reduce(nbar)
    nb = np.where(den[..., None] > 1e-12, num / np.maximum(den, 1e-30)[..., None], plain)
    t = np.linalg.norm(nb, axis=-1)
    nh = nb / np.where(t > 0, t, 1.0)[..., None]
    nh = np.where(t[..., None] > 0, nh, np.array([0.0, 0.0, 1.0]))
    return box_reduce(rho_d.astype(np.float64)), nh, t


def _level_from_slope(model, rho_d, nh, t, mean, cov, mass, weight) -> BTFLevel:
    """Store form of a level from its slope-space lobes."""
    H, W, K = weight.shape
    filled = weight > 0
    n, psi, sx, sy, rho_s = lb.from_slope(model, mean, _unpack(cov), mass)
    wsum = weight.sum(axis=-1, keepdims=True)
    share = np.where(wsum > 0, weight / np.where(wsum > 0, wsum, 1.0), 0.0)
    return BTFLevel(
        rho_d=rho_d.astype(np.float32), diffuse_normal=nh.astype(np.float32),
        diffuse_length=t.astype(np.float32), weight=share.astype(np.float32),
        slope_mean=np.where(filled[..., None], mean, 0.0).astype(np.float32),
        sigma=np.where(filled[..., None], np.stack([sx, sy], -1), 1.0).astype(np.float32),
        psi=np.where(filled, psi, 0.0).astype(np.float32),
        rho_s=np.where(filled[..., None], rho_s, 0.0).astype(np.float32))


def slope_form(model, level: BTFLevel):
    """(mean (H,W,K,2), packed cov (H,W,K,3), mass (H,W,K,3)) of a level's slots, float64;
    empty slots get mass 0."""
    filled = level.weight > 0
    n = level.lobe_normals()[filled]
    m, c, ms = lb.to_slope(model, n, level.psi[filled], level.sigma[..., 0][filled], level.sigma[..., 1][filled],
                           level.rho_s[filled])
    shape = level.weight.shape
    mean = np.zeros(shape + (2,))
    cov = np.zeros(shape + (3,))
    cov[..., 0] = cov[..., 2] = EMPTY_VAR
    mass = np.zeros(shape + (3,))
    mean[filled] = m
    cov[filled] = _pack(c)
    mass[filled] = ms
    return mean, cov, mass


# --------------------------------------------------------------------------- build
def clamp_lobe_mass(material: Material, max_mass: float) -> tuple[Material, int]:
    """A copy of `material` whose lobes' slope-space mass (luminance of the model's
    `lobe_mass`) is at most `max_mass` (in perfect-mirror units: beckmann rho_s = 1), the
    colour kept; and the number of texels changed. Each lobe is clamped on its own (the
    primary and every extra slot). For fits that left non-physical lobes (huge rho_s on a
    peak no measured light reached)."""
    from dataclasses import replace

    from takigi.material import ExtraLobes
    from takigi.models import get_model
    model = get_model(material.model)

    def clamp(rho_s, sigma_x, sigma_y):
        rs = np.asarray(rho_s, np.float64)
        mass = lb.luminance(model.lobe_mass(rs, np.asarray(sigma_x, np.float64), np.asarray(sigma_y, np.float64)))
        over = mass > max_mass
        scale = np.where(over, max_mass / np.where(over, mass, 1.0), 1.0)
        return (rs * scale[..., None]).astype(np.float32), over

    rho_s, changed = clamp(material.rho_s, material.sigma_x, material.sigma_y)
    extra = material.extra_lobes
    if extra is not None:
        ers, eover = clamp(extra.rho_s, extra.sigma_x, extra.sigma_y)
        extra = ExtraLobes(rho_s=ers, normal=extra.normal, psi=extra.psi, sigma_x=extra.sigma_x,
                           sigma_y=extra.sigma_y)
        changed = changed | eover.any(axis=0)
    out = replace(material, rho_s=rho_s, extra_lobes=extra, metadata=dict(material.metadata))
    return out, int(changed.sum())


MIN_DEFAULT_LOBES = 2    # the default K: the material's lobes per texel, at least this many


def default_lobes(material: Material) -> int:
    """The default K of `build_pyramid`: the largest number of filled lobes of a texel of the
    material (`filled_lobes`), at least MIN_DEFAULT_LOBES and at most MAX_LOBES, so that level 0
    holds every lobe of the fit (a K below it merges lobes at level 0: a 3-lobe material's
    level 0 at K = 2 was 20 % off the material, docs/btf.md)."""
    return int(min(MAX_LOBES, max(MIN_DEFAULT_LOBES, int(filled_lobes(material).max(initial=0)))))


def build_pyramid(material: Material, lobes: int | None = None, iterations: int = 20,
                  model_options: dict | None = None, levels: int | None = None,
                  timings: dict | None = None, max_mass: float | None = None,
                  weighting: str | None = None, refine: bool = False) -> BTF:
    """All levels of the multi-resolution BTF of a fitted material.

    lobes: K, slots per texel (1..4; 1 = LEAN moment matching); None (default): the
    material's largest lobe count per texel, at least 2 (`default_lobes`). iterations: EM iteration
    cap per texel. levels: stop after this many levels (default: down to 1 x 1).
    timings: if a dict, filled with seconds per stage. max_mass: if given, first clamp
    level-0 lobes to this slope-space mass (`clamp_lobe_mass`); the count is recorded in
    the BTF's source as `clamped_texels`. weighting: "mass" (moments, Runnalls cost and EM
    objective weighted by lobe mass: the literal hierarchical EM, and K = 1 is exactly LEAN)
    or "peak" (weighted by peak height mass / sqrt(det Sigma), masses still summed: keeps
    sharp glints sharp, takigi.btf.reduce); default "mass" for K = 1, "peak" for K >= 2."""
    if lobes is None:
        _check_material(material)
        lobes = default_lobes(material)
    if not isinstance(lobes, (int, np.integer)) or not 1 <= lobes <= MAX_LOBES:
        raise InputError(f"must be an integer in 1..{MAX_LOBES}, got {lobes!r}", entry="lobes")
    if weighting is None:
        weighting = "mass" if lobes == 1 else "peak"
    if weighting not in ("mass", "peak"):
        raise InputError(f"must be 'mass' or 'peak', got {weighting!r}", entry="weighting")
    model = _check_material(material)
    clamped = 0
    if max_mass is not None:
        if not max_mass > 0:
            raise InputError(f"must be > 0, got {max_mass!r}", entry="max_mass")
        material, clamped = clamp_lobe_mass(material, float(max_mass))
    t0 = time.perf_counter()
    H, W = material.shape
    sizes = level_sizes(H, W)
    if levels is not None:
        sizes = sizes[:max(1, int(levels))]
    lv0 = level0_from_material(material, lobes, iterations, weighting)
    mean, cov, mass = slope_form(model, lv0)
    t1 = time.perf_counter()
    out = [lv0]
    rho_d, nh, t = lv0.rho_d.astype(np.float64), lv0.diffuse_normal.astype(np.float64), lv0.diffuse_length.astype(np.float64)
    t_reduce = 0.0
    t_store = 0.0
    for (h2, w2) in sizes[1:]:
        a = time.perf_counter()
        om = np.zeros((h2, w2, lobes, 2))
        oc = np.zeros((h2, w2, lobes, 3))
        oms = np.zeros((h2, w2, lobes, 3))
        ow = np.zeros((h2, w2, lobes))
        reduce_level(np.ascontiguousarray(mean), np.ascontiguousarray(cov), np.ascontiguousarray(mass),
                     lobes, iterations, om, oc, oms, ow, weighting == "peak")
        rho_d, nh, t = reduce_diffuse(rho_d, nh, t)
        b = time.perf_counter()
        out.append(_level_from_slope(model, rho_d, nh, t, om, oc, oms, ow))
        t_store += time.perf_counter() - b
        t_reduce += b - a
        mean, cov, mass = om, oc, oms
    if timings is not None:
        timings.update({"level0": t1 - t0, "reduce": t_reduce, "convert": t_store,
                        "total": time.perf_counter() - t0})
    from takigi import __version__
    opts = dict(model.DEFAULT_OPTIONS)
    opts.update(model_options or material.metadata.get("options", {}) or {})
    nfill = filled_lobes(material)
    src = {"material": str(material.metadata.get("path", "")), "lobes": lobes, "iterations": iterations,
           "max_mass": max_mass, "clamped_texels": clamped, "weighting": weighting, "takigi": __version__,
           "level0_max_lobes": int(nfill.max()) if nfill.size else 0,
           "level0_merged_texels": int((nfill > lobes).sum())}
    btf = BTF(levels=out, model=material.model, model_options=opts, wrap=True, source=src)
    if refine:
        from takigi.btf.refine import refine_pyramid
        a = time.perf_counter()
        rep = refine_pyramid(btf)
        src["refine"] = {str(k): {"rms_before": round(v[0], 5), "rms_after": round(v[1], 5)} for k, v in rep.items()}
        if timings is not None:
            timings["refine"] = time.perf_counter() - a
            timings["total"] = time.perf_counter() - t0
    return btf


def naive_pyramid(material: Material, levels: int | None = None) -> BTF:
    """The baseline: a mipmap that box-averages each parameter map (trilinear mipmapping).

    rho_d, rho_s, sigma_x, sigma_y averaged; the normal averaged and renormalised; psi
    averaged as the doubled angle (psi has period pi), which is kinder to the baseline than
    averaging raw angles. One lobe per texel, diffuse length 1. A material with J extra
    lobe slots gets 1 + J slots per texel, each slot's maps averaged on their own (what
    mipmapping every lobe texture does; an empty slot averages in as rho_s = 0), so its
    level 0 is still the material itself."""
    from takigi.material import ExtraLobes
    model = _check_material(material)
    H, W = material.shape
    sizes = level_sizes(H, W)
    if levels is not None:
        sizes = sizes[:max(1, int(levels))]

    def maps_of(rho_s, normal, psi, sx, sy):
        psi = np.asarray(psi, np.float64)
        return {"rho_s": np.asarray(rho_s, np.float64), "normal": np.asarray(normal, np.float64),
                "c2": np.cos(2 * psi), "s2": np.sin(2 * psi), "sx": np.asarray(sx, np.float64),
                "sy": np.asarray(sy, np.float64)}

    def lobe_of(m):
        n = m["normal"] / np.linalg.norm(m["normal"], axis=-1, keepdims=True)
        return m["rho_s"], n, np.mod(0.5 * np.arctan2(m["s2"], m["c2"]), np.pi), m["sx"], m["sy"]

    rho_d = np.asarray(material.rho_d, np.float64)
    slots = [maps_of(*lo) for lo in material.lobes()]
    K = len(slots)
    out = []
    for i in range(len(sizes)):
        if i:
            rho_d = box_reduce(rho_d)
            slots = [{k: box_reduce(v) for k, v in m.items()} for m in slots]
        r, n, p, sx, sy = lobe_of(slots[0])
        extra = None
        if K > 1:
            ex = [lobe_of(m) for m in slots[1:]]
            extra = ExtraLobes(*(np.stack([e[j] for e in ex]) for j in range(5)))
        m = Material(rho_d=rho_d, rho_s=r, normal=n, psi=p, sigma_x=sx, sigma_y=sy, model=material.model,
                     extra_lobes=extra)
        out.append(level0_from_material(m, K))
    opts = dict(model.DEFAULT_OPTIONS)
    opts.update(material.metadata.get("options", {}) or {})
    return BTF(levels=out, model=material.model, model_options=opts, wrap=True,
               source={"baseline": "naive parameter averaging"})


def material_from_level0(btf: BTF) -> Material:
    """The fitted material a BTF's level 0 holds, e.g. to rebuild with another K.

    Normal = the level's diffuse normal (the primary lobe's, exact at level 0). Where slot 0
    is the primary lobe (its normal is the diffuse normal: level0_from_material's usual
    placement) it is the primary lobe and slots 1..K-1 become extra lobes; where it is not
    (a texel whose primary was empty, or whose lobes were merged to fit K), the primary
    lobe is empty (rho_s 0) and slots 0..K-1 are all extra lobes, so R is unchanged (a web
    export's float16 rounds slopes and diffuse normals apart, so from `read_web` this is
    the form nearly every texel takes; R is still the one the viewer computes). Extra
    slots: ExtraLobes with J = K - 1 (or K where some texel needs it); None if no texel has
    a filled extra slot. Empty slots get the contract's nominal geometry."""
    from takigi.material import EMPTY_LOBE, ExtraLobes
    lv = btf.levels[0]
    H, W = lv.shape
    K = lv.lobes
    nd = lv.diffuse_normal.astype(np.float64)
    nd = nd / np.linalg.norm(nd, axis=-1, keepdims=True)
    ln = lv.lobe_normals()
    prim = np.all(np.abs(ln[..., 0, :] - nd) < 1e-5, axis=-1)
    on = lv.weight > 0
    pr = prim[..., None]
    rho_s = np.where(pr, lv.rho_s[..., 0, :], 0.0).astype(np.float32)
    psi = np.where(prim, lv.psi[..., 0], EMPTY_LOBE["psi"]).astype(np.float32)
    sx = np.where(prim, lv.sigma[..., 0, 0], EMPTY_LOBE["sigma"]).astype(np.float32)
    sy = np.where(prim, lv.sigma[..., 0, 1], EMPTY_LOBE["sigma"]).astype(np.float32)
    J = K - 1 if prim.all() else K
    extra = ExtraLobes.empty(J, (H, W)) if J > 0 else None
    if extra is not None:
        for j in range(J):
            src = np.where(prim, j + 1, j)                         # slot feeding extra lobe j
            ok = (src < K)
            s_ = np.minimum(src, K - 1)[..., None]

            def pick(a, s_=s_):
                return np.take_along_axis(a, s_.reshape(s_.shape + (1,) * (a.ndim - 3)), axis=2)[:, :, 0]

            f = ok & pick(on)
            extra.rho_s[j] = np.where(f[..., None], pick(lv.rho_s), 0.0)
            extra.normal[j] = np.where(f[..., None], pick(ln), EMPTY_LOBE["normal"])
            extra.psi[j] = np.where(f, pick(lv.psi), EMPTY_LOBE["psi"])
            extra.sigma_x[j] = np.where(f, pick(lv.sigma[..., 0]), EMPTY_LOBE["sigma"])
            extra.sigma_y[j] = np.where(f, pick(lv.sigma[..., 1]), EMPTY_LOBE["sigma"])
        if not extra.filled().any():
            extra = None
    return Material(rho_d=lv.rho_d.copy(), rho_s=rho_s, normal=nd.astype(np.float32), psi=psi, sigma_x=sx,
                    sigma_y=sy, model=btf.model, metadata={"options": dict(btf.model_options)}, extra_lobes=extra)
