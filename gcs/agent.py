"""One vehicle's agent: the Searcher driven by the vehicle's real telemetry over MAVLink.

Flow: preflight (the autopilot's heartbeat, its streams requested, a valid position,
home, battery), then the adapter's mode/arm/takeoff to the search altitude (metres above
the home set at arming), then position hold under the setpoint stream (PX4: OFFBOARD
after > 1 s of stream), then the search, then RTL or land, and landed and disarmed.

The search loop runs at ``setpoint_hz`` on absolute deadlines. Each tick, as in
``gcs.sim``: peer messages are heard, the vehicle looks at its actual (reported)
position, camera detections are recorded once each, a plan is made when due, and the
trajectory's position, velocity and acceleration are sent as
SET_POSITION_TARGET_LOCAL_NED; then the vehicle's state is published to its peers.
Every setpoint the agent streams (the hold before the search and the search's own)
passes the safety envelope (gcs.safety) on its way out: ``_send`` is the one place that
calls the adapter's ``send_setpoint``. Take-off, return and landing are autopilot
commands, flown by the autopilot's own controller and limits.
The search ends when every target is found (where the mission knows how many), the
belief left is below ``belief_epsilon``, the vehicle has had nothing to search for
``idle_end_s``, the time budget is spent, or the operator aborts.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from gcs.clock import Clock, next_deadline
from gcs.deadlines import StreamStats
from gcs.geo import GeoOrigin, LocalFrame, enu_to_ned
from gcs.link.adapters.base import AdapterError, Autopilot
from gcs.link.codec import M
from gcs.link.commands import CommandRejected
from gcs.link.detections import Detection
from gcs.link.provision import provision_signing
from gcs.link.signing import SigningKey, TimestampStore
from gcs.peers.crdt import CoverageSummary, CoverageSync
from gcs.peers.memory import PeerBus, TargetReport
from gcs.planner.base import Plan, VehicleState
from gcs.planning import RemotePlanning, ThreadPlanning
from gcs.safety import Checked, CorrectionLog, SafetyEnvelope, Setpoint, predict
from gcs.searcher import PeerState, Searcher
from gcs.track import Track

log = logging.getLogger("gcs.agent")
TargetKey = Callable[[Detection, tuple[float, float, float]], int]


@dataclass(frozen=True, kw_only=True)
class AgentConfig:
    vehicle_id: int
    search_alt_m: float
    time_budget_s: float
    n_targets: int | None = None
    setpoint_hz: float = 15.0
    belief_epsilon: float = 1e-4
    idle_end_s: float = 5.0
    end_action: str = "rtl"
    takeoff_timeout_s: float = 60.0
    land_timeout_s: float = 600.0
    link_lost_s: float = 5.0
    #: peers run in other processes, each with its own mission clock (``gcs agent``):
    #: their time stamps are moved onto this agent's clock (see ``Agent._on_my_clock``)
    peers_elsewhere: bool = False
    #: after the link is lost mid-search, wait this long (mission s) for it to come back
    link_regain_s: float = 60.0
    #: a vehicle found landed and disarmed after a link outage (its failsafe landed it)
    #: or when a mission is resumed takes off again only if this is set
    relaunch: bool = False
    #: the return altitude set on the autopilot before takeoff (None: the autopilot's own)
    rtl_alt_m: float | None = None
    #: detections not matched to a known target that lie this close (m) to an earlier
    #: one are the same object (a detector re-reports what it tracks)
    same_object_m: float = 1.5
    #: a plan whose setpoint on arrival lies farther than this (m) from the vehicle was
    #: made from a state too old to fly (gcs run: one step at top speed)
    stale_plan_m: float = 5.0

    def __post_init__(self) -> None:
        if not self.setpoint_hz >= 10.0:
            raise ValueError(f"setpoint_hz must be at least 10, got {self.setpoint_hz}")


#: a peer message stamped further ahead of this agent's clock than this is dropped
MAX_AHEAD_S = 30.0
#: a peer's stamp that would move this agent's estimate of the peer's clock offset
#: down (ahead) by more than this at once (s) is dropped and counted, unless
#: OFFSET_CONFIRM messages in a row agree on the new offset (a clock that really
#: jumped); stamps that agree again clear the count
MAX_OFFSET_STEP_S = 5.0
OFFSET_CONFIRM = 3


class VehicleLost(ConnectionError):
    """The vehicle's heartbeat stopped: the link (or the vehicle) is gone."""


