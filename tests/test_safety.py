"""The safety envelope (gcs.safety): each rule on its own, and two vehicles meeting."""

import ast
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gcs.mission.generators import generate_scene
from gcs.planner.config import SearchSettings
from gcs.safety import Fence, PolygonError, SafetyEnvelope, Setpoint, check_polygon, predict
from gcs.safety.envelope import CorrectionLog
from gcs.safety.separation import MAX_AGE_S, OwnTrack, state_age_s
from gcs.sim import SimVehicle, simulate

ROOT = Path(__file__).resolve().parents[1]
BOX = Fence.rectangle(40.0, 30.0, 1.0)  # x in [1, 39], y in [1, 29]
#: a U: the notch x in (10, 30), y > 10 is outside
U = [(0, 0), (40, 0), (40, 30), (30, 30), (30, 10), (10, 10), (10, 30), (0, 30)]


def sp(p, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0)) -> Setpoint:
    p = tuple(p) + (10.0,) * (3 - len(p))
    v = tuple(v) + (0.0,) * (3 - len(v))
    a = tuple(a) + (0.0,) * (3 - len(a))
    return Setpoint.of(p, v, a)


# ----- the fence ----------------------------------------------------------------------
def test_inside_setpoints_pass_unchanged_bit_for_bit():
    env = SafetyEnvelope(vehicle_id=1, fence=BOX, min_alt_m=1, max_alt_m=120, vmax_mps=2,
                         amax_mps2=2)
    s = sp((20.0, 15.0), (1.2, -1.0), (0.5, 0.5))
    out = env.check(s)
    assert out.setpoint is s and out.corrections == ()
    assert set(env.counts.values()) == {0}


@pytest.mark.parametrize("p, v, expect_p, expect_v", [
    ((41.5, 15.0), (2.0, 1.0), (39.0, 15.0), (0.0, 1.0)),     # east edge: outward vx dropped
    ((-0.5, 15.0), (-1.0, 0.0), (1.0, 15.0), (0.0, 0.0)),     # west edge
    ((20.0, 29.5), (0.0, 1.5), (20.0, 29.0), (0.0, 0.0)),     # north edge, within the margin
    ((20.0, 0.2), (0.3, -2.0), (20.0, 1.0), (0.3, 0.0)),      # south edge
    ((45.0, -3.0), (2.0, -2.0), (39.0, 1.0), (0.0, 0.0)),     # a corner
    ((45.0, -3.0), (2.0, 0.0), (39.0, 1.0), (0.0, 0.0)),      # a corner, out along one axis
    ((41.5, 15.0), (-1.0, 0.0), (39.0, 15.0), (-1.0, 0.0)),   # already heading back in
])
def test_the_map_fence_moves_points_in_and_stops_them_heading_out(p, v, expect_p, expect_v):
    env = SafetyEnvelope(vehicle_id=1, fence=BOX)
    out = env.check(sp(p, v, v))
    assert out.kinds == ("fence",) and env.counts["fence"] == 1
    q = out.setpoint
    assert np.allclose(q.p_m[:2], expect_p) and np.allclose(q.v_mps[:2], expect_v)
    assert np.allclose(q.a_mps2[:2], expect_v)


def test_a_map_narrower_than_twice_the_margin_keeps_its_centre_line():
    fence = Fence.rectangle(40.0, 1.0, 1.0)
    q, _ = fence.project(np.array([10.0, 0.9]))
    assert q[1] == pytest.approx(0.5)


def _nearest_allowed_by_brute_force(fence: Fence, x: np.ndarray, step: float = 0.05):
    g = np.stack(np.meshgrid(np.arange(-5, 45, step), np.arange(-5, 35, step)), -1)
    g = g.reshape(-1, 2)
    ok = g[fence._allowed(g)]
    return float(np.hypot(*(ok - x).T).min())


