"""Running vehicles: the physics loop on the injected clock, and the UDP links.

``run`` is the whole simulator as one coroutine; :class:`SimThread` runs it on a
background thread (for tests and for embedding in other programs).
Physics advances in fixed ``dt_s`` steps of simulated time on absolute deadlines
(``next_t += dt``); if the host falls behind, up to ``MAX_CATCH_UP`` steps run back to
back and any further lag is skipped (and counted in ``overruns``).
"""

from __future__ import annotations

import asyncio
import logging
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from vehicle_sim.camera_link import CameraComponent
from vehicle_sim.clock import Clock, unix_time_s
from vehicle_sim.endpoint import VehicleEndpoint
from vehicle_sim.routing import router_for
from vehicle_sim.scene import SceneTruth
from vehicle_sim.signing import LinkSigning, SigningKey, TimestampStore
from vehicle_sim.transport import ConnSpec, UdpLink
from vehicle_sim.vehicle import SimVehicle, VehicleConfig

log = logging.getLogger("vehicle_sim")
MAX_CATCH_UP = 25


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    vehicles: list[VehicleConfig]
    #: one connection per vehicle, or one shared by all
    conns: list[ConnSpec]
    scene: SceneTruth | None = None
    dt_s: float = 0.02
    #: MAVLink signing: the key and its timestamps (None: signing off)
    signing: tuple[SigningKey, TimestampStore] | None = None
    #: fault injection: (start, duration) in simulated seconds when the link is dead
    link_outages: tuple[tuple[float, float], ...] = ()
    #: companion links (``--companion``): one per vehicle, one shared, or none; each
    #: vehicle's channel 1 (ArduPilot SERIAL1 / MAV2_*, PX4 an onboard-mode instance)
    companions: list[ConnSpec] = field(default_factory=list)
    #: where a key put on an ArduPilot-profile vehicle by SETUP_SIGNING is kept
    #: (``sysid-N.key`` and its timestamps; None: a fresh temporary directory)
    signing_store: Path | None = None


@dataclass
class Running:
    """What a running simulation exposes: its vehicles, endpoints and links."""

    vehicles: list[SimVehicle] = field(default_factory=list)
    endpoints: list[VehicleEndpoint] = field(default_factory=list)
    links: list[UdpLink] = field(default_factory=list)
    #: the companion links (``SimConfig.companions``) and their endpoints
    companion_links: list[UdpLink] = field(default_factory=list)
    companion_endpoints: list[VehicleEndpoint] = field(default_factory=list)
    cameras: list[CameraComponent] = field(default_factory=list)
    routers: list = field(default_factory=list)
    overruns: int = 0
    t_s: float = 0.0


async def run(cfg: SimConfig, clock: Clock, stop: asyncio.Event,
              on_ready: Callable[[Running], None] | None = None) -> Running:
    state = Running()
    shared = len(cfg.conns) == 1 and len(cfg.vehicles) > 1
    shared_companion = len(cfg.companions) == 1 and len(cfg.vehicles) > 1
    try:
        link_id = 0
        for spec in cfg.conns:
            link_id += 1
            signing = None if cfg.signing is None else LinkSigning(*cfg.signing, link_id=link_id)
            state.links.append(await UdpLink(spec, clock.now, signing=signing,
                                             outages=cfg.link_outages).open())
        for spec in cfg.companions:
            link_id += 1
            signing = None if cfg.signing is None else LinkSigning(*cfg.signing, link_id=link_id)
            state.companion_links.append(await UdpLink(spec, clock.now, signing=signing).open())
        for k, vc in enumerate(cfg.vehicles):
            link = state.links[0 if shared else k]
            v = SimVehicle(vc, cfg.scene)
            camera = None
            if v.camera is not None:
                camera = CameraComponent(v, link.send)
                state.cameras.append(camera)
            ep = VehicleEndpoint(v, link.send, link_stats=link.stats, index=0,
                                 mavlink_mode=vc.mavlink_mode, camera=camera)
            link.endpoints[v.sysid] = ep
            state.vehicles.append(v)
            state.endpoints.append(ep)
            channels = {link: ep}
            if state.companion_links:
                clink = state.companion_links[0 if shared_companion else k]
                # PX4 SITL's companion links run in onboard mode (px4-rc.mavlink "-m onboard")
                cep = VehicleEndpoint(v, clink.send, link_stats=clink.stats, index=1,
                                      mavlink_mode="onboard", camera=camera)
                clink.endpoints[v.sysid] = cep
                state.companion_endpoints.append(cep)
                channels[clink] = cep
                if camera is not None:
                    camera.add_link(clink.send)
            for each_ep in channels.values():
                each_ep.on_setup_signing = _provisioner(cfg, v.sysid, list(channels))
            router = router_for(v.autopilot.name, v.sysid, channels)
            state.routers.append(router)
            for each in channels:
                each.routers.append(router)
        if on_ready is not None:
            on_ready(state)
        await _loop(cfg, clock, stop, state)
    finally:
        for link in state.links + state.companion_links:
            link.close()
    return state


