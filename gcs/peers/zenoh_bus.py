"""The peer bus on eclipse-zenoh, with the link emulator at its receiving edge.

Keys (``P`` = ``<key_prefix>/<mission>``; payloads in gcs.peers.codec, version 1):

- ``P/vehicles/<id>/state``: position, velocity, time, seq and goal, every tick;
- ``P/vehicles/<id>/found`` and ``P/vehicles/<id>/coverage``: detections, and coverage
  deltas/snapshots (the CRDT of gcs.peers.crdt);
- ``P/vehicles/<id>/alive``: a liveliness token for presence. When it goes (the session
  closed, or its transport lease ran out after a crash) the vehicle is reported by
  :meth:`ZenohPeerBus.vanished`, and the agent drops it from the partition.

Samples wait in Zenoh's own ring buffers (one per topic, ``RING_CAPACITY`` samples; the
oldest go first when a consumer falls that far behind, and the CRDT's snapshots repair a
lost coverage delta). No Python runs on Zenoh's threads for them: :meth:`pump`, called by
:meth:`drain` on the consumer's thread, takes them out. Each is decoded (malformed:
dropped and counted in ``stats``), checked against the id in its key, then handed to the
seeded emulator for the link ``sender -> this vehicle``: it is dropped, or held until its
emulated arrival time on the injected clock. :meth:`drain` returns what has arrived. The
data itself always travels through the real Zenoh sessions. A session's own samples are
not delivered to it (``allowed_origin`` REMOTE).

Sessions must be closed (:meth:`close`, or use the bus as a context manager): an open
session with callback subscribers keeps the interpreter from exiting.
"""

from __future__ import annotations

import contextlib
import json
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zenoh

from gcs.clock import Clock
from gcs.peers.codec import Message, PayloadError, decode, encode, sender, topic
from gcs.peers.linkmodel import DelayLine, LinkEmulator, NetworkModel
from gcs.peers.memory import PeerBusError
from gcs.searcher import PeerState

TOPICS = ("state", "found", "coverage")
#: samples Zenoh holds per topic for :meth:`ZenohPeerBus.pump`
RING_CAPACITY = 4096


@dataclass(frozen=True, kw_only=True)
class ZenohBusConfig:
    vehicle_id: int
    mission: str
    key_prefix: str = "search"
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    #: a zenoh JSON5 file (TLS, user/password...); the fields above are applied on top
    config_file: Path | None = None
    #: the emulated links; None: ideal (what Zenoh delivers is delivered)
    network: NetworkModel | None = None
    #: grid size, to refuse coverage cells outside it
    n_cells: int | None = None

    @property
    def base_key(self) -> str:
        return f"{self.key_prefix}/{self.mission}/vehicles"


@dataclass
class BusStats:
    received: int = 0
    malformed: int = 0
    spoofed: int = 0
    emulated_lost: int = 0
    published: int = 0
    #: payload bytes put and taken (own samples excluded), for traffic per vehicle
    published_bytes: int = 0
    received_bytes: int = 0
    last_error: str = ""


def zenoh_config(cfg: ZenohBusConfig) -> zenoh.Config:
    """The session's config: the file (if any), then mode and endpoints; multicast scouting
    is off unless the file turns it on (endpoints are explicit).

    Zenoh's shared-memory transport is always off, whatever the file says: peers talk
    over the network, never through shared memory, the same on one machine as on many.
    Zenoh (1.x) turns it on by default and then puts every message over 3 kB (coverage
    summaries) in a 16 MB pool per process, which every other process on the machine
    maps: 8 agents on one machine each showed 9 such pools, 144 MB of their 297 MB
    peak RSS (benchmarks/results/scale.md)."""
    conf = zenoh.Config.from_file(str(cfg.config_file)) if cfg.config_file else zenoh.Config()
    conf.insert_json5("transport/shared_memory/enabled", "false")
    conf.insert_json5("mode", json.dumps(cfg.mode))
    if cfg.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(cfg.listen)))
    if cfg.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(cfg.connect)))
    if cfg.config_file is None:
        conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def open_session(conf: zenoh.Config, *, mode: str, listen, connect) -> zenoh.Session:
    """``zenoh.open`` with its failure (no router at the endpoints, credentials or
    certificates refused, a listen port taken) as one :class:`PeerBusError` line."""
    try:
        return zenoh.open(conf)
    except zenoh.ZError as e:
        why = str(e).splitlines()[0].split("  at /")[0].split(" at /")[0].strip()
        raise PeerBusError(
            f"zenoh: cannot open a {mode} session (listen {list(listen)}, connect "
            f"{list(connect)}): {why}; check [zenoh] endpoints, that the router is up, and "
            "the credentials or certificates in zenoh.config_file") from None


def open_hub(mission: str, spec, local: str) -> zenoh.Session:
    """The mission's router session: listening on ``spec.listen`` (the mission's
    endpoints) and on ``local`` (a loopback endpoint for this process's own agents),
    joined to the routers in ``spec.connect``, configured by ``spec.config_file``."""
    cfg = ZenohBusConfig(vehicle_id=0, mission=mission, key_prefix=spec.key_prefix,
                         mode="router", listen=(*spec.listen, local), connect=spec.connect,
                         config_file=spec.config_file)
    return open_session(zenoh_config(cfg), mode="router", listen=spec.listen,
                        connect=spec.connect)


def close_session(session: zenoh.Session | None, entities) -> None:
    """Undeclare ``entities`` (subscribers, tokens, publishers; last declared first) and
    close ``session``. An open session with callback subscribers hangs interpreter exit,
    so every owner of a session ends it through here."""
    if session is None:
        return
    for e in reversed(list(entities)):
        with contextlib.suppress(zenoh.ZError):
            e.undeclare()
    session.close()


