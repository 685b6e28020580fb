"""The mission runner: one agent per vehicle, supervised, with vehicle-sim processes
under ``--sim``, live progress, and the report.

With ``--sim`` every vehicle gets a ``vehicle-sim`` process (its profile from the
vehicle's ``autopilot``; ``mavsdk`` vehicles simulate PX4). A vehicle without a
``connection`` gets its own socket on a free loopback port, bound before its simulator
starts, so no port can be taken in between. The mission's search starts for all
vehicles at once, when every vehicle is holding at the search altitude (or failed):
that instant is t = 0 of the mission time, as in ``gcs simulate``.

Plans are made in planner worker processes (:mod:`gcs.planning`), so the setpoint
streams and the MAVLink I/O on this process's event loop never wait for a planner.

SIGINT/SIGTERM set the abort flag: every airborne vehicle returns home and lands; a
second signal stops waiting. The simulators are stopped in every case.

A vehicle with a signing key (its own or the mission's) gets a connection that signs
and checks every frame (:mod:`gcs.link.signing`), one link id per connection, and one
timestamp state per key file; under ``--sim`` its simulator gets the same key file.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import os
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs.agent import Agent, AgentConfig
from gcs.clock import (
    Clock,
    ScaledClock,
    WallClock,
    clock_origin_unix_s,
    perf_timer,
    unix_time_s,
)
from gcs.geo import GeoOrigin
from gcs.journal import JOURNAL_NAME, JournalWriter
from gcs.link.adapters import make_adapter
from gcs.link.connection import MavConnection
from gcs.link.detections import Detection
from gcs.link.signing import (
    LinkSigner,
    SigningKey,
    SigningKeyError,
    TimestampStore,
    load_key,
)
from gcs.link.timecheck import ClockRatio
from gcs.link.tlog import TlogWriter
from gcs.link.transport import parse_udp
from gcs.link.vehicle import VehicleLink
from gcs.mission import Mission, MissionFileError, Scene, save_scene
from gcs.mission.flight import vehicle_key_file
from gcs.mission.network import NetworkSpec
from gcs.peers.crdt import CoverageSync
from gcs.peers.live import peer_buses
from gcs.planner.base import PlannerContext
from gcs.planner.registry import make_planner
from gcs.planning import PlannerPool, default_workers
from gcs.recorder import JournalRecorder, start_record
from gcs.resume import ResumePlan, restore_agent, stop_pids
from gcs.safety import live_envelope, prior_inside
from gcs.searcher import Searcher

READY_TIMEOUT_S = 120.0
SIM_STOP_TIMEOUT_S = 5.0


@dataclass
class RunResult:
    mission: Mission
    scene: Scene
    agents: list[Agent]
    links: dict[int, VehicleLink]
    connections: dict[str, MavConnection]
    out_dir: Path
    aborted: bool = False
    sim_logs: dict[int, Path] = field(default_factory=dict)
    sim_exit_codes: dict[int, int | None] = field(default_factory=dict)
    wall_s: float = 0.0
    speedup: float = 1.0
    #: tlog time stamp (Unix seconds on the mission clock) of the search start, t = 0
    search_start_tlog_s: float | None = None
    #: left behind when the run ended (a leak check): asyncio tasks other than the
    #: runner's own, and threads other than the main one
    tasks_left: int = 0
    threads_left: int = 0
    #: clock times at which the mission was resumed from its journal (gcs.resume)
    resumed_clock_s: list[float] = field(default_factory=list)
    search_start_clock_s: float | None = None
    #: each vehicle's clock against the mission clock (gcs.link.timecheck)
    vehicle_clocks: dict[int, ClockRatio] = field(default_factory=dict)
    #: PIDs of the planner worker processes (gcs.planning; empty: planning on threads)
    planner_pids: list[int] = field(default_factory=list)


def target_key_for(scene: Scene):
    """Which target a detection is: the nearest of the scene's known targets within 1.5
    cells (a simulated mission knows them), else its cell (a negative key). A detection
    can therefore never add a target the scene does not have."""
    grid, truth = scene.grid, np.asarray(scene.targets_xy_m)

    def key(det: Detection, xyz: tuple[float, float, float]) -> int:
        x, y = xyz[0], xyz[1]
        if len(truth):
            d = np.hypot(truth[:, 0] - x, truth[:, 1] - y)
            k = int(np.argmin(d))
            if d[k] <= grid.cell_m * 1.5:
                return k
        i, j = grid.cell_of(x, y)
        return -(1 + i * grid.cols + j)

    return key


def ground_connections(mission: Mission) -> dict[int, str]:
    """Each vehicle's ground-side connection string (free loopback port if unset)."""
    return {v.id: v.connection or "udpin:127.0.0.1:0" for v in mission.vehicles}


