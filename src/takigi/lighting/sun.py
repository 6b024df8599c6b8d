"""Solar position: apparent geocentric coordinates (Meeus ch. 25, the algorithm of the NOAA
solar calculator), topocentric zenith/azimuth with parallax and refraction (NREL SPA steps),
sunrise and sunset.

Accuracy (stated, and tested in tests/lighting/test_sun_moon.py): Meeus gives 0.01 degree for
the sun's apparent longitude from the ch. 25 series over 1900-2100; against the NREL SPA
published test case (Reda and Andreas 2004, table A4.1: 2003-10-17 12:30:30 UTC-7,
39.742476 N, 105.1786 W, 1830.14 m, 820 mbar, 11 C, Delta T 67 s) this module reproduces
the topocentric zenith 50.11162 and azimuth 194.34024 degrees within 0.01 degree and sunrise
06:12:43 / sunset 17:20:19 within 10 s. This is NOAA class, not the full SPA (whose VSOP87
tables give 0.0003 degree); the project's uses (sky model, light directions) need ~0.05 degree.
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass

from scipy.optimize import brentq

from takigi.lighting import astro

SUN_RADIUS_DEG = 0.2666   # mean angular semi-diameter (16')
AU_KM = 149597870.7


@dataclass
class SunPosition:
    zenith_deg: float
    azimuth_deg: float            # from north, eastwards
    elevation_deg: float          # with refraction
    elevation_true_deg: float     # without refraction
    ra_deg: float
    dec_deg: float
    distance_au: float

    def direction(self):
        """Unit vector towards the sun in the scene frame (Y up, north = -Z, east = +X)."""
        return horizontal_to_scene(self.azimuth_deg, self.elevation_deg)


def horizontal_to_scene(azimuth_deg: float, elevation_deg: float):
    """Scene-frame unit vector for an azimuth (from north, eastwards) and elevation (degrees)."""
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    return (math.cos(e) * math.sin(a), math.sin(e), -math.cos(e) * math.cos(a))


def sun_apparent(T: float) -> tuple[float, float, float, astro.Nutation]:
    """Apparent ecliptic longitude (deg), latitude (0), radius vector (AU) and nutation, Meeus ch. 25."""
    L0 = 280.46646 + 36000.76983 * T + 0.0003032 * T * T
    M = math.radians(357.52911 + 35999.05029 * T - 0.0001537 * T * T)
    e = 0.016708634 - 0.000042037 * T - 0.0000001267 * T * T
    C = ((1.914602 - 0.004817 * T - 0.000014 * T * T) * math.sin(M)
         + (0.019993 - 0.000101 * T) * math.sin(2 * M) + 0.000289 * math.sin(3 * M))
    true_lon = L0 + C
    nu = M + math.radians(C)
    R = 1.000001018 * (1 - e * e) / (1 + e * math.cos(nu))
    nut = astro.nutation(T)
    lam = true_lon + nut.dpsi_deg - 20.4898 / 3600.0 / R   # nutation + aberration
    return lam % 360.0, 0.0, R, nut


def sun_position(t: _dt.datetime, lat_deg: float, lon_deg: float, elevation_m: float = 0.0,
                 pressure_mbar: float | None = 1010.0, temperature_c: float = 10.0,
                 delta_t: float | None = None) -> SunPosition:
    """Topocentric solar position at the aware datetime `t` for a site (east longitude positive)."""
    jd, T, delta_t = astro.site_centuries_tt(t, lat_deg, lon_deg, elevation_m, pressure_mbar, temperature_c,
                                             delta_t)
    lam, beta, R, nut = sun_apparent(T)
    ra, dec = astro.ecliptic_to_equatorial(lam, beta, nut.eps_deg)
    gast = astro.apparent_sidereal_time_deg(jd, T, nut)
    xi = 8.794 / (3600.0 * R)   # SPA eq. 33, equatorial horizontal parallax
    hz = astro.topocentric_horizontal(ra, dec, gast, xi, lat_deg, lon_deg, elevation_m, pressure_mbar,
                                      temperature_c)
    return SunPosition(hz.zenith_deg, hz.azimuth_deg, hz.elevation_deg, hz.elevation_true_deg, ra, dec, R)


def sunrise_sunset(day: _dt.date, tz: _dt.tzinfo, lat_deg: float, lon_deg: float, elevation_m: float = 0.0,
                   delta_t: float | None = None, h0_deg: float = -0.8333, day_convention: str = "local"
                   ) -> tuple[_dt.datetime | None, _dt.datetime | None]:
    """Sunrise and sunset (aware datetimes in `tz`): when the sun's centre (true, topocentric)
    elevation crosses h0 (-0.8333 deg: 34' refraction + 16' semi-diameter, as SPA appendix A.2).

    day_convention "local": the events of the local calendar day `day` in `tz`; "ut": the events
    inside the UT day `day` (0-24 h UT), which is what NREL SPA reports -- its published test
    case's "sunset 17:20:19" at UTC-7 is the sunset of the local evening *before* the date
    (00:20 UT on the date). None if the sun does not cross h0 in the window (polar day/night).
    """
    if day_convention not in ("local", "ut"):
        raise ValueError("day_convention must be 'local' or 'ut'")
    zone = tz if day_convention == "local" else _dt.timezone.utc
    start = _dt.datetime.combine(day, _dt.time(0, 0), tzinfo=zone)

    def f(hours: float) -> float:
        p = sun_position(start + _dt.timedelta(hours=hours), lat_deg, lon_deg, elevation_m, None, 10.0, delta_t)
        return p.elevation_true_deg - h0_deg

    grid = [i * 0.25 for i in range(97)]
    vals = [f(h) for h in grid]
    rise = set_ = None
    for i in range(len(grid) - 1):
        if rise is None and vals[i] < 0 <= vals[i + 1]:
            rise = brentq(f, grid[i], grid[i + 1], xtol=1e-6)
        if set_ is None and vals[i] >= 0 > vals[i + 1]:
            set_ = brentq(f, grid[i], grid[i + 1], xtol=1e-6)
    conv = (lambda h: None if h is None else (start + _dt.timedelta(hours=h)).astimezone(tz))
    return conv(rise), conv(set_)
