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
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from vehicle_sim.camera_link import CameraComponent
from vehicle_sim.clock import Clock
from vehicle_sim.endpoint import VehicleEndpoint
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


@dataclass
class Running:
    """What a running simulation exposes: its vehicles, endpoints and links."""

    vehicles: list[SimVehicle] = field(default_factory=list)
    endpoints: list[VehicleEndpoint] = field(default_factory=list)
    links: list[UdpLink] = field(default_factory=list)
    cameras: list[CameraComponent] = field(default_factory=list)
    overruns: int = 0
    t_s: float = 0.0


async def run(cfg: SimConfig, clock: Clock, stop: asyncio.Event,
              on_ready: Callable[[Running], None] | None = None) -> Running:
    state = Running()
    shared = len(cfg.conns) == 1 and len(cfg.vehicles) > 1
    try:
        for k, spec in enumerate(cfg.conns):
            signing = None if cfg.signing is None else LinkSigning(*cfg.signing, link_id=k + 1)
            state.links.append(await UdpLink(spec, clock.now, signing=signing,
                                             outages=cfg.link_outages).open())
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
        if on_ready is not None:
            on_ready(state)
        await _loop(cfg, clock, stop, state)
    finally:
        for link in state.links:
            link.close()
    return state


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
        for ep in state.endpoints:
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

    def stop(self, timeout_s: float = 5.0) -> None:
        if self._loop is not None and self._stop is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout_s)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()
