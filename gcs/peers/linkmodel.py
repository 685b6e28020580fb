"""A seeded lossy-link emulator in simulated time.

It decides, for one message on one directed link ``src -> dst`` sent at ``t_s``, whether
the message arrives and when. It never moves data: the fast-time simulator's in-memory bus
and the Zenoh bus's receiving edge both ask it, then deliver (or not) themselves.

Per message, in this order (every message draws the same random numbers, so a link's
outcomes depend only on its own traffic):

1. **range**: if both ends' positions are known and farther apart than ``range_m``,
   the message is lost (``range``);
2. **burst loss** (Gilbert-Elliott): the link's two-state chain steps once, then the
   message is lost with the state's loss probability (``burst``);
3. **independent loss** with ``drop_probability`` (``drop``);
4. **bandwidth**: the link sends ``bandwidth_bps`` bytes per second, one message after
   the other; a message that would wait longer than ``queue_s`` behind earlier ones is
   tail-dropped (``queue``);
5. **latency + jitter**: it arrives ``latency_s + U(-jitter_s, +jitter_s)`` (never less
   than 0) after it has been sent. Independent jitter per message reorders messages.

Time is an argument everywhere; nothing here reads a clock.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")
LOSS_CAUSES = ("range", "burst", "drop", "queue")


@dataclass(frozen=True, kw_only=True)
class GilbertElliott:
    """Two-state burst loss: per message the chain moves good -> bad with
    ``p_good_to_bad`` and bad -> good with ``p_bad_to_good``; in each state a message
    is lost with ``loss_good`` / ``loss_bad``. Mean burst length: ``1 / p_bad_to_good``
    messages; long-run share of time in the bad state:
    ``p_good_to_bad / (p_good_to_bad + p_bad_to_good)``."""

    p_good_to_bad: float
    p_bad_to_good: float
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self) -> None:
        for name in ("p_good_to_bad", "p_bad_to_good", "loss_good", "loss_bad"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")

    @property
    def loss_rate(self) -> float:
        """Long-run share of messages this model loses."""
        total = self.p_good_to_bad + self.p_bad_to_good
        bad = self.p_good_to_bad / total if total > 0 else 0.0
        return bad * self.loss_bad + (1.0 - bad) * self.loss_good


@dataclass(frozen=True, kw_only=True)
class LinkParams:
    """One directed link's behaviour. ``None`` means unlimited (bandwidth, range)."""

    drop_probability: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    bandwidth_bps: float | None = None
    queue_s: float = 1.0
    range_m: float | None = None
    burst: GilbertElliott | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.drop_probability <= 1.0:
            raise ValueError(f"drop_probability must be in [0, 1], got {self.drop_probability}")
        for name in ("latency_s", "jitter_s", "queue_s"):
            if not (getattr(self, name) >= 0.0 and math.isfinite(getattr(self, name))):
                raise ValueError(f"{name} must be a finite number >= 0, got {getattr(self, name)}")
        for name in ("bandwidth_bps", "range_m"):
            v = getattr(self, name)
            if v is not None and not v > 0.0:
                raise ValueError(f"{name} must be positive, got {v}")

    @property
    def ideal(self) -> bool:
        """True when this link never loses or delays anything."""
        return (self.drop_probability == 0.0 and self.latency_s == 0.0 and self.jitter_s == 0.0
                and self.bandwidth_bps is None and self.range_m is None and self.burst is None)


@dataclass(frozen=True, kw_only=True)
class NetworkModel:
    """Global link settings, with per-link overrides keyed by ``(src, dst)`` vehicle ids."""

    default: LinkParams = field(default_factory=LinkParams)
    links: Mapping[tuple[int, int], LinkParams] = field(default_factory=dict)
    seed: int = 0

    def params(self, src: int, dst: int) -> LinkParams:
        return self.links.get((src, dst), self.default)


@dataclass
class LinkStats:
    sent: int = 0
    delivered: int = 0
    bytes_sent: int = 0
    lost: dict[str, int] = field(default_factory=lambda: dict.fromkeys(LOSS_CAUSES, 0))

    @property
    def lost_total(self) -> int:
        return sum(self.lost.values())


class _Link:
    def __init__(self, params: LinkParams, seed: int, src: int, dst: int) -> None:
        self.params = params
        self.rng = np.random.default_rng([seed, src, dst])
        self.bad = False
        self.busy_until_s = -math.inf
        self.stats = LinkStats()


class LinkEmulator:
    """Decides each message's fate on each directed link; deterministic given the seed
    and the sequence of calls per link."""

    def __init__(self, model: NetworkModel) -> None:
        self.model = model
        self._links: dict[tuple[int, int], _Link] = {}

    def _link(self, src: int, dst: int) -> _Link:
        link = self._links.get((src, dst))
        if link is None:
            link = _Link(self.model.params(src, dst), self.model.seed, src, dst)
            self._links[(src, dst)] = link
        return link

    def transmit(self, *, src: int, dst: int, t_s: float, size_bytes: int,
                 distance_m: float | None = None) -> float | None:
        """The arrival time of a message sent at ``t_s``, or None if it is lost."""
        link = self._link(src, dst)
        p, st = link.params, link.stats
        st.sent += 1
        st.bytes_sent += size_bytes
        u_drop, u_flip, u_burst, u_jitter = link.rng.random(4)
        cause = None
        if p.range_m is not None and distance_m is not None and distance_m > p.range_m:
            cause = "range"
        if p.burst is not None:
            g = p.burst
            link.bad = (u_flip >= g.p_bad_to_good) if link.bad else (u_flip < g.p_good_to_bad)
            if cause is None and u_burst < (g.loss_bad if link.bad else g.loss_good):
                cause = "burst"
        if cause is None and u_drop < p.drop_probability:
            cause = "drop"
        sent_s = t_s
        if cause is None and p.bandwidth_bps is not None:
            start_s = max(t_s, link.busy_until_s)
            if start_s - t_s > p.queue_s:
                cause = "queue"
            else:
                link.busy_until_s = start_s + size_bytes / p.bandwidth_bps
                sent_s = link.busy_until_s
        if cause is not None:
            st.lost[cause] += 1
            return None
        st.delivered += 1
        delay = p.latency_s + p.jitter_s * (2.0 * u_jitter - 1.0)
        return sent_s + max(0.0, delay)

    def stats(self) -> dict[tuple[int, int], LinkStats]:
        return {k: link.stats for k, link in sorted(self._links.items())}

    def totals(self) -> LinkStats:
        out = LinkStats()
        for s in self.stats().values():
            out.sent += s.sent
            out.delivered += s.delivered
            out.bytes_sent += s.bytes_sent
            for k, n in s.lost.items():
                out.lost[k] += n
        return out


class DelayLine(Generic[T]):
    """Items waiting for their arrival time; released in arrival order (ties: push order)."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, T]] = []
        self._n = 0

    def push(self, arrival_s: float, item: T) -> None:
        heapq.heappush(self._heap, (arrival_s, self._n, item))
        self._n += 1

    def pop_due(self, now_s: float) -> list[T]:
        out: list[T] = []
        while self._heap and self._heap[0][0] <= now_s:
            out.append(heapq.heappop(self._heap)[2])
        return out

    def __len__(self) -> int:
        return len(self._heap)
