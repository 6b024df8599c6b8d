import datetime as dt

import numpy as np
import pytest

from takigi.errors import InputError
from takigi.lighting import astro
from takigi.lighting.moon import moon_geocentric, moon_position
from takigi.lighting.sun import sun_position, sunrise_sunset

SPA_TZ = dt.timezone(dt.timedelta(hours=-7))
SPA_SITE = dict(lat_deg=39.742476, lon_deg=-105.1786, elevation_m=1830.14)


def test_nrel_spa_test_case_position():
    """Reda and Andreas (2004), NREL/TP-560-34302, the published test case."""
    t = dt.datetime(2003, 10, 17, 12, 30, 30, tzinfo=SPA_TZ)
    p = sun_position(t, **SPA_SITE, pressure_mbar=820.0, temperature_c=11.0, delta_t=67.0)
    assert abs(p.zenith_deg - 50.11162) < 0.05
    assert abs(p.azimuth_deg - 194.34024) < 0.05
    # what this module actually achieves (documented in docs/lighting.md)
    assert abs(p.zenith_deg - 50.11162) < 0.005 and abs(p.azimuth_deg - 194.34024) < 0.01


def test_nrel_spa_test_case_sunrise_sunset():
    # SPA reports the events of the UT day (its sunset 17:20:19 is the local evening before the date)
    rise, set_ = sunrise_sunset(dt.date(2003, 10, 17), SPA_TZ, **SPA_SITE, delta_t=67.0, day_convention="ut")
    want_rise = dt.datetime(2003, 10, 17, 6, 12, 43, tzinfo=SPA_TZ)
    want_set = dt.datetime(2003, 10, 16, 17, 20, 19, tzinfo=SPA_TZ)
    assert abs((rise - want_rise).total_seconds()) < 60
    assert abs((set_ - want_set).total_seconds()) < 60
    # the local-day convention gives that day's own sunset, ~1.5 minutes earlier (days shorten in October)
    _, set_local = sunrise_sunset(dt.date(2003, 10, 17), SPA_TZ, **SPA_SITE, delta_t=67.0)
    assert 60 < (want_set + dt.timedelta(days=1) - set_local).total_seconds() < 120


def test_polar_night_has_no_sunrise():
    rise, set_ = sunrise_sunset(dt.date(2026, 12, 21), dt.timezone.utc, 80.0, 15.0)
    assert rise is None and set_ is None


def test_meeus_example_47a_moon():
    """Meeus, Astronomical Algorithms, example 47.a: 1992 April 12, 0h TD."""
    T = (2448724.5 - 2451545.0) / 36525.0
    g = moon_geocentric(T)
    assert g.sum_l == pytest.approx(-1127527, abs=2)
    assert g.sum_b == pytest.approx(-3229126, abs=2)
    assert g.sum_r == pytest.approx(-16590875, abs=2)
    assert g.lon_deg == pytest.approx(133.162655, abs=1e-5)
    assert g.lat_deg == pytest.approx(-3.229126, abs=1e-5)
    assert g.distance_km == pytest.approx(368409.7, abs=0.1)
    nut = astro.nutation(T)
    ra, dec = astro.ecliptic_to_equatorial(g.lon_deg + nut.dpsi_deg, g.lat_deg, nut.eps_deg)
    # Meeus: alpha 134.688470, delta 13.768368 (full nutation; ours is the 0.5" series)
    assert ra == pytest.approx(134.688470, abs=2e-4) and dec == pytest.approx(13.768368, abs=2e-4)


def test_full_moon_phase():
    # full moon of 2026-08-28 (about 04:18 UT): illuminated fraction ~1, opposite the sun
    t = dt.datetime(2026, 8, 28, 4, 18, tzinfo=dt.timezone.utc)
    m = moon_position(t, 34.99, 135.75)
    assert m.illuminated_fraction > 0.99 and m.phase_angle_deg < 10


def test_julian_day_meeus_examples():
    assert astro.julian_day(dt.datetime(2000, 1, 1, 12, tzinfo=dt.timezone.utc)) == 2451545.0
    assert astro.julian_day(dt.datetime(1957, 10, 4, 19, 26, 24, tzinfo=dt.timezone.utc)) == pytest.approx(2436116.31)


@pytest.mark.parametrize("date,time,entry", [("2026-02-30", "19:00", "--date"), ("2026-13-01", "19:00", "--date"),
                                             ("15/08/2026", "19:00", "--date"), ("2026-08-15", "25:10", "--time"),
                                             ("2026-08-15", "19:61", "--time"), ("1500-08-15", "19:00", "--date")])
def test_impossible_dates(date, time, entry):
    with pytest.raises(InputError) as e:
        astro.parse_local_time(date, time, 9.0)
    assert entry in str(e.value)


@pytest.mark.parametrize("lat,lon,entry", [(91.0, 0.0, "--lat"), (-90.5, 0.0, "--lat"), (0.0, 400.0, "--lon"),
                                           (float("nan"), 0.0, "--lat")])
def test_impossible_coordinates(lat, lon, entry):
    t = dt.datetime(2026, 8, 15, 10, tzinfo=dt.timezone.utc)
    with pytest.raises(InputError) as e:
        sun_position(t, lat, lon)
    assert entry in str(e.value)


def test_bad_utc_offset():
    with pytest.raises(InputError, match="--utc-offset"):
        astro.parse_local_time("2026-08-15", "19:00", 20.0)


def test_kyoto_sunset_august():
    # plausibility bracket only (not a published reference): Kyoto mid-August sunset is a little
    # before 19:00 JST and sunrise a little after 05:00; this module gives 05:16:36 and 18:45:53
    tz = dt.timezone(dt.timedelta(hours=9))
    rise, set_ = sunrise_sunset(dt.date(2026, 8, 15), tz, 35.0116, 135.7681)
    assert dt.time(18, 35) < set_.time() < dt.time(19, 0)
    assert dt.time(5, 5) < rise.time() < dt.time(5, 30)
    assert np.isfinite(sun_position(set_, 35.0, 135.77).azimuth_deg)
