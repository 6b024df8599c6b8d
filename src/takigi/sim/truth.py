"""Per-texel ground truth of a simulated swatch: the single-lobe equivalent of its sub-facets.

A texel of the virtual gonioreflectometer reflects the mean of its S sub-facets' beckmann
lobes (takigi.sim.render). Its ground truth is the *single* beckmann lobe (parameters of
takigi.models.beckmann) that matches that mixture, found by moment matching in slope
space (the anisotropic Beckmann D is a Gaussian density of the lobe-frame slopes,
Heitz 2014 eq. 86, with mass rho_s; see takigi.models.beckmann):

1. common frame: n0 = normalize(sum_k w_k n_k) (w_k = lobe masses, normalised), psi0 the
   weighted axial mean of psi_k; (T0, B0, n0) from takigi.models.geometry.tangent_frame;
2. each sub-facet lobe k as a Gaussian in the common frame's slopes: mean
   mu_k = (n_k.T0, n_k.B0) / (n_k.n0), covariance R(a_k) diag(sx_k^2, sy_k^2) R(a_k)^T with
   a_k the angle of sub-facet k's tangent in (T0, B0) (approximation: the Jacobian of the
   change of frame is taken as a rotation, exact to first order in the tilt between n_k
   and n0, which single-lobe texels keep small);
3. mixture moments mu = sum w_k mu_k, C = sum w_k (C_k + (mu_k - mu)(mu_k - mu)^T);
   n = normalize(n0 + mu_x T0 + mu_y B0); repeated twice with n0 <- n;
4. sigma_x, sigma_y = sqrt of C's eigenvalues, the x axis the eigenvector nearer the
   sub-facets' thread direction; psi the sample-plane angle whose Gram-Schmidt tangent
   (takigi.models.geometry) is that eigenvector;
5. rho_s = mean_k rho_s,k (the beckmann lobe mass is rho_s); rho_d = (mean_k rho_d,k n_k) . n
   (the mixture's diffuse term, rho_d,k (l . n_k), is linear in n_k while lit).

``single_lobe`` marks texels whose sub-facets really form one lobe, so that a single lobe
fitted to the noise-free data lands on these moments (tests/capture/test_truth.py fits
one and checks): all sub-facets of one thread material, every sub-facet's tangent within
``PSI_SPREAD_DEG`` of psi (mod 180), and every sub-facet's lobe centre within Mahalanobis
distance ``MAX_OFFSET`` of the mixture centre under the mean sub-facet covariance
sum w_k C_k (two Gaussians +-0.5 sigma apart make a mixture whose best single Gaussian
is its moment match to within a few per cent; beyond ~1 sigma they bimodalise).
``psi_defined`` marks single-lobe texels anisotropic enough for psi to be meaningful
(sigma ratio >= ``PSI_MIN_RATIO``); (psi, sx, sy) == (psi + 180 deg, sx, sy) ==
(psi + 90 deg, sy, sx) describe the same lobe.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

MAX_OFFSET = 0.5
PSI_SPREAD_DEG = 12.0
PSI_MIN_RATIO = 1.25

TRUTH_FIELDS = ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y", "single_lobe", "psi_defined",
                "region", "offset")


@dataclass
class Truth:
    """Per-texel ground truth maps (module docstring), sample frame, beckmann parameters.

    rho_d, rho_s (H, W, 3); normal (H, W, 3) unit; psi (H, W) radians in [0, pi);
    sigma_x, sigma_y (H, W) slope units; single_lobe, psi_defined (H, W) bool;
    region (H, W) int16 into `regions`; offset (H, W) the largest Mahalanobis offset of a
    sub-facet (the single-lobe criterion's statistic)."""
    rho_d: np.ndarray
    rho_s: np.ndarray
    normal: np.ndarray
    psi: np.ndarray
    sigma_x: np.ndarray
    sigma_y: np.ndarray
    single_lobe: np.ndarray
    psi_defined: np.ndarray
    region: np.ndarray
    offset: np.ndarray
    regions: tuple[str, ...]
    model: str = "beckmann"

    def as_material(self):
        from takigi.material import Material
        return Material(rho_d=self.rho_d.astype(np.float32), rho_s=self.rho_s.astype(np.float32),
                        normal=self.normal.astype(np.float32), psi=self.psi.astype(np.float32),
                        sigma_x=self.sigma_x.astype(np.float32), sigma_y=self.sigma_y.astype(np.float32),
                        model=self.model, metadata={"source": "takigi.sim ground truth"})


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def single_lobe_truth(swatch) -> Truth:
    """Moment-matched single-lobe ground truth of a Swatch (module docstring)."""
    from takigi.models.geometry import tangent_frame

    n_k = swatch.normal                               # (S, H, W, 3)
    psi_k = swatch.psi
    mass = swatch.rho_s.mean(axis=-1)                 # (S, H, W) beckmann lobe mass
    w = mass / np.maximum(mass.sum(axis=0, keepdims=True), 1e-12)
    # weighted axial mean of the tangents
    c2 = np.sum(w * np.cos(2 * psi_k), axis=0)
    s2 = np.sum(w * np.sin(2 * psi_k), axis=0)
    psi0 = 0.5 * np.arctan2(s2, c2)
    n0 = np.sum(w[..., None] * n_k, axis=0)
    n0 /= np.linalg.norm(n0, axis=-1, keepdims=True)
    tk, _ = tangent_frame(n_k, psi_k)
    for _ in range(3):
        t0, b0 = tangent_frame(n0, psi0)
        nz = _dot(n_k, n0)
        mu_k = np.stack([_dot(n_k, t0) / nz, _dot(n_k, b0) / nz], axis=-1)     # (S, H, W, 2)
        mu = np.sum(w[..., None] * mu_k, axis=0)
        n_new = n0 + mu[..., :1] * t0 + mu[..., 1:] * b0
        n0 = n_new / np.linalg.norm(n_new, axis=-1, keepdims=True)
    t0, b0 = tangent_frame(n0, psi0)
    nz = _dot(n_k, n0)
    mu_k = np.stack([_dot(n_k, t0) / nz, _dot(n_k, b0) / nz], axis=-1)
    mu = np.sum(w[..., None] * mu_k, axis=0)                                   # ~0 after iterating
    a_k = np.arctan2(_dot(tk, b0), _dot(tk, t0))
    ca, sa = np.cos(a_k), np.sin(a_k)
    vx, vy = swatch.sigma_x ** 2, swatch.sigma_y ** 2
    cxx = ca * ca * vx + sa * sa * vy
    cyy = sa * sa * vx + ca * ca * vy
    cxy = ca * sa * (vx - vy)
    cov_lobes = np.stack([np.sum(w * cxx, 0), np.sum(w * cxy, 0), np.sum(w * cyy, 0)], axis=-1)
    d = mu_k - mu
    cov = cov_lobes + np.stack([np.sum(w * d[..., 0] ** 2, 0), np.sum(w * d[..., 0] * d[..., 1], 0),
                                np.sum(w * d[..., 1] ** 2, 0)], axis=-1)
    # eigen-decomposition of [[a, b], [b, c]]
    a, b, c = cov[..., 0], cov[..., 1], cov[..., 2]
    beta = 0.5 * np.arctan2(2 * b, a - c)             # angle of the major axis in (T0, B0)
    mid, rad = 0.5 * (a + c), np.sqrt(0.25 * (a - c) ** 2 + b * b)
    lam_major, lam_minor = mid + rad, np.maximum(mid - rad, 1e-12)
    # lobe x axis: the eigen-axis nearer T0 (the sub-facets' thread direction)
    near_x = np.abs(np.cos(beta)) >= np.sqrt(0.5)
    ang = np.where(near_x, beta, beta - 0.5 * np.pi)
    sx2 = np.where(near_x, lam_major, lam_minor)
    sy2 = np.where(near_x, lam_minor, lam_major)
    t_eq = np.cos(ang)[..., None] * t0 + np.sin(ang)[..., None] * b0
    # psi whose Gram-Schmidt tangent is t_eq: the sample-plane direction of t_eq - (t_z/n_z) n
    p = t_eq - (t_eq[..., 2:] / n0[..., 2:]) * n0
    psi = np.mod(np.arctan2(p[..., 1], p[..., 0]), np.pi)
    rho_s = swatch.rho_s.mean(axis=0)
    rho_d = np.einsum("shwc,shwk,hwk->hwc", swatch.rho_d, n_k, n0) / n_k.shape[0]
    # single-lobe criterion
    inv_det = 1.0 / np.maximum(cov_lobes[..., 0] * cov_lobes[..., 2] - cov_lobes[..., 1] ** 2, 1e-30)
    m2 = (d[..., 0] ** 2 * cov_lobes[..., 2] - 2 * d[..., 0] * d[..., 1] * cov_lobes[..., 1]
          + d[..., 1] ** 2 * cov_lobes[..., 0]) * inv_det
    offset = np.sqrt(np.max(m2, axis=0))
    same_mat = np.all(swatch.material == swatch.material[:1], axis=0)
    dpsi = np.abs(np.angle(np.exp(2j * (psi_k - psi0)))) / 2.0
    psi_ok = np.all(dpsi <= np.deg2rad(PSI_SPREAD_DEG), axis=0)
    single = same_mat & psi_ok & (offset <= MAX_OFFSET)
    sx, sy = np.sqrt(sx2), np.sqrt(sy2)
    ratio = np.maximum(sx, sy) / np.minimum(sx, sy)
    return Truth(rho_d=rho_d, rho_s=rho_s, normal=n0, psi=psi, sigma_x=sx, sigma_y=sy,
                 single_lobe=single, psi_defined=single & (ratio >= PSI_MIN_RATIO),
                 region=swatch.region.copy(), offset=offset, regions=tuple(swatch.regions))


def save_truth(truth: Truth, path: str | os.PathLike) -> None:
    """Write truth.npz atomically (fields: docs/formats/capture.md, "Ground truth")."""
    from takigi.atomic import atomic_file

    with atomic_file(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(
                f, format=np.array("takigi.truth"), version=np.array(1), model=np.array(truth.model),
                rho_d=truth.rho_d.astype(np.float32), rho_s=truth.rho_s.astype(np.float32),
                normal=truth.normal.astype(np.float32), psi_deg=np.rad2deg(truth.psi).astype(np.float32),
                sigma_x=truth.sigma_x.astype(np.float32), sigma_y=truth.sigma_y.astype(np.float32),
                single_lobe=truth.single_lobe, psi_defined=truth.psi_defined,
                region=truth.region.astype(np.int16), regions=np.array(truth.regions),
                offset=truth.offset.astype(np.float32))


def load_truth(path: str | os.PathLike) -> Truth:
    from takigi.errors import InputError

    try:
        z = np.load(path)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read ground truth ({exc}); expected a truth.npz written by "
                         "`takigi capture simulate`", path=path) from None
    with z:
        if str(z.get("format", "")) != "takigi.truth":
            raise InputError("not a takigi ground-truth file (format != 'takigi.truth')", path=path)
        return Truth(rho_d=z["rho_d"], rho_s=z["rho_s"], normal=z["normal"], psi=np.deg2rad(z["psi_deg"]),
                     sigma_x=z["sigma_x"], sigma_y=z["sigma_y"], single_lobe=z["single_lobe"],
                     psi_defined=z["psi_defined"], region=z["region"], offset=z["offset"],
                     regions=tuple(str(r) for r in z["regions"]), model=str(z["model"]))
