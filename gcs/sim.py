"""Fast-time simulator: the real Searcher/Planner code on ideal kinematics.

Vehicles follow their trajectories exactly (ideal tracking), sampled every
``dt_s`` of simulated time. At each tick, in vehicle-id order:

1. peer states published on the previous tick are delivered (in-memory bus);
2. each vehicle looks at its actual position: its belief is updated and the
   targets it sees (ground truth, which no planner reads) are recorded once;
3. vehicles whose plan is due replan;
4. each vehicle publishes its state;
5. each vehicle moves to its trajectory's next sample, through the safety envelope's
   fast-time rules (``gcs.safety.sim_envelope``: separation from the peer states it has
   heard, speed and acceleration limits, a geofence the mission gives). A vehicle the
   separation rule moved off its trajectory, or whose setpoint was refused as not
   finite, replans on the next tick.

The run ends when every target is found, when every vehicle has nothing left
to search, or when the time budget is spent. Given the same inputs and seed
the run is bit-for-bit reproducible; only the planner step timings (wall
clock, measured by the injected ``timer``) differ between runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from gcs.bench.expected import FirstLook, Stratum, expected_find_all, fly_on_until_s
from gcs.mission.network import NetworkSpec
from gcs.mission.safety import SafetySpec
from gcs.peers.crdt import CoverageSummary, CoverageSync
from gcs.peers.simbus import LossyBus
from gcs.planner.base import PlannerContext, VehicleState
from gcs.planner.belief import FoundTargets, targets_in_footprint
from gcs.planner.config import SearchSettings
from gcs.planner.grid import Grid
from gcs.planner.registry import make_planner
from gcs.safety import SafetyEnvelope, Setpoint, predict, prior_inside, sim_envelope
from gcs.searcher import PeerState, Searcher

Progress = Callable[[float, float, int, int], None]


@dataclass(frozen=True, kw_only=True)
class SimVehicle:
    id: int
    start_xy_m: tuple[float, float]


class MemoryBus:
    """In-memory peer bus: what is published on one tick arrives on the next."""

    def __init__(self) -> None:
        self._pending: list[PeerState] = []
        self._ready: list[PeerState] = []

    def publish(self, msg: PeerState) -> None:
        self._pending.append(msg)

    def flip(self) -> None:
        self._ready, self._pending = self._pending, []

    def deliver(self, vehicle_id: int) -> list[PeerState]:
        return [m for m in self._ready if m.id != vehicle_id]


@dataclass
class _Track:
    id: int
    searcher: Searcher
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    path_m: float = 0.0
    seq: int = 0
    idle_since_s: float | None = None
    samples: list[tuple[float, float, float]] = field(default_factory=list)
    sync: CoverageSync | None = None
    envelope: SafetyEnvelope | None = None


@dataclass(frozen=True, kw_only=True)
class SimResult:
    metrics: dict
    tracks: dict[int, np.ndarray]  # id -> (n, 3) array of t_s, x_m, y_m


def simulate(
    *,
    grid: Grid,
    prior: np.ndarray,
    targets_xy_m: np.ndarray,
    settings: SearchSettings,
    vehicles: Sequence[SimVehicle],
    time_budget_s: float,
    dt_s: float = 0.2,
    seed: int = 0,
    mission_name: str = "",
    timer: Callable[[], float] | None = None,
    progress: Progress | None = None,
    network: NetworkSpec | None = None,
    safety: SafetySpec | None = SafetySpec(),  # noqa: B008 - frozen, so a safe default
    truth: Sequence[Stratum] | None = None,
) -> SimResult:
    """Fly one mission in simulated time and return its metrics (see gcs.metrics).

    With ``network`` the peer messages (states, and coverage/detection summaries merged
    as a CRDT) go through the seeded link emulator in simulated time; without it every
    state arrives on the next tick. ``safety`` (None: off) gives the
    envelope's settings; each vehicle's counts are in ``metrics["vehicles"][k]["safety"]``.

    ``truth`` (how the targets were drawn; evaluation only, the planners never see it)
    adds ``metrics["expected_find_all"]``, the find-all time and path expected over
    every draw of the targets (gcs.bench.expected). The flight then goes on after the
    real targets are all found, until the draws' targets are too; the metrics of the
    real targets are those at the moment they were all found, as without it (it flies
    on until ``fly_on_until_s`` at the latest). It needs detection rate 1 and no peer
    network, where the flight does not depend on the targets (ValueError otherwise).
    """
    if truth is not None and (network is not None or settings.detection_probability < 1.0):
        raise ValueError("expected find-all needs detection rate 1 and no peer network")
    rng = np.random.default_rng(seed)
    fleet = tuple(sorted(v.id for v in vehicles))
    starts = {v.id: np.asarray(v.start_xy_m, dtype=np.float64) for v in vehicles}
    norm_prior = np.asarray(prior, dtype=np.float64) / float(np.sum(prior))
    search_prior = prior_inside(prior, grid, safety)  # norm_prior without a geofence
    tracks = []
    for v in sorted(vehicles, key=_vid):
        ctx = PlannerContext(grid=grid, settings=settings, vehicle_id=v.id, prior=search_prior,
                             fleet=fleet, starts_xy_m=starts)
        tr = _make_track(v, ctx, timer, network)
        if safety is not None:
            tr.envelope = sim_envelope(safety, grid, settings, v.id, dt_s)
        tracks.append(tr)
    found = FoundTargets()
    bus = MemoryBus()
    lossy = None if network is None else LossyBus(
        network.model, list(fleet), positions=lambda: {tr.id: tr.p for tr in tracks})
    n_targets = len(targets_xy_m)
    first = None if truth is None else FirstLook(grid, truth, settings.sensor_side_m)
    t, tick, all_found_t = 0.0, 0, None
    while True:
        if lossy is None:
            bus.flip()
            for tr in tracks:
                for msg in bus.deliver(tr.id):
                    tr.searcher.hear(msg)
        else:
            lossy.flip(t)
            for tr in tracks:
                for msg in lossy.deliver(tr.id):
                    _receive(tr, msg, t)
        for tr in tracks:
            _look(tr, t, grid, targets_xy_m, settings, found, rng)
            if first is not None:
                first.look(t, float(tr.p[0]), float(tr.p[1]))
        if n_targets and len(found) == n_targets and all_found_t is None:
            all_found_t = t
            stop_t = fly_on_until_s(t, grid.width_m * grid.height_m, settings.sensor_side_m,
                                    settings.vmax_mps, len(tracks))
            if safety is not None:  # as they stood when the real targets were all found
                safety_counts = [dict(tr.envelope.counts) for tr in tracks]
        if all_found_t is not None and (
                first is None or first.done() or t >= stop_t):
            break
        for tr in tracks:
            _maybe_replan(tr, t)
        if all(tr.idle_since_s is not None for tr in tracks) or t >= time_budget_s - 1e-9:
            break
        for tr in tracks:
            tr.seq += 1
            state = PeerState(id=tr.id, t_s=t, seq=tr.seq, p_xy_m=tr.p.copy(),
                              v_xy_mps=tr.v.copy(), goal_xy_m=tr.searcher.plan.goal_xy_m)
            if lossy is None:
                bus.publish(state)
                continue
            lossy.publish(state, t)
            summary = tr.sync.outgoing(t, tr.searcher.belief)
            if summary is not None:
                lossy.publish(summary, t)
        tick += 1
        t = tick * dt_s
        for tr in tracks:
            _advance(tr, t)
        if progress is not None and tick % 50 == 0:
            progress(t, time_budget_s, len(found), n_targets)
    end_t = t if all_found_t is None else all_found_t
    if progress is not None:
        progress(end_t, time_budget_s, len(found), n_targets)
    from gcs.metrics import build_metrics, prior_rank_ideal

    metrics = build_metrics(
        mission=mission_name, planner=settings.planner, seed=seed, n_targets=n_targets,
        found=found, end_t_s=end_t, time_budget_s=time_budget_s,
        vehicles=[(tr.id, tr.samples, tr.idle_since_s) for tr in tracks],
        step_s=[s for tr in tracks for s in tr.searcher.step_s] if timer else None,
        ideal=prior_rank_ideal(grid, norm_prior, targets_xy_m, settings.sensor_side_m),
    )
    if safety is not None:
        if all_found_t is None:
            safety_counts = [dict(tr.envelope.counts) for tr in tracks]
        for row, counts in zip(metrics["vehicles"], safety_counts, strict=True):
            row["safety"] = counts
    if lossy is not None:
        metrics["network"] = _network_metrics(lossy, tracks, found)
    flown = {tr.id: np.array(tr.samples) for tr in tracks}
    if first is not None:
        metrics["expected_find_all"] = expected_find_all(first, flown)
    return SimResult(metrics=metrics, tracks=flown)


def fleet_for(mission, scene, n: int | None) -> list[SimVehicle]:
    """The mission's vehicles; ``n`` takes the first n, or adds vehicles at the scene's
    ``starts`` and then spread along the map's southern edge, with the next free ids."""
    listed = [SimVehicle(id=v.id, start_xy_m=v.start_xy_m) for v in mission.vehicles]
    if n is None:
        return listed
    if n < 1:
        raise ValueError(f"expected a positive number of vehicles, got {n}")
    if n <= len(listed):
        return listed[:n]
    starts = [] if scene.starts_xy_m is None else scene.starts_xy_m
    extra = [(float(s[0]), float(s[1])) for s in starts]
    k = n - len(listed) - len(extra)
    if k > 0:
        xs = (0.5 + np.arange(k)) * scene.grid.width_m / k
        extra += [(float(x), 0.5 * scene.grid.cell_m) for x in xs]
    next_id = max(v.id for v in listed) + 1
    for s in extra[: n - len(listed)]:
        listed.append(SimVehicle(id=next_id, start_xy_m=s))
        next_id += 1
    return listed


