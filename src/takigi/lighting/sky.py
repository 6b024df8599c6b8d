"""A physically based clear sky from day through civil twilight into night, in absolute units.

Model (named, with its valid range):
- **Single scattering** in a spherical, layered atmosphere, integrated numerically along each
  view ray (Nishita et al., "Display of the Earth taking into account atmospheric scattering",
  SIGGRAPH 1993). Rayleigh: beta_R(lambda) = 33.1e-6 (440 nm / lambda)^4.05 per m, scale height
  8 km (Bruneton and Neyret, "Precomputed atmospheric scattering", EGSR 2008). Mie: scattering
  3.996e-6 /m, extinction 4.44e-6 /m, scale height 1.2 km, Cornette-Shanks phase with g = 0.8
  (the values of Bruneton's 2017 reference implementation). Ozone absorption (Chappuis band):
  a 300 DU column in a tent profile peaking at 25 km (that implementation's profile), cross
  sections tabulated below (approximate values read from the 293 K spectrum of Serdyuchenko
  et al. 2014 at 20 nm; ~10 % accuracy).
- The sunlit part of each view ray is found exactly (a sample in the Earth's shadow gets no
  sunlight), so the model keeps working with the sun **below** the horizon: this is what
  makes twilight.
- **Multiple scattering** (orders >= 2) by Hillaire's approximation ("A scalable and production
  ready sky and atmosphere rendering technique", EGSR 2020, section 5.5): a table over height
  and sun zenith cosine of Psi = L2 / (1 - f_ms), the second-order radiance from an isotropic
  phase plus the sunlit Lambertian ground, summed to all orders as a geometric series; added
  as isotropic in-scattering along each view ray. Its assumption (a point's neighbourhood is
  lit like the point) is rough where the Earth's shadow passes close by, i.e. in deep twilight.
  Valid range: sun elevation >= -6 degrees (civil twilight) as a physical model; down to about
  -12 degrees qualitatively (it keeps the ozone-blue twilight zenith); below, the night floor
  dominates. `multiple_scattering=False` gives the single-scattering model.
- Spectral: 21 wavelengths 380-780 nm; extraterrestrial sun = 5778 K blackbody scaled to the
  solar constant 1361 W m^-2 (a coarse approximation of the measured spectrum, not compared
  with ASTM E-490 here), integrated with CIE 1931 CMFs to linear Rec.709 (colour.py).
- **Moon**: moonlit sky = the same single-scattering sky for the moon's direction scaled by the
  ratio of moon to sun illuminance (moonlight is reflected sunlight; spectrum approximated as
  solar). Moon illuminance outside the atmosphere from its phase angle alpha (degrees) by
  Krisciunas and Schaefer (1991, PASP 103, eq. 8-9): V = -12.73 + 0.026 |alpha| + 4e-9 alpha^4,
  I = 10^(-0.4 (V + 16.57)) foot-candles = 2.54e-6 10^(-0.4 V) lux, times (384400 km / distance)^2.
- **Night floor**: airglow + integrated starlight + zodiacal light as a constant radiance of
  luminance `night_floor_cd_m2` (default 1.7e-4 cd/m^2 = 22.0 mag/arcsec^2 in V, the natural
  zenith background adopted by Falchi et al. 2016, "The new world atlas of artificial night sky
  brightness", Science Advances; a city site such as Kyoto is 10-50x brighter: set it), with
  the colour of a 4000 K blackbody (approximation).
- Ground: below the horizon a Lambertian ground of albedo `ground_albedo` lit by the sky and
  sun's horizontal irradiance (one bounce, no shadowing).

Units: radiance in W m^-2 sr^-1 per Rec.709 channel (Y x 683 = cd/m^2).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import asdict, dataclass

import numpy as np

from takigi.lighting import colour
from takigi.lighting.panorama import Panorama, pixel_directions, row_solid_angles

R_EARTH = 6360e3
R_TOP = 6420e3
LAMBDA_NM = np.arange(380.0, 781.0, 20.0)
D_LAMBDA = 20.0
SOLAR_CONSTANT = 1361.0
T_SUN = 5778.0
SUN_SOLID_ANGLE = 6.794e-5   # sr, the solar disk (semi-diameter 0.2666 deg)

# ozone absorption cross section (m^2 / molecule), 380..780 nm every 20 nm (approximate, see above)
_O3_CROSS = np.array([0.0, 0.0, 0.01, 0.05, 0.19, 0.39, 0.85, 1.58, 2.3, 3.2, 4.1, 4.8, 5.0,
                      4.2, 3.3, 2.4, 1.6, 1.0, 0.6, 0.35, 0.2]) * 1e-25


@dataclass
class AtmosphereParams:
    rayleigh_440: float = 33.1e-6      # 1/m at 440 nm (Bruneton and Neyret 2008)
    rayleigh_height: float = 8000.0
    mie_scattering: float = 3.996e-6
    mie_extinction: float = 4.440e-6
    mie_height: float = 1200.0
    mie_g: float = 0.8
    ozone_du: float = 300.0
    ground_albedo: float = 0.15
    night_floor_cd_m2: float = 1.7e-4
    site_elevation_m: float = 0.0
    multiple_scattering: bool = True   # Hillaire (2020) approximation of all orders >= 2


def solar_spectrum() -> np.ndarray:
    """Extraterrestrial solar spectral irradiance W m^-2 nm^-1 at LAMBDA_NM (blackbody approx.)."""
    sigma = 5.670374419e-8
    bb = colour.planck(LAMBDA_NM, T_SUN)            # W m^-2 sr^-1 nm^-1
    # irradiance at 1 AU = pi B * (R_sun/AU)^2 ; scale so the total over all wavelengths = solar constant
    return np.pi * bb * SOLAR_CONSTANT / (sigma * T_SUN ** 4)


class Atmosphere:
    """Precomputed coefficients and the transmittance table of one atmosphere."""

    def __init__(self, params: AtmosphereParams | None = None):
        self.p = params or AtmosphereParams()
        p = self.p
        self.beta_r = p.rayleigh_440 * (440.0 / LAMBDA_NM) ** 4.05
        # ozone tent profile: peak density at 25 km, zero at 10 and 40 km; column = ozone_du
        column = p.ozone_du * 2.687e20      # molecules / m^2 (1 DU = 2.687e20 m^-2)
        self.ozone_peak = column / 15e3     # tent of half-width 15 km has integral peak * 15 km
        self.beta_o = _O3_CROSS
        self.r_cam = R_EARTH + p.site_elevation_m + 1.0
        self._build_transmittance()
        self.lut_ms = self._build_multiple_scattering() if self.p.multiple_scattering else None

    def densities(self, h: np.ndarray):
        h = np.maximum(h, 0.0)
        rho_r = np.exp(-h / self.p.rayleigh_height)
        rho_m = np.exp(-h / self.p.mie_height)
        rho_o = np.maximum(0.0, 1.0 - np.abs(h - 25e3) / 15e3) * self.ozone_peak
        return rho_r, rho_m, rho_o

    def extinction(self, rho_r, rho_m, rho_o):
        """(..., n_lambda) extinction coefficient from densities (...)."""
        return (rho_r[..., None] * self.beta_r + (rho_m * self.p.mie_extinction)[..., None]
                + rho_o[..., None] * self.beta_o)

    def _build_transmittance(self, n_h: int = 64, n_mu: int = 256, steps: int = 96):
        # heights with quadratic spacing (finer near the ground), mu in [-1, 1]
        self.lut_h = (np.linspace(0, 1, n_h) ** 2) * (R_TOP - R_EARTH)
        self.lut_mu = np.linspace(-1, 1, n_mu)
        r = R_EARTH + self.lut_h[:, None]
        mu = self.lut_mu[None, :]
        # distance to the top of the atmosphere along (r, mu)
        dist = -r * mu + np.sqrt(np.maximum(r * r * (mu * mu - 1) + R_TOP * R_TOP, 0))
        s = (np.arange(steps) + 0.5) / steps
        ds = dist / steps
        rr = np.sqrt(r[..., None] ** 2 + (dist[..., None] * s) ** 2 + 2 * r[..., None] * mu[..., None] * dist[..., None] * s)
        # column densities of the three species (midpoint rule), then per wavelength
        cols = [d.sum(axis=2) * ds for d in self.densities(rr - R_EARTH)]   # 3 x (n_h, n_mu)
        self.lut_tau = self.extinction(*cols)                                # (n_h, n_mu, L)

    def scattering(self, rho_r, rho_m):
        """(..., L) scattering coefficient (Rayleigh + Mie) from densities (...)."""
        return rho_r[..., None] * self.beta_r + (rho_m * self.p.mie_scattering)[..., None]

    def _build_multiple_scattering(self, n_h: int = 24, n_mu: int = 48, n_dir: int = 64, steps: int = 24):
        """Hillaire, "A scalable and production ready sky and atmosphere rendering technique",
        EGSR 2020, section 5.5: at each (height, sun zenith cosine) the second-order radiance
        L2 = int L'(x, -w) p_u dw (single scattering arriving from every direction w with an
        isotropic phase p_u = 1/(4 pi), plus sunlight reflected by the Lambertian ground) and the
        transfer f_ms = int L_f(x, -w) p_u dw; all higher orders sum to Psi = L2 / (1 - f_ms)
        (his eq. 9, isotropic-phase approximation). Stored per unit extraterrestrial irradiance."""
        from takigi.lighting.error import fibonacci_sphere

        hs = (np.linspace(0, 1, n_h) ** 2) * (R_TOP - R_EARTH - 1.0)
        mus = np.linspace(-1, 1, n_mu)
        dirs = fibonacci_sphere(n_dir)
        u = (np.arange(steps) + 0.5) / steps
        albedo = self.p.ground_albedo
        lut = np.zeros((n_h, n_mu, len(LAMBDA_NM)))
        for a, h in enumerate(hs):
            x = np.array([0.0, R_EARTH + h, 0.0])
            b = dirs @ x
            c_top = x @ x - R_TOP ** 2
            t_top = -b + np.sqrt(np.maximum(b * b - c_top, 0))
            disc_g = b * b - (x @ x - R_EARTH ** 2)
            hits = (disc_g > 0) & (b < 0)
            t_end = np.where(hits, -b - np.sqrt(np.maximum(disc_g, 0)), t_top)       # (D,)
            t = t_end[:, None] * u[None, :]
            dt = (t_end / steps)[:, None]
            pos = x[None, None, :] + t[..., None] * dirs[:, None, :]                 # (D, S, 3)
            r = np.linalg.norm(pos, axis=-1)
            rho = self.densities(r - R_EARTH)
            ext = self.extinction(*rho)
            sca = self.scattering(rho[0], rho[1])
            tau = np.cumsum(ext * dt[..., None], axis=1) - 0.5 * ext * dt[..., None]
            t_cam = np.exp(-tau)                                                      # (D, S, L)
            l_f = np.sum(t_cam * sca * dt[..., None], axis=1)                         # (D, L)
            f_ms = l_f.mean(axis=0)            # int L_f p_u dw over the sphere = the mean over dirs
            gpos = x[None, :] + t_end[:, None] * dirs
            t_ground = np.exp(-(tau[:, -1] + 0.5 * ext[:, -1] * dt))                  # (D, L) to the ground
            for k, mu in enumerate(mus):
                sun = np.array([np.sqrt(max(0.0, 1 - mu * mu)), mu, 0.0])
                mu_p = (pos @ sun) / r
                shadow = (mu_p < 0) & (r * r * (1 - mu_p * mu_p) < R_EARTH ** 2)
                t_sun = np.exp(-self.tau_to_top(r - R_EARTH, mu_p)) * (~shadow)[..., None]
                l2 = np.sum(t_cam * sca * t_sun * dt[..., None], axis=1) / (4 * np.pi)   # (D, L)
                # ground bounce: Lambertian, lit by the sun (no sky light: that is a higher order)
                gn = gpos / np.linalg.norm(gpos, axis=1, keepdims=True)
                cos_g = gn @ sun
                t_sun_g = np.exp(-self.tau_to_top(np.zeros(n_dir), cos_g)) * (cos_g > 0)[:, None]
                l2 = l2 + hits[:, None] * t_ground * albedo / np.pi * np.maximum(cos_g, 0)[:, None] * t_sun_g
                lut[a, k] = l2.mean(axis=0) / (1.0 - f_ms)
        self.ms_h, self.ms_mu = hs, mus
        return lut

    def multiple_scattering(self, h: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """(..., L) Psi_ms (radiance per unit extraterrestrial irradiance, isotropic), bilinear."""
        fh = np.sqrt(np.clip(h / (R_TOP - R_EARTH - 1.0), 0, 1)) * (len(self.ms_h) - 1)
        fm = (np.clip(mu, -1, 1) + 1) / 2 * (len(self.ms_mu) - 1)
        i0 = np.minimum(fh.astype(int), len(self.ms_h) - 2)
        j0 = np.minimum(fm.astype(int), len(self.ms_mu) - 2)
        a = (fh - i0)[..., None]
        b = (fm - j0)[..., None]
        t = self.lut_ms
        return ((1 - a) * (1 - b) * t[i0, j0] + a * (1 - b) * t[i0 + 1, j0]
                + (1 - a) * b * t[i0, j0 + 1] + a * b * t[i0 + 1, j0 + 1])

    def tau_to_top(self, h: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """(..., L) optical depth from height h along zenith-cosine mu to space (bilinear lookup)."""
        fh = np.sqrt(np.clip(h / (R_TOP - R_EARTH), 0, 1)) * (len(self.lut_h) - 1)
        fm = (np.clip(mu, -1, 1) + 1) / 2 * (len(self.lut_mu) - 1)
        i0 = np.minimum(fh.astype(int), len(self.lut_h) - 2)
        j0 = np.minimum(fm.astype(int), len(self.lut_mu) - 2)
        a = (fh - i0)[..., None]
        b = (fm - j0)[..., None]
        t = self.lut_tau
        return ((1 - a) * (1 - b) * t[i0, j0] + a * (1 - b) * t[i0 + 1, j0]
                + (1 - a) * b * t[i0, j0 + 1] + a * b * t[i0 + 1, j0 + 1])

    def sky_radiance(self, view: np.ndarray, light_dir: np.ndarray, steps: int = 40) -> np.ndarray:
        """(V, L) single-scattered spectral radiance per unit extraterrestrial irradiance (1/sr/nm
        scale factor times E(lambda)) for view directions (V, 3) in the scene frame (Y up), light
        (sun or moon) direction (3,). View rays below the horizon return the atmosphere between
        camera and ground."""
        c = np.array([0.0, self.r_cam, 0.0])              # Earth centre at origin
        v = np.asarray(view, dtype=np.float64)
        ld = np.asarray(light_dir, dtype=np.float64)
        b = v @ c
        disc = b * b - (c @ c - R_TOP ** 2)
        t_top = -b + np.sqrt(np.maximum(disc, 0))
        disc_g = b * b - (c @ c - R_EARTH ** 2)
        hits = (disc_g > 0) & (b < 0)
        t_ground = np.where(hits, -b - np.sqrt(np.maximum(disc_g, 0)), np.inf)
        t_end = np.minimum(t_top, t_ground)
        # samples with spacing growing towards the far end (most scattering is near the camera)
        u = (np.arange(steps) + 0.5) / steps
        w = u ** 2
        dw = 2 * u / steps
        t = t_end[:, None] * w[None, :]
        dt = t_end[:, None] * dw[None, :]
        pos = c[None, None, :] + t[..., None] * v[:, None, :]
        r = np.linalg.norm(pos, axis=-1)
        h = r - R_EARTH
        rho_r, rho_m, rho_o = self.densities(h)
        ext = self.extinction(rho_r, rho_m, rho_o)                       # (V, S, L)
        tau_cam = np.cumsum(ext * dt[..., None], axis=1) - 0.5 * ext * dt[..., None]
        mu_l = (pos @ ld) / r
        # Earth's shadow: the ray towards the light from pos hits the ground
        shadow = (mu_l < 0) & (r * r * (1 - mu_l * mu_l) < R_EARTH ** 2)
        tau_l = self.tau_to_top(h, mu_l)
        trans = np.exp(-(tau_cam + tau_l)) * (~shadow)[..., None]
        cos_t = v @ ld
        pr = 3.0 / (16 * np.pi) * (1 + cos_t ** 2)
        g = self.p.mie_g
        pm = 3.0 / (8 * np.pi) * (1 - g * g) * (1 + cos_t ** 2) / ((2 + g * g) * (1 + g * g - 2 * g * cos_t) ** 1.5)
        scat = (rho_r[..., None] * self.beta_r * pr[:, None, None]
                + (rho_m * self.p.mie_scattering)[..., None] * pm[:, None, None])
        out = np.sum(trans * scat * dt[..., None], axis=1)
        if self.lut_ms is not None:
            # orders >= 2 (Hillaire 2020): isotropic in-scattering of Psi_ms at each sample
            ms = self.multiple_scattering(h, mu_l) * self.scattering(rho_r, rho_m)
            out = out + np.sum(np.exp(-tau_cam) * ms * dt[..., None], axis=1)
        return out

    def ground_transmittance(self, light_dir: np.ndarray) -> np.ndarray:
        """(L,) transmittance from the site to space towards light_dir (0 below the geometric horizon)."""
        mu = float(light_dir[1])
        r = self.r_cam
        if mu < 0 and r * r * (1 - mu * mu) < R_EARTH ** 2:
            return np.zeros(len(LAMBDA_NM))
        return np.exp(-self.tau_to_top(np.array(self.p.site_elevation_m), np.array(mu)))


def moon_illuminance_lux(phase_angle_deg: float, distance_km: float) -> float:
    """Moonlight illuminance outside the atmosphere (lux), Krisciunas and Schaefer (1991) eq. 8-9."""
    a = abs(phase_angle_deg)
    v = -12.73 + 0.026 * a + 4e-9 * a ** 4
    return 2.54e-6 * 10 ** (-0.4 * v) * (384400.0 / distance_km) ** 2


@dataclass
class SkyFrame:
    panorama: Panorama                   # W m^-2 sr^-1, the sky dome (+ ground), no sun/moon disk
    sun_rgb: np.ndarray                  # (3,) irradiance at normal incidence of the sun disk, W m^-2
    moon_rgb: np.ndarray
    sun_dir: np.ndarray
    moon_dir: np.ndarray
    zenith_luminance_cd_m2: float


def disk_irradiances(atm: Atmosphere, sun_dir, moon_dir, moon_phase_angle_deg: float,
                     moon_distance_km: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(sun_rgb, moon_rgb, k_moon): the disks' irradiance at normal incidence at the site (W m^-2
    per channel, 0 once the disk's top has set) and the moon/sun illuminance ratio outside the
    atmosphere."""
    e_sun = solar_spectrum()
    sun_dir = np.asarray(sun_dir, float)
    moon_dir = np.asarray(moon_dir, float)
    sun_lux = colour.K_M * float(colour.spectrum_to_rgb(e_sun, LAMBDA_NM, D_LAMBDA) @ [0.2126, 0.7152, 0.0722])
    k_moon = moon_illuminance_lux(moon_phase_angle_deg, moon_distance_km) / sun_lux
    sun_rgb = colour.spectrum_to_rgb(e_sun * atm.ground_transmittance(sun_dir), LAMBDA_NM, D_LAMBDA)
    moon_rgb = colour.spectrum_to_rgb(e_sun * k_moon * atm.ground_transmittance(moon_dir), LAMBDA_NM, D_LAMBDA)
    sun_rgb = np.maximum(sun_rgb, 0) * (sun_dir[1] > -0.0047)    # disk gone once its top has set
    moon_rgb = np.maximum(moon_rgb, 0) * (moon_dir[1] > -0.0047)
    return sun_rgb, moon_rgb, k_moon