def test_points_outside_a_concave_polygon_go_to_the_nearest_point_inside_the_margin():
    fence = Fence.polygon(U, 1.0)
    rng = np.random.default_rng(7)
    for x in rng.uniform((-5, -5), (45, 35), size=(60, 2)):
        q, normals = fence.project(x)
        assert fence.allows(q)
        if normals:  # moved: nowhere allowed is nearer (up to the brute-force grid)
            assert np.hypot(*(q - x)) <= _nearest_allowed_by_brute_force(fence, x) + 1e-9
        else:
            assert np.array_equal(q, x)


@pytest.mark.parametrize("x, expect", [
    ((18.0, 20.0), (9.0, 20.0)),    # deep in the notch, nearer its west side: the west arm
    ((27.0, 20.0), (31.0, 20.0)),   # nearer the east side: the east arm, not the hull
    ((20.0, 10.5), (20.0, 9.0)),    # just inside the notch: back below its floor
    ((20.0, 9.5), (20.0, 9.0)),     # inside the polygon but within the margin of the floor
])
def test_a_point_in_the_notch_of_a_u_goes_to_the_nearest_arm(x, expect):
    fence = Fence.polygon(U, 1.0)
    q, _ = fence.project(np.array(x))
    assert np.allclose(q, expect)


def test_near_a_reflex_corner_the_margin_is_a_circle_round_the_vertex():
    fence = Fence.polygon(U, 1.0)
    q, normals = fence.project(np.array([9.7, 9.8]))  # inside, 0.36 m from vertex (10, 10)
    assert np.hypot(*(q - (10.0, 10.0))) == pytest.approx(1.0)
    assert np.allclose(q, (10.0, 10.0) + (np.array([9.7, 9.8]) - (10, 10)) / np.hypot(0.3, 0.2))
    assert len(normals) >= 1


def test_outward_velocity_is_dropped_at_a_concave_polygons_edge():
    env = SafetyEnvelope(vehicle_id=1, fence=Fence.polygon(U, 1.0))
    out = env.check(sp((20.0, 10.5), (1.5, 1.0), (0.0, 2.0))).setpoint
    assert np.allclose(out.p_m[:2], (20.0, 9.0))
    assert np.allclose(out.v_mps[:2], (1.5, 0.0)) and np.allclose(out.a_mps2[:2], (0.0, 0.0))


@pytest.mark.parametrize("poly, fragment", [
    ([(0, 0), (1, 1)], "at least 3 vertices"),
    ([(0, 0), (10, 0), (0, 10), (10, 10)], "simple polygon"),   # a bow tie
    ([(0, 0), (10, 0), (10, 0), (0, 10)], "zero length"),
    ([(0, 0), (float("nan"), 0), (0, 10)], "finite"),
    ([(0, 0), (float("inf"), 0), (0, 10)], "finite"),
    ([(0, 0), (10, 0), (20, 0)], "simple polygon"),             # no area
    ([(0, 0), (10, 0), (10, 10), (5, 0), (0, 10)], "simple polygon"),  # touches itself
])
def test_polygons_that_cannot_be_a_fence_are_refused(poly, fragment):
    with pytest.raises(PolygonError, match=fragment):
        check_polygon(poly)


def test_a_polygon_too_narrow_for_its_margin_is_refused_and_either_winding_works():
    with pytest.raises(PolygonError, match="too narrow"):
        Fence.polygon([(0, 0), (10, 0), (10, 1.5), (0, 1.5)], 1.0)
    cw = Fence.polygon(list(reversed(U)), 1.0)
    assert cw.allows((5.0, 20.0)) and not cw.allows((20.0, 20.0))



@pytest.mark.parametrize("poly, margin", [(U, 1.0), (U, 0.0), (list(reversed(U)), 2.5),
                                          ([(0, 0), (40, 0), (40, 30), (0, 30)], 1.0)])
