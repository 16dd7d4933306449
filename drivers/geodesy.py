"""WGS-84 local tangent plane: geodetic ↔ ECEF ↔ NED about an origin (pure math).

Geodetic (latitude φ, longitude λ, height h above the ellipsoid) to Earth-centred Earth-fixed,
with the prime-vertical radius N(φ) = a / √(1 − e² sin²φ):

    X = (N + h) cos φ cos λ,   Y = (N + h) cos φ sin λ,   Z = (N (1 − e²) + h) sin φ

and ECEF to north-east-down about the origin (φ0, λ0, h0) by the rotation of the origin's
local vertical: with Δ = ECEF − ECEF(origin),

    n = −sin φ0 cos λ0 Δx − sin φ0 sin λ0 Δy + cos φ0 Δz
    e = −sin λ0 Δx + cos λ0 Δy
    d = −(cos φ0 cos λ0 Δx + cos φ0 sin λ0 Δy + sin φ0 Δz)

The inverse rotates back (the matrix is orthonormal) and solves ECEF → geodetic by iterating
φ ← atan2(Z + e² N(φ) sin φ, p) with p = √(X² + Y²) (each step shrinks the error by about e²,
so a dozen steps reach the last bit), h = p cos φ + Z sin φ − a √(1 − e² sin²φ); the pair is
an inverse to well under a micrometre anywhere outside the polar axis.

Error bounds of treating NED as a flat frame about the origin (sphere of radius R ≈ 6371 km,
horizontal range r from the origin):

* the plane departs from the sea surface by r² / (2R): 7.8 cm at 1 km (0.78 mm at 100 m,
  7.8 m at 10 km). A point on the surface 1 km away has d ≈ +0.078 m: a USBL fix's depth must
  not be taken from ``d`` (``drivers/usbl.py`` takes it from the altitude field instead);
* horizontally the plane's coordinates are the chord's projection, R sin(s/R), of the
  distance s along the surface: short by s³ / (6R²) = 4 µm at 1 km (4 mm at 10 km);
* a plain equirectangular approximation (n = M Δφ, e = N cos φ0 Δλ, with the meridian radius
  M) differs from the plane by the parallels' curvature, r² tan φ0 / (2N) at range r: a point
  1 km due east along the origin's parallel is 7.8 cm north of the plane's east axis at 45°
  latitude (13.5 cm at 60°, 0 at the equator); 707 m north and 707 m east at 45° it is
  4 cm off in north and 7.8 cm in east; due north they agree to < 1 mm. That is below a USBL
  fix's 0.1 m + 1 % of slant range within 1 km, but it grows with tan φ0 and r², and the exact
  transform here costs nothing (``tests/drivers/test_geodesy.py`` checks these figures).
"""

from __future__ import annotations

import math

WGS84_A = 6378137.0
"""Semi-major axis [m]."""
WGS84_F = 1.0 / 298.257223563
"""Flattening."""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""First eccentricity squared."""


def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """ECEF (X, Y, Z) [m] of a WGS-84 latitude, longitude [deg] and ellipsoidal height [m]."""
    phi, lam = math.radians(lat_deg), math.radians(lon_deg)
    s, c = math.sin(phi), math.cos(phi)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)
    return (
        (n + alt_m) * c * math.cos(lam),
        (n + alt_m) * c * math.sin(lam),
        (n * (1.0 - WGS84_E2) + alt_m) * s,
    )


def ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """WGS-84 latitude, longitude [deg] and ellipsoidal height [m] of an ECEF point [m]."""
    p = math.hypot(x, y)
    lam = math.atan2(y, x)
    phi = math.atan2(z, p * (1.0 - WGS84_E2))  # the geocentric guess, corrected below
    for _ in range(12):
        s = math.sin(phi)
        n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)
        phi = math.atan2(z + WGS84_E2 * n * s, p)
    s, c = math.sin(phi), math.cos(phi)
    h = p * c + z * s - WGS84_A * math.sqrt(1.0 - WGS84_E2 * s * s)
    return math.degrees(phi), math.degrees(lam), h


class LocalTangentPlane:
    """North-east-down coordinates [m] about a WGS-84 origin (see the module for the bounds).

    Args:
        lat0_deg, lon0_deg: the origin's latitude and longitude [deg];
        alt0_m: its height [m] (the plane's d = 0).

    Raises:
        ValueError: a latitude outside [−90, 90], a longitude outside [−180, 360], or a value
            that is not finite.
    """

    def __init__(self, lat0_deg: float, lon0_deg: float, alt0_m: float = 0.0) -> None:
        vals = (float(lat0_deg), float(lon0_deg), float(alt0_m))
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"origin must be finite, got {vals}")
        if not -90.0 <= vals[0] <= 90.0 or not -180.0 <= vals[1] <= 360.0:
            raise ValueError(f"origin latitude/longitude out of range: {vals[:2]}")
        self.lat0_deg, self.lon0_deg, self.alt0_m = vals
        self._origin = geodetic_to_ecef(*vals)
        phi, lam = math.radians(vals[0]), math.radians(vals[1])
        sp, cp, sl, cl = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)
        # rows: north, east, down unit vectors in ECEF
        self._rot = (
            (-sp * cl, -sp * sl, cp),
            (-sl, cl, 0.0),
            (-cp * cl, -cp * sl, -sp),
        )

    def ecef_to_ned(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """NED [m] of an ECEF point [m]."""
        dx, dy, dz = x - self._origin[0], y - self._origin[1], z - self._origin[2]
        n, e, d = (r[0] * dx + r[1] * dy + r[2] * dz for r in self._rot)
        return n, e, d

    def ned_to_ecef(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        """ECEF [m] of a NED point [m] (the transpose rotation)."""
        r = self._rot
        return (
            self._origin[0] + r[0][0] * n + r[1][0] * e + r[2][0] * d,
            self._origin[1] + r[0][1] * n + r[1][1] * e + r[2][1] * d,
            self._origin[2] + r[0][2] * n + r[1][2] * e + r[2][2] * d,
        )

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """(north, east, down) [m] of a geodetic point [deg, deg, m] about the origin."""
        return self.ecef_to_ned(*geodetic_to_ecef(lat_deg, lon_deg, alt_m))

    def to_geodetic(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        """(latitude [deg], longitude [deg], height [m]) of a NED point [m]; the inverse of
        :meth:`to_ned` (longitude in (−180, 180])."""
        return ecef_to_geodetic(*self.ned_to_ecef(n, e, d))