def sky_dome(atm: Atmosphere, sun_dir, moon_dir, k_moon: float, height: int = 64) -> tuple[np.ndarray, float]:
    """((h, 2h, 3) radiance of the sky dome, W m^-2 sr^-1, the lower half 0; zenith luminance
    cd/m^2): sunlit and moonlit sky plus the night floor, no disks, no ground."""
    w = 2 * height
    dirs = pixel_directions(height, w).reshape(-1, 3)
    up = dirs[:, 1] >= 0
    e_sun = solar_spectrum()
    spec = np.zeros((dirs.shape[0], len(LAMBDA_NM)))
    sun_dir = np.asarray(sun_dir, float)
    moon_dir = np.asarray(moon_dir, float)
    spec[up] += atm.sky_radiance(dirs[up], sun_dir) * e_sun
    if moon_dir[1] > -0.1:
        spec[up] += atm.sky_radiance(dirs[up], moon_dir) * e_sun * k_moon
    # night floor (constant radiance with a 4000 K colour), luminance night_floor_cd_m2
    floor = colour.planck(LAMBDA_NM, 4000.0)
    floor_y = float(floor @ colour.cmf(LAMBDA_NM)[:, 1] * D_LAMBDA)
    spec[up] += floor * (atm.p.night_floor_cd_m2 / colour.K_M / floor_y)
    rgb = np.maximum(colour.spectrum_to_rgb(spec, LAMBDA_NM, D_LAMBDA), 0)
    rgb[~up] = 0.0
    zen = atm.sky_radiance(np.array([[0.0, 1.0, 0.0]]), sun_dir)[0] * e_sun
    zen_y = colour.K_M * float(colour.spectrum_to_rgb(zen, LAMBDA_NM, D_LAMBDA) @ [0.2126, 0.7152, 0.0722])
    return rgb.reshape(height, w, 3), zen_y + atm.p.night_floor_cd_m2


