"""Forwarding MAVLink between a vehicle's links, as the autopilot's router does.

A vehicle on several links (the ground link and a ``--companion`` link) passes on what
one link's peers send to the others, the way the firmware does; the vehicle's own
processing of the message (``endpoint``) is separate. Forwarded frames go out as they
came (with their signature, if any), never back on the link they came from.

ArduPilot (libraries/GCS_MAVLink/MAVLink_routing.cpp MAVLink_routing::check_and_forward,
learn_route, handle_heartbeat): every message teaches a route (its sysid/compid on that
link; not sysid 0, not the vehicle itself). RADIO and RADIO_STATUS are never forwarded.
A HEARTBEAT goes to every *active* link (one that has received something) except where
that sysid/compid is known to come from. Other messages: those without a target, or
with target_system 0, go to every link with a route; those for a system go where that
system was seen (and, for this system, where the target component was seen).

PX4 (src/modules/mavlink/mavlink_main.cpp Mavlink::forward_message, every instance
started with ``-f``; MavlinkReceiver::component_was_seen): a message is kept when it is
for this system's autopilot alone; otherwise it goes to every other link on which its
target was seen (target_system 0: any component seen there). Heartbeats are forwarded
too (MAV_HB_FORW_EN defaults to 1).
"""

from __future__ import annotations

from typing import Protocol

#: MAVLink_routing.h MAVLINK_MAX_ROUTES
MAX_ROUTES = 20
_NEVER_FORWARDED = ("RADIO", "RADIO_STATUS")


class Link(Protocol):
    def send_raw(self, buf: bytes) -> None: ...


def targets(msg) -> tuple[int, int]:
    """(target_system, target_component); -1 where the message has no such field."""
    return (int(getattr(msg, "target_system", -1)), int(getattr(msg, "target_component", -1)))


class ArduPilotRouter:
    def __init__(self, sysid: int, links: dict[Link, object]) -> None:
        """``links``: each of the vehicle's links and its endpoint (for ``active``)."""
        self.sysid = sysid
        self.links = links
        self.routes: list[tuple[int, int, Link]] = []
        self.forwarded = 0

    def _learn(self, msg, link: Link) -> None:
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if sysid == 0 or (sysid == self.sysid and compid in (1, 0)):
            return
        route = (sysid, compid, link)
        if route not in self.routes and len(self.routes) < MAX_ROUTES:
            self.routes.append(route)

    def forward_to(self, msg, in_link: Link) -> list[Link]:
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == 1:
            return []  # our own messages looped back
        self._learn(msg, in_link)
        name = msg.get_type()
        if name in _NEVER_FORWARDED:
            return []
        if name == "HEARTBEAT":
            sources = {r[2] for r in self.routes
                       if (r[0], r[1]) == (msg.get_srcSystem(), msg.get_srcComponent())}
            out = [link for link, ep in self.links.items()
                   if link is not in_link and getattr(ep, "active", True) and link not in sources]
            self.forwarded += len(out)
            return out
        ts, tc = targets(msg)
        broadcast_sys = ts in (0, -1)
        broadcast_comp = tc in (0, -1)
        match_system = broadcast_sys or ts == self.sysid
        if match_system and not broadcast_sys and not broadcast_comp and tc == 1:
            return []  # it can only be for us
        out: list[Link] = []
        for sysid, compid, link in self.routes:
            if link is in_link or link in out:
                continue
            if broadcast_sys or (ts == sysid and (broadcast_comp or tc == compid
                                                  or not match_system)):
                out.append(link)
        self.forwarded += len(out)
        return out


class Px4Router:
    def __init__(self, sysid: int, links: dict[Link, object]) -> None:
        self.sysid = sysid
        self.links = links
        self.seen: dict[Link, set[tuple[int, int]]] = {link: set() for link in links}
        self.forwarded = 0

    def _was_seen(self, link: Link, ts: int, tc: int) -> bool:
        seen = self.seen.get(link, set())
        if ts == 0:
            return bool(seen)
        return any(s == ts and (tc == 0 or c == tc) for s, c in seen)

    def forward_to(self, msg, in_link: Link) -> list[Link]:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == (self.sysid, 1):
            return []
        self.seen.setdefault(in_link, set()).add(src)
        ts, tc = (max(v, 0) for v in targets(msg))
        if (ts, tc) == (self.sysid, 1):
            return []  # only for us
        out = [link for link in self.links
               if link is not in_link and self._was_seen(link, ts, tc)]
        self.forwarded += len(out)
        return out


def router_for(profile_name: str, sysid: int, links: dict[Link, object]):
    cls = ArduPilotRouter if profile_name == "ardupilot" else Px4Router
    return cls(sysid, links)
