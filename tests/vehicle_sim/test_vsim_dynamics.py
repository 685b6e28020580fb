import math

import pytest

from vehicle_sim.battery import Battery
from vehicle_sim.dynamics import Limits, PointMass, Setpoint, Wind

DT = 0.02


def fly(body: PointMass, sp: Setpoint, seconds: float, wind=None, record=None):
    for _ in range(int(round(seconds / DT))):
        w = wind.step(DT) if wind else (0.0, 0.0, 0.0)
        body.step(DT, sp, armed=True, wind_ned_mps=w)
        if record is not None:
            record.append(body.state())
    return body.state()


def airborne(limits: Limits | None = None) -> PointMass:
    return PointMass(limits=limits or Limits(), pos_ned_m=(0.0, 0.0, -10.0))


def test_position_target_reached_within_limits():
    lim = Limits(vmax_xy_mps=4.0, amax_xy_mps2=2.0)
    body = airborne(lim)
    rec = []
    st = fly(body, Setpoint(pos_ned_m=(30.0, -20.0, -10.0)), 25.0, record=rec)
    assert math.dist(st.pos_ned_m, (30.0, -20.0, -10.0)) < 0.05
    assert max(math.hypot(*s.vel_ned_mps[:2]) for s in rec) <= 4.0 + 1e-6
    assert max(math.hypot(*s.acc_ned_mps2[:2]) for s in rec) <= 2.0 + 1e-6
    # no overshoot past the target along the path
    assert max(s.pos_ned_m[0] for s in rec) < 30.3


def test_velocity_and_acceleration_targets():
    body = airborne()
    st = fly(body, Setpoint(vel_ned_mps=(1.0, 2.0, 0.0)), 5.0)
    assert st.vel_ned_mps == pytest.approx((1.0, 2.0, 0.0), abs=1e-3)
    body = airborne()
    st = fly(body, Setpoint(acc_ned_mps2=(1.0, 0.0, 0.0), vel_ned_mps=(None, 0.0, 0.0)), 2.0)
    assert st.vel_ned_mps[0] == pytest.approx(2.0, abs=0.05)


def test_mixed_axes_position_xy_velocity_z():
    body = airborne()
    st = fly(body, Setpoint(pos_ned_m=(5.0, 5.0, None), vel_ned_mps=(None, None, -1.0)), 4.0)
    assert st.vel_ned_mps[2] == pytest.approx(-1.0, abs=1e-3)
    assert st.pos_ned_m[2] == pytest.approx(-14.0 + 1.0 / PointMass.KV, abs=0.1)


def test_vertical_limits_per_direction():
    body = airborne(Limits(vmax_up_mps=2.0, vmax_down_mps=1.0))
    rec = []
    fly(body, Setpoint(pos_ned_m=(0.0, 0.0, -30.0)), 5.0, record=rec)
    assert min(s.vel_ned_mps[2] for s in rec) >= -2.0 - 1e-9
    rec.clear()
    fly(body, Setpoint(pos_ned_m=(0.0, 0.0, -1.0)), 5.0, record=rec)
    assert max(s.vel_ned_mps[2] for s in rec) <= 1.0 + 1e-9


def test_ground_contact_and_disarmed_fall():
    body = PointMass(limits=Limits())
    body.step(DT, Setpoint(vel_ned_mps=(0.0, 0.0, 0.0)), armed=True)
    assert body.state().on_ground
    body = airborne()
    for _ in range(200):
        body.step(DT, None, armed=False)
    st = body.state()
    assert st.on_ground and st.pos_ned_m[2] == 0.0 and st.vel_ned_mps == (0.0, 0.0, 0.0)


def test_wind_is_seeded_and_rejected_by_the_controller():
    w0 = Wind(mean_ne_mps=(2.0, 0.0), gust_sd_mps=1.0, seed=3)
    a = [w0.step(DT) for _ in range(3)]
    w1, w2 = Wind(mean_ne_mps=(2.0, 0.0), gust_sd_mps=1.0, seed=3), Wind(gust_sd_mps=1.0, seed=3)
    assert [w1.step(DT) for _ in range(3)] == a
    assert [w2.step(DT) for _ in range(3)] != a
    body = airborne()
    st = fly(body, Setpoint(pos_ned_m=(0.0, 0.0, -10.0)), 30.0, wind=Wind(mean_ne_mps=(3.0, 0.0)))
    assert math.hypot(*st.pos_ned_m[:2]) < 0.5


def test_yaw_tracks_target_at_limited_rate():
    body = airborne(Limits(yaw_rate_max_radps=math.radians(90)))
    st = fly(body, Setpoint(pos_ned_m=(0.0, 0.0, -10.0), yaw_rad=math.pi / 2), 0.5)
    assert st.yaw_rad == pytest.approx(math.radians(45), abs=0.02)
    st = fly(body, Setpoint(pos_ned_m=(0.0, 0.0, -10.0), yaw_rad=math.pi / 2), 5.0)
    assert st.yaw_rad == pytest.approx(math.pi / 2, abs=1e-3)


def test_attitude_follows_acceleration():
    body = airborne()
    body.step(DT, Setpoint(acc_ned_mps2=(2.0, 0.0, 0.0), vel_ned_mps=(None, 0.0, 0.0)), armed=True)
    st = body.state()
    assert st.pitch_rad < -0.1 and abs(st.roll_rad) < 1e-9  # nose down to go north


def test_battery_drains_with_time_and_speed():
    slow, fast = Battery(), Battery()
    for _ in range(600):
        slow.step(1.0, armed=True, airborne=True, speed_mps=0.0)
        fast.step(1.0, armed=True, airborne=True, speed_mps=8.0)
    assert 0.0 < fast.remaining < slow.remaining < 1.0
    assert slow.voltage_v > fast.voltage_v
    idle = Battery()
    idle.step(600.0, armed=False, airborne=False, speed_mps=0.0)
    assert idle.remaining == 1.0