@dataclass(frozen=True, kw_only=True)
class OwnDetection:
    key: int
    t_s: float
    path_length_m: float
    x_m: float
    y_m: float
    lat_deg: float
    lon_deg: float
    #: the MAVLink component that reported it (the detector)
    component: int


@dataclass
class AgentRecord:
    """What the agent did, filled in as it flies (read by progress and the report)."""

    vehicle_id: int
    autopilot: str
    phase: str = "connecting"
    error: str | None = None
    end_reason: str | None = None
    #: (t_s, x_m, y_m) on every telemetry update (gcs.track: 24 bytes a sample)
    samples: Track = field(default_factory=Track)
    detections: list[OwnDetection] = field(default_factory=list)
    team_found: set[int] = field(default_factory=set)
    #: targets peers found, heard over the bus: key -> (t_s, vehicle) of the first report
    peer_found: dict[int, tuple[float, int]] = field(default_factory=dict)
    duplicates_dropped: int = 0
    idle_since_s: float | None = None
    path_m: float = 0.0
    plan_modes: dict[str, int] = field(default_factory=dict)
    #: (lat_deg, lon_deg, alt_amsl_m) every fifth sample
    wgs84_path: Track = field(default_factory=Track)
    #: setpoints the safety envelope corrected or refused, per kind (gcs.safety.KINDS)
    safety: dict[str, int] = field(default_factory=dict)
    #: peers' coverage summaries merged into the belief (gcs.peers.crdt)
    coverage_merged: int = 0
    #: the vehicle's heartbeat stopped mid-flight and did not come back in time
    lost: bool = False
    #: peer messages stamped more than MAX_AHEAD_S ahead of this agent's clock, or (peers
    #: in other processes) far ahead of the peer's clock offset, dropped
    peer_stamps_refused: int = 0
    #: link outages survived: lost_t_s, back_t_s (mission time), mode_back (the mode
    #: the vehicle's failsafe had put it in)
    link_outages: list[dict] = field(default_factory=list)
    #: plans dropped because they started too far from where the vehicle had got to
    stale_plans: int = 0
    #: mission time from asking for each plan to flying it (gcs.planning)
    plan_latency_s: list[float] = field(default_factory=list)