def frame_from_dome(dome: np.ndarray, sun_dir, moon_dir, sun_rgb, moon_rgb, zenith_cd_m2: float,
                    ground_albedo: float) -> SkyFrame:
    """A SkyFrame from a dome (sky_dome's first value, or one interpolated between two) and the
    disks: below the horizon a Lambertian ground lit by the dome and the disks (one bounce)."""
    height, w = dome.shape[:2]
    dirs = pixel_directions(height, w).reshape(-1, 3)
    up = dirs[:, 1] >= 0
    rgb = np.array(dome, dtype=np.float64).reshape(-1, 3)
    sun_dir = np.asarray(sun_dir, float)
    moon_dir = np.asarray(moon_dir, float)
    sa = np.broadcast_to(row_solid_angles(height, w)[:, None], (height, w)).reshape(-1)
    e_h = (rgb[up] * (sa[up] * dirs[up, 1])[:, None]).sum(axis=0)
    e_h = e_h + sun_rgb * max(sun_dir[1], 0) + moon_rgb * max(moon_dir[1], 0)
    rgb[~up] = ground_albedo / np.pi * e_h
    pano = Panorama(rgb=rgb.reshape(height, w, 3).astype(np.float32), path=None)
    return SkyFrame(pano, sun_rgb, moon_rgb, sun_dir, moon_dir, zenith_cd_m2)


