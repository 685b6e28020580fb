"""Profile logic without sockets: simulated time is passed in, no clock at all."""

import math

from vsim_helpers import READY

from vehicle_sim.profiles.base import Mode
from vehicle_sim.vehicle import SimVehicle, VehicleConfig

DT = 0.02


def ready(profile: str = "px4", **params) -> SimVehicle:
    """A vehicle whose estimator is ready at boot (its first step at t = 0 has run)."""
    v = SimVehicle(VehicleConfig(sysid=1, profile=profile, params={**READY, **params}))
    v.step(0.0, 0.0)
    return v


def run(v: SimVehicle, t0: float, seconds: float) -> float:
    t = t0
    for _ in range(int(round(seconds / DT))):
        t += DT
        v.step(t, DT)
    return t


def test_ardupilot_low_battery_rtl():
    v = ready("ardupilot", VSIM_BAT_DRAIN=100.0)
    ap = v.autopilot
    assert ap.set_mode(0.0, Mode.OFFBOARD) == 0 and ap.arm(0.0, True, False) == 0
    assert ap.takeoff(0.0, 5.0, None) == 0
    t = run(v, 0.0, 4.0)
    assert ap.mode is Mode.OFFBOARD and v.state().alt_m > 3.0
    t = run(v, t, 8.0)
    assert ap.mode is Mode.RTL and v.battery.remaining_mah < 750


def test_px4_gcs_link_loss_when_enabled():
    v = ready("px4", NAV_DLL_ACT=3, COM_DL_LOSS_T=5.0)
    ap = v.autopilot
    ap.on_gcs_heartbeat(0.0)
    assert ap.arm(0.0, True, False) == 0 and ap.takeoff(0.0, float("nan"), None) == 0
    t = run(v, 0.0, 4.0)
    assert ap.mode is Mode.HOLD
    ap.on_gcs_heartbeat(t)
    t = run(v, t, 4.9)
    assert ap.mode is Mode.HOLD and not ap.statustexts[-1][1].startswith("Failsafe")
    t = run(v, t, 0.3)
    # failsafe/framework.cpp: UserTakeoverAllowed::Auto with COM_FAIL_ACT_T 5 s: Hold
    # first, then the action
    assert ap.mode is Mode.HOLD
    assert ap.statustexts[-1] == (2, "Failsafe activated: entering Hold for 5 seconds")
    t = run(v, t, 4.8)
    assert ap.mode is Mode.HOLD
    run(v, t, 0.3)
    assert ap.mode is Mode.LAND


def test_px4_lands_and_disarms_itself_and_refuses_disarm_in_the_air():
    v = ready("px4")
    ap = v.autopilot
    ap.arm(0.0, True, False)
    ap.takeoff(0.0, float("nan"), None)
    t = run(v, 0.0, 4.0)
    # Commander::disarm: TRANSITION_DENIED when not landed, which handle_command answers
    # with TEMPORARILY_REJECTED
    assert ap.arm(t, False, False) == 1
    assert ap.land(t) == 0
    t = run(v, t, 2.5 / 0.7 + 1.0)
    assert v.state().on_ground and ap.armed
    run(v, t, 2.1)  # COM_DISARM_LAND
    assert not ap.armed


def test_gps_noise_is_seeded_and_has_the_configured_size():
    """Same seed and sysid: the same error sequence; another seed: another one. The
    error is a slow process of about the configured standard deviation."""
    def errors(seed: int, n: int = 3000) -> list[tuple[float, float, float]]:
        v = SimVehicle(VehicleConfig(sysid=1, seed=seed, gps_noise_m=2.0))
        out = []
        for k in range(n):
            v.step(k * 0.1, 0.1)
            m, p = v.measured_pos_ned_m(), v.state().pos_ned_m
            out.append((m[0] - p[0], m[1] - p[1], m[2] - p[2]))
        return out

    a, b, c = errors(5), errors(5), errors(6)
    assert a == b and a != c
    north = [e[0] for e in a[500:]]
    sd = math.sqrt(sum(x * x for x in north) / len(north))
    assert 0.8 < sd < 3.2  # 2 m configured; ~25 correlation times in the sample
    assert SimVehicle(VehicleConfig(sysid=1, seed=5)).measured_pos_ned_m() == (0.0, 0.0, 0.0)


def test_arm_deny_parameter_refuses_arming_with_a_status_text():
    # a refused arm: TEMPORARILY_REJECTED on PX4 (Commander::handle_command), FAILED on
    # ArduPilot (GCS_MAVLINK::handle_command_component_arm_disarm)
    for profile, refused in (("px4", 1), ("ardupilot", 4)):
        v = ready(profile, VSIM_ARM_DENY=1)
        ap = v.autopilot
        assert ap.arm(0.0, True, False) == refused
        assert not ap.armed
        assert any("VSIM_ARM_DENY" in text for _, text in ap.statustexts)
        ap.params.set("VSIM_ARM_DENY", 0)
        assert ap.arm(0.0, True, False) == 0 and ap.armed