class Agent:
    def __init__(self, *, config: AgentConfig, searcher: Searcher, adapter: Autopilot,
                 geo: GeoOrigin, bus: PeerBus, clock: Clock, target_key: TargetKey,
                 envelope: SafetyEnvelope, coverage: CoverageSync | None = None) -> None:
        self.cfg = config
        self.searcher = searcher
        self.ap = adapter
        self.geo = geo
        self.bus = bus
        self.clock = clock
        self.target_key = target_key
        self.record = AgentRecord(vehicle_id=config.vehicle_id, autopilot=adapter.name)
        self.frame: LocalFrame | None = None
        self.ready = asyncio.Event()
        self._t0: float | None = None
        self._hold: Setpoint | None = None
        self._streaming = False
        self._seq = 0
        self._last_local_t: float | None = None
        self._held: list = []
        self._peer_offset: dict[int, float] = {}
        self._offset_outliers: dict[int, list[float]] = {}  # ages off the offset, in a row
        self._plan_task: asyncio.Future | None = None
        self._plan_asked_s = 0.0
        #: where the plans are made (gcs.planning): a pool worker, or a thread here
        self.planning: ThreadPlanning | RemotePlanning = ThreadPlanning()
        #: every interval between two setpoints sent (mission time; gcs.deadlines)
        self.stream_stats = StreamStats(1.0 / config.setpoint_hz)
        #: scene x, y of every object the team found, by key (own and heard)
        self.found_xy: dict[int, tuple[float, float]] = {}
        self._deferred_looks: list[np.ndarray] = []
        self._out_of_control_t: float | None = None
        self.envelope = envelope
        self.record.safety = envelope.counts  # the envelope counts, the report reads
        self._safety_log = CorrectionLog(log, f"vehicle {config.vehicle_id}")
        #: the coverage/detection CRDT shared with the peers (missions with [network])
        self.coverage = coverage
        #: a resumed mission (gcs.resume): re-enter the flight where the vehicle is
        self.resuming = False
        #: the vehicle took off in this mission (a takeoff after a landing is a relaunch)
        self.has_flown = False
        #: (key, timestamps, link id) to put on the vehicle with SETUP_SIGNING before
        #: preflight (run.provision_signing; gcs.link.provision), or None
        self.provision: tuple[SigningKey, TimestampStore, int] | None = None
        #: called with (agent, detection, detector report) for every new detection
        self.on_detection: Callable[[Agent, OwnDetection, Detection], None] | None = None

    # ----- the whole flight --------------------------------------------------------
    async def run(self, start: asyncio.Event, abort: asyncio.Event) -> AgentRecord:
        """Fly the mission; errors end up in ``record.error``, never raised."""
        rec = self.record
        hb = asyncio.ensure_future(self.ap.link.heartbeat_loop())
        stream = None
        try:
            await self.ap.start()
            if self.provision is not None:
                rec.phase = "signing"
                key, stamps, link_id = self.provision
                await provision_signing(self.ap.link, key, stamps, timeout_s=self.ap.timeout_s,
                                        link_id=min(link_id, 255))
            rec.phase = "preflight"
            if self.resuming:
                stream = await self._reenter()
            else:
                s = await self.ap.preflight()
                self.frame = self._frame(s)
                if self.cfg.rtl_alt_m is not None:
                    await self.ap.set_return_altitude(self.cfg.rtl_alt_m)
                rec.phase = "takeoff"
                self.has_flown = True
                await self.ap.takeoff(self.cfg.search_alt_m)
                self.frame = self._frame(self.ap.state)  # home is set again at arming
                self._hold_here()
                stream = asyncio.ensure_future(self._stream())
                await self.ap.start_offboard()
            rec.phase = "ready"
            self.ready.set()
            await _first(start.wait(), abort.wait())
            if not abort.is_set():
                rec.phase = "search"
                await self._search_through_outages(abort)
        except asyncio.CancelledError:
            rec.error = rec.error or "cancelled"
            raise
        except StayedHome as e:  # resumed, found landed with too little battery
            rec.end_reason = str(e)
            log.warning("vehicle %d: %s", self.cfg.vehicle_id, e)
        except Exception as e:  # noqa: BLE001 - reported, and the others fly on
            if isinstance(e, CommandRejected | AdapterError):  # a STATUSTEXT follows the ACK
                before = self.ap.state.last_text
                with contextlib.suppress(Exception):
                    await self.ap.link.wait_for("status text", lambda s: s.last_text != before,
                                                1.0)
            rec.lost = isinstance(e, VehicleLost)
            rec.error = f"{rec.phase}: {e}" + _text_hint(self.ap.state.last_text)
            log.warning("vehicle %d: %s", self.cfg.vehicle_id, rec.error)
        finally:
            self.ready.set()
            try:
                await self._come_home(stream)
            finally:
                hb.cancel()
                with contextlib.suppress(Exception):
                    await self.ap.close()
        return rec

    async def _search_through_outages(self, abort: asyncio.Event) -> None:
        """Search; when the link drops (the vehicle takes its failsafe: PX4 holds once
        setpoints stop, ArduPilot per its GCS failsafe), wait up to ``link_regain_s``
        for it. Back in time: with enough battery take the vehicle back where it is and
        search on; with too little, send it home. Not back: the vehicle is lost."""
        rec = self.record
        while True:
            try:
                await self._search(abort)
                return
            except VehicleLost:
                self.stream_stats.pause(self.clock.now())
                t_lost = self.clock.now() - (self._t0 or 0.0)
                rec.phase = "link lost"
                log.warning("vehicle %d: link lost at t = %.1f s; waiting %g s for it",
                            self.cfg.vehicle_id, t_lost, self.cfg.link_regain_s)
                if not await self._link_back(abort):
                    raise
            t_back = self.clock.now() - (self._t0 or 0.0)
            s = self.ap.state
            rec.link_outages.append({"lost_t_s": t_lost, "back_t_s": t_back,
                                     "mode_back": self.ap.mode_name(s)})
            log.warning("vehicle %d: link back at t = %.1f s (%s, battery %s)",
                        self.cfg.vehicle_id, t_back, self.ap.mode_name(s),
                        "?" if s.battery_fraction is None else f"{s.battery_fraction:.0%}")
            if s.battery_fraction is not None and s.battery_fraction < self.ap.min_battery:
                rec.end_reason = (f"link back after an outage with battery "
                                  f"{s.battery_fraction:.0%}, below the mission's minimum "
                                  f"{self.ap.min_battery:.0%}: sent home")
                return  # _come_home returns it (or leaves it landed)
            await self._reenter()  # hold setpoints here, then control again
            self.searcher.plan = None  # replan from where the failsafe left it
            rec.phase = "search"

    async def _link_back(self, abort: asyncio.Event) -> bool:
        """Whether fresh heartbeats arrive within ``link_regain_s`` (False on abort)."""
        link = self.ap.link
        last = link.state.heartbeat_t_s
        regained = asyncio.ensure_future(link.wait_for(
            "heartbeat after the outage", lambda s: s.heartbeat_t_s != last,
            self.cfg.link_regain_s))
        await _first(regained, abort.wait())
        return regained.done() and not regained.cancelled() and regained.exception() is None

    async def _reenter(self) -> asyncio.Task:
        """Take the vehicle back where it is (a resumed ground service, or the link back
        after an outage). Airborne (ArduPilot holds its last position target; PX4 flies
        the RTL its offboard-loss failsafe chose): hold setpoints here, at the search
        altitude, then take control again. Landed and disarmed: a vehicle that has flown
        in this mission (a failsafe landed it, or RTL completed) stays landed
        (:class:`StayedHome`) unless ``relaunch`` is set; one that never took off (the
        ground died in preflight) takes off as it would have. Neither takes off with a
        battery below the mission's minimum. Returns the hold stream."""
        link, cfg, wait_s = self.ap.link, self.cfg, self.ap.timeout_s
        await self.ap.connect()  # the streams again: the vehicle may have rebooted
        await link.wait_for("valid position", lambda s: s.position_valid, wait_s)
        await self.ap.wait_home(wait_s)
        s = await link.wait_for("battery and landed state",
                                lambda s: s.sys_status_t_s is not None
                                and s.landed_state != M.MAV_LANDED_STATE_UNDEFINED, wait_s)
        self.frame = self._frame(s)
        if s.on_ground:
            if s.armed:
                s = await self.ap.wait_landed_disarmed(cfg.land_timeout_s)
            if self.has_flown and not cfg.relaunch:
                raise StayedHome("found landed and disarmed; it stays landed: a relaunch "
                                 "needs run.relaunch_after_failsafe = true in the mission "
                                 "(or gcs run --resume DIR --relaunch)")
            frac = s.battery_fraction
            if frac is not None and frac < self.ap.min_battery:
                raise StayedHome(f"stayed home: landed with battery {frac:.0%}, "
                                 f"below the mission's minimum {self.ap.min_battery:.0%}")
            if cfg.rtl_alt_m is not None:
                await self.ap.set_return_altitude(cfg.rtl_alt_m)
            self.record.phase = "takeoff"
            self.has_flown = True
            await self.ap.takeoff(cfg.search_alt_m)
            self.frame = self._frame(self.ap.state)
        self._hold_here()
        stream = asyncio.ensure_future(self._stream())
        await self.ap.resume_control()
        return stream

    async def _come_home(self, stream: asyncio.Task | None) -> None:
        rec = self.record
        self.stream_stats.pause(self.clock.now())  # the search's stream has ended
        s = self.ap.state
        if rec.lost:  # nothing to command over a dead link
            if stream is not None:
                stream.cancel()
            rec.phase = "lost"
            return
        if not s.armed and (s.on_ground or rec.phase in ("connecting", "preflight")):
            if stream is not None:
                stream.cancel()
            rec.phase = "failed" if rec.error else "done"
            return
        rec.phase = "returning"
        try:
            await self.ap.go_home(self.cfg.end_action)
            self._streaming = False
            if stream is not None:
                stream.cancel()
            rec.phase = "landing"
            await self.ap.wait_landed_disarmed(self.cfg.land_timeout_s)
            rec.phase = "failed" if rec.error else "done"
        except Exception as e:  # noqa: BLE001
            rec.error = (rec.error + "; " if rec.error else "") + f"return: {e}"
            rec.phase = "failed"
        finally:
            if stream is not None:
                stream.cancel()

    # ----- setpoints ---------------------------------------------------------------
    def _hold_here(self) -> None:
        own = self._own_m()
        self._hold = Setpoint.hold([own[0], own[1], self.cfg.search_alt_m])
        self._streaming = True

    async def _stream(self) -> None:
        """Hold setpoints until the search takes over the stream (same absolute rate)."""
        period = 1.0 / self.cfg.setpoint_hz
        next_t = self.clock.now()
        while self._streaming and self.record.phase != "search":
            self._send(self._hold)
            next_t = next_deadline(next_t, period, self.clock.now())
            await self.clock.sleep_until(next_t)

    def _frame(self, s) -> LocalFrame:
        """The vehicle's local frame in the scene, placed by its home (HOME_POSITION)."""
        return LocalFrame.from_home(self.geo, s.home_wgs84, s.home_local_m)

    def _own_m(self) -> np.ndarray | None:
        """Where the vehicle is: scene x, y and altitude above home (None: not known)."""
        pos = self.ap.state.pos_ned_m
        if pos is None:
            return None
        e, n, u = self.frame.ned_to_scene(*pos)
        return np.array([e, n, u - self.frame.home_u_m])

    def _send(self, sp: Setpoint, t: float | None = None) -> Checked:
        """The one way out for setpoints (scene frame): through the safety envelope, then
        converted to the vehicle's NED frame. ``t`` (mission time, during the search)
        brings in the peers heard, for the separation rule."""
        env = self.envelope
        peers = [] if t is None or env.min_separation_m is None else predict(
            self.searcher.heard_peers(), t, min_separation_m=env.min_separation_m,
            amax_mps2=env.separation_amax_mps2)
        own_v = None
        if self.ap.state.vel_ned_mps is not None:
            vn, ve, vd = self.ap.state.vel_ned_mps
            own_v = np.array([ve, vn, -vd])
        checked = env.check(sp, now_s=t, own_m=self._own_m(), own_v_mps=own_v, peers=peers)
        self._safety_log.note(self.clock.now(), checked.corrections)
        out = checked.setpoint
        if out is not None:
            f = self.frame
            p, v, a = out.p_m, out.v_mps, out.a_mps2
            self.ap.send_setpoint(f.scene_to_ned(float(p[0]), float(p[1]),
                                                 f.home_u_m + float(p[2])),
                                  enu_to_ned(*map(float, v)), enu_to_ned(*map(float, a)))
            self.stream_stats.sent(self.clock.now())
        return checked

    def start_time(self, t0: float) -> None:
        """The common mission start (clock time) chosen by the runner."""
        self._t0 = t0

    # ----- the search ----------------------------------------------------------------
    async def _search(self, abort: asyncio.Event) -> None:
        cfg, rec = self.cfg, self.record
        t0 = self._t0 if self._t0 is not None else self.clock.now()
        period = 1.0 / cfg.setpoint_hz
        next_t = self.clock.now()
        self._observe(max(0.0, self.clock.now() - t0))
        while True:
            t = self.clock.now() - t0
            reason = self._tick(t, abort)
            if reason is not None:
                rec.end_reason = reason
                return
            next_t = next_deadline(next_t, period, self.clock.now())
            await self.clock.sleep_until(next_t)

    def _tick(self, t: float, abort: asyncio.Event) -> str | None:
        cfg, sr = self.cfg, self.searcher
        self._collect_plan()
        replanning = self._plan_task is not None
        # a planner on a thread here reads this belief while it plans: peers and looks
        # wait for the plan; a pool worker plans from its own replica (gcs.planning)
        defer = replanning and self.planning.shares_belief
        if not defer:
            self._hear(t)
        self._observe(t, defer=defer)
        self._detections(t)
        reason = self._end_reason(t, abort)
        if reason is not None:
            return reason
        state = self._vehicle_state(t)
        if not replanning and sr.due(t):
            # the plan is made elsewhere (gcs.planning) so the setpoint stream never
            # waits for it; meanwhile the old trajectory is flown and looks are queued
            # (gcs.sim applies them in the same order: look, plan, fly)
            self._plan_task = asyncio.ensure_future(self.planning.plan(sr, t, state))
            self._plan_asked_s, self._plan_asked_t = self.clock.now(), t
        self._idle(t, state)
        if sr.plan is None:
            self._send(self._hold, t)
            return None
        p, v, a = sr.setpoint(t)
        checked = self._send(Setpoint.of([p[0], p[1], cfg.search_alt_m], [v[0], v[1], 0.0],
                                         [a[0], a[1], 0.0]), t)
        if {"separation", "nonfinite"} & set(checked.kinds):
            sr.replan_soon()  # off its trajectory: the next plan starts where it is
        self._seq += 1
        self.bus.publish(PeerState(id=cfg.vehicle_id, t_s=t, seq=self._seq, p_xy_m=state.p_xy_m,
                                   v_xy_mps=state.v_xy_mps, goal_xy_m=sr.plan.goal_xy_m))
        return None

    def _collect_plan(self) -> None:
        task = self._plan_task
        if task is None or not task.done():
            return
        self._plan_task = None
        plan, step_s = task.result()  # a planner error ends this vehicle's search (reported)
        self.record.plan_latency_s.append(self.clock.now() - self._plan_asked_s)
        plan, t_plan = self._flyable(plan)
        if plan is None:
            self.record.stale_plans += 1
            self.searcher.plan = None  # hold (self._hold), and plan again from here
        else:
            self.searcher.take_plan(t_plan, plan, step_s)
            modes = self.record.plan_modes
            modes[plan.mode] = modes.get(plan.mode, 0) + 1
        for p in self._deferred_looks:
            self.searcher.observe(p)
        self._deferred_looks.clear()

    def _flyable(self, plan: Plan) -> tuple[Plan | None, float]:
        """The plan to fly now and the time it counts as made, or None. A plan made from
        the state at ``t_ask`` is flown as made while its setpoint now lies within
        ``stale_plan_m`` of the vehicle. A plan that took longer is flown from its start,
        shifted to now, if the vehicle is still there (it held); otherwise it would be
        a jump, and the vehicle holds where it is instead."""
        own, t_ask = self._own_m(), self._plan_asked_t
        t = t_ask + (self.clock.now() - self._plan_asked_s)
        if own is None:
            return plan, t_ask
        traj, near = plan.trajectory, self.cfg.stale_plan_m
        if np.hypot(*(traj.sample(t)[0] - own[:2])) <= near:
            return plan, t_ask
        if np.hypot(*(traj.sample(t_ask)[0] - own[:2])) <= 0.5 * near:
            return replace(plan, trajectory=replace(traj, t0_s=traj.t0_s + t - t_ask)), t
        self._hold_here()
        return None, t

    def _end_reason(self, t: float, abort: asyncio.Event) -> str | None:
        cfg, rec, s = self.cfg, self.record, self.ap.state
        if abort.is_set():
            return "aborted by the operator"
        if cfg.n_targets and len(rec.team_found) >= cfg.n_targets:
            return "all targets found"
        if self.searcher.belief.remaining < cfg.belief_epsilon:
            return "belief left below epsilon"
        if t >= cfg.time_budget_s:
            return "time budget spent"
        if rec.idle_since_s is not None and t - rec.idle_since_s >= cfg.idle_end_s:
            return "nothing left to search"
        if s.heartbeat_t_s is not None and self.clock.now() - s.heartbeat_t_s > cfg.link_lost_s:
            raise VehicleLost(f"no heartbeat for {cfg.link_lost_s:g} s; the vehicle's own "
                              "failsafe has it (lost)")
        if self.ap.in_control(s):
            self._out_of_control_t = None
        elif self._out_of_control_t is None:
            self._out_of_control_t = self.clock.now()
        elif self.clock.now() - self._out_of_control_t > 1.0:
            raise RuntimeError(f"the vehicle left the search mode ({self.ap.mode_name(s)}, "
                               f"{'armed' if s.armed else 'disarmed'})")
        return None

    def _idle(self, t: float, state: VehicleState) -> None:
        plan = self.searcher.plan
        still = float(np.linalg.norm(state.v_xy_mps)) < 0.2
        if plan is not None and plan.mode == "hold" and still:
            if self.record.idle_since_s is None:
                self.record.idle_since_s = t
        else:
            self.record.idle_since_s = None

    def _position(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.ap.state
        e, n, _ = self.frame.ned_to_scene(*s.pos_ned_m)
        ve, vn = s.vel_ned_mps[1], s.vel_ned_mps[0]
        return np.array([e, n]), np.array([ve, vn])

    def _vehicle_state(self, t: float) -> VehicleState:
        p, v = self._position()
        a = np.zeros(2)
        if self.searcher.plan is not None:
            a = self.searcher.setpoint(t)[2]
        return VehicleState(id=self.cfg.vehicle_id, t_s=t, p_xy_m=p, v_xy_mps=v, a_xy_mps2=a)

    def _observe(self, t: float, defer: bool = False) -> None:
        s = self.ap.state
        if s.local_t_s == self._last_local_t:
            return
        self._last_local_t = s.local_t_s
        p, _ = self._position()
        if defer:
            self._deferred_looks.append(p)
        else:
            self.searcher.observe(p)
        rec = self.record
        if rec.samples:
            _, x0, y0 = rec.samples[-1]
            rec.path_m += float(np.hypot(p[0] - x0, p[1] - y0))
        rec.samples.append((t, float(p[0]), float(p[1])))
        if s.lat_deg is not None and len(rec.samples) % 5 == 1:
            rec.wgs84_path.append((s.lat_deg, s.lon_deg, s.alt_amsl_m))

    def _hear(self, t: float) -> None:
        """Peer messages stamped before this tick (as in gcs.sim, where what is published
        on one tick arrives on the next: the order agents tick in does not matter)."""
        rec = self.record
        for vid in self.bus.vanished():  # its liveliness ended: the partition absorbs it
            self.searcher.forget(vid)
        fresh = self.bus.drain(self.cfg.vehicle_id)
        if self.cfg.peers_elsewhere:
            moved = [self._on_my_clock(m, t) for m in fresh]
            fresh = [m for m in moved if m is not None]
            rec.peer_stamps_refused += len(moved) - len(fresh)
        msgs = self._held + fresh
        # stamped ahead of this clock (the next tick's, as in gcs.sim): held, but not
        # for ever: a stamp far in the future is a broken or hostile peer (counted)
        ahead = [m for m in msgs if m.t_s >= t - 1e-9]
        self._held = [m for m in ahead if m.t_s <= t + MAX_AHEAD_S]
        rec.peer_stamps_refused += len(ahead) - len(self._held)
        msgs = [m for m in msgs if m.t_s <= t + MAX_AHEAD_S]
        for msg in msgs:
            if msg.t_s >= t - 1e-9:
                continue
            if isinstance(msg, TargetReport):
                rec.team_found.add(msg.key)
                self.found_xy.setdefault(msg.key, (msg.x_m, msg.y_m))
                self._heard_found(msg.key, msg.t_s, msg.vehicle)
            elif isinstance(msg, PeerState):
                self.searcher.hear(msg)
            elif isinstance(msg, CoverageSummary) and self.coverage is not None:
                self.coverage.incoming(msg, self.searcher.belief)  # no planner reads it now
                rec.coverage_merged += 1
                rec.team_found.update(self.coverage.replica.found)
                for d in self.coverage.replica.found.values():
                    self._heard_found(d.key, d.t_s, d.vehicle)
        if self.coverage is not None:
            summary = self.coverage.outgoing(t, self.searcher.belief)
            if summary is not None:
                self.bus.publish(summary)

    def _on_my_clock(self, msg, t: float):
        """``msg`` with its time stamp on this agent's mission clock. An agent in another
        process started its search clock at another instant, so the raw stamp is off by
        that offset (seconds, as vehicles get ready one by one): a peer ahead would be
        held back, one behind would look stale and leave the partition. The offset is
        estimated per peer as the smallest age seen (offset plus the fastest delivery),
        the classic one-way estimate, so corrected ages stay >= 0 and delayed messages
        still look delayed.

        One stamp far off the rest must not set the offset for good: taken as the
        smallest age, a stamp from far in the future made every later message of the
        peer look ancient, and the peer left the partition. So an age more than
        MAX_OFFSET_STEP_S off the offset counts as an outlier: below it (stamped ahead),
        the message is dropped (None; counted by the caller); above it (late, or the
        offset was set by such a stamp), it is moved by the offset as it stands. Once
        OFFSET_CONFIRM outliers in a row agree within that step, the offset is taken
        from them (a clock that jumped, or a first stamp that was the broken one)."""
        vid = msg.vehicle if isinstance(msg, (TargetReport, CoverageSummary)) else msg.id
        age = t - msg.t_s
        off = self._peer_offset.get(vid)
        if off is None:
            off = self._peer_offset[vid] = age
        elif abs(age - off) <= MAX_OFFSET_STEP_S:
            self._offset_outliers.pop(vid, None)
            if age < off:
                off = self._peer_offset[vid] = age
        else:
            run = self._offset_outliers.setdefault(vid, [])
            if run and abs(age - run[-1]) > MAX_OFFSET_STEP_S:
                run.clear()
            run.append(age)
            if len(run) >= OFFSET_CONFIRM:
                off = self._peer_offset[vid] = min(run)
                self._offset_outliers.pop(vid, None)
            elif age < off:
                return None
        if isinstance(msg, CoverageSummary):
            found = tuple(replace(d, t_s=d.t_s + self._peer_offset.get(d.vehicle, off))
                          for d in msg.found)
            return replace(msg, t_s=msg.t_s + off, found=found)
        return replace(msg, t_s=msg.t_s + off)

    def _same_object(self, key: int, x: float, y: float) -> int:
        """An unmatched detection (a cell key, < 0) close to an object already found is
        that object; anything else keeps its key."""
        if key >= 0:
            return key
        r = self.cfg.same_object_m
        for k, (fx, fy) in self.found_xy.items():
            if k < 0 and abs(fx - x) <= r and abs(fy - y) <= r:
                return k
        return key

    def _heard_found(self, key: int, t_s: float, vehicle: int) -> None:
        if vehicle == self.cfg.vehicle_id:
            return
        seen = self.record.peer_found.get(key)
        if seen is None or (t_s, vehicle) < seen:
            self.record.peer_found[key] = (t_s, vehicle)

    def _detections(self, t: float) -> None:
        q = self.ap.link.detections
        rec = self.record
        while not q.empty():
            det = q.get_nowait()
            alt = det.alt_amsl_m if det.alt_amsl_m is not None else self.geo.alt_m
            x, y, z = self.frame.wgs84_to_scene(det.lat_deg, det.lon_deg, alt)
            key = self._same_object(self.target_key(det, (x, y, z)), x, y)
            if key in rec.team_found:
                rec.duplicates_dropped += 1
                continue
            rec.team_found.add(key)
            self.found_xy[key] = (x, y)
            if self.coverage is not None:
                self.coverage.record_found(key, t)
            rec.detections.append(OwnDetection(key=key, t_s=t, path_length_m=rec.path_m, x_m=x,
                                               y_m=y, lat_deg=det.lat_deg, lon_deg=det.lon_deg,
                                               component=det.component))
            if self.on_detection is not None:  # the journal: durable before it is told on
                self.on_detection(self, rec.detections[-1], det)
            self.bus.publish(TargetReport(vehicle=self.cfg.vehicle_id, key=key, t_s=t, x_m=x,
                                          y_m=y))


class StayedHome(Exception):
    """A resumed vehicle found landed that should not take off again; the text says why."""


async def _first(*aws) -> None:
    tasks = [asyncio.ensure_future(a) for a in aws]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()


def _text_hint(text: str) -> str:
    return f" (vehicle says: {text})" if text else ""