def _provisioner(cfg: SimConfig, sysid: int, links: list[UdpLink]):
    """SETUP_SIGNING on the ArduPilot profile (GCS_Signing.cpp
    GCS_MAVLINK::handle_setup_signing): the key and its initial timestamp go to every
    link of the vehicle at once (an all-zero key with timestamp 0 turns signing off),
    kept in ``cfg.signing_store``. A link shared with other vehicles is signed for all."""

    def take(secret: bytes, initial_timestamp: int) -> None:
        if not any(secret) and initial_timestamp == 0:
            for link in links:
                link.signing = None
            log.info("sysid %d: signing turned off by SETUP_SIGNING", sysid)
            return
        where = cfg.signing_store or Path(tempfile.mkdtemp(prefix="vehicle-sim-signing-"))
        where.mkdir(parents=True, exist_ok=True)
        path = where / f"sysid-{sysid}.key"
        path.write_text(secret.hex() + "\n")
        key = SigningKey(secret)
        stamps = TimestampStore.beside(path, unix_now=unix_time_s)
        stamps.observe(initial_timestamp)
        for k, link in enumerate(links):
            link.signing = LinkSigning(key, stamps, link_id=k + 1)
        log.info("sysid %d: signing key %s set by SETUP_SIGNING", sysid, key.key_id)

    return take


async def _loop(cfg: SimConfig, clock: Clock, stop: asyncio.Event, state: Running) -> None:
    dt = cfg.dt_s
    t_phys = clock.now()
    while not stop.is_set():
        await clock.sleep_until(t_phys + dt)
        now = clock.now()
        steps = 0
        while t_phys + dt <= now + 1e-9 and steps < MAX_CATCH_UP:
            t_phys += dt
            steps += 1
            for v in state.vehicles:
                v.step(t_phys, dt)
        if t_phys + dt <= now:
            state.overruns += 1
            t_phys = now
        state.t_s = t_phys
        for ep in state.endpoints + state.companion_endpoints:
            ep.tick(t_phys)
        for cam in state.cameras:
            cam.tick(t_phys)


class SimThread:
    """Run a simulation on its own thread and event loop; ``stop()`` ends it cleanly."""

    def __init__(self, cfg: SimConfig, clock: Clock, *, ready_timeout_s: float = 10.0) -> None:
        self.cfg = cfg
        self.clock = clock
        self._ready = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self.running: Running | None = None
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, name="vehicle-sim", daemon=True)
        self._thread.start()
        if not self._ready.wait(ready_timeout_s):
            raise TimeoutError("vehicle_sim did not start")
        if self.error is not None:
            raise self.error

    def _main(self) -> None:
        async def main() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop = asyncio.Event()

            def ready(r: Running) -> None:
                self.running = r
                self._ready.set()

            await run(self.cfg, self.clock, self._stop, ready)

        try:
            asyncio.run(main())
        except BaseException as e:  # reported to the starting thread
            self.error = e
            self._ready.set()

    def ports(self) -> list[int]:
        assert self.running is not None
        return [link.bound[1] for link in self.running.links]

    def companion_ports(self) -> list[int]:
        assert self.running is not None
        return [link.bound[1] for link in self.running.companion_links]

    def stop(self, timeout_s: float = 5.0) -> None:
        if self._loop is not None and self._stop is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout_s)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()