def render_sky(sun_dir, moon_dir, moon_phase_angle_deg: float, moon_distance_km: float,
               atmosphere: Atmosphere | None = None, height: int = 64) -> SkyFrame:
    """An equirectangular (2h x h) sky panorama in W m^-2 sr^-1 plus the sun and moon disk
    irradiances, for given directions (scene frame, unit, towards the body)."""
    atm = atmosphere or Atmosphere()
    sun_rgb, moon_rgb, k_moon = disk_irradiances(atm, sun_dir, moon_dir, moon_phase_angle_deg, moon_distance_km)
    dome, zen_y = sky_dome(atm, sun_dir, moon_dir, k_moon, height)
    return frame_from_dome(dome, sun_dir, moon_dir, sun_rgb, moon_rgb, zen_y, atm.p.ground_albedo)


def horizontal_illuminance_lux(frame: SkyFrame) -> float:
    """Illuminance on an unobstructed horizontal surface (sky dome + sun + moon), lux."""
    p = frame.panorama
    d = p.directions()
    up = d[..., 1] > 0
    luma = np.array([0.2126, 0.7152, 0.0722])
    e = float(((p.rgb.astype(np.float64) @ luma) * p.solid_angles() * d[..., 1])[up].sum())
    e += float(frame.sun_rgb @ luma) * max(float(frame.sun_dir[1]), 0.0)
    e += float(frame.moon_rgb @ luma) * max(float(frame.moon_dir[1]), 0.0)
    return colour.K_M * e


