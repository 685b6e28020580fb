"""The mission's ``[network]`` and ``[zenoh]`` tables (both optional).

```toml
[network]
bus = "zenoh"                # the peer bus of gcs run / gcs agent (default); "memory":
                             # one in-process bus (gcs simulate always has its own)
seed = 0                     # the link emulator's seed (a non-negative integer)
drop_probability = 0.2       # [0, 1], per message
latency_s = 0.2              # >= 0
jitter_s = 0.05              # >= 0; arrival = latency + U(-jitter, +jitter), never < 0
bandwidth_bps = 20000        # bytes per second per directed link; absent: unlimited
queue_s = 1.0                # longest wait behind earlier messages before a tail drop
range_m = 80.0               # peers farther apart hear nothing; absent: unlimited
coverage_period_s = 1.0      # coverage/detection deltas, every this often
snapshot_period_s = 10.0     # and a full coverage snapshot every this often
peer_timeout_s = 5.0         # a peer not heard for this long leaves the partition
extrapolate_max_s = 2.0      # peer positions extrapolated along their velocity, up to this age

[network.burst]              # Gilbert-Elliott burst loss (optional)
p_good_to_bad = 0.05
p_bad_to_good = 0.25
loss_good = 0.0
loss_bad = 1.0

[[network.links]]            # per-link overrides of any link key above, one direction
from = 1
to = 2
drop_probability = 1.0

[zenoh]                      # the Zenoh bus's endpoints (gcs.peers.live)
mode = "peer"                # of the agents' sessions with only connect: "peer", "client"
                             # or "router"
listen = ["tcp/127.0.0.1:7447"]  # the mission's endpoint: a router session in gcs run
                             # listens here, its agents are its clients
connect = []                 # routers to join (with listen: the router joins them)
key_prefix = "search"
config_file = "zenoh.json5"  # optional, relative to the mission file; the flags above win
```
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from gcs.mission._fields import (
    MissionFileError,
    check_keys,
    integer_field,
    number_field,
    show,
    string_field,
)
from gcs.peers.linkmodel import GilbertElliott, LinkParams, NetworkModel

BUSES = ("memory", "zenoh")
ZENOH_MODES = ("peer", "client", "router")
_LINK_KEYS = ("drop_probability", "latency_s", "jitter_s", "bandwidth_bps", "queue_s",
              "range_m", "burst")
_PERIODS = ("coverage_period_s", "snapshot_period_s", "peer_timeout_s")
_NETWORK_KEYS = ("bus", "seed", "extrapolate_max_s", "links") + _PERIODS + _LINK_KEYS
_BURST_KEYS = ("p_good_to_bad", "p_bad_to_good", "loss_good", "loss_bad")
_ZENOH_KEYS = ("mode", "listen", "connect", "key_prefix", "config_file")


@dataclass(frozen=True, kw_only=True)
class NetworkSpec:
    bus: str = "zenoh"
    model: NetworkModel = field(default_factory=NetworkModel)
    coverage_period_s: float = 1.0
    snapshot_period_s: float = 10.0
    peer_timeout_s: float = 5.0
    extrapolate_max_s: float = 2.0


@dataclass(frozen=True, kw_only=True)
class ZenohSpec:
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    key_prefix: str = "search"
    config_file: Path | None = None


def _fraction(path: Path, name: str, value: Any) -> float:
    return number_field(path, name, value, "a number from 0 to 1", lambda v: 0.0 <= v <= 1.0)


def _seconds(path: Path, name: str, value: Any, *, positive: bool = False) -> float:
    if positive:
        return number_field(path, name, value, "a positive number of seconds", lambda v: v > 0)
    return number_field(path, name, value, "a number of seconds >= 0", lambda v: v >= 0)


def _burst(path: Path, prefix: str, value: Any) -> GilbertElliott:
    if not isinstance(value, dict):
        raise MissionFileError(path, prefix, f"expected a table, got {show(value)}")
    check_keys(path, prefix, value, _BURST_KEYS, {k: "a number from 0 to 1"
                                                  for k in _BURST_KEYS[:2]})
    return GilbertElliott(**{k: _fraction(path, f"{prefix}.{k}", v) for k, v in value.items()})


def _link_values(path: Path, prefix: str, table: dict[str, Any]) -> dict[str, Any]:
    """The link keys present in ``table``, checked."""
    out: dict[str, Any] = {}
    for key in _LINK_KEYS:
        if key not in table:
            continue
        name, v = f"{prefix}.{key}", table[key]
        if key == "drop_probability":
            out[key] = _fraction(path, name, v)
        elif key in ("latency_s", "jitter_s", "queue_s"):
            out[key] = _seconds(path, name, v)
        elif key == "bandwidth_bps":
            out[key] = number_field(path, name, v, "a positive number of bytes per second",
                                    lambda x: x > 0)
        elif key == "range_m":
            out[key] = number_field(path, name, v, "a positive number of metres",
                                    lambda x: x > 0)
        else:
            out[key] = _burst(path, name, v)
    return out


def _links(path: Path, value: Any, default: LinkParams,
           vehicle_ids: set[int]) -> dict[tuple[int, int], LinkParams]:
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        raise MissionFileError(path, "network.links",
                               f"expected an array of tables [[network.links]], got {show(value)}")
    out: dict[tuple[int, int], LinkParams] = {}
    for k, table in enumerate(value):
        prefix = f"network.links[{k}]"
        check_keys(path, prefix, table, ("from", "to") + _LINK_KEYS,
                   {"from": "a vehicle id", "to": "a vehicle id"})
        ends = []
        for end in ("from", "to"):
            vid = integer_field(path, f"{prefix}.{end}", table[end], "a vehicle id of this "
                                f"mission ({', '.join(map(str, sorted(vehicle_ids)))})",
                                lambda v: v in vehicle_ids)
            ends.append(vid)
        src, dst = ends
        if src == dst:
            raise MissionFileError(path, f"{prefix}.to", f"expected another vehicle than "
                                   f"'from', got {dst} for both")
        if (src, dst) in out:
            raise MissionFileError(path, prefix, f"link {src} -> {dst} is given twice")
        out[(src, dst)] = replace(default, **_link_values(path, prefix, table))
    return out


def parse_network(path: Path, table: Any, vehicle_ids: set[int]) -> NetworkSpec:
    if not isinstance(table, dict):
        raise MissionFileError(path, "network", f"expected a table [network], got {show(table)}")
    check_keys(path, "network", table, _NETWORK_KEYS, {})
    bus = table.get("bus", "zenoh")
    if bus not in BUSES:
        raise MissionFileError(path, "network.bus",
                               f"expected one of {', '.join(map(repr, BUSES))}, got {show(bus)}")
    seed = integer_field(path, "network.seed", table.get("seed", 0), "a non-negative integer",
                         lambda v: v >= 0)
    default = LinkParams(**_link_values(path, "network", table))
    links = _links(path, table.get("links", []), default, vehicle_ids)
    periods = {k: _seconds(path, f"network.{k}", table[k], positive=True)
               for k in _PERIODS if k in table}
    if "extrapolate_max_s" in table:
        periods["extrapolate_max_s"] = _seconds(path, "network.extrapolate_max_s",
                                                table["extrapolate_max_s"])
    return NetworkSpec(bus=bus, model=NetworkModel(default=default, links=links, seed=seed),
                       **periods)


def _endpoints(path: Path, name: str, value: Any) -> tuple[str, ...]:
    ok = isinstance(value, list) and all(isinstance(v, str) and "/" in v for v in value)
    if not ok:
        raise MissionFileError(path, name, "expected a list of endpoints such as "
                               f"\"tcp/127.0.0.1:7447\", got {show(value)}")
    return tuple(value)


def parse_zenoh(path: Path, table: Any) -> ZenohSpec:
    if not isinstance(table, dict):
        raise MissionFileError(path, "zenoh", f"expected a table [zenoh], got {show(table)}")
    check_keys(path, "zenoh", table, _ZENOH_KEYS, {})
    mode = table.get("mode", "peer")
    if mode not in ZENOH_MODES:
        raise MissionFileError(path, "zenoh.mode", f"expected one of "
                               f"{', '.join(map(repr, ZENOH_MODES))}, got {show(mode)}")
    prefix = string_field(path, "zenoh.key_prefix", table.get("key_prefix", "search"),
                          "a non-empty key expression without wildcards")
    if any(c in prefix for c in "*$?#") or prefix.startswith("/") or prefix.endswith("/"):
        raise MissionFileError(path, "zenoh.key_prefix", "expected a key expression without "
                               f"wildcards or leading/trailing '/', got {show(prefix)}")
    config_file = None
    if "config_file" in table:
        name = string_field(path, "zenoh.config_file", table["config_file"], "a file name")
        config_file = path.parent / name
        if not config_file.is_file():
            raise MissionFileError(path, "zenoh.config_file", f"file not found: {config_file}")
        _check_zenoh_file(path, config_file)
    return ZenohSpec(mode=mode, listen=_endpoints(path, "zenoh.listen", table.get("listen", [])),
                     connect=_endpoints(path, "zenoh.connect", table.get("connect", [])),
                     key_prefix=prefix, config_file=config_file)


def _check_zenoh_file(path: Path, config_file: Path) -> None:
    """Parse the Zenoh config file now, so that a typo is a mission error naming the
    file and where Zenoh's parser stopped, not a failure at take-off."""
    import re

    import zenoh

    try:
        zenoh.Config.from_file(str(config_file))
    except zenoh.ZError as e:
        text = " ".join(str(e).split())
        text = re.sub(r"\s*at /\S+:\d+\.?$", "", text)
        m = re.search(r"-->\s*(\d+):(\d+).*?=\s*(.*)$", text)
        if m:  # pest's "--> line:col | ... = expected ..." in one line
            text = f"line {m[1]}, column {m[2]}: {m[3]}"
        raise MissionFileError(path, "zenoh.config_file", "expected a Zenoh config "
                               f"(.json5, .json or .yaml) that Zenoh accepts; {config_file.name}"
                               f": {text}") from None
