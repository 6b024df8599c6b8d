"""The bright stars where they are: J2000 catalogue -> precessed -> horizontal, photometry, colour.

- Catalogue: `bright_stars` (108 stars to V = 4.3 from the Hipparcos Catalogue, ESA 1997).
- Precession J2000.0 -> date: Meeus, *Astronomical Algorithms* (2nd ed. 1998), eq. 21.2-21.4
  (rigorous, angles zeta, z, theta). Nutation and annual aberration (< 20") are left out.
- Horizontal coordinates: astro.topocentric_horizontal (SPA's steps) with zero parallax and
  **no refraction** (under 0.6 degrees, only near the horizon, where the stage hides the sky).
- Over the sky series the stars turn rigidly about the celestial pole at the sidereal rate
  (Meeus eq. 12.4: 360.98564736629 degrees per UT day); `rotate_about_pole` is that rotation
  (the viewer's twin is viewer/src/sky.ts) and is tested against the full computation.
- Photometry: a star of visual magnitude V gives the illuminance E_V = 2.54e-6 10^(-0.4 V) lux
  outside the atmosphere (the zero point sky.py's moon uses, Krisciunas and Schaefer 1991).
- Extinction: k_V = 0.2 mag per air mass (a clear low-altitude site; Schaefer 1993, "Astronomy
  and the limits of vision", Vistas in Astronomy 36, section 3) with Kasten and Young's (1989,
  Applied Optics 28) air mass X = 1 / (sin h + 0.50572 (h + 6.07995 deg)^-1.6364).
- Colour: a blackbody at the effective temperature of the spectral class (the dwarf scale of
  Gray and Corbally 2009, "Stellar spectral classification", table at classes 0 and 5,
  interpolated by subclass; an approximation for giants, ~10 % in temperature).
"""

from __future__ import annotations

import datetime as _dt
import math

import numpy as np

from takigi.lighting import astro, colour
from takigi.lighting.bright_stars import rows
from takigi.lighting.sun import horizontal_to_scene

SIDEREAL_DEG_PER_S = 360.98564736629 / 86400.0
E0_LUX = 2.54e-6          # illuminance of a V = 0 star outside the atmosphere
K_V = 0.2                 # extinction, magnitudes per air mass
# effective temperature (K) at subclass 0 and 5 of each class (Gray and Corbally 2009, dwarfs)
_TEFF = {"O": (45000, 42000), "B": (30000, 15400), "A": (9600, 8200), "F": (7200, 6500),
         "G": (5900, 5600), "K": (5200, 4400), "M": (3800, 3200)}
_NEXT = {"O": "B", "B": "A", "A": "F", "F": "G", "G": "K", "K": "M", "M": "M"}