def test_one_point_checks_in_python_floats_agree_with_the_vectorised_test(poly, margin):
    """Every setpoint takes the one-point path; it must answer as the array path does,
    on random points and on points placed on and next to the margin."""
    fence = Fence.polygon(poly, margin)
    rng = np.random.default_rng(4)
    pts = rng.uniform(-5.0, 45.0, (3000, 2))
    edge_pts = [np.array(a) + t * (np.array(b) - np.array(a)) + off
                for a, b in zip(poly, poly[1:] + poly[:1], strict=True)
                for t in (0.0, 0.3, 1.0) for off in ((0, 0), (margin, 0), (0, -margin),
                                                      (margin + 1e-7, margin - 1e-7))]
    pts = np.vstack([pts, edge_pts])
    assert fence._edges
    one = np.array([fence.allows(p) for p in pts])
    np.testing.assert_array_equal(one, fence._allowed(pts))
    assert 0 < one.sum() < len(one)

# ----- non-finite setpoints --------------------------------------------------------------
@pytest.mark.parametrize("field", ["p", "v", "a"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_setpoint_is_refused_for_a_hold_at_the_last_safe_one(field, bad):
    env = SafetyEnvelope(vehicle_id=1, fence=BOX, vmax_mps=2, amax_mps2=2)
    good = env.check(sp((20.0, 15.0), (1.0, 0.0))).setpoint
    vec = {"p": [21.0, 15.0, 10.0], "v": [1.0, 0.0, 0.0], "a": [0.0, 0.0, 0.0]}
    vec[field][1] = bad
    out = env.check(Setpoint.of(vec["p"], vec["v"], vec["a"]), own_m=(21.0, 15.0, 10.0))
    assert "nonfinite" in out.kinds and env.counts["nonfinite"] == 1
    s = out.setpoint
    assert s.finite()
    assert np.array_equal(s.p_m, good.p_m)
    assert not s.v_mps.any() and not s.a_mps2.any()


def test_with_nothing_safe_before_a_non_finite_setpoint_holds_where_the_vehicle_is():
    env = SafetyEnvelope(vehicle_id=1, fence=BOX)
    out = env.check(sp((np.nan, 15.0)), own_m=(12.0, 8.0, 3.0)).setpoint
    assert np.array_equal(out.p_m, (12.0, 8.0, 3.0)) and not out.v_mps.any()
    nothing = SafetyEnvelope(vehicle_id=1).check(sp((np.nan, 15.0)))
    assert nothing.setpoint is None and nothing.kinds == ("nonfinite",)


# ----- altitude, speed, acceleration -----------------------------------------------------
@pytest.mark.parametrize("z, vz, expect_z, expect_vz", [
    (130.0, 1.0, 120.0, 0.0),    # above the ceiling, climbing: clamped, climb dropped
    (130.0, -1.0, 120.0, -1.0),  # above it but descending: the descent is kept
    (0.5, -0.5, 1.0, 0.0),       # below the floor, descending
    (0.5, 0.5, 1.0, 0.5),
])
def test_altitude_is_clamped_and_vertical_motion_further_out_dropped(z, vz, expect_z, expect_vz):
    env = SafetyEnvelope(vehicle_id=1, min_alt_m=1.0, max_alt_m=120.0)
    out = env.check(Setpoint.of((20, 15, z), (0, 0, vz), (0, 0, vz)))
    assert out.kinds == ("altitude",) and env.counts["altitude"] == 1
    assert out.setpoint.p_m[2] == expect_z and out.setpoint.v_mps[2] == expect_vz
    assert out.setpoint.a_mps2[2] == expect_vz
    assert env.check(Setpoint.of((20, 15, 60), (0, 0, 1), (0, 0, 0))).corrections == ()


def test_speed_and_acceleration_are_clipped_keeping_their_direction():
    env = SafetyEnvelope(vehicle_id=1, vmax_mps=2.0, amax_mps2=2.0)
    out = env.check(Setpoint.of((20, 15, 10), (3.0, 4.0, 0.0), (0.0, -6.0, 8.0)))
    assert sorted(out.kinds) == ["accel", "speed"]
    assert env.counts["speed"] == 1 and env.counts["accel"] == 1
    assert np.allclose(out.setpoint.v_mps, (1.2, 1.6, 0.0))
    assert np.allclose(out.setpoint.a_mps2, (0.0, -1.2, 1.6))


def test_a_limit_met_to_floating_point_noise_is_no_correction():
    env = SafetyEnvelope(vehicle_id=1, vmax_mps=2.0, amax_mps2=2.0)
    s = Setpoint.of((20, 15, 10), (2.0 * (1 + 1e-9), 0, 0), (0, 2.0, 0))
    assert env.check(s).setpoint is s and env.counts["speed"] == 0


def test_several_rules_on_one_setpoint_count_once_each():
    env = SafetyEnvelope(vehicle_id=1, fence=BOX, min_alt_m=1, max_alt_m=120, vmax_mps=2,
                         amax_mps2=2)
    env.check(Setpoint.of((45, 15, 200), (5, 5, 0), (0, 9, 0)))
    assert env.counts == {"nonfinite": 0, "fence": 1, "altitude": 1, "speed": 1, "accel": 1,
                          "separation": 0}


# ----- separation ------------------------------------------------------------------------
def state(vid, t_s, p, v=(0.0, 0.0)):
    return SimpleNamespace(id=vid, t_s=t_s, p_xy_m=np.array(p, float), v_xy_mps=np.array(v, float))


def encounter(starts, goals, *, dt=0.2, delay_ticks=2, sep=3.0, vmax=2.0, seconds=60.0,
              until_arrived=True):
    """Two vehicles flying straight to their goals at vmax, each through its own envelope,
    hearing the other's state ``delay_ticks`` late (gcs simulate: two ticks). Returns the
    setpoint distance at every tick, the arrival times and both envelopes."""
    pos = {i: np.array(s, float) for i, s in zip((1, 2), starts, strict=True)}
    vel = {i: np.zeros(2) for i in pos}
    goal = {i: np.array(g, float) for i, g in zip((1, 2), goals, strict=True)}
    env = {i: SafetyEnvelope(vehicle_id=i, vmax_mps=vmax, amax_mps2=2.0, min_separation_m=sep,
                             tick_s=dt) for i in pos}
    published, dist, arrived = [], [], {}
    for k in range(int(seconds / dt)):
        t = k * dt
        published.append({i: state(i, t, pos[i], vel[i]) for i in pos})
        nxt = {}
        for i in pos:
            d = goal[i] - pos[i]
            n = float(np.hypot(*d))
            u = d / n if n > 1e-9 else np.zeros(2)
            step = min(n, vmax * dt)
            heard = published[-delay_ticks][3 - i] if len(published) >= delay_ticks else None
            peers = [] if heard is None or sep is None else predict(
                [(heard, heard.t_s)], t + dt, min_separation_m=sep, amax_mps2=2.0)
            out = env[i].check(sp(pos[i] + step * u, u * step / dt), now_s=t + dt,
                               own_m=(*pos[i], 10.0), own_v_mps=vel[i], own_t_s=t, peers=peers)
            nxt[i] = out.setpoint.p_m[:2], out.setpoint.v_mps[:2]
        for i in pos:
            pos[i], vel[i] = nxt[i]
            if np.hypot(*(pos[i] - goal[i])) < 1e-6:
                arrived.setdefault(i, t + dt)
        dist.append(float(np.hypot(*(pos[1] - pos[2]))))
        if until_arrived and len(arrived) == 2:
            break
    return np.array(dist), arrived, env


@pytest.mark.parametrize("dt, delay", [(0.2, 2), (1 / 15, 1), (1 / 15, 3)])
@pytest.mark.parametrize("offset", [0.0, 0.4, -0.4])
def test_head_on_both_keep_their_distance_and_both_pass(dt, delay, offset):
    dist, arrived, env = encounter([(0.0, 0.0), (30.0, offset)], [(30.0, 0.0), (0.0, offset)],
                                   dt=dt, delay_ticks=delay)
    assert dist.min() >= 3.0
    assert sorted(arrived) == [1, 2]  # nobody waits for ever
    assert max(arrived.values()) < 30.0  # 15 s in a straight line
    assert env[1].counts["separation"] > 0 and env[2].counts["separation"] > 0


@pytest.mark.parametrize("seed", range(8))
def test_random_encounters_keep_their_distance_and_everyone_arrives(seed):
    rng = np.random.default_rng(seed)
    for k in range(3):
        while True:  # starts and goals well apart, legs long enough to meet on the way
            s1, s2, g1, g2 = rng.uniform(0, 40, size=(4, 2))
            if (min(np.hypot(*(s1 - s2)), np.hypot(*(g1 - g2))) > 8
                    and min(np.hypot(*(g1 - s1)), np.hypot(*(g2 - s2))) > 10):
                break
        dt, delay = [(0.2, 2), (1 / 15, 1), (1 / 15, 3)][k]
        dist, arrived, _ = encounter([s1, s2], [g1, g2], dt=dt, delay_ticks=delay,
                                     seconds=120.0)
        straight = max(np.hypot(*(g1 - s1)), np.hypot(*(g2 - s2))) / 2.0
        assert dist.min() >= 3.0
        assert sorted(arrived) == [1, 2] and max(arrived.values()) <= straight + 15.0


def test_without_the_rule_the_same_encounter_collides():
    dist, _, _ = encounter([(0.0, 0.0), (30.0, 0.0)], [(30.0, 0.0), (0.0, 0.0)], sep=None)
    assert dist.min() < 1.0


def test_head_on_each_keeps_right():
    pos = {1: np.array([0.0, 0.0]), 2: np.array([10.0, 0.0])}
    env = SafetyEnvelope(vehicle_id=1, vmax_mps=2, min_separation_m=3.0, tick_s=0.2)
    peers = predict([(state(2, 0.0, pos[2], (-2.0, 0.0)), 0.0)], 0.0, min_separation_m=3.0,
                    amax_mps2=2.0)
    out = env.check(sp((0.4 + 6.0, 0.0), (2.0, 0.0)), now_s=0.0, own_m=(6.0, 0.0, 10.0),
                    own_v_mps=(2.0, 0.0, 0.0), peers=peers)
    assert out.kinds == ("separation",)
    assert out.setpoint.p_m[1] < 0  # heading east, it turns south: to its right


def test_crossing_paths_keep_their_distance():
    dist, arrived, _ = encounter([(0.0, 0.0), (30.0, 0.0)], [(30.0, 30.0), (0.0, 30.0)])
    assert dist.min() >= 3.0 and sorted(arrived) == [1, 2]


def test_a_vehicle_standing_on_the_path_is_flown_round():
    dist, arrived, _ = encounter([(0.0, 0.0), (15.0, 0.1)], [(30.0, 0.0), (15.0, 0.1)])
    assert dist.min() >= 3.0 and sorted(arrived) == [1, 2]


@pytest.mark.parametrize("starts", [[(10.0, 10.0), (11.0, 10.0)], [(10.0, 10.0), (10.0, 10.0)]])
def test_vehicles_inside_the_distance_move_apart_rather_than_freeze(starts):
    # each wants to stay where it is, inside the other's distance: they part, and then
    # hover at the distance, never closer again
    dist, _, env = encounter(starts, starts, seconds=20.0, until_arrived=False)
    apart = int(np.argmax(dist >= 3.0))
    assert 0 < apart <= 5 and dist[apart:].min() >= 3.0
    assert env[1].counts["separation"] > 0 and env[2].counts["separation"] > 0


def test_vehicles_on_top_of_each_other_part_deterministically_lower_id_west():
    runs = [encounter([(10.0, 10.0)] * 2, [(10.0, 10.0)] * 2, seconds=3.0, until_arrived=False)
            for _ in range(2)]
    assert np.array_equal(runs[0][0], runs[1][0])
    env1 = SafetyEnvelope(vehicle_id=1, vmax_mps=2, min_separation_m=3, tick_s=0.2)
    env2 = SafetyEnvelope(vehicle_id=2, vmax_mps=2, min_separation_m=3, tick_s=0.2)
    here = (10.0, 10.0, 10.0)
    a = env1.check(sp(here), now_s=0.0, own_m=here,
                   peers=predict([(state(2, 0.0, here[:2]), 0.0)], 0.0, min_separation_m=3,
                                 amax_mps2=2))
    b = env2.check(sp(here), now_s=0.0, own_m=here,
                   peers=predict([(state(1, 0.0, here[:2]), 0.0)], 0.0, min_separation_m=3,
                                 amax_mps2=2))
    assert a.setpoint.p_m[0] < 10.0 < b.setpoint.p_m[0]


def test_a_vehicle_squeezed_between_two_peers_holds():
    env = SafetyEnvelope(vehicle_id=1, vmax_mps=2, min_separation_m=3, tick_s=0.2)
    peers = predict([(state(2, 0.0, (3.5, 0.0)), 0.0), (state(3, 0.0, (-3.5, 0.0)), 0.0)], 0.0,
                    min_separation_m=3, amax_mps2=2)
    out = env.check(sp((0.2, 0.0), (1.0, 0.0)), now_s=0.0, own_m=(0.0, 0.0, 10.0), peers=peers)
    assert out.kinds == ("separation",) and "hold" in out.corrections[0].what
    assert np.array_equal(out.setpoint.p_m[:2], (0.0, 0.0)) and not out.setpoint.v_mps.any()


def test_stale_or_non_finite_peer_states_are_not_separated_from():
    fresh = state(2, 0.0, (5.0, 0.0))
    assert len(predict([(fresh, 0.0)], MAX_AGE_S - 0.1, min_separation_m=3, amax_mps2=2)) == 1
    assert predict([(fresh, 0.0)], MAX_AGE_S + 0.1, min_separation_m=3, amax_mps2=2) == []
    assert predict([(state(2, 0.0, (np.nan, 0.0)), 0.0)], 0.0, min_separation_m=3,
                   amax_mps2=2) == []


def test_a_peer_is_extrapolated_and_its_disc_grows_with_age():
    [peer] = predict([(state(2, 0.0, (0.0, 0.0), (1.0, 0.0)), 0.0)], 0.5, min_separation_m=3,
                     amax_mps2=2)
    assert np.allclose(peer.q_xy_m, (0.5, 0.0)) and peer.radius_m == 4.0
    [old] = predict([(state(2, 0.0, (0.0, 0.0), (1.0, 0.0)), 0.0)], 1.8, min_separation_m=3,
                    amax_mps2=2)
    assert np.allclose(old.q_xy_m, (1.0, 0.0)) and old.radius_m == pytest.approx(3 + 1.8**2)


def test_a_states_age_is_at_least_since_it_arrived_and_at_most_a_second_more():
    assert state_age_s(10.0, 9.8, 9.9) == pytest.approx(0.2)
    assert state_age_s(10.0, 9.95, 9.9) == pytest.approx(0.1)  # stamped "after" it arrived
    assert state_age_s(10.0, 2.0, 9.9) == pytest.approx(1.1)   # another process's clock


def test_own_track_looks_up_where_the_vehicle_was():
    track = OwnTrack()
    track.add(0.0, (0.0, 0.0), (1.0, 0.0))
    track.add(1.0, (1.0, 0.0), (0.0, 1.0))
    assert np.allclose(track.at(0.5)[0], (0.5, 0.0))
    assert np.allclose(track.at(1.5)[0], (1.0, 0.5))


def test_simulate_parts_vehicles_that_start_on_top_of_each_other():
    scene = generate_scene("blobs", 3, {"width_m": 40.0, "height_m": 30.0, "n_blobs": 2,
                                        "n_targets": 3})
    both = [SimVehicle(id=1, start_xy_m=(20.0, 2.5)), SimVehicle(id=2, start_xy_m=(20.0, 2.5))]

    def run(**kw):
        r = simulate(grid=scene.grid, prior=scene.prior, targets_xy_m=scene.targets_xy_m,
                     settings=SearchSettings(), vehicles=both, time_budget_s=300.0, **kw)
        a, b = r.tracks[1], r.tracks[2]
        n = min(len(a), len(b))
        return np.hypot(*(a[:n, 1:] - b[:n, 1:]).T), r.metrics

    free, _ = run(safety=None)
    assert free.max() < 3.0  # without the envelope the twins fly as one
    dist, metrics = run()
    apart = int(np.argmax(dist >= 3.0))
    assert apart * 0.2 <= 2.0 and dist[apart:].min() >= 3.0
    assert metrics["targets_found"] == metrics["targets_total"]
    assert all(v["safety"]["separation"] > 0 for v in metrics["vehicles"])
    assert run()[1] == metrics  # deterministic


# ----- where the rules are applied, and the log --------------------------------------------
def test_the_agent_sends_setpoints_only_through_the_envelope():
    tree = ast.parse((ROOT / "gcs" / "agent.py").read_text())
    callers = []
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef):
            for node in ast.walk(fn):
                if isinstance(node, ast.Attribute) and node.attr == "send_setpoint":
                    callers.append(fn.name)
    assert callers == ["_send"]
    send = next(f for f in ast.walk(tree) if isinstance(f, ast.FunctionDef) and f.name == "_send")
    assert "self.envelope" in ast.unparse(send) or "env.check" in ast.unparse(send)


def test_corrections_are_logged_one_line_at_most_every_period_per_kind(caplog):
    import logging

    env = SafetyEnvelope(vehicle_id=3, fence=BOX)
    note = CorrectionLog(logging.getLogger("gcs.test"), "vehicle 3", period_s=10.0)
    with caplog.at_level(logging.WARNING, logger="gcs.test"):
        for k in range(30):  # 3 s at 10 Hz: one line
            note.note(k * 0.1, env.check(sp((45.0, 15.0))).corrections)
        note.note(12.0, env.check(sp((45.0, 15.0))).corrections)
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 2 and all("\n" not in m for m in lines)
    assert lines[0].startswith("vehicle 3: safety: fence: (45.00, 15.00) moved 6.00 m inside")
    assert lines[1].endswith("(+29 more since the last line)")
    assert env.counts["fence"] == 31


def test_a_mission_geofence_is_the_search_area_and_without_one_the_prior_is_unchanged():
    from gcs.mission.safety import SafetySpec
    from gcs.planner.grid import Grid
    from gcs.safety import prior_inside

    grid = Grid(30, 40, 1.0)
    prior = np.random.default_rng(1).uniform(0.5, 1.0, size=grid.shape)
    assert np.array_equal(prior_inside(prior, grid, SafetySpec()), prior / prior.sum())
    assert np.array_equal(prior_inside(prior, grid, None), prior / prior.sum())
    inside = prior_inside(prior, grid, SafetySpec(geofence=tuple(U)))
    assert inside.sum() == pytest.approx(1.0)
    assert not inside[12:, 11:29].any()  # the notch: y > 12, 11 < x < 29 (cell centres)
    assert (inside[:10] > 0).all() and (inside[:, :10] > 0).all()
