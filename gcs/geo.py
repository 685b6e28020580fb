"""Frames, converted in exactly this one place.

- Scene frame: ENU metres from the map's lower-left corner (x east, y north, z up).
- MAVLink local frame: NED metres from a vehicle's local origin (its GPS_GLOBAL_ORIGIN,
  on a real autopilot where it was switched on): x north, y east, z down.
- WGS84: latitude and longitude in degrees, altitude in metres above mean sea level.

The mission's geographic origin is the WGS84 position of the scene origin (ENU 0, 0, 0).
The conversion is a local tangent plane at that origin with the WGS84 meridional (M)
and prime-vertical (N) radii of curvature at its latitude: lat = lat0 + north / M,
lon = lon0 + east / (N cos lat0), alt = alt0 + up. Against the exact ellipsoidal
solution it is off by about 1 cm at 150 m, 10 cm at 1 km and 0.7 m at 2.5 km (and the
height by the curvature drop d^2 / 2R); checked in ``tests/test_geo.py``. Missions are a
few hundred metres across.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Triple = tuple[float, float, float]
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


@dataclass(frozen=True, kw_only=True)
class GeoOrigin:
    """WGS84 position of the scene's ENU origin."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def radii_m(self) -> tuple[float, float]:
        """(meridional M, prime vertical N) radii of curvature at the origin's latitude."""
        s = math.sin(math.radians(self.lat_deg))
        w = math.sqrt(1.0 - WGS84_E2 * s * s)
        return WGS84_A_M * (1.0 - WGS84_E2) / w**3, WGS84_A_M / w

    def enu_to_wgs84(self, e_m: float, n_m: float, u_m: float) -> Triple:
        """Scene ENU metres to (lat_deg, lon_deg, alt_m AMSL)."""
        m, n = self.radii_m()
        lat = self.lat_deg + math.degrees(n_m / m)
        lon = self.lon_deg + math.degrees(e_m / (n * math.cos(math.radians(self.lat_deg))))
        return lat, lon, self.alt_m + u_m

    def wgs84_to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> Triple:
        """(lat_deg, lon_deg, alt_m AMSL) to scene ENU metres."""
        m, n = self.radii_m()
        n_m = math.radians(lat_deg - self.lat_deg) * m
        e_m = math.radians(lon_deg - self.lon_deg) * n * math.cos(math.radians(self.lat_deg))
        return e_m, n_m, alt_m - self.alt_m


#: PX4 SITL's default home (Zurich), also vehicle_sim's default --home
DEFAULT_ORIGIN = GeoOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def enu_to_ned(e: float, n: float, u: float) -> Triple:
    """ENU to NED about the same origin (positions, velocities or accelerations)."""
    return n, e, -u


def ned_to_enu(x: float, y: float, z: float) -> Triple:
    """NED to ENU about the same origin."""
    return y, x, -z


@dataclass(frozen=True, kw_only=True)
class LocalFrame:
    """One vehicle's MAVLink local NED frame: its origin placed in the scene's ENU frame,
    and the altitude of the vehicle's home (``home_u_m``, scene up), which altitudes
    above home are measured from. The EKF origin and home differ: the origin is where
    the estimator first had GPS, home where the vehicle armed."""

    geo: GeoOrigin
    origin_e_m: float
    origin_n_m: float
    origin_u_m: float = 0.0
    home_u_m: float = 0.0

    @classmethod
    def from_wgs84_origin(cls, geo: GeoOrigin, lat_deg: float, lon_deg: float,
                          alt_m: float) -> LocalFrame:
        """The frame whose NED origin is at this WGS84 point, home at the origin."""
        e, n, u = geo.wgs84_to_enu(lat_deg, lon_deg, alt_m)
        return cls(geo=geo, origin_e_m=e, origin_n_m=n, origin_u_m=u, home_u_m=u)

    @classmethod
    def from_home(cls, geo: GeoOrigin, home_wgs84: Triple, home_ned_m: Triple) -> LocalFrame:
        """The frame placed by home: its WGS84 position (HOME_POSITION) and its position
        in the local NED frame (HOME_POSITION's x, y, z)."""
        e, n, u = geo.wgs84_to_enu(*home_wgs84)
        x, y, z = home_ned_m
        return cls(geo=geo, origin_e_m=e - y, origin_n_m=n - x, origin_u_m=u + z, home_u_m=u)

    def ned_to_scene(self, x: float, y: float, z: float) -> Triple:
        e, n, u = ned_to_enu(x, y, z)
        return e + self.origin_e_m, n + self.origin_n_m, u + self.origin_u_m

    def scene_to_ned(self, e: float, n: float, u: float) -> Triple:
        return enu_to_ned(e - self.origin_e_m, n - self.origin_n_m, u - self.origin_u_m)

    def ned_to_wgs84(self, x: float, y: float, z: float) -> Triple:
        return self.geo.enu_to_wgs84(*self.ned_to_scene(x, y, z))

    def wgs84_to_scene(self, lat_deg: float, lon_deg: float, alt_m: float) -> Triple:
        return self.geo.wgs84_to_enu(lat_deg, lon_deg, alt_m)
