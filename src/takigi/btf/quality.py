"""The quality metric of the pyramid (issue 4, item 3).

Ground truth of a coarse texel: the mean of the level-0 model's reflectance over its
footprint, per light/view pair (reflectance averages linearly over area), computed by the
same wrapped 2 x 2 grouping as the pyramid (for power-of-two sizes this is exactly the
mean over the 2^l x 2^l footprint). A method's error at level l is the relative L2 error

    e_l = || R_method,l - T_l ||_2 / || T_l ||_2

over all texels of the level, all direction pairs and the three channels.

Direction set (`dense_directions`): lights on a Fibonacci hemisphere up to 80 degrees and a
set of views (overhead, 30 degrees at four azimuths, 60 degrees at two); every light is
paired with every view. It is streamed in chunks so level 0 is never held for all pairs.
"""

from __future__ import annotations

import numpy as np

from takigi.btf.evaluate import evaluate_texels
from takigi.btf.pyramid import BTF, box_reduce, level_sizes
from takigi.frames import dir_from_angles_deg

VIEWS_DEG = ((0, 0), (30, 0), (30, 90), (30, 180), (30, 270), (60, 45), (60, 225))


def fibonacci_hemisphere(n: int, theta_max_deg: float = 80.0) -> np.ndarray:
    """n unit directions spread evenly (in solid angle) over theta <= theta_max."""
    i = np.arange(n) + 0.5
    cmin = np.cos(np.deg2rad(theta_max_deg))
    z = 1.0 - (1.0 - cmin) * i / n
    phi = np.pi * (1.0 + 5 ** 0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def dense_directions(n_lights: int = 512, views_deg=VIEWS_DEG):
    """(light (P, 3), view (P, 3)) for every pair of a Fibonacci light set and the views."""
    lights = fibonacci_hemisphere(n_lights)
    views = dir_from_angles_deg(np.array([v[0] for v in views_deg], float), np.array([v[1] for v in views_deg], float))
    L = np.repeat(lights[None], len(views), 0).reshape(-1, 3)
    V = np.repeat(views[:, None], len(lights), 1).reshape(-1, 3)
    return L, V


def texel_sums(reference: BTF, methods: dict[str, BTF], levels, n_lights: int = 512,
               views_deg=VIEWS_DEG, chunk: int = 64):
    """Per coarse texel sums over directions and channels: (num {method: {level: (H_l, W_l)}}
    of squared error, den {level: (H_l, W_l)} of squared truth), truth = footprint mean of
    `reference`'s level 0 (module docstring). All methods must share the reference's model."""
    from takigi.models import get_model
    model = get_model(reference.model)
    opts = reference.model_options
    L, V = dense_directions(n_lights, views_deg)
    levels = sorted(levels)
    sizes = level_sizes(*reference.levels[0].shape)      # the reference may hold level 0 only
    num = {name: {lv: np.zeros(sizes[lv]) for lv in levels} for name in methods}
    den = {lv: np.zeros(sizes[lv]) for lv in levels}
    for a in range(0, L.shape[0], chunk):
        l, v = L[a:a + chunk], V[a:a + chunk]
        T = evaluate_texels(reference.levels[0], model, l, v, opts)
        for lv in range(0, levels[-1] + 1):
            if lv:
                T = box_reduce(T)
            if lv in levels:
                den[lv] += np.sum(T * T, axis=(2, 3))
                for name, btf in methods.items():
                    R = evaluate_texels(btf.levels[lv], model, l, v, opts)
                    num[name][lv] += np.sum((R - T) ** 2, axis=(2, 3))
    return num, den


def truth_btf(material) -> BTF:
    """A one-level BTF whose level 0 is exactly `material` (takigi.relight), extra lobes and
    all: K = the largest lobe count of any texel, so no texel's lobes are merged. The
    reference of `texel_sums` / `relative_errors` for a multi-lobe fit, where a K = 2
    pyramid's level 0 has already merged the texels that hold 3 lobes."""
    from takigi.btf.pyramid import build_pyramid
    return build_pyramid(material, lobes=max(1, int(material.lobe_count().max())), levels=1)


def coarse_mask(valid: np.ndarray | None, levels, sizes) -> dict[int, np.ndarray]:
    """{level: (H_l, W_l) bool}: coarse texels whose whole footprint is `valid` (all if None)."""
    out = {}
    vm = None if valid is None else np.asarray(valid, dtype=np.float64)
    for lv in range(0, max(levels) + 1):
        if vm is not None and lv:
            vm = box_reduce(vm)
        if lv in levels:
            out[lv] = np.ones(sizes[lv], bool) if vm is None else vm > 1.0 - 1e-9
    return out


def pooled_errors(num, den, keep=None) -> dict[str, dict[int, float]]:
    """{method: {level: sqrt(sum num / sum den)}} over the kept coarse texels."""
    out = {}
    for name, d in num.items():
        out[name] = {}
        for lv, n in d.items():
            k = np.ones(n.shape, bool) if keep is None else keep[lv]
            D = den[lv][k].sum()
            out[name][lv] = float(np.sqrt(n[k].sum() / D)) if D > 0 else float("nan")
    return out


def median_errors(num, den) -> dict[str, dict[int, float]]:
    """Median over coarse texels of each texel's own relative L2 error."""
    return {name: {lv: float(np.nanmedian(np.sqrt(n / np.where(den[lv] > 0, den[lv], np.nan))))
                   for lv, n in d.items()} for name, d in num.items()}


def relative_errors(reference: BTF, methods: dict[str, BTF], levels, n_lights: int = 512,
                    views_deg=VIEWS_DEG, chunk: int = 64, valid: np.ndarray | None = None
                    ) -> dict[str, dict[int, float]]:
    """{method: {level: relative L2 error}} against the footprint mean of `reference`'s level 0,
    pooled over coarse texels (only those whose footprint is all `valid`, if given)."""
    num, den = texel_sums(reference, methods, levels, n_lights, views_deg, chunk)
    return pooled_errors(num, den, coarse_mask(valid, sorted(levels), level_sizes(*reference.levels[0].shape)))


def plausible_texels(material, max_mass: float = 2.0) -> np.ndarray:
    """(H, W) bool: level-0 texels whose specular lobe is physically plausible, i.e. whose
    slope-space mass (the model's `lobe_mass`, luminance) is at most `max_mass` times that of
    a perfect mirror facet (beckmann rho_s = 1). A fit can put an unbounded rho_s on a lobe
    whose peak no measured light reaches (e.g. a normal tilted past 45 degrees under the
    paper's overhead camera); such texels dominate any pooled L2 error at other views.
    With extra lobes (Material.extra_lobes) every lobe of the texel must pass."""
    from takigi.btf.lobes import luminance
    from takigi.models import get_model
    model = get_model(material.model)
    ok = np.ones(material.shape, bool)
    for rho_s, _n, _psi, sx, sy in material.lobes():
        mass = model.lobe_mass(np.asarray(rho_s, np.float64), np.asarray(sx, np.float64), np.asarray(sy, np.float64))
        ok &= luminance(mass) <= max_mass
    return ok


def format_table(errors: dict[str, dict[int, float]], baseline: str = "naive") -> str:
    """Markdown table: one row per level, a column per method, plus each method's ratio to
    the baseline."""
    names = list(errors)
    levels = sorted(next(iter(errors.values())))
    head = "| level | " + " | ".join(names) + " | " + " | ".join(f"{n}/{baseline}" for n in names if n != baseline) + " |"
    sep = "|" + "---|" * (1 + len(names) + len([n for n in names if n != baseline]))
    rows = [head, sep]
    for lv in levels:
        vals = " | ".join(f"{errors[n][lv]:.4f}" for n in names)
        ratios = " | ".join(f"{errors[n][lv] / errors[baseline][lv]:.3f}" if errors[baseline][lv] > 0 else "-"
                            for n in names if n != baseline)
        rows.append(f"| {lv} | {vals} | {ratios} |")
    return "\n".join(rows)
