import math

import pytest

from vehicle_sim.geo import GeoOrigin, LocalFrame, enu_to_ned, ned_to_enu

ORIGIN = GeoOrigin(lat_deg=52.0, lon_deg=4.0, alt_m=10.0)


def test_enu_ned_swap_round_trip():
    assert enu_to_ned(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)
    assert ned_to_enu(*enu_to_ned(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)


def test_wgs84_round_trip_and_scale():
    lat, lon, alt = ORIGIN.enu_to_wgs84(1000.0, 2000.0, 5.0)
    assert ORIGIN.wgs84_to_enu(lat, lon, alt) == pytest.approx((1000.0, 2000.0, 5.0), abs=1e-6)
    # one degree of latitude is about 111.25 km at 52 N; a degree of longitude about 68.7 km
    _, _, _ = lat, lon, alt
    assert ORIGIN.wgs84_to_enu(53.0, 4.0, 10.0)[1] == pytest.approx(111_250, rel=2e-3)
    assert ORIGIN.wgs84_to_enu(52.0, 5.0, 10.0)[0] == pytest.approx(68_710, rel=2e-3)


def test_local_frame_origin_is_home():
    f = LocalFrame(geo=ORIGIN, home_e_m=30.0, home_n_m=40.0)
    assert f.ned_to_scene(0.0, 0.0, 0.0) == (30.0, 40.0, 0.0)
    assert f.ned_to_scene(1.0, 2.0, -3.0) == (32.0, 41.0, 3.0)
    assert f.scene_to_ned(32.0, 41.0, 3.0) == (1.0, 2.0, -3.0)
    lat, lon, alt = f.home_wgs84
    assert f.wgs84_to_ned(lat, lon, alt) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert math.isclose(alt, 10.0)
