"""Fixtures for vehicle_sim tests: a simulator on a background thread, and its clients."""

from __future__ import annotations

import pytest
from vsim_helpers import READY, Client

from vehicle_sim.clock import ScaledClock
from vehicle_sim.runner import SimConfig, SimThread
from vehicle_sim.transport import ConnSpec
from vehicle_sim.vehicle import VehicleConfig


@pytest.fixture
def start_sim():
    """start_sim(profile=..., speedup=..., count=..., shared=..., scene=..., ready=...,
    **VehicleConfig). ``ready`` (default True) sets the estimator delays to 0 under the
    test's own ``params`` (a test of the boot sequence passes ready=False)."""
    sims: list[SimThread] = []
    clients: list[Client] = []

    def start(*, profile: str = "px4", speedup: float = 10.0, count: int = 1,
              shared: bool = False, scene=None, clock=None, starts=None, ready: bool = True,
              **vkw):
        if ready:
            vkw["params"] = {**READY, **vkw.get("params", {})}
        vehicles = [VehicleConfig(sysid=1 + k, profile=profile,
                                  start_xy_m=(starts[k] if starts else (2.0 * k, 0.0)), **vkw)
                    for k in range(count)]
        spec = ConnSpec(mode="udpin", host="127.0.0.1", port=0)
        conns = [spec] if shared else [spec] * count
        sim = SimThread(SimConfig(vehicles=vehicles, conns=conns, scene=scene),
                        clock or ScaledClock(speedup))
        sims.append(sim)
        return sim

    def client(port: int, **kw) -> Client:
        c = Client(port, **kw)
        clients.append(c)
        return c

    start.client = client
    yield start
    for c in clients:
        c.close()
    for s in sims:
        s.stop()