def params_dict(p: AtmosphereParams) -> dict:
    name = ("rayleigh_mie_ozone_single_plus_hillaire2020_multiple_scattering" if p.multiple_scattering
            else "rayleigh_mie_ozone_single_scattering")
    return {"name": name, "valid_sun_elevation_deg": ">= -6 (civil twilight); to about -12 qualitatively; "
            "below, the night floor dominates", **asdict(p)}


def sky_lightset(frame: SkyFrame, n: int = 20):
    """The frame's light set: sun and moon disks (when up) + the sky dome sampled by lloyd_sh
    into the remaining lights (SH9 correction of the dome included). Units W m^-2."""
    from takigi.lighting.lightset import LightSet
    from takigi.lighting.sampling import lloyd_sh

    disks = []
    for kind, e, d, radius in (("sun", frame.sun_rgb, frame.sun_dir, 0.2666),
                               ("moon", frame.moon_rgb, frame.moon_dir, 0.259)):
        if np.any(e > 0):
            disks.append((kind, e, d, radius))
    n_sky = max(1, n - len(disks))
    dome = lloyd_sh(frame.panorama.rgb, n_sky)
    dirs = [dome.directions] + [np.asarray(d, float)[None] for _, _, d, _ in disks]
    irr = [dome.irradiance] + [np.asarray(e, float)[None] for _, e, _, _ in disks]
    sa = [dome.solid_angle] + [np.array([np.pi * np.radians(r) ** 2]) for *_, r in disks]
    # a uniform disk of angular radius r: per-axis RMS angle r / 2 (E[x^2] = r^2 / 4)
    sp = [dome.spread] + [np.array([np.radians(r) / 2]) for *_, r in disks]
    kinds = ["sky"] * n_sky + [k for k, *_ in disks]
    return LightSet(np.concatenate(dirs), np.concatenate(irr), np.concatenate(sa), np.concatenate(sp),
                    sh9=dome.sh9, method="sky", units="W m^-2", kinds=kinds,
                    source={"kind": "sky", "width": frame.panorama.width, "height": frame.panorama.height})