def precess_from_j2000(ra_deg: np.ndarray, dec_deg: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """(ra, dec) of date, degrees, from J2000.0 at T Julian centuries (TT) after J2000 (Meeus 21.2-21.4)."""
    a = np.radians(2306.2181 * T + 0.30188 * T * T + 0.017998 * T ** 3) / 3600.0    # zeta
    z = np.radians(2306.2181 * T + 1.09468 * T * T + 0.018203 * T ** 3) / 3600.0
    th = np.radians(2004.3109 * T - 0.42665 * T * T - 0.041833 * T ** 3) / 3600.0
    r0, d0 = np.radians(ra_deg), np.radians(dec_deg)
    A = np.cos(d0) * np.sin(r0 + a)
    B = np.cos(th) * np.cos(d0) * np.cos(r0 + a) - np.sin(th) * np.sin(d0)
    C = np.sin(th) * np.cos(d0) * np.cos(r0 + a) + np.cos(th) * np.sin(d0)
    return (np.degrees(np.arctan2(A, B) + z) % 360.0, np.degrees(np.arcsin(np.clip(C, -1, 1))))


def spectral_temperature(sp: str) -> float:
    """Effective temperature (K) of a spectral class such as 'B3' or 'K0' (see the module notes)."""
    letter = sp[:1].upper()
    if letter not in _TEFF:
        return 5800.0
    try:
        sub = float(sp[1:2])
    except ValueError:
        sub = 0.0
    t0, t5 = _TEFF[letter]
    t10 = _TEFF[_NEXT[letter]][0] if letter != "M" else 2600
    return t0 + (t5 - t0) * sub / 5 if sub <= 5 else t5 + (t10 - t5) * (sub - 5) / 5


def star_rgb(v_mag: float, sp: str) -> np.ndarray:
    """(3,) irradiance W m^-2 per Rec.709 channel outside the atmosphere (Y x 683 = E_V in lux)."""
    e_v = E0_LUX * 10 ** (-0.4 * v_mag)
    return colour.blackbody_rgb(spectral_temperature(sp)) * (e_v / colour.K_M)


def air_mass(elevation_deg: np.ndarray) -> np.ndarray:
    """Kasten and Young (1989) relative optical air mass at apparent elevation h (degrees)."""
    h = np.maximum(np.asarray(elevation_deg, dtype=np.float64), -6.0)
    return 1.0 / (np.sin(np.radians(np.maximum(h, 0.0))) + 0.50572 * (h + 6.07995) ** -1.6364)


def extinction(elevation_deg: np.ndarray) -> np.ndarray:
    """Transmitted fraction 10^(-0.4 k_V X) of a star's light at elevation h (0 below the horizon)."""
    h = np.asarray(elevation_deg, dtype=np.float64)
    return np.where(h > 0, 10 ** (-0.4 * K_V * air_mass(h)), 0.0)


def star_directions(t: _dt.datetime, lat_deg: float, lon_deg: float, elevation_m: float = 0.0) -> np.ndarray:
    """(N, 3) scene-frame unit vectors (north -Z, east +X, up +Y) of the catalogue's stars at `t`."""
    jd, T, _ = astro.site_centuries_tt(t, lat_deg, lon_deg, elevation_m, None, 10.0, None)
    nut = astro.nutation(T)
    gast = astro.apparent_sidereal_time_deg(jd, T, nut)
    cat = rows()
    ra, dec = precess_from_j2000(np.array([r[1] * 15.0 for r in cat]), np.array([r[2] for r in cat]), T)
    out = np.empty((len(cat), 3))
    for i in range(len(cat)):
        hz = astro.topocentric_horizontal(float(ra[i]), float(dec[i]), gast, 0.0, lat_deg, lon_deg, elevation_m,
                                          pressure_mbar=None)
        out[i] = horizontal_to_scene(hz.azimuth_deg, hz.elevation_deg)
    return out


def pole_direction(lat_deg: float) -> np.ndarray:
    """Scene-frame unit vector to the north celestial pole (azimuth 0, elevation = latitude)."""
    return np.array(horizontal_to_scene(0.0, lat_deg))


def rotate_about_pole(dirs: np.ndarray, pole: np.ndarray, seconds: float) -> np.ndarray:
    """Directions after `seconds` of the sky's diurnal turn: a rotation by -omega t about the
    pole (the sky turns westward, opposite to the Earth's right-handed spin about its axis);
    Rodrigues' formula."""
    a = -math.radians(SIDEREAL_DEG_PER_S * seconds)
    k = np.asarray(pole, dtype=np.float64)
    d = np.asarray(dirs, dtype=np.float64)
    return (d * math.cos(a) + np.cross(k, d) * math.sin(a)
            + np.outer(d @ k, k) * (1 - math.cos(a)))


def star_field(t: _dt.datetime, lat_deg: float, lon_deg: float, elevation_m: float = 0.0) -> dict:
    """The skyseries' "stars" section (docs/formats/lights.md section 2): every star's direction
    at `t` (the series' t_s = 0), its irradiance outside the atmosphere, and the pole and rate
    that turn them to any later t_s."""
    dirs = star_directions(t, lat_deg, lon_deg, elevation_m)
    cat = rows()
    return {"catalogue": "Hipparcos (ESA 1997) via PyEphem 4.2.1 stars.py: 108 stars, V <= 4.3",
            "directions_at": t.isoformat(), "pole_direction": [round(float(x), 7) for x in pole_direction(lat_deg)],
            "sidereal_rate_deg_s": SIDEREAL_DEG_PER_S, "extinction_mag_per_airmass": K_V,
            "units": "W m^-2 (irradiance outside the atmosphere, per Rec.709 channel)",
            "stars": [{"name": n, "v_mag": m, "spectral_class": sp,
                       "direction": [round(float(x), 7) for x in dirs[i]],
                       "irradiance": [float(f"{x:.5g}") for x in star_rgb(m, sp)]}
                      for i, (n, _, _, m, sp) in enumerate(cat)]}
