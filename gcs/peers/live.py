"""The peer buses of a live mission (``gcs run``, ``gcs agent``), chosen by ``[network] bus``.

``zenoh`` (the default): one Zenoh session per agent, so agents in one process still
talk only through Zenoh.

- With ``[zenoh] listen``: those endpoints are the mission's, one per process however
  many agents it hosts. A router session here listens on them (and joins the routers in
  ``[zenoh] connect``); every agent is a client of it over a private loopback port.
  ``gcs monitor --connect ENDPOINT`` then follows the mission, no router to run first.
- With only ``connect`` (or a ``config_file``): every agent's session uses them, in
  ``[zenoh] mode`` (say clients of routers elsewhere).
- Without ``[zenoh]``: each agent listens on a free loopback TCP port and connects to
  the agents before it (a full mesh on 127.0.0.1, scouting off).

``memory``: one in-process bus for every agent (asked for explicitly; ``gcs simulate``
has its own).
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
    if net is not None and net.bus == "memory":
        shared = MemoryPeerBus(ids)
        yield {vid: shared for vid in ids}
        return
    from gcs.peers.zenoh_bus import ZenohBusConfig, ZenohPeerBus, open_hub

    z = mission.zenoh
    model = net.model if net is not None else None
    hub = None
    buses: dict[int, PeerBus] = {}
    try:
        if z.listen:
            local = f"tcp/127.0.0.1:{_free_tcp_port()}"
            hub = open_hub(mission.name, z, local)
            plan = {vid: ("client", (), (local,)) for vid in ids}
        elif z.connect or z.config_file:
            plan = {vid: (z.mode, (), z.connect) for vid in ids}
        else:
            ports = {vid: _free_tcp_port() for vid in ids}
            plan = {vid: ("peer", (f"tcp/127.0.0.1:{ports[vid]}",),
                          tuple(f"tcp/127.0.0.1:{ports[o]}" for o in ids[:k]))
                    for k, vid in enumerate(ids)}
        for vid in ids:
            mode, listen, connect = plan[vid]
            cfg = ZenohBusConfig(vehicle_id=vid, mission=mission.name, key_prefix=z.key_prefix,
                                 mode=mode, listen=listen, connect=connect,
                                 config_file=None if z.listen else z.config_file,
                                 network=model, n_cells=n_cells)
            buses[vid] = ZenohPeerBus(cfg, clock).open()
        yield buses
    finally:
        for bus in buses.values():
            bus.close()
        if hub is not None:
            hub.close()
