"""Frames, converted in exactly this one place.

- Scene frame: ENU metres from the map's lower-left corner (x east, y north, z up).
- MAVLink local frame: NED metres from the vehicle's local origin (its home, where it
  was switched on, as on a real autopilot): x north, y east, z down.
- WGS84: latitude/longitude in degrees, altitude in metres above mean sea level.

``--home LAT,LON,ALT`` geo-references the scene: it is the WGS84 position of the scene
origin (ENU 0, 0, 0). Geodetic conversion is a local tangent plane at that origin, with
the WGS84 meridional (M) and prime-vertical (N) radii of curvature at its latitude:
lat = lat0 + north / M, lon = lon0 + east / (N cos lat0), alt = alt0 + up. Over a few
kilometres this is within centimetres of the exact ellipsoidal solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Triple = tuple[float, float, float]
WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


@dataclass(frozen=True, kw_only=True)
class GeoOrigin:
    """WGS84 position of the scene's ENU origin."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def _radii_m(self) -> tuple[float, float]:
        s = math.sin(math.radians(self.lat_deg))
        w = math.sqrt(1.0 - WGS84_E2 * s * s)
        meridional = WGS84_A_M * (1.0 - WGS84_E2) / (w**3)
        prime_vertical = WGS84_A_M / w
        return meridional, prime_vertical

    def enu_to_wgs84(self, e_m: float, n_m: float, u_m: float) -> tuple[float, float, float]:
        """Scene ENU metres to (lat_deg, lon_deg, alt_m AMSL)."""
        m, n = self._radii_m()
        lat = self.lat_deg + math.degrees(n_m / m)
        lon = self.lon_deg + math.degrees(e_m / (n * math.cos(math.radians(self.lat_deg))))
        return lat, lon, self.alt_m + u_m

    def wgs84_to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> Triple:
        """(lat_deg, lon_deg, alt_m AMSL) to scene ENU metres (inverse of enu_to_wgs84)."""
        m, n = self._radii_m()
        n_m = math.radians(lat_deg - self.lat_deg) * m
        e_m = math.radians(lon_deg - self.lon_deg) * n * math.cos(math.radians(self.lat_deg))
        return e_m, n_m, alt_m - self.alt_m


DEFAULT_ORIGIN = GeoOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def enu_to_ned(e_m: float, n_m: float, u_m: float) -> tuple[float, float, float]:
    """Swap axes: ENU to NED (same origin)."""
    return n_m, e_m, -u_m


def ned_to_enu(x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
    """Swap axes: NED to ENU (same origin)."""
    return y_m, x_m, -z_m


@dataclass(frozen=True, kw_only=True)
class LocalFrame:
    """A vehicle's MAVLink local NED frame: its origin (home) in the scene's ENU frame."""

    geo: GeoOrigin
    home_e_m: float
    home_n_m: float
    home_u_m: float = 0.0

    def ned_to_scene(self, x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
        e, n, u = ned_to_enu(x_m, y_m, z_m)
        return e + self.home_e_m, n + self.home_n_m, u + self.home_u_m

    def scene_to_ned(self, e_m: float, n_m: float, u_m: float) -> tuple[float, float, float]:
        return enu_to_ned(e_m - self.home_e_m, n_m - self.home_n_m, u_m - self.home_u_m)

    def ned_to_wgs84(self, x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
        return self.geo.enu_to_wgs84(*self.ned_to_scene(x_m, y_m, z_m))

    def wgs84_to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> Triple:
        return self.scene_to_ned(*self.geo.wgs84_to_enu(lat_deg, lon_deg, alt_m))

    @property
    def home_wgs84(self) -> tuple[float, float, float]:
        return self.ned_to_wgs84(0.0, 0.0, 0.0)