def bound_connection(text: str, conn: MavConnection) -> str:
    """``text`` with a port 0 replaced by the port the socket actually bound (journaled:
    a resumed ground service binds the same one, where the simulators keep sending)."""
    spec = parse_udp(text)
    if spec is None or spec.mode != "udpin" or spec.port != 0:
        return text
    return f"udpin:{spec.host}:{conn.transport.bound[1]}"


def sim_connect_string(ground: str, bound_port: int) -> str:
    """The vehicle-sim --connect that talks to a ground-side connection."""
    spec = parse_udp(ground)
    if spec is None:
        raise ValueError(f"--sim needs UDP connections, got {ground!r}")
    if spec.mode == "udpin":
        host = "127.0.0.1" if spec.host in ("0.0.0.0", "") else spec.host
        return f"udpout:{host}:{bound_port}"
    return f"udpin:{spec.host}:{spec.port}"


def make_searcher(mission: Mission, scene: Scene, vehicle_id: int,
                  fleet_mission: Mission | None = None) -> Searcher:
    """The vehicle's Searcher; the planner knows the whole fleet of ``fleet_mission``
    (default ``mission``): ids and start points, which rank the endgame's work bands."""
    settings = mission.search
    everyone = (fleet_mission or mission).vehicles
    prior = prior_inside(scene.prior, scene.grid, mission.safety)
    fleet = tuple(sorted(v.id for v in everyone))
    starts = {v.id: np.asarray(v.start_xy_m, dtype=np.float64) for v in everyone}
    ctx = PlannerContext(grid=scene.grid, settings=settings, vehicle_id=vehicle_id, prior=prior,
                         fleet=fleet, starts_xy_m=starts)
    # a live peer that goes silent (its vehicle-sim died, its link dropped, its agent
    # failed) leaves the partition after peer_timeout_s, so the others absorb its region
    net = mission.network or NetworkSpec()
    return Searcher(vehicle_id=vehicle_id, grid=scene.grid, prior=prior,
                    planner=make_planner(settings.planner, ctx),
                    sensor_side_m=settings.sensor_side_m, replan_period_s=settings.step_s,
                    detection_probability=settings.detection_probability, timer=perf_timer,
                    peer_timeout_s=net.peer_timeout_s, extrapolate_max_s=net.extrapolate_max_s)


def spawn_sim(mission: Mission, v, connect: str, scene_path: Path, speedup: float,
              log_path: Path) -> subprocess.Popen:
    profile = "px4" if v.autopilot == "mavsdk" else v.autopilot
    lat, lon, alt = mission.origin
    cmd = [sys.executable, "-m", "vehicle_sim", "--sysid", str(v.id), "--connect", connect,
           "--profile", profile, "--scene", str(scene_path), "--home", f"{lat},{lon},{alt}",
           "--speedup", repr(float(speedup)), "--start",
           f"{v.start_xy_m[0]!r},{v.start_xy_m[1]!r}",
           "--fov", repr(mission.run.sim_fov_deg(mission.search.sensor_side_m))]
    for start, duration in v.sim_link_outages:
        cmd += ["--link-outage", f"{start!r}:{duration!r}"]
    for name, value in v.sim_params.items():
        cmd += ["--param", f"{name}={value!r}"]
    if any(v.sim_origin_offset_m):
        cmd += ["--origin-offset", ",".join(repr(x) for x in v.sim_origin_offset_m)]
    if v.sim_photo_interval_s is not None:
        cmd += ["--photo-interval", repr(v.sim_photo_interval_s)]
    key_file = vehicle_key_file(mission.run, v)
    if key_file is not None and mission.run.provision_signing:
        # the simulator starts without a key and keeps the one SETUP_SIGNING gives it
        cmd += ["--signing-store", str(log_path.parent / f"vehicle-sim{v.id}-signing")]
    elif key_file is not None:  # the path only: the key never appears on a command line
        cmd += ["--signing-key-file", str(key_file.resolve())]
    log = open(log_path, "w")  # noqa: SIM115 - the child owns it; closed by the OS
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            env=dict(os.environ), start_new_session=True)


