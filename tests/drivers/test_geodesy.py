"""The WGS-84 local tangent plane: exact round trips, distances known independently, and the
flat-frame error figures its docstring states."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rovd.drivers.geodesy import (
    WGS84_A,
    WGS84_E2,
    WGS84_F,
    LocalTangentPlane,
    ecef_to_geodetic,
    geodetic_to_ecef,
)

LAT = st.floats(-89.0, 89.0, allow_nan=False)
LON = st.floats(-180.0, 180.0, allow_nan=False)
ALT = st.floats(-11_000.0, 5_000.0, allow_nan=False)
OFFSET = st.floats(-10_000.0, 10_000.0, allow_nan=False)


def _radii(lat_deg: float) -> tuple[float, float]:
    """(meridian M, prime vertical N) radii of curvature [m] at ``lat_deg``, textbook form."""
    s2 = math.sin(math.radians(lat_deg)) ** 2
    w = math.sqrt(1.0 - WGS84_E2 * s2)
    return WGS84_A * (1.0 - WGS84_E2) / w**3, WGS84_A / w


def test_ecef_of_the_equator_and_the_pole() -> None:
    assert geodetic_to_ecef(0.0, 0.0, 0.0) == pytest.approx((WGS84_A, 0.0, 0.0))
    assert geodetic_to_ecef(0.0, 90.0, 10.0) == pytest.approx((0.0, WGS84_A + 10.0, 0.0), abs=1e-6)
    b = WGS84_A * (1.0 - WGS84_F)  # the semi-minor axis, 6356752.314 m
    assert geodetic_to_ecef(90.0, 0.0, 0.0) == pytest.approx((0.0, 0.0, b), abs=1e-6)
    assert b == pytest.approx(6356752.3142, abs=1e-4)


@settings(max_examples=300, deadline=None)
@given(lat0=LAT, lon0=LON, alt0=ALT, n=OFFSET, e=OFFSET, d=st.floats(-5000, 11_000))
def test_ned_round_trip_is_exact(lat0, lon0, alt0, n, e, d) -> None:
    ltp = LocalTangentPlane(lat0, lon0, alt0)
    lat, lon, alt = ltp.to_geodetic(n, e, d)
    assert ltp.to_ned(lat, lon, alt) == pytest.approx((n, e, d), abs=1e-6)  # 1 um


@settings(max_examples=300, deadline=None)
@given(lat=LAT, lon=LON, alt=ALT)
def test_geodetic_round_trip_through_ecef(lat, lon, alt) -> None:
    back = ecef_to_geodetic(*geodetic_to_ecef(lat, lon, alt))
    assert back[0] == pytest.approx(lat, abs=1e-11)  # ~1 um of latitude
    assert (back[1] - lon + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-11)
    assert back[2] == pytest.approx(alt, abs=1e-6)


def test_the_origin_is_zero_and_down_is_down() -> None:
    ltp = LocalTangentPlane(-33.86, 151.21, 12.0)
    assert ltp.to_ned(-33.86, 151.21, 12.0) == pytest.approx((0, 0, 0), abs=1e-8)
    assert ltp.to_ned(-33.86, 151.21, 2.0) == pytest.approx((0, 0, 10.0), abs=1e-8)


def test_known_distances() -> None:
    # along the equator by dlon: the plane sees the chord, e = a sin(dlon), d = a (1 - cos dlon)
    ltp = LocalTangentPlane(0.0, 0.0)
    dlon = math.radians(0.01)
    n, e, d = ltp.to_ned(0.0, 0.01, 0.0)
    assert (n, e, d) == pytest.approx(
        (0.0, WGS84_A * math.sin(dlon), WGS84_A * (1 - math.cos(dlon))), abs=1e-6
    )
    assert e == pytest.approx(1113.1949, abs=1e-4)  # 0.01 deg of longitude at the equator
    # north by 0.01 deg at 45 deg: the meridian arc M(mid) * dphi (chord vs arc: 5 um); a
    # degree of latitude there is the published 111 132 m
    ltp = LocalTangentPlane(45.0, 7.0)
    n, e, _ = ltp.to_ned(45.01, 7.0, 0.0)
    assert n == pytest.approx(_radii(45.005)[0] * math.radians(0.01), abs=1e-3)
    assert n == pytest.approx(1111.32, abs=0.01) and e == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    ("lat0", "north_of_east_axis"), [(0.0, 0.0), (45.0, 0.0783), (60.0, 0.1354)]
)
def test_flat_frame_error_figures_of_the_docstring(lat0: float, north_of_east_axis: float) -> None:
    ltp = LocalTangentPlane(lat0, 10.0)
    m, n_radius = _radii(lat0)
    # 1 km east along the parallel, as an equirectangular approximation would place it
    lon = 10.0 + math.degrees(1000.0 / (n_radius * math.cos(math.radians(lat0))))
    n, e, d = ltp.to_ned(lat0, lon, 0.0)
    assert n == pytest.approx(north_of_east_axis, abs=5e-4)  # the parallels' curvature
    assert n == pytest.approx(1000.0**2 * math.tan(math.radians(lat0)) / (2 * n_radius), abs=1e-4)
    assert e == pytest.approx(1000.0, abs=1e-4)
    assert d == pytest.approx(1000.0**2 / (2 * 6_371_000.0), abs=1e-3)  # r^2/2R = 7.8 cm
    # 1 km north: the equirectangular northing agrees to < 1 mm
    n, e, _ = ltp.to_ned(lat0 + math.degrees(1000.0 / m), 10.0, 0.0)
    assert abs(n - 1000.0) < 1e-3 and abs(e) < 1e-9


@pytest.mark.parametrize(
    "origin", [(91.0, 0.0), (0.0, -181.0), (math.nan, 0.0), (0.0, 0.0, math.inf)]
)
def test_a_bad_origin_is_refused(origin: tuple[float, ...]) -> None:
    with pytest.raises(ValueError, match="origin"):
        LocalTangentPlane(*origin)
