"""`takigi plot material MATERIAL`: parameter maps (the paper's figure 5), the residual map,
and measured-vs-fitted reflectance curves for chosen texels or regions (figure 4, right)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from takigi.errors import InputError


def plot_maps(material, path) -> Path:
    """One PNG with rho_d, rho_s, normal, psi, sigma_x, sigma_y, residual and flags maps."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from takigi.atomic import atomic_file
    m = material
    fig, axes = plt.subplots(2, 4, figsize=(16, 8), constrained_layout=True)
    rgb = lambda a: np.clip(np.nan_to_num(a) / max(np.nanpercentile(a, 99), 1e-6), 0, 1)  # noqa: E731
    panels = [("rho_d (scaled to p99)", rgb(m.rho_d), None), ("rho_s (scaled to p99)", rgb(m.rho_s), None),
              ("normal (xyz -> rgb)", np.clip((np.nan_to_num(m.normal) + 1) / 2, 0, 1), None),
              ("psi (deg)", np.rad2deg(m.psi), "twilight"), ("sigma_x", m.sigma_x, "viridis"),
              ("sigma_y", m.sigma_y, "viridis"),
              ("residual (relative RMSE)", m.residual if m.residual is not None else np.zeros(m.shape), "magma"),
              ("flags (bit field, docs/fit.md)", m.flags if m.flags is not None else np.zeros(m.shape), "tab10")]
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
    from takigi.material import Material
    s = (slice(y0, y1), slice(x0, x1))
    return Material(rho_d=m.rho_d[s], rho_s=m.rho_s[s], normal=m.normal[s], psi=m.psi[s], sigma_x=m.sigma_x[s],
                    sigma_y=m.sigma_y[s], model=m.model, metadata={"options": m.metadata.get("options", {})})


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
