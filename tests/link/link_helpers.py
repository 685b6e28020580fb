"""Fakes for link tests: frames from a pretend vehicle, a loop yield without sleeping."""

from __future__ import annotations

import asyncio

from gcs.link.codec import Codec, decode_datagram


def from_vehicle(msg, *, sysid: int = 1, compid: int = 1):
    """``msg`` as the ground would receive it from (sysid, compid): encoded and decoded."""
    frame = Codec(sysid=sysid, compid=compid).encode(msg)
    (out,), bad = decode_datagram(frame)
    assert not bad
    return out


async def settle(rounds: int = 10) -> None:
    """Let ready callbacks run (no clock involved)."""
    loop = asyncio.get_running_loop()
    for _ in range(rounds):
        fut = loop.create_future()
        loop.call_soon(fut.set_result, None)
        await fut
