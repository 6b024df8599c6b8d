"""Time scales, nutation, sidereal time and the topocentric/refraction steps shared by sun and moon.

References:
- Meeus, J., Astronomical Algorithms, 2nd ed. (Willmann-Bell 1998), ch. 7 (Julian day),
  ch. 12 (sidereal time, eq. 12.4), ch. 22 (nutation, the low-precision series quoted there,
  0.5" in psi and 0.1" in epsilon; mean obliquity eq. 22.2).
- Reda, I. and Andreas, A., Solar Position Algorithm for Solar Radiation Applications,
  NREL/TP-560-34302 (2004), rev. 2008: sections 3.8-3.14 (parallax, topocentric coordinates,
  atmospheric refraction, azimuth); the same steps serve the moon with its own parallax.
- Espenak and Meeus (2006), NASA polynomial expressions for Delta T, 2005-2050 branch.
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass

from takigi.errors import InputError

YEAR_MIN, YEAR_MAX = 1900, 2100   # range the low-order series below are trusted for


def julian_day(t: _dt.datetime) -> float:
    """Julian day (UT) of an aware datetime (Meeus ch. 7, Gregorian calendar)."""
    if t.tzinfo is None:
        raise ValueError("julian_day needs a timezone-aware datetime")
    u = t.astimezone(_dt.timezone.utc)
    y, m = u.year, u.month
    d = u.day + (u.hour + (u.minute + (u.second + u.microsecond * 1e-6) / 60.0) / 60.0) / 24.0
    if m <= 2:
        y -= 1
        m += 12
    a = y // 100
    b = 2 - a + a // 4
    return math.floor(365.25 * (y + 4716)) + math.floor(30.6001 * (m + 1)) + d + b - 1524.5


def delta_t_estimate(year: float) -> float:
    """Delta T = TT - UT in seconds (Espenak and Meeus 2006; 2005-2050 branch, used to 2100;
    about 1-6 s high for 2020-2030 against IERS values -- negligible for these uses)."""
    t = year - 2000.0
    if year < 2005:
        return 63.86 + 0.3345 * t - 0.060374 * t * t  # 1986-2005 branch (approximate)
    return 62.92 + 0.32217 * t + 0.005589 * t * t


def centuries_tt(jd_ut: float, delta_t: float) -> float:
    return (jd_ut + delta_t / 86400.0 - 2451545.0) / 36525.0


@dataclass
class Nutation:
    dpsi_deg: float
    deps_deg: float
    eps_deg: float          # true obliquity


def nutation(T: float) -> Nutation:
    """Nutation in longitude/obliquity and true obliquity (Meeus ch. 22, low-precision terms)."""
    omega = math.radians(125.04452 - 1934.136261 * T + 0.0020708 * T * T + T ** 3 / 450000.0)
    L = math.radians(280.4665 + 36000.7698 * T)
    Lp = math.radians(218.3165 + 481267.8813 * T)
    dpsi = (-17.20 * math.sin(omega) - 1.32 * math.sin(2 * L) - 0.23 * math.sin(2 * Lp)
            + 0.21 * math.sin(2 * omega)) / 3600.0
    deps = (9.20 * math.cos(omega) + 0.57 * math.cos(2 * L) + 0.10 * math.cos(2 * Lp)
            - 0.09 * math.cos(2 * omega)) / 3600.0
    eps0 = (23.0 + 26.0 / 60 + 21.448 / 3600) - (46.8150 * T + 0.00059 * T * T - 0.001813 * T ** 3) / 3600.0
    return Nutation(dpsi, deps, eps0 + deps)


def apparent_sidereal_time_deg(jd_ut: float, T: float, nut: Nutation) -> float:
    """Greenwich apparent sidereal time in degrees (Meeus eq. 12.4 + equation of the equinoxes)."""
    Tu = (jd_ut - 2451545.0) / 36525.0
    theta0 = (280.46061837 + 360.98564736629 * (jd_ut - 2451545.0) + 0.000387933 * Tu * Tu
              - Tu ** 3 / 38710000.0)
    return (theta0 + nut.dpsi_deg * math.cos(math.radians(nut.eps_deg))) % 360.0


def ecliptic_to_equatorial(lam_deg: float, beta_deg: float, eps_deg: float) -> tuple[float, float]:
    """(right ascension, declination) in degrees (Meeus eq. 13.3, 13.4)."""
    lam, beta, eps = map(math.radians, (lam_deg, beta_deg, eps_deg))
    ra = math.atan2(math.sin(lam) * math.cos(eps) - math.tan(beta) * math.sin(eps), math.cos(lam))
    dec = math.asin(math.sin(beta) * math.cos(eps) + math.cos(beta) * math.sin(eps) * math.sin(lam))
    return math.degrees(ra) % 360.0, math.degrees(dec)


@dataclass
class Horizontal:
    zenith_deg: float        # topocentric, refraction applied (if atmosphere given)
    azimuth_deg: float       # from north, eastwards
    elevation_deg: float     # 90 - zenith
    elevation_true_deg: float  # topocentric, no refraction


def topocentric_horizontal(ra_deg: float, dec_deg: float, gast_deg: float, parallax_deg: float,
                           lat_deg: float, lon_deg: float, elevation_m: float,
                           pressure_mbar: float | None = 1010.0, temperature_c: float = 10.0,
                           refraction_limit_deg: float = -0.83337) -> Horizontal:
    """SPA sections 3.8-3.15 for any body: parallax, topocentric hour angle/declination,
    elevation, refraction (Bennett-type formula of SPA eq. 42, applied when the true
    elevation is above `refraction_limit_deg`; pressure None = no refraction), azimuth."""
    phi = math.radians(lat_deg)
    H = math.radians((gast_deg + lon_deg - ra_deg) % 360.0)
    dec = math.radians(dec_deg)
    xi = math.radians(parallax_deg)
    u = math.atan(0.99664719 * math.tan(phi))
    x = math.cos(u) + elevation_m / 6378140.0 * math.cos(phi)
    y = 0.99664719 * math.sin(u) + elevation_m / 6378140.0 * math.sin(phi)
    dalpha = math.atan2(-x * math.sin(xi) * math.sin(H), math.cos(dec) - x * math.sin(xi) * math.cos(H))
    dec_p = math.atan2((math.sin(dec) - y * math.sin(xi)) * math.cos(dalpha),
                       math.cos(dec) - x * math.sin(xi) * math.cos(H))
    Hp = H - dalpha
    e0 = math.degrees(math.asin(math.sin(phi) * math.sin(dec_p) + math.cos(phi) * math.cos(dec_p) * math.cos(Hp)))
    de = 0.0
    if pressure_mbar is not None and e0 >= refraction_limit_deg:
        de = (pressure_mbar / 1010.0) * (283.0 / (273.0 + temperature_c)) * 1.02 / (
            60.0 * math.tan(math.radians(e0 + 10.3 / (e0 + 5.11))))
    e = e0 + de
    gamma = math.degrees(math.atan2(math.sin(Hp), math.cos(Hp) * math.sin(phi) - math.tan(dec_p) * math.cos(phi)))
    return Horizontal(zenith_deg=90.0 - e, azimuth_deg=(gamma + 180.0) % 360.0, elevation_deg=e,
                      elevation_true_deg=e0)


def check_site(lat_deg: float, lon_deg: float, elevation_m: float = 0.0, pressure_mbar: float = 1010.0,
               temperature_c: float = 10.0) -> None:
    """InputError for impossible coordinates or atmosphere."""
    for name, v in (("--lat", lat_deg), ("--lon", lon_deg), ("--elevation", elevation_m),
                    ("--pressure", pressure_mbar), ("--temperature", temperature_c)):
        if v is None or not math.isfinite(v):
            raise InputError(f"must be a finite number, got {v!r}", entry=name)
    if not -90.0 <= lat_deg <= 90.0:
        raise InputError(f"latitude {lat_deg} is outside -90..90 degrees (north positive)", entry="--lat")
    if not -180.0 <= lon_deg <= 360.0:
        raise InputError(f"longitude {lon_deg} is outside -180..180 degrees (east positive)", entry="--lon")
    if not -500.0 <= elevation_m <= 9000.0:
        raise InputError(f"site elevation {elevation_m} m is outside -500..9000 m", entry="--elevation")
    if not 300.0 <= pressure_mbar <= 1100.0:
        raise InputError(f"pressure {pressure_mbar} mbar is outside 300..1100 mbar", entry="--pressure")
    if not -90.0 <= temperature_c <= 60.0:
        raise InputError(f"temperature {temperature_c} C is outside -90..60 C", entry="--temperature")


def site_centuries_tt(t: _dt.datetime, lat_deg: float, lon_deg: float, elevation_m: float,
                      pressure_mbar: float | None, temperature_c: float,
                      delta_t: float | None) -> tuple[float, float, float]:
    """Check the site, then (jd_ut, T, delta_t): the Julian day of `t` and Julian centuries
    of terrestrial time since J2000 (delta_t estimated from the date when None), the common
    start of the sun and moon algorithms."""
    check_site(lat_deg, lon_deg, elevation_m, 1010.0 if pressure_mbar is None else pressure_mbar,
               temperature_c)
    if delta_t is None:
        delta_t = delta_t_estimate(t.year + (t.timetuple().tm_yday - 0.5) / 365.25)
    jd = julian_day(t)
    return jd, centuries_tt(jd, delta_t), delta_t


def parse_local_time(date: str, time: str, utc_offset_h: float) -> _dt.datetime:
    """An aware datetime from 'YYYY-MM-DD', 'HH:MM[:SS]' and a UTC offset in hours; InputError
    names the bad part (impossible dates such as 2026-02-30 included)."""
    if not isinstance(utc_offset_h, (int, float)) or not math.isfinite(utc_offset_h) or not -14 <= utc_offset_h <= 14:
        raise InputError(f"UTC offset {utc_offset_h!r} h is outside -14..14 h", entry="--utc-offset")
    try:
        d = _dt.date.fromisoformat(date)
    except (TypeError, ValueError):
        raise InputError(f"{date!r} is not a real calendar date; write YYYY-MM-DD (e.g. 2026-08-15)",
                         entry="--date") from None
    try:
        t = _dt.time.fromisoformat(time)
    except (TypeError, ValueError):
        raise InputError(f"{time!r} is not a time of day; write HH:MM or HH:MM:SS (00:00-23:59:59)",
                         entry="--time") from None
    if not YEAR_MIN <= d.year <= YEAR_MAX:
        raise InputError(f"year {d.year} is outside {YEAR_MIN}..{YEAR_MAX}, the range the ephemeris "
                         "series here are accurate for", entry="--date")
    tz = _dt.timezone(_dt.timedelta(hours=utc_offset_h))
    return _dt.datetime.combine(d, t, tzinfo=tz)
