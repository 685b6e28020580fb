"""The peer buses of a live mission (``gcs run``), chosen by ``[network] bus``.

``memory`` (the default): one in-process bus for every agent. ``zenoh``: one Zenoh
session per agent, so agents in one process still talk only through Zenoh. With the
mission's ``[zenoh]`` endpoints (say ``mode = "client"`` and ``connect`` to routers)
every session uses them; without, each agent listens on a free loopback TCP port and
connects to the agents before it (a full mesh on 127.0.0.1, scouting off).
"""

from __future__ import annotations

import contextlib
import socket
from collections.abc import Iterator

from gcs.clock import Clock
from gcs.peers.memory import MemoryPeerBus, PeerBus


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def peer_buses(mission, clock: Clock, *,
               n_cells: int | None = None) -> Iterator[dict[int, PeerBus]]:
    """{vehicle id: its bus} for the mission's vehicles; Zenoh sessions are closed on exit.
    ``n_cells`` (the scene's) makes Zenoh buses refuse coverage cells off the grid."""
    ids = [v.id for v in mission.vehicles]
    net = mission.network
    if net is None or net.bus == "memory":
        shared = MemoryPeerBus(ids)
        yield {vid: shared for vid in ids}
        return
    from gcs.peers.zenoh_bus import ZenohBusConfig, ZenohPeerBus

    z = mission.zenoh
    explicit = bool(z.listen or z.connect or z.config_file)
    ports = {} if explicit else {vid: _free_tcp_port() for vid in ids}
    buses: dict[int, PeerBus] = {}
    try:
        for k, vid in enumerate(ids):
            if explicit:
                listen, connect = z.listen, z.connect
            else:
                listen = (f"tcp/127.0.0.1:{ports[vid]}",)
                connect = tuple(f"tcp/127.0.0.1:{ports[o]}" for o in ids[:k])
            cfg = ZenohBusConfig(vehicle_id=vid, mission=mission.name, key_prefix=z.key_prefix,
                                 mode=z.mode if explicit else "peer", listen=listen,
                                 connect=connect, config_file=z.config_file,
                                 network=net.model, n_cells=n_cells)
            buses[vid] = ZenohPeerBus(cfg, clock).open()
        yield buses
    finally:
        for bus in buses.values():
            bus.close()
