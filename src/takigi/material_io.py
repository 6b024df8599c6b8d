"""Read and write a fitted Material (takigi.material) as a directory of OpenEXR + JSON.

Layout (docs/formats/material.md):

    MATERIAL/
      material.exr      parameter maps, 32-bit float, ZIP, one channel per component:
                        rho_d.R rho_d.G rho_d.B  rho_s.R rho_s.G rho_s.B
                        normal.X normal.Y normal.Z  psi_deg  sigma_x  sigma_y
                        header attributes: takigi_model, takigi_options (JSON), takigi_format
      diagnostics.exr   residual (relative RMSE of the fit per texel), chi2 (reduced chi^2),
                        converged (0/1), flags (bit field), iterations, n_obs
      summary.json      what the fit did and how well (docs/fit.md)

Written into MATERIAL.partial/ and renamed when complete (takigi.atomic).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import OpenEXR

from takigi.atomic import atomic_file, write_text_atomic
from takigi.errors import InputError
from takigi.material import Material

FORMAT = "takigi-material-1"
_RGB = ("R", "G", "B")
_XYZ = ("X", "Y", "Z")


def _write_exr(path: Path, channels: dict, attrs: dict) -> None:
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, **attrs}
    with atomic_file(path) as tmp:
        OpenEXR.File(header, channels).write(str(tmp))


def write_material_files(directory: str | os.PathLike, material: Material, summary: dict | None = None) -> None:
    """Write material.exr, diagnostics.exr and summary.json into `directory` (each atomic)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    ch = {}
    for name, comps in (("rho_d", _RGB), ("rho_s", _RGB), ("normal", _XYZ)):
        arr = getattr(material, name)
        for i, c in enumerate(comps):
            ch[f"{name}.{c}"] = f32(arr[..., i])
    ch["psi_deg"] = f32(np.rad2deg(material.psi))
    ch["sigma_x"] = f32(material.sigma_x)
    ch["sigma_y"] = f32(material.sigma_y)
    attrs = {"takigi_model": material.model, "takigi_format": FORMAT,
             "takigi_options": json.dumps(material.metadata.get("options", {}), sort_keys=True)}
    _write_exr(d / "material.exr", ch, attrs)
    diag = {}
    h, w = material.shape
    if material.residual is not None:
        diag["residual"] = f32(material.residual)
    if "chi2" in material.metadata.get("_maps", {}):
        diag["chi2"] = f32(material.metadata["_maps"]["chi2"])
    if material.converged is not None:
        diag["converged"] = np.ascontiguousarray(material.converged, dtype=np.uint32)
    if material.flags is not None:
        diag["flags"] = np.ascontiguousarray(material.flags, dtype=np.uint32)
    for k in ("iterations", "n_obs"):
        if k in material.metadata.get("_maps", {}):
            diag[k] = np.ascontiguousarray(material.metadata["_maps"][k], dtype=np.uint32)
    if diag:
        _write_exr(d / "diagnostics.exr", diag, {"takigi_format": FORMAT})
    if summary is not None:
        write_text_atomic(d / "summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")


def read_material(directory: str | os.PathLike) -> Material:
    """Load a material directory written by `takigi fit` (or write_material_files)."""
    d = Path(directory)
    path = d / "material.exr"
    if not path.is_file():
        raise InputError("not a takigi material: material.exr is missing; pass the directory written "
                         "by `takigi fit STORE -o MATERIAL`", path=d)
    try:
        f = OpenEXR.File(str(path), separate_channels=True)
        ch = {k: v.pixels for k, v in f.channels().items()}
        header = f.header()
    except Exception as exc:  # the OpenEXR binding raises plain exceptions
        raise InputError(f"cannot read OpenEXR file ({exc})", path=path) from exc
    need = [f"rho_d.{c}" for c in _RGB] + [f"rho_s.{c}" for c in _RGB] + [f"normal.{c}" for c in _XYZ] \
        + ["psi_deg", "sigma_x", "sigma_y"]
    missing = [n for n in need if n not in ch]
    if missing:
        raise InputError(f"missing channels {missing}; a material.exr has {need}", path=path)
    stack = lambda name, comps: np.stack([ch[f"{name}.{c}"] for c in comps], axis=-1)  # noqa: E731
    model = header.get("takigi_model", "beckmann")
    if isinstance(model, bytes):
        model = model.decode()
    opts = header.get("takigi_options", "{}")
    meta = {"options": json.loads(opts.decode() if isinstance(opts, bytes) else opts)}
    mat = Material(rho_d=stack("rho_d", _RGB), rho_s=stack("rho_s", _RGB), normal=stack("normal", _XYZ),
                   psi=np.deg2rad(ch["psi_deg"]).astype(np.float32), sigma_x=ch["sigma_x"],
                   sigma_y=ch["sigma_y"], model=str(model), metadata=meta)
    dpath = d / "diagnostics.exr"
    if dpath.is_file():
        df = OpenEXR.File(str(dpath), separate_channels=True)
        dch = {k: v.pixels for k, v in df.channels().items()}
        mat.residual = dch.get("residual")
        mat.converged = None if "converged" not in dch else dch["converged"].astype(np.uint8)
        mat.flags = None if "flags" not in dch else dch["flags"].astype(np.uint16)
        mat.metadata["_maps"] = {k: dch[k] for k in ("chi2", "iterations", "n_obs") if k in dch}
    spath = d / "summary.json"
    if spath.is_file():
        mat.metadata["summary"] = json.loads(spath.read_text())
    return mat
