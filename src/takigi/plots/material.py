"""`takigi plot material MATERIAL`: parameter maps (the paper's figure 5), the residual map,
the lobe count per texel (and lobe 2's normal and mass share where the material has extra
lobes), and measured-vs-fitted reflectance curves for chosen texels or regions (figure 4,
right; the fitted curve is takigi.relight, so it sums every lobe)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from takigi.errors import InputError


def map_panels(material) -> list[tuple[str, np.ndarray, str | None]]:
    """(title, image, colour map or None for RGB) of every map `plot_maps` draws: rho_d, rho_s,
    normal, psi, sigma_x, sigma_y, residual, flags, and the lobe count per texel; with extra
    lobes (Material.extra_lobes) also lobe 2's normal and its share of the texel's specular
    mass (luminance of the model's lobe_mass; NaN where the texel has no lobe 2)."""
    from takigi.btf.lobes import luminance
    from takigi.models import get_model
    m = material
    rgb = lambda a: np.clip(np.nan_to_num(a) / max(np.nanpercentile(a, 99), 1e-6), 0, 1)  # noqa: E731
    panels = [("rho_d (scaled to p99)", rgb(m.rho_d), None), ("rho_s (scaled to p99)", rgb(m.rho_s), None),
              ("normal (xyz -> rgb)", np.clip((np.nan_to_num(m.normal) + 1) / 2, 0, 1), None),
              ("psi (deg)", np.rad2deg(m.psi), "twilight"), ("sigma_x", m.sigma_x, "viridis"),
              ("sigma_y", m.sigma_y, "viridis"),
              ("residual (relative RMSE)", m.residual if m.residual is not None else np.zeros(m.shape), "magma"),
              ("flags (bit field, docs/fit.md)", m.flags if m.flags is not None else np.zeros(m.shape), "tab10")]
    slots = 1 + (m.extra_lobes.slots if m.extra_lobes is not None else 0)
    panels.append((f"specular lobes per texel (1..{slots})", m.lobe_count().astype(np.float64), "viridis"))
    if m.extra_lobes is not None and m.extra_lobes.slots:
        e = m.extra_lobes
        on = e.filled()[0]
        panels.append(("lobe 2 normal (xyz -> rgb; black: none)",
                       np.where(on[..., None], np.clip((np.nan_to_num(e.normal[0]) + 1) / 2, 0, 1), 0.0), None))
        model = get_model(m.model)
        mass = [np.where(np.any(np.asarray(r) != 0, axis=-1),
                         luminance(model.lobe_mass(np.asarray(r, np.float64), np.asarray(sx, np.float64),
                                                   np.asarray(sy, np.float64))), 0.0)
                for r, _n, _p, sx, sy in m.lobes()]
        tot = np.sum(mass, axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(on & (tot > 0), mass[1] / tot, np.nan)
        panels.append(("lobe 2 share of specular mass", share, "magma"))
    return panels


def plot_maps(material, path) -> Path:
    """One PNG of every map of `map_panels` (figure 5 of the paper, plus diagnostics)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from takigi.atomic import atomic_file
    m = material
    panels = map_panels(m)
    cols = 4
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(16, 4 * rows), constrained_layout=True, squeeze=False)
    for ax in axes.ravel()[len(panels):]:
        ax.set_axis_off()
    for ax, (title, img, cmap) in zip(axes.ravel(), panels):
        im = ax.imshow(img, cmap=cmap, interpolation="nearest")
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
        if cmap is not None:
            fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(f"fitted material ({m.model})")
    path = Path(path)
    with atomic_file(path) as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    return path


def plot_curves(material, capture, regions, path) -> Path:
    """Measured vs fitted luminance against light elevation, for each region (y0, y1, x0, x1),
    on the lights nearest the azimuths psi and psi + 90 deg (the region's mean psi)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from takigi.atomic import atomic_file
    from takigi.frames import angles_deg_from_dir
    from takigi.relighting import relight

    ld, vd = capture.light_dirs, capture.view_dirs
    th, ph = angles_deg_from_dir(ld)
    fig, axes = plt.subplots(1, len(regions), figsize=(5 * len(regions), 4), squeeze=False, constrained_layout=True)
    for ax, (y0, y1, x0, x1) in zip(axes[0], regions):
        H, W = material.shape
        if not (0 <= y0 < y1 <= H and 0 <= x0 < x1 <= W):
            raise InputError(f"region {y0}:{y1}, {x0}:{x1} is outside the {H}x{W} material", entry="--region")
        obs, var = capture.read_tile(y0, y1, x0, x1)
        sub = _crop(material, y0, y1, x0, x1)
        psi_deg = float(np.rad2deg(np.nanmean(sub.psi)))
        for off, colour in ((0.0, "C0"), (90.0, "C1")):
            az = (psi_deg + off) % 360.0
            dphi = np.abs((ph - az + 180.0) % 360.0 - 180.0)
            step = np.min(dphi[th > 1]) if np.any(th > 1) else 0.0
            sel = np.flatnonzero((dphi <= step + 1e-6) & (th > 1e-6))
            sel = sel[np.argsort(th[sel])]
            pred = np.stack([relight(sub, ld[i], vd[i])[0] for i in sel])
            mask = np.isfinite(var[sel]) & np.isfinite(obs[sel])
            meas = np.nanmean(np.where(mask, obs[sel], np.nan), axis=(1, 2, 3))
            ax.plot(th[sel], meas, "o", ms=3, color=colour, label=f"measured, phi ~ {az:.0f}")
            ax.plot(th[sel], np.nanmean(pred, axis=(1, 2, 3)), "-", color=colour, label="fitted")
        ax.set_xlabel("light theta (deg)")
        ax.set_ylabel("reflectance factor (mean RGB)")
        ax.set_title(f"texels y {y0}:{y1}, x {x0}:{x1}")
        ax.legend(fontsize=7)
    path = Path(path)
    with atomic_file(path) as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    return path


def _crop(m, y0, y1, x0, x1):
    """The texels y0:y1, x0:x1 with all their lobes (so the fitted curves, via relight, include
    the extra lobes)."""
    sub = m.select((slice(y0, y1), slice(x0, x1)))
    sub.metadata = {"options": m.metadata.get("options", {})}
    return sub


def _cmd(args) -> int:
    from takigi.material_io import read_material
    mat = read_material(args.material)
    out = Path(args.output)
    print(plot_maps(mat, out))
    regions = [tuple(r) for r in (args.region or [])] + [(y, y + 1, x, x + 1) for y, x in (args.texel or [])]
    if regions:
        if not args.store:
            raise InputError("curves need the measurements: add --store STORE", entry="--texel/--region")
        from takigi.fit.cli import open_capture
        print(plot_curves(mat, open_capture(args.store), regions, out.with_name(out.stem + "_curves.png")))
    return 0


def register(kinds) -> None:
    p = kinds.add_parser("material", help="fitted parameter maps, residual map, measured-vs-fitted curves")
    p.add_argument("material", help="material directory written by `takigi fit`")
    p.add_argument("-o", "--output", default="material.png", help="PNG of the maps (curves go to *_curves.png)")
    p.add_argument("--store", help="the observation store the material was fitted to (for curves)")
    p.add_argument("--texel", nargs=2, type=int, action="append", metavar=("Y", "X"))
    p.add_argument("--region", nargs=4, type=int, action="append", metavar=("Y0", "Y1", "X0", "X1"))
    p.set_defaults(func=_cmd)