def _vid(v: SimVehicle) -> int:
    return v.id


def _make_track(v: SimVehicle, ctx: PlannerContext, timer, network: NetworkSpec | None) -> _Track:
    settings = ctx.settings
    planner = make_planner(settings.planner, ctx)
    peers = {} if network is None else {"peer_timeout_s": network.peer_timeout_s,
                                        "extrapolate_max_s": network.extrapolate_max_s}
    searcher = Searcher(
        vehicle_id=v.id, grid=ctx.grid, prior=ctx.prior, planner=planner,
        sensor_side_m=settings.sensor_side_m, replan_period_s=settings.step_s,
        detection_probability=settings.detection_probability, timer=timer, **peers,
    )
    p = np.array(v.start_xy_m, dtype=np.float64)
    tr = _Track(id=v.id, searcher=searcher, p=p, v=np.zeros(2), a=np.zeros(2))
    if network is not None:
        tr.sync = CoverageSync(vehicle_id=v.id, base=searcher.belief.values,
                               coverage_period_s=network.coverage_period_s,
                               snapshot_period_s=network.snapshot_period_s)
    tr.samples.append((0.0, float(p[0]), float(p[1])))
    return tr


def _look(tr: _Track, t, grid, targets_xy_m, settings, found: FoundTargets, rng) -> None:
    tr.searcher.observe(tr.p)
    seen = targets_in_footprint(grid, targets_xy_m, tr.p[0], tr.p[1], settings.sensor_side_m)
    for k in seen:
        if int(k) in found:
            continue
        if settings.detection_probability < 1.0 and rng.random() >= settings.detection_probability:
            continue
        if found.record(int(k), tr.id, t, tr.path_m) and tr.sync is not None:
            tr.sync.record_found(int(k), t)


