"""Lunar position and phase: Meeus, Astronomical Algorithms (2nd ed. 1998), chapter 47
(ELP-2000/82 truncated to the 60 + 60 periodic terms of its tables 47.A and 47.B) and
chapter 48 (illuminated fraction), with SPA's topocentric/refraction steps (astro.py).

Accuracy, as Meeus states for ch. 47: about 10" in longitude and 4" in latitude (the
truncated series); tested against Meeus example 47.a (1992-04-12 0h TD: lambda 133.162655,
beta -3.229126 degrees, distance 368409.7 km). The moon's brightness (moonlight
irradiance, sky.py) needs far less.
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass

import numpy as np

from takigi.lighting import astro, sun

# Table 47.A: D, M, M', F, sum_l coefficient (1e-6 deg), sum_r coefficient (1e-3 km)
_LR = np.array([
    (0, 0, 1, 0, 6288774, -20905355), (2, 0, -1, 0, 1274027, -3699111), (2, 0, 0, 0, 658314, -2955968),
    (0, 0, 2, 0, 213618, -569925), (0, 1, 0, 0, -185116, 48888), (0, 0, 0, 2, -114332, -3149),
    (2, 0, -2, 0, 58793, 246158), (2, -1, -1, 0, 57066, -152138), (2, 0, 1, 0, 53322, -170733),
    (2, -1, 0, 0, 45758, -204586), (0, 1, -1, 0, -40923, -129620), (1, 0, 0, 0, -34720, 108743),
    (0, 1, 1, 0, -30383, 104755), (2, 0, 0, -2, 15327, 10321), (0, 0, 1, 2, -12528, 0),
    (0, 0, 1, -2, 10980, 79661), (4, 0, -1, 0, 10675, -34782), (0, 0, 3, 0, 10034, -23210),
    (4, 0, -2, 0, 8548, -21636), (2, 1, -1, 0, -7888, 24208), (2, 1, 0, 0, -6766, 30824),
    (1, 0, -1, 0, -5163, -8379), (1, 1, 0, 0, 4987, -16675), (2, -1, 1, 0, 4036, -12831),
    (2, 0, 2, 0, 3994, -10445), (4, 0, 0, 0, 3861, -11650), (2, 0, -3, 0, 3665, 14403),
    (0, 1, -2, 0, -2689, -7003), (2, 0, -1, 2, -2602, 0), (2, -1, -2, 0, 2390, 10056),
    (1, 0, 1, 0, -2348, 6322), (2, -2, 0, 0, 2236, -9884), (0, 1, 2, 0, -2120, 5751),
    (0, 2, 0, 0, -2069, 0), (2, -2, -1, 0, 2048, -4950), (2, 0, 1, -2, -1773, 4130),
    (2, 0, 0, 2, -1595, 0), (4, -1, -1, 0, 1215, -3958), (0, 0, 2, 2, -1110, 0),
    (3, 0, -1, 0, -892, 3258), (2, 1, 1, 0, -810, 2616), (4, -1, -2, 0, 759, -1897),
    (0, 2, -1, 0, -713, -2117), (2, 2, -1, 0, -700, 2354), (2, 1, -2, 0, 691, 0),
    (2, -1, 0, -2, 596, 0), (4, 0, 1, 0, 549, -1423), (0, 0, 4, 0, 537, -1117),
    (4, -1, 0, 0, 520, -1571), (1, 0, -2, 0, -487, -1739), (2, 1, 0, -2, -399, 0),
    (0, 0, 2, -2, -381, -4421), (1, 1, 1, 0, 351, 0), (3, 0, -2, 0, -340, 0),
    (4, 0, -3, 0, 330, 0), (2, -1, 2, 0, 327, 0), (0, 2, 1, 0, -323, 1165),
    (1, 1, -1, 0, 299, 0), (2, 0, 3, 0, 294, 0), (2, 0, -1, -2, 0, 8752),
], dtype=np.float64)

# Table 47.B: D, M, M', F, sum_b coefficient (1e-6 deg)
_B = np.array([
    (0, 0, 0, 1, 5128122), (0, 0, 1, 1, 280602), (0, 0, 1, -1, 277693), (2, 0, 0, -1, 173237),
    (2, 0, -1, 1, 55413), (2, 0, -1, -1, 46271), (2, 0, 0, 1, 32573), (0, 0, 2, 1, 17198),
    (2, 0, 1, -1, 9266), (0, 0, 2, -1, 8822), (2, -1, 0, -1, 8216), (2, 0, -2, -1, 4324),
    (2, 0, 1, 1, 4200), (2, 1, 0, -1, -3359), (2, -1, -1, 1, 2463), (2, -1, 0, 1, 2211),
    (2, -1, -1, -1, 2065), (0, 1, -1, -1, -1870), (4, 0, -1, -1, 1828), (0, 1, 0, 1, -1794),
    (0, 0, 0, 3, -1749), (0, 1, -1, 1, -1565), (1, 0, 0, 1, -1491), (0, 1, 1, 1, -1475),
    (0, 1, 1, -1, -1410), (0, 1, 0, -1, -1344), (1, 0, 0, -1, -1335), (0, 0, 3, 1, 1107),
    (4, 0, 0, -1, 1021), (4, 0, -1, 1, 833), (0, 0, 1, -3, 777), (4, 0, -2, 1, 671),
    (2, 0, 0, -3, 607), (2, 0, 2, -1, 596), (2, -1, 1, -1, 491), (2, 0, -2, 1, -451),
    (0, 0, 3, -1, 439), (2, 0, 2, 1, 422), (2, 0, -3, -1, 421), (2, 1, -1, 1, -366),
    (2, 1, 0, 1, -351), (4, 0, 0, 1, 331), (2, -1, 1, 1, 315), (2, -2, 0, -1, 302),
    (0, 0, 1, 3, -283), (2, 1, 1, -1, -229), (1, 1, 0, -1, 223), (1, 1, 0, 1, 223),
    (0, 1, -2, -1, -220), (2, 1, -1, -1, -220), (1, 0, 1, 1, -185), (2, -1, -2, -1, 181),
    (0, 1, 2, 1, -177), (4, 0, -2, -1, 176), (4, -1, -1, -1, 166), (1, 0, 1, -1, -164),
    (4, 0, 1, -1, 132), (1, 0, -1, -1, -119), (4, -1, 0, -1, 115), (2, -2, 0, 1, 107),
], dtype=np.float64)

MOON_RADIUS_KM = 1737.4


@dataclass
class MoonGeocentric:
    lon_deg: float       # geometric ecliptic longitude
    lat_deg: float
    distance_km: float
    sum_l: float
    sum_b: float
    sum_r: float


def moon_geocentric(T: float) -> MoonGeocentric:
    """Geocentric ecliptic longitude/latitude (mean equinox of date) and distance, Meeus ch. 47."""
    Lp = 218.3164477 + 481267.88123421 * T - 0.0015786 * T ** 2 + T ** 3 / 538841 - T ** 4 / 65194000
    D = 297.8501921 + 445267.1114034 * T - 0.0018819 * T ** 2 + T ** 3 / 545868 - T ** 4 / 113065000
    M = 357.5291092 + 35999.0502909 * T - 0.0001536 * T ** 2 + T ** 3 / 24490000
    Mp = 134.9633964 + 477198.8675055 * T + 0.0087414 * T ** 2 + T ** 3 / 69699 - T ** 4 / 14712000
    F = 93.2720950 + 483202.0175233 * T - 0.0036539 * T ** 2 - T ** 3 / 3526000 + T ** 4 / 863310000
    A1 = math.radians(119.75 + 131.849 * T)
    A2 = math.radians(53.09 + 479264.290 * T)
    A3 = math.radians(313.45 + 481266.484 * T)
    E = 1 - 0.002516 * T - 0.0000074 * T ** 2
    args = np.radians(np.array([D, M, Mp, F]))

    def series(tab, col, fn):
        arg = tab[:, :4] @ args
        ecc = E ** np.abs(tab[:, 1])      # terms with M carry E^|M| (Meeus, after table 47.B)
        return float(np.sum(tab[:, col] * ecc * fn(arg)))

    sl = series(_LR, 4, np.sin)
    sr = series(_LR, 5, np.cos)
    sb = series(_B, 4, np.sin)
    Lr, Mpr, Fr = math.radians(Lp), math.radians(Mp), math.radians(F)
    sl += 3958 * math.sin(A1) + 1962 * math.sin(Lr - Fr) + 318 * math.sin(A2)
    sb += (-2235 * math.sin(Lr) + 382 * math.sin(A3) + 175 * math.sin(A1 - Fr) + 175 * math.sin(A1 + Fr)
           + 127 * math.sin(Lr - Mpr) - 115 * math.sin(Lr + Mpr))
    return MoonGeocentric((Lp + sl / 1e6) % 360.0, sb / 1e6, 385000.56 + sr / 1000.0, sl, sb, sr)


@dataclass
class MoonPosition:
    zenith_deg: float
    azimuth_deg: float            # from north, eastwards
    elevation_deg: float
    elevation_true_deg: float
    ra_deg: float
    dec_deg: float
    distance_km: float
    phase_angle_deg: float        # sun-moon-earth angle (0 = full moon)
    illuminated_fraction: float
    angular_radius_deg: float

    def direction(self):
        return sun.horizontal_to_scene(self.azimuth_deg, self.elevation_deg)


def moon_position(t: _dt.datetime, lat_deg: float, lon_deg: float, elevation_m: float = 0.0,
                  pressure_mbar: float | None = 1010.0, temperature_c: float = 10.0,
                  delta_t: float | None = None) -> MoonPosition:
    jd, T, delta_t = astro.site_centuries_tt(t, lat_deg, lon_deg, elevation_m, pressure_mbar, temperature_c,
                                             delta_t)
    g = moon_geocentric(T)
    nut = astro.nutation(T)
    lam = g.lon_deg + nut.dpsi_deg
    ra, dec = astro.ecliptic_to_equatorial(lam, g.lat_deg, nut.eps_deg)
    gast = astro.apparent_sidereal_time_deg(jd, T, nut)
    parallax = math.degrees(math.asin(6378.14 / g.distance_km))   # Meeus eq. 47 (horizontal parallax)
    hz = astro.topocentric_horizontal(ra, dec, gast, parallax, lat_deg, lon_deg, elevation_m, pressure_mbar,
                                      temperature_c)
    # phase (Meeus ch. 48, eq. 48.2-48.3 with the sun's longitude)
    lam_sun, _, R, _ = sun.sun_apparent(T)
    cos_psi = math.cos(math.radians(g.lat_deg)) * math.cos(math.radians(lam - lam_sun))
    psi = math.acos(max(-1.0, min(1.0, cos_psi)))
    R_km = R * sun.AU_KM
    i = math.atan2(R_km * math.sin(psi), g.distance_km - R_km * math.cos(psi))
    k = (1 + math.cos(i)) / 2
    return MoonPosition(hz.zenith_deg, hz.azimuth_deg, hz.elevation_deg, hz.elevation_true_deg, ra, dec,
                        g.distance_km, math.degrees(i), k,
                        math.degrees(math.asin(MOON_RADIUS_KM / g.distance_km)))
