"""Frame conversions against known points and an exact ellipsoidal reference."""

from __future__ import annotations

import math

import pytest

from gcs.geo import (
    DEFAULT_ORIGIN,
    WGS84_A_M,
    WGS84_E2,
    GeoOrigin,
    LocalFrame,
    enu_to_ned,
    ned_to_enu,
)


def ecef(lat_deg: float, lon_deg: float, h_m: float) -> tuple[float, float, float]:
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = WGS84_A_M / math.sqrt(1 - WGS84_E2 * math.sin(lat) ** 2)
    return ((n + h_m) * math.cos(lat) * math.cos(lon), (n + h_m) * math.cos(lat) * math.sin(lon),
            (n * (1 - WGS84_E2) + h_m) * math.sin(lat))


def exact_enu(o: GeoOrigin, lat: float, lon: float, h: float) -> tuple[float, float, float]:
    """ENU of a point about the origin through ECEF (exact on the ellipsoid)."""
    x0, y0, z0 = ecef(o.lat_deg, o.lon_deg, o.alt_m)
    x, y, z = ecef(lat, lon, h)
    dx, dy, dz = x - x0, y - y0, z - z0
    la, lo = math.radians(o.lat_deg), math.radians(o.lon_deg)
    e = -math.sin(lo) * dx + math.cos(lo) * dy
    n = (-math.sin(la) * math.cos(lo) * dx - math.sin(la) * math.sin(lo) * dy
         + math.cos(la) * dz)
    u = math.cos(la) * math.cos(lo) * dx + math.cos(la) * math.sin(lo) * dy + math.sin(la) * dz
    return e, n, u


def test_known_lengths_of_a_degree():
    # equator: one degree of longitude is a * pi / 180 = 111 319.49 m
    eq = GeoOrigin(lat_deg=0.0, lon_deg=0.0, alt_m=0.0)
    e, n, _ = eq.wgs84_to_enu(0.0, 1e-3, 0.0)
    assert e == pytest.approx(111.31949, abs=1e-4) and n == 0.0
    # 45 deg: a degree of latitude is 111 132.95 m, of longitude 78 846.84 m (WGS84 tables)
    mid = GeoOrigin(lat_deg=45.0, lon_deg=10.0, alt_m=100.0)
    _, n, _ = mid.wgs84_to_enu(45.001, 10.0, 100.0)
    e, _, _ = mid.wgs84_to_enu(45.0, 10.001, 100.0)
    assert n == pytest.approx(111.13295, abs=2e-3)
    assert e == pytest.approx(78.84684, abs=2e-3)


@pytest.mark.parametrize("e,n,u", [(120.0, 90.0, 2.6), (-500.0, 800.0, 30.0), (0.0, 0.0, 0.0),
                                   (2000.0, -1500.0, -5.0)])
def test_round_trip_and_agreement_with_the_exact_solution(e, n, u):
    o = DEFAULT_ORIGIN
    lat, lon, alt = o.enu_to_wgs84(e, n, u)
    back = o.wgs84_to_enu(lat, lon, alt)
    assert back == pytest.approx((e, n, u), abs=1e-6)
    ex = exact_enu(o, lat, lon, alt)
    # the tangent plane drops the Earth's curvature: about 1 cm at the demo's 150 m,
    # 10 cm at 1 km (horizontal), and the height drop d^2 / 2R
    d_km = math.hypot(e, n) / 1000
    assert math.hypot(ex[0] - e, ex[1] - n) < 0.15 * d_km**2 + 0.02
    assert abs(ex[2] - u) < 1.1 * (d_km * 1000) ** 2 / (2 * 6.371e6) + 0.01


def test_enu_ned_swap_and_a_vehicle_frame():
    assert enu_to_ned(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)
    assert ned_to_enu(*enu_to_ned(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)
    o = DEFAULT_ORIGIN
    # a vehicle switched on at scene (20, 2.5): its local NED origin is there
    lat, lon, alt = o.enu_to_wgs84(20.0, 2.5, 0.0)
    f = LocalFrame.from_wgs84_origin(o, lat, lon, alt)
    assert f.ned_to_scene(0.0, 0.0, 0.0) == pytest.approx((20.0, 2.5, 0.0), abs=1e-6)
    # 10 m north, 5 m east, 2.6 m up of its home
    assert f.ned_to_scene(10.0, 5.0, -2.6) == pytest.approx((25.0, 12.5, 2.6), abs=1e-6)
    assert f.scene_to_ned(25.0, 12.5, 2.6) == pytest.approx((10.0, 5.0, -2.6), abs=1e-6)
    la, lo, al = f.ned_to_wgs84(10.0, 5.0, -2.6)
    assert f.wgs84_to_scene(la, lo, al) == pytest.approx((25.0, 12.5, 2.6), abs=1e-6)


def test_agrees_with_vehicle_sim_frames():
    from vehicle_sim.geo import GeoOrigin as SimOrigin

    ours = DEFAULT_ORIGIN
    theirs = SimOrigin(lat_deg=ours.lat_deg, lon_deg=ours.lon_deg, alt_m=ours.alt_m)
    for p in [(0.0, 0.0, 0.0), (119.5, 89.5, 2.6), (-30.0, 400.0, 10.0)]:
        assert ours.enu_to_wgs84(*p) == pytest.approx(theirs.enu_to_wgs84(*p), abs=1e-9)


def test_a_frame_placed_by_home_puts_altitudes_above_home_not_the_ekf_origin():
    """HOME_POSITION gives home's WGS84 position and its place in the local frame (home
    0.67 m below the EKF origin here, as measured on PX4 SITL): 15 m above home is local
    z = home_z - 15, and back again."""
    from gcs.geo import LocalFrame

    geo = GeoOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
    home = geo.enu_to_wgs84(20.0, 2.5, 2.5)  # home 2.5 m above the scene origin
    f = LocalFrame.from_home(geo, home, (3.0, -1.0, 0.67))
    assert f.home_u_m == pytest.approx(2.5)
    x, y, z = f.scene_to_ned(20.0, 2.5, f.home_u_m + 15.0)
    assert (x, y, z) == pytest.approx((3.0, -1.0, 0.67 - 15.0))
    e, n, u = f.ned_to_scene(x, y, z)
    assert (e, n, u - f.home_u_m) == pytest.approx((20.0, 2.5, 15.0))


def test_the_vehicle_clock_check_warns_once_when_the_speedup_is_wrong():
    from gcs.link.timecheck import ClockRatio

    right, wrong = ClockRatio(), ClockRatio()
    for k in range(40):  # 40 s of mission time: one vehicle at pace, one at a tenth
        assert right.update(float(k), 100.0 + k) is None
        warning = wrong.update(float(k), 100.0 + 0.1 * k)
        if k < 20:
            assert warning is None
        elif k == 20:
            assert warning.startswith("its clock runs at 0.10x the mission clock")
            assert "--speedup" in warning
        else:
            assert warning is None  # once
    assert right.ratio == pytest.approx(1.0) and wrong.ratio == pytest.approx(0.1)
    rebooted = ClockRatio()
    rebooted.update(0.0, 500.0)
    rebooted.update(5.0, 1.0)  # boot time went back: a reboot, measured afresh
    assert rebooted.first == (5.0, 1.0)