def sky_series(start: _dt.datetime, until: _dt.datetime | None, step_min: float, lat_deg: float, lon_deg: float,
               params: AtmosphereParams | None = None, n_lights: int = 20, height: int = 64,
               pressure_mbar: float = 1010.0, temperature_c: float = 20.0, key_step_min: float | None = None,
               stars: bool = False):
    """(frames, document): a takigi.skyseries document (docs/formats/lights.md section 2) from
    `start` to `until` (inclusive) every `step_min` minutes, and the SkyFrames.

    `key_step_min`: run the full model only every that many minutes (and at `until`), adding
    keys by bisection where the interpolation errs by more than sky_interp.adaptive_keys' tolerances, and
    interpolate each pixel's radiance log-linearly between keys (takigi.lighting.sky_interp); the
    disks, the ground and the light sets are computed at every frame. None: the full model at
    every frame. `stars`: add the bright stars (takigi.lighting.stars) as the "stars" section."""
    from takigi.errors import InputError
    from takigi.lighting import astro
    from takigi.lighting.moon import moon_position
    from takigi.lighting.sky_interp import key_bracket, log_lerp
    from takigi.lighting.sun import sun_position

    params = params or AtmosphereParams()
    astro.check_site(lat_deg, lon_deg, params.site_elevation_m, pressure_mbar, temperature_c)
    if until is None:
        until = start
    if until < start:
        raise InputError(f"end time {until.isoformat()} is before the start {start.isoformat()}", entry="--until")
    if not np.isfinite(step_min) or step_min <= 0:
        raise InputError(f"step must be > 0 minutes, got {step_min}", entry="--step-min")
    if key_step_min is not None and (not np.isfinite(key_step_min) or key_step_min < step_min):
        raise InputError(f"the key step must be a number of minutes >= the step ({step_min}), got {key_step_min}",
                         entry="--key-step-min")
    n_frames = int(np.floor((until - start).total_seconds() / 60.0 / step_min + 1e-9)) + 1
    if n_frames > 2000:
        raise InputError(f"{n_frames} frames requested; use a larger step (at most 2000 frames)", entry="--step-min")
    atm = Atmosphere(params)
    frame_min = np.arange(n_frames) * step_min
    span = float(frame_min[-1])

    def position(minutes: float):
        t = start + _dt.timedelta(minutes=minutes)
        return (t, sun_position(t, lat_deg, lon_deg, params.site_elevation_m, pressure_mbar, temperature_c),
                moon_position(t, lat_deg, lon_deg, params.site_elevation_m, pressure_mbar, temperature_c))

    def dome_of(sp, mp):
        # the scattering geometry takes the bodies' true (unrefracted) directions: straight rays,
        # and no jump where refraction is switched off below the horizon (astro.py); the
        # disks, below, are where they are seen (refracted)
        from takigi.lighting.sun import horizontal_to_scene

        k_moon = disk_irradiances(atm, sp.direction(), mp.direction(), mp.phase_angle_deg, mp.distance_km)[2]
        return sky_dome(atm, np.array(horizontal_to_scene(sp.azimuth_deg, sp.elevation_true_deg)),
                        np.array(horizontal_to_scene(mp.azimuth_deg, mp.elevation_true_deg)), k_moon, height)

    keys = None
    if key_step_min is not None:
        from takigi.lighting.sky_interp import adaptive_keys

        def dome_at(minutes: float):
            return dome_of(*position(minutes)[1:])

        dirs = pixel_directions(height, 2 * height)
        keyd = adaptive_keys(dome_at, 0.0, span, key_step_min, step_min, row_solid_angles(height, 2 * height)[:, None],
                             dirs[..., 1] >= 0)
        key_min = np.array(list(keyd))
        keys = list(keyd.values())
    frames, docs = [], []
    for k in range(n_frames):
        t, sp, mp = position(float(frame_min[k]))
        sun_d, moon_d = np.array(sp.direction()), np.array(mp.direction())
        sun_rgb, moon_rgb, _ = disk_irradiances(atm, sun_d, moon_d, mp.phase_angle_deg, mp.distance_km)
        if keys is None:
            dome, zen = dome_of(sp, mp)
        else:
            i, j, w = key_bracket(key_min, float(frame_min[k]))
            dome = log_lerp(keys[i][0], keys[j][0], w)
            zen = float(np.exp((1 - w) * np.log(keys[i][1]) + w * np.log(keys[j][1])))
        f = frame_from_dome(dome, sun_d, moon_d, sun_rgb, moon_rgb, zen, params.ground_albedo)
        ls = sky_lightset(f, n_lights)
        frames.append(f)
        docs.append({"time_local": t.isoformat(), "time_utc": t.astimezone(_dt.timezone.utc).isoformat(),
                     "t_s": float(frame_min[k] * 60.0),
                     "sun": {"azimuth_deg": round(sp.azimuth_deg, 5), "elevation_deg": round(sp.elevation_deg, 5),
                             "direction": [round(x, 7) for x in sp.direction()]},
                     "moon": {"azimuth_deg": round(mp.azimuth_deg, 5), "elevation_deg": round(mp.elevation_deg, 5),
                              "direction": [round(x, 7) for x in mp.direction()],
                              "phase_angle_deg": round(mp.phase_angle_deg, 3),
                              "illuminated_fraction": round(mp.illuminated_fraction, 4),
                              "angular_radius_deg": round(mp.angular_radius_deg, 5),
                              "irradiance": [float(f"{x:.5g}") for x in f.moon_rgb]},
                     "sky_luminance_zenith_cd_m2": float(f"{f.zenith_luminance_cd_m2:.5g}"),
                     "horizontal_illuminance_lux": float(f"{horizontal_illuminance_lux(f):.5g}"),
                     "lightset": ls.to_dict()})
    off = start.utcoffset().total_seconds() / 3600.0
    model = params_dict(params)
    if keys is not None:
        model["interpolation"] = {"method": "log-linear per pixel and channel between key frames "
                                            "(takigi.lighting.sky_interp)", "key_step_min": key_step_min,
                                  "tolerance": {"dome": 0.04, "pixel_p99": 0.35},
                                  "key_t_s": [float(m * 60.0) for m in key_min]}
    doc = {"format": "takigi.skyseries", "version": 1,
           "site": {"lat_deg": lat_deg, "lon_deg": lon_deg, "elevation_m": params.site_elevation_m,
                    "utc_offset_h": off, "pressure_mbar": pressure_mbar, "temperature_c": temperature_c},
           "model": model, "frames": docs}
    if stars:
        from takigi.lighting.stars import star_field

        doc["stars"] = star_field(start, lat_deg, lon_deg, params.site_elevation_m)
    return frames, doc
