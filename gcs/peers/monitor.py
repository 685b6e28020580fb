"""``gcs monitor``: follow a running mission over Zenoh alone.

The monitor is a pure listener: one Zenoh session with subscribers on
``<prefix>/<mission>/vehicles/*/{state,found,coverage}`` and on the ``alive`` liveliness
tokens. It declares no token and publishes nothing, so the agents never count it as a
vehicle.

:class:`MonitorState` is fed decoded messages (and malformed payloads, and presence
changes) with the monitor's own clock time; it renders one plain status line. It does no
I/O, so it is unit tested without Zenoh. :class:`MonitorSession` is the Zenoh side; its
callbacks run on Zenoh's threads, so it guards the state with a lock.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import threading
from dataclasses import dataclass

import numpy as np

from gcs.clock import Clock
from gcs.peers.codec import Message, PayloadError, decode, sender, topic
from gcs.peers.crdt import Coverage, CoverageSummary
from gcs.peers.memory import TargetReport
from gcs.searcher import PeerState

TOPICS = ("state", "found", "coverage")


@dataclass(frozen=True, kw_only=True)
class MonitorConfig:
    mission: str
    key_prefix: str = "search"
    mode: str = "client"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: object = None  # Path | None, passed to the zenoh config

    @property
    def base_key(self) -> str:
        return f"{self.key_prefix}/{self.mission}/vehicles"


@dataclass(frozen=True, kw_only=True)
class VehicleView:
    id: int
    p_xy_m: tuple[float, float] | None
    last_state_s: float | None  # monitor-clock time of its last state
    present: bool


class MonitorState:
    """What has been heard of a mission: vehicles, found targets, coverage."""

    def __init__(self, *, base: np.ndarray | None = None, targets_total: int | None = None):
        self.coverage = Coverage(base) if base is not None else None
        self.targets_total = targets_total
        self._vehicles: dict[int, VehicleView] = {}
        self.found: dict[int, int] = {}  # target key -> first reporting vehicle
        self.received = 0
        self.malformed = 0
        self.spoofed = 0
        self.coverage_messages = 0
        self.last_error = ""

    # ----- feeding -----------------------------------------------------------------
    def _vehicle(self, vid: int) -> VehicleView:
        return self._vehicles.get(vid) or VehicleView(id=vid, p_xy_m=None, last_state_s=None,
                                                       present=False)

    def on_message(self, msg: Message, now_s: float, *, key_id: int | None = None,
                   key_topic: str | None = None) -> None:
        """A decoded message; ``key_id``/``key_topic`` from its key, checked if given."""
        self.received += 1
        src = sender(msg)
        if (key_id is not None and key_id != src) or (key_topic is not None
                                                       and key_topic != topic(msg)):
            self.spoofed += 1
            return
        v = self._vehicle(src)
        if isinstance(msg, PeerState):
            p = (float(msg.p_xy_m[0]), float(msg.p_xy_m[1]))
            self._vehicles[src] = VehicleView(id=src, p_xy_m=p, last_state_s=now_s,
                                              present=v.present)
        elif isinstance(msg, TargetReport):
            self.found.setdefault(msg.key, msg.vehicle)
            self._vehicles.setdefault(src, v)
        elif isinstance(msg, CoverageSummary):
            self.coverage_messages += 1
            for d in msg.found:
                self.found.setdefault(d.key, d.vehicle)
            if self.coverage is not None:
                self.coverage.merge(msg)
            self._vehicles.setdefault(src, v)

    def on_malformed(self, reason: str) -> None:
        self.malformed += 1
        self.last_error = reason[:200]

    def on_presence(self, vid: int, present: bool) -> None:
        v = self._vehicle(vid)
        self._vehicles[vid] = VehicleView(id=vid, p_xy_m=v.p_xy_m, last_state_s=v.last_state_s,
                                          present=present)

    # ----- reading -----------------------------------------------------------------
    def vehicles(self) -> list[VehicleView]:
        return [self._vehicles[k] for k in sorted(self._vehicles)]

    def covered_pct(self) -> float | None:
        """Prior belief mass cleared, in percent (None before any coverage message)."""
        if self.coverage is None or self.coverage_messages == 0:
            return None
        total = self.coverage.base_total
        return 100.0 * (1.0 - float(self.coverage.values.sum()) / total) if total > 0 else 0.0

    def line(self, now_s: float) -> str:
        """One plain status line."""
        parts = [f"t={now_s:.0f}s"]
        vs = self.vehicles()
        if not vs:
            parts.append("no vehicles heard")
        for v in vs:
            pos = "(?)" if v.p_xy_m is None else f"({v.p_xy_m[0]:.1f}, {v.p_xy_m[1]:.1f}) m"
            age = "never" if v.last_state_s is None else f"{max(0.0, now_s - v.last_state_s):.1f}s"
            parts.append(f"vehicle {v.id} {pos} age {age} "
                         f"{'present' if v.present else 'absent'}")
        total = "" if self.targets_total is None else f"/{self.targets_total}"
        keys = ",".join(str(k) for k in sorted(self.found))
        parts.append(f"found {len(self.found)}{total} [{keys}]")
        pct = self.covered_pct()
        if pct is not None:
            parts.append(f"coverage {pct:.1f}%")
        elif self.coverage_messages:
            parts.append(f"coverage msgs {self.coverage_messages}")
        parts.append(f"malformed {self.malformed}")
        return " | ".join(parts)

    def signature(self) -> tuple:
        """What changes the line apart from ages: printing on change uses it."""
        return (tuple((v.id, v.p_xy_m, v.present) for v in self.vehicles()),
                tuple(sorted(self.found)), self.coverage_messages, self.malformed)


def key_parts(key: str) -> tuple[int | None, str]:
    """(vehicle id, last segment) of ``.../vehicles/<id>/<topic>``."""
    parts = key.split("/")
    try:
        return int(parts[-2]), parts[-1]
    except (IndexError, ValueError):
        return None, parts[-1]


class MonitorSession:
    """The Zenoh side: subscribers only, feeding a :class:`MonitorState` under a lock."""

    def __init__(self, cfg: MonitorConfig, state: MonitorState, clock: Clock,
                 *, n_cells: int | None = None) -> None:
        self.cfg, self.state, self.clock, self.n_cells = cfg, state, clock, n_cells
        self.lock = threading.Lock()
        self._session = None
        self._entities: list = []

    def open(self) -> MonitorSession:
        from gcs.peers.zenoh_bus import ZenohBusConfig, open_session, zenoh_config

        c = self.cfg
        conf = zenoh_config(ZenohBusConfig(vehicle_id=-1, mission=c.mission,
                                           key_prefix=c.key_prefix, mode=c.mode,
                                           listen=c.listen, connect=c.connect,
                                           config_file=c.config_file))
        self._session = s = open_session(conf, mode=c.mode, listen=c.listen, connect=c.connect)
        try:
            for t in TOPICS:
                self._entities.append(s.declare_subscriber(f"{c.base_key}/*/{t}",
                                                           self._on_sample))
            self._entities.append(s.liveliness().declare_subscriber(
                f"{c.base_key}/*/alive", self._on_alive, history=True))
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        from gcs.peers.zenoh_bus import close_session

        session, self._session = self._session, None
        entities, self._entities = self._entities, []
        close_session(session, entities)

    def feed(self, key: str, data: bytes) -> None:
        """One sample's key and payload (also the unit-test entry point)."""
        key_id, key_topic = key_parts(key)
        try:
            msg = decode(data, n_cells=self.n_cells)
        except PayloadError as e:
            with self.lock:
                self.state.on_malformed(e.reason)
            return
        with self.lock:
            self.state.on_message(msg, self.clock.now(), key_id=key_id, key_topic=key_topic)

    def _on_sample(self, sample) -> None:
        try:
            self.feed(str(sample.key_expr), sample.payload.to_bytes())
        except Exception as e:  # noqa: BLE001 - a callback must never raise into Zenoh
            with self.lock:
                self.state.on_malformed(f"{type(e).__name__}: {e}")

    def _on_alive(self, sample) -> None:
        import zenoh

        vid, _ = key_parts(str(sample.key_expr))
        if vid is None:
            return
        with self.lock:
            self.state.on_presence(vid, sample.kind == zenoh.SampleKind.PUT)

    def line(self) -> tuple[str, tuple]:
        with self.lock:
            return self.state.line(self.clock.now()), self.state.signature()


async def follow(session: MonitorSession, clock: Clock, *, duration_s: float | None,
                 period_s: float = 1.0, out=print) -> None:
    """Print a line every ``period_s`` (and as soon as something changes, checked ten
    times per period) until SIGINT/SIGTERM or ``duration_s``."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    installed = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            loop.add_signal_handler(sig, stop.set)
            installed.append(sig)
    try:
        t0 = clock.now()
        next_line, last_sig = t0, None
        while not stop.is_set():
            now = clock.now()
            if duration_s is not None and now - t0 >= duration_s:
                break
            text, sig = session.line()
            if now >= next_line or sig != last_sig:
                out(text)
                last_sig, next_line = sig, now + period_s
            await clock.sleep_until(now + period_s / 10)
        out(session.line()[0])
    finally:
        for sig in installed:
            loop.remove_signal_handler(sig)