def stop_sims(procs: dict[int, subprocess.Popen], timeout_s: float = SIM_STOP_TIMEOUT_S) -> None:
    for p in procs.values():
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGTERM)
    for p in procs.values():
        try:
            p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


class MissionRunner:
    def __init__(self, mission: Mission, scene: Scene, *, out_dir: Path, sim: bool,
                 speedup: float = 1.0, clock: Clock | None = None, progress=None,
                 gcs_sysid: int = 255, fleet_mission: Mission | None = None,
                 resume: ResumePlan | None = None, relaunch: bool = False) -> None:
        self.mission, self.scene, self.out_dir = mission, scene, out_dir
        #: the whole mission when this runner flies only some of its vehicles (gcs agent)
        self.fleet_mission = fleet_mission
        self.sim, self.speedup = sim, speedup
        #: a mission taken over from its journal (gcs run --resume): its clock continues
        self.resume = resume
        #: the operator asked (gcs run --resume --relaunch) that vehicles found landed
        #: take off again, whatever the mission's run.relaunch_after_failsafe says
        self.relaunch = relaunch
        origin = resume.origin_unix_s if resume is not None else None
        self.clock = clock or (ScaledClock(speedup, origin) if speedup != 1
                               else WallClock(origin))
        self.progress = progress
        self.gcs_sysid = gcs_sysid
        self.abort = asyncio.Event()
        self.start = asyncio.Event()
        self.procs: dict[int, subprocess.Popen] = {}
        self._signals = 0
        #: one timestamp state per key file, shared by the connections using it
        self._stamps: dict[Path, TimestampStore] = {}

    def _on_signal(self) -> None:
        self._signals += 1
        self.abort.set()
        if self._signals > 1:
            for task in self._tasks:
                task.cancel()

    async def run(self) -> RunResult:
        m = self.mission
        self.out_dir.mkdir(parents=True, exist_ok=True)
        wall0 = perf_timer()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, self._on_signal)
        self._tasks: list[asyncio.Task] = []
        result = RunResult(mission=m, scene=self.scene, agents=[], links={}, connections={},
                           out_dir=self.out_dir, speedup=self.speedup)
        self.recorder = self._journal()
        workers = m.run.planner_workers
        if workers is None:
            workers = default_workers(len(m.vehicles))
        self.pool = PlannerPool(workers) if workers > 0 else None
        if self.pool is None:
            # planner threads must not hold the event loop (and so the setpoint streams)
            # for the default 5 ms at a time: at speedup 20 that is 0.1 s of mission time
            sys.setswitchinterval(0.001)
        try:
            with peer_buses(m, self.clock, n_cells=self.scene.prior.size) as self._buses:
                await self._open(result)
                await self._fly(result)
            self.recorder.end(aborted=self.abort.is_set())
        finally:
            if self.pool is not None:
                result.planner_pids = self.pool.pids
                self.pool.close()
            stop_sims(self.procs)
            if self.resume is not None and self.sim:  # not our children: by PID
                stop_pids(self.resume.sim_pids)
            self.recorder.close()
            result.sim_exit_codes = {k: p.returncode for k, p in self.procs.items()}
            for link in result.links.values():
                link.close()
                if link.tlog is not None:
                    link.tlog.close()
            for conn in result.connections.values():
                conn.close()
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError):
                    loop.remove_signal_handler(sig)
        result.aborted = self.abort.is_set()
        result.wall_s = perf_timer() - wall0
        result.tasks_left = len([t for t in asyncio.all_tasks() if not t.done()]) - 1
        result.threads_left = threading.active_count() - 1
        return result

    def _journal(self) -> JournalRecorder:
        """The journal (gcs.journal): a new one, or a resumed one cut after its last good
        record (a torn tail, already reported, is dropped before anything is appended)."""
        path = self.out_dir / JOURNAL_NAME
        if self.resume is None:
            path.unlink(missing_ok=True)
            writer = JournalWriter(path)
        else:
            writer = JournalWriter(path, truncate_to=self.resume.read.good_bytes)
        return JournalRecorder(writer, self.clock,
                               snapshot_period_s=self.mission.run.snapshot_period_s)

    async def _open(self, result: RunResult) -> None:
        m, scene = self.mission, self.scene
        scene_path = self.out_dir / "scene.npz"
        resume = self.resume
        if self.sim and resume is None:
            save_scene(scene, scene_path)
        grounds = ground_connections(m) if resume is None else resume.connections
        epoch = clock_origin_unix_s(self.clock, self.speedup)
        self._epoch = epoch
        geo = GeoOrigin(lat_deg=m.origin[0], lon_deg=m.origin[1], alt_m=m.origin[2])
        key = target_key_for(scene)
        n_targets = len(scene.targets_xy_m) or None
        alt = m.run.search_alt_m
        fleet_ids = sorted(v.id for v in (self.fleet_mission or m).vehicles)
        for v in m.vehicles:
            text = grounds[v.id]
            shared = v.connection is not None and text in result.connections
            conn = result.connections[text] if shared else await MavConnection(
                text, signer=self._signer(v, len(result.connections) + 1),
                clock=self.clock).open()
            result.connections[text if v.connection else f"{text}#{v.id}"] = conn
            tlog = TlogWriter(self.out_dir / f"vehicle{v.id}.tlog", now=self.clock.now,
                              epoch_s=epoch, append=resume is not None)
            link = VehicleLink(conn=conn, sysid=v.id, clock=self.clock, gcs_sysid=self.gcs_sysid,
                               tlog=tlog)
            result.links[v.id] = link
            if self.sim and resume is None:
                port = conn.transport.bound[1] if hasattr(conn.transport, "bound") else 0
                log_path = self.out_dir / f"vehicle-sim{v.id}.log"
                result.sim_logs[v.id] = log_path
                self.procs[v.id] = spawn_sim(m, v, sim_connect_string(text, port), scene_path,
                                             self.speedup, log_path)
            cfg = AgentConfig(vehicle_id=v.id, search_alt_m=alt, time_budget_s=m.time_budget_s,
                              n_targets=n_targets, setpoint_hz=m.run.setpoint_hz,
                              belief_epsilon=m.run.belief_epsilon, end_action=m.run.end_action,
                              peers_elsewhere=self._peers_elsewhere(),
                              relaunch=m.run.relaunch_after_failsafe or self.relaunch,
                              same_object_m=1.5 * scene.grid.cell_m,
                              stale_plan_m=m.search.vmax_mps * m.search.step_s,
                              rtl_alt_m=m.run.rtl_alt_for(fleet_ids.index(v.id)))
            adapter = make_adapter(v.autopilot, link, min_battery=m.run.min_battery,
                                   ready_timeout_s=m.run.preflight_timeout_s,
                                   arm_timeout_s=m.run.arm_timeout_s)
            searcher = make_searcher(m, scene, v.id, self.fleet_mission)
            coverage = None if m.network is None else CoverageSync(
                vehicle_id=v.id, base=searcher.belief.values,
                coverage_period_s=m.network.coverage_period_s,
                snapshot_period_s=m.network.snapshot_period_s)
            envelope = live_envelope(m.safety, scene.grid, m.search, v.id,
                                     1.0 / m.run.setpoint_hz)
            result.agents.append(Agent(config=cfg, searcher=searcher, adapter=adapter, geo=geo,
                                       bus=self._buses[v.id], clock=self.clock,
                                       target_key=key, coverage=coverage, envelope=envelope))
            if self.pool is not None:
                result.agents[-1].planning = self.pool.planning_for(v.id)
            if m.run.provision_signing:
                key_file_key = self._key(v)
                if key_file_key is not None:
                    result.agents[-1].provision = (*key_file_key, len(result.connections))
            if resume is not None:
                restore_agent(result.agents[-1], link, resume)
            self.recorder.watch(result.agents[-1], link)
        self._journal_opened(result, grounds)

    def _journal_opened(self, result: RunResult, grounds: dict[int, str]) -> None:
        """``start`` (the mission, clock, bound ports, PIDs), or ``resume`` and a snapshot
        of what was restored (every vehicle's belief equal to the journal's last)."""
        rec, resume = self.recorder, self.resume
        if resume is None:
            links = result.links
            bound = {vid: bound_connection(text, links[vid].conn) for vid, text in grounds.items()}
            fleet = [v.id for v in (self.fleet_mission or self.mission).vehicles]
            rec.append(start_record(
                mission=self.mission, out_dir=self.out_dir, origin_unix_s=self._epoch,
                speedup=self.speedup, sim=self.sim, connections=bound,
                sim_pids={vid: p.pid for vid, p in self.procs.items()}, fleet_ids=fleet),
                sync=True)
            return
        result.resumed_clock_s = [*resume.resumes_clock_s, self.clock.now()]
        rec.append({"kind": "resume", "connections": {str(k): v for k, v in grounds.items()},
                    "t0_clock_s": resume.t0_clock_s}, sync=True)
        rec.snapshot("resume")

    def _signer(self, v, link_id: int) -> LinkSigner | None:
        """The signer of a vehicle's connection (None without a key, or while the key is
        still to be provisioned: the agent then switches it on, gcs.link.provision)."""
        found = self._key(v)
        if found is None or self.mission.run.provision_signing:
            return None
        key, stamps = found
        return LinkSigner(key, stamps, link_id=min(link_id, 255))

    def _key(self, v) -> tuple[SigningKey, TimestampStore] | None:
        """The vehicle's signing key and its timestamp state (None without a key); key or
        timestamp trouble is a one-line mission error naming the field, never the key."""
        key_file = vehicle_key_file(self.mission.run, v)
        if key_file is None:
            return None
        fleet = (self.fleet_mission or self.mission).vehicles
        k = next(k for k, w in enumerate(fleet) if w.id == v.id)
        field = (f"vehicles[{k}].signing_key_file" if v.signing_key_file is not None
                 else "run.signing_key_file")
        try:
            key = load_key(key_file)
            where = key_file.resolve()
            if where not in self._stamps:
                self._stamps[where] = TimestampStore.beside(key_file, unix_now=unix_time_s)
        except SigningKeyError as e:
            raise MissionFileError(self.mission.path, field, str(e)) from None
        return key, self._stamps[where]

    def _peers_elsewhere(self) -> bool:
        """Whether some of the fleet is flown by other processes (``gcs agent``)."""
        mine = {v.id for v in self.mission.vehicles}
        return any(v.id not in mine for v in (self.fleet_mission or self.mission).vehicles)

    async def _fly(self, result: RunResult) -> None:
        agents = result.agents
        # what is built by now (modules, the scene, links, agents) stays out of every later
        # garbage collection: a full collection then walks only what the flight allocates,
        # a pause of milliseconds, not of the tens of ms that stall the setpoint streams
        gc.freeze()
        self._tasks = [asyncio.ensure_future(a.run(self.start, self.abort)) for a in agents]
        watch = asyncio.ensure_future(self._watch(result))
        journal = asyncio.ensure_future(self.recorder.loop())
        try:
            ready = asyncio.gather(*(a.ready.wait() for a in agents))
            with contextlib.suppress(TimeoutError):
                from gcs.clock import with_deadline

                await with_deadline(self.clock, ready, self.clock.now() + READY_TIMEOUT_S)
            if self.pool is not None:
                await self.pool.started()
            t0 = self.clock.now()
            if self.resume is not None and self.resume.t0_clock_s is not None:
                t0 = self.resume.t0_clock_s  # the search goes on: mission time continues
                self.recorder.t0_clock_s = t0
            else:
                self.recorder.search(t0)
            result.search_start_tlog_s = self._epoch + t0
            result.search_start_clock_s = t0
            for a in agents:
                a.start_time(t0)
            gc.freeze()  # and what preflight and takeoff built
            self.start.set()
            await asyncio.gather(*self._tasks, return_exceptions=True)
        finally:
            watch.cancel()
            journal.cancel()
            for task in self._tasks:
                task.cancel()
            if self.progress is not None:
                self.progress.close()

    async def _watch(self, result: RunResult) -> None:
        """Progress every 0.5 s of mission time; a simulator that died is reported, and
        so is a vehicle whose clock does not run at the mission clock's pace."""
        next_t = self.clock.now()
        while True:
            for vid, p in self.procs.items():
                if p.poll() is not None and result.sim_exit_codes.get(vid) is None:
                    result.sim_exit_codes[vid] = p.returncode
            for vid, link in result.links.items():
                boot = link.state.boot_s
                if boot is not None:
                    check = result.vehicle_clocks.setdefault(vid, ClockRatio())
                    warning = check.update(self.clock.now(), boot)
                    if warning is not None:
                        print(f"gcs: warning: vehicle {vid}: {warning} (now {self.speedup:g})",
                              file=sys.stderr, flush=True)
            if self.progress is not None:
                self.progress.update(self, result)
            next_t += 0.5
            await self.clock.sleep_until(next_t)
