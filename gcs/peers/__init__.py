"""Peer buses: how agents hear each other: in memory (one process) or on Zenoh.

A bus has two methods: ``publish(msg)`` and ``drain(vehicle_id)`` (the messages from
the others since the last drain). Messages are :class:`gcs.searcher.PeerState` and
:class:`TargetReport`.
"""

from gcs.peers.memory import MemoryPeerBus, PeerBus, PeerBusError, TargetReport

__all__ = ["MemoryPeerBus", "PeerBus", "PeerBusError", "TargetReport"]