def _receive(tr: _Track, msg, t: float) -> None:
    if isinstance(msg, CoverageSummary):
        tr.sync.incoming(msg, tr.searcher.belief)
    else:
        tr.searcher.hear(msg, now_s=t)


def _network_metrics(lossy: LossyBus, tracks: list[_Track], found: FoundTargets) -> dict:
    """Link statistics, and what each vehicle's replica knows of the team's detections."""
    tot = lossy.emulator.totals()
    known = {tr.id: sorted(tr.sync.replica.found) for tr in tracks}
    return {
        "messages_sent": tot.sent, "messages_delivered": tot.delivered,
        "bytes_sent": tot.bytes_sent, "lost": dict(tot.lost),
        "found_known_by_vehicle": {str(k): len(v) for k, v in known.items()},
        "found_known_not_found": sorted({k for v in known.values() for k in v} - {
            d.target for d in found.detections}),
    }


def _maybe_replan(tr: _Track, t: float) -> None:
    if not tr.searcher.due(t):
        return
    state = VehicleState(id=tr.id, t_s=t, p_xy_m=tr.p, v_xy_mps=tr.v, a_xy_mps2=tr.a)
    plan = tr.searcher.replan(t, state)
    if plan.mode == "hold" and float(np.linalg.norm(tr.v)) < 1e-6:
        if tr.idle_since_s is None:
            tr.idle_since_s = t
    else:
        tr.idle_since_s = None


def _advance(tr: _Track, t: float) -> None:
    p, v, a = tr.searcher.setpoint(t)
    if tr.envelope is not None:
        p, v, a = _enveloped(tr, t, p, v, a)
    tr.path_m += float(np.hypot(*(p - tr.p)))
    tr.p, tr.v, tr.a = p, v, a
    tr.samples.append((t, float(p[0]), float(p[1])))


def _enveloped(tr: _Track, t: float, p, v, a):
    """The setpoint through the vehicle's envelope (the altitude is not modelled here)."""
    env = tr.envelope
    peers = [] if env.min_separation_m is None else predict(
        tr.searcher.heard_peers(), t, min_separation_m=env.min_separation_m,
        amax_mps2=env.separation_amax_mps2)
    checked = env.check(Setpoint.of([p[0], p[1], 0.0], [v[0], v[1], 0.0], [a[0], a[1], 0.0]),
                        now_s=t, own_m=np.array([tr.p[0], tr.p[1], 0.0]), own_v_mps=tr.v,
                        own_t_s=t - env.tick_s, peers=peers)
    if not checked.corrections:
        return p, v, a
    if {"separation", "nonfinite"} & set(checked.kinds):
        tr.searcher.replan_soon()
    out = checked.setpoint
    return out.p_m[:2].copy(), out.v_mps[:2].copy(), out.a_mps2[:2].copy()
