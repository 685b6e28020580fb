"""Peer buses: how agents hear each other. In memory here; the Zenoh bus is a later issue.

A bus has two methods: ``publish(msg)`` and ``drain(vehicle_id)`` (the messages from
the others since the last drain). Messages are :class:`gcs.searcher.PeerState` and
:class:`TargetReport`.
"""

from gcs.peers.memory import MemoryPeerBus, PeerBus, TargetReport

__all__ = ["MemoryPeerBus", "PeerBus", "TargetReport"]