class ZenohPeerBus:
    """``publish(msg)`` / ``drain(vehicle_id)`` over Zenoh, plus presence."""

    def __init__(self, cfg: ZenohBusConfig, clock: Clock) -> None:
        self.cfg = cfg
        self.clock = clock
        self.stats = BusStats()
        self._lock = threading.Lock()
        self._inbox: DelayLine[Message] = DelayLine()
        self._emulator = LinkEmulator(cfg.network) if cfg.network is not None else None
        self._positions: dict[int, np.ndarray] = {}
        self._present: set[int] = set()
        self._vanished: list[int] = []
        self._session: zenoh.Session | None = None
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._entities: list = []
        self._subscribers: list[zenoh.Subscriber] = []

    # ----- life cycle ------------------------------------------------------------
    def open(self) -> ZenohPeerBus:
        cfg = self.cfg
        s = open_session(zenoh_config(cfg), mode=cfg.mode, listen=cfg.listen,
                         connect=cfg.connect)
        self._session = s
        try:
            base, me = cfg.base_key, cfg.vehicle_id
            self._publishers = {t: s.declare_publisher(f"{base}/{me}/{t}") for t in TOPICS}
            self._subscribers = [
                s.declare_subscriber(f"{base}/*/{t}", zenoh.handlers.RingChannel(RING_CAPACITY),
                                     allowed_origin=zenoh.Locality.REMOTE)
                for t in TOPICS]
            self._entities.extend(self._subscribers)
            live = s.liveliness()
            self._entities.append(live.declare_subscriber(f"{base}/*/alive", self._on_alive,
                                                          history=True))
            self._entities.append(live.declare_token(f"{base}/{me}/alive"))
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Take in what Zenoh still holds (so ``stats`` count every sample that arrived,
        also after the consumer stopped draining), then undeclare everything and close the
        session (idempotent)."""
        if self._session is not None:
            with contextlib.suppress(zenoh.ZError):
                self.pump()
        session, self._session = self._session, None
        entities = [*self._publishers.values(), *self._entities]
        self._entities, self._publishers, self._subscribers = [], {}, []
        close_session(session, entities)

    def __enter__(self) -> ZenohPeerBus:
        return self.open() if self._session is None else self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----- the bus ---------------------------------------------------------------
    def publish(self, msg: Message) -> None:
        if self._session is None:
            raise RuntimeError("publish() on a closed ZenohPeerBus")
        if isinstance(msg, PeerState):
            with self._lock:
                self._positions[msg.id] = np.asarray(msg.p_xy_m, dtype=np.float64)
        data = encode(msg)
        self._publishers[topic(msg)].put(data)
        self.stats.published += 1
        self.stats.published_bytes += len(data)

    def pump(self) -> int:
        """Take every sample Zenoh holds into the emulator; returns how many there were."""
        n = 0
        for sub in self._subscribers:
            while (sample := sub.try_recv()) is not None:
                self._on_sample(sample)
                n += 1
        return n

    def drain(self, vehicle_id: int | None = None) -> list[Message]:
        """The messages from the others that have arrived by now (emulated arrival time)."""
        self.pump()
        with self._lock:
            return self._inbox.pop_due(self.clock.now())

    def present(self) -> set[int]:
        """The peers whose liveliness token is alive."""
        with self._lock:
            return set(self._present)

    def vanished(self) -> list[int]:
        """Peers whose liveliness token went away since the last call."""
        with self._lock:
            out, self._vanished = self._vanished, []
        return out

    # ----- samples (pump) and liveliness (a callback on Zenoh's threads) --------------
    def _key_id(self, key: str) -> int | None:
        parts = key.split("/")
        try:
            return int(parts[-2])
        except (IndexError, ValueError):
            return None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            self._take(str(sample.key_expr), sample.payload.to_bytes())
        except Exception as e:  # noqa: BLE001 - a malformed sample is counted, never raised
            with self._lock:
                self.stats.malformed += 1
                self.stats.last_error = f"{type(e).__name__}: {e}"[:200]

    def _take(self, key: str, data: bytes) -> None:
        key_id = self._key_id(key)
        if key_id == self.cfg.vehicle_id:
            return
        with self._lock:
            self.stats.received_bytes += len(data)
        try:
            msg = decode(data, n_cells=self.cfg.n_cells)
        except PayloadError as e:
            with self._lock:
                self.stats.malformed += 1
                self.stats.last_error = e.reason
            return
        src = sender(msg)
        with self._lock:
            self.stats.received += 1
            if src != key_id or topic(msg) != key.rsplit("/", 1)[-1]:
                self.stats.spoofed += 1
                return
            now = self.clock.now()
            arrival = now
            if self._emulator is not None:
                arrival = self._emulator.transmit(src=src, dst=self.cfg.vehicle_id, t_s=now,
                                                  size_bytes=len(data),
                                                  distance_m=self._distance(msg))
            if arrival is None:
                self.stats.emulated_lost += 1
                return
            if isinstance(msg, PeerState):
                self._positions[src] = msg.p_xy_m
            self._inbox.push(arrival, msg)

    def _distance(self, msg: Message) -> float | None:
        a = self._positions.get(self.cfg.vehicle_id)
        b = msg.p_xy_m if isinstance(msg, PeerState) else self._positions.get(sender(msg))
        if a is None or b is None:
            return None
        return float(np.hypot(*(a - b)))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        vid = self._key_id(str(sample.key_expr))
        if vid is None or vid == self.cfg.vehicle_id:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._present.add(vid)
            elif vid in self._present:
                self._present.discard(vid)
                self._vanished.append(vid)

