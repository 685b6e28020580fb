"""Putting a MAVLink 2 signing key on a vehicle with SETUP_SIGNING (id 256), and checking
that it took.

What the autopilots do with SETUP_SIGNING (target system and component, the 32-byte key,
an initial timestamp in 10 µs ticks since 2015-01-01):

- ArduPilot (``GCS_MAVLINK::handle_setup_signing``): refused while armed (STATUSTEXT
  "Won't setup signing when armed"); otherwise the key is stored and signing starts on
  every link at once. Nothing is sent back. An all-zero key with timestamp 0 turns
  signing off. Once on, unsigned frames are dropped on every channel except channel 0
  (SERIAL0, USB), and RADIO_STATUS is always accepted.
- PX4 at the commit this project is tested against (PX4/PX4-Autopilot 02e73e3b, March
  2026) has no MAVLink signing: no SETUP_SIGNING handler in src/modules/mavlink, no
  signing parameter, every frame accepted unsigned and nothing signed. Signing came to
  PX4 later (PX4-Autopilot#25284, with its own key storage and rules). So this module
  does not decide by the autopilot: it checks, and a PX4 that did not take the key gets
  that hint in the error.

:func:`provision_signing`:

1. waits for a HEARTBEAT (within ``timeout_s``), and refuses, sending nothing, if it
   says the vehicle is armed;
2. sends SETUP_SIGNING ``copies`` times, ``COPY_GAP_S`` apart on the link's clock, with
   a fresh timestamp from ``stamps``. The frames go straight to the connection, never to
   the tlog or the frame hooks, since they carry the key in clear. They are unsigned if
   the connection does not sign yet, else signed with its current key (a key change).
   A vehicle that took the first copy drops the later unsigned ones (ArduPilot takes them
   again on channel 0: the same key and timestamp);
3. switches the connection's signer to the new key (every vehicle on that connection
   is then held to it: provision one vehicle per connection);
4. checks, within what is left of ``timeout_s``, that frames from the vehicle arrive
   correctly signed with the key (TRUSTED for its sysid) and that a signed
   MAV_CMD_REQUEST_MESSAGE(AUTOPILOT_VERSION) is answered by a COMMAND_ACK (whatever
   its result: a vehicle that signs acts only on signed commands, except ArduPilot on
   channel 0).

Any failure is one :class:`ProvisionError` line saying what was seen (frames by kind,
what the vehicle said), and the connection's previous signer is put back.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs.clock import with_deadline
from gcs.link.codec import M, decode_datagram
from gcs.link.commands import RESULT_NAMES, CommandRejected, CommandTimeout
from gcs.link.signing import LinkSigner, SigningKey, TimestampStore
from gcs.link.vehicle import LinkTimeout, VehicleLink

COPY_GAP_S = 0.1
COMMAND_TIMEOUT_S = 0.5
PX4_HINT = ("PX4 without MAVLink signing support (the PX4 SITL tested here has none) ignores "
            "SETUP_SIGNING; signing needs a PX4 with PX4-Autopilot#25284, see its release's "
            "message signing page")


class ProvisionError(Exception):
    """The key was not provisioned: ``vehicle N: signing: reason`` (one line)."""

    def __init__(self, sysid: int, reason: str) -> None:
        super().__init__(sysid, reason)
        self.sysid, self.reason = sysid, reason

    def __str__(self) -> str:
        return f"vehicle {self.sysid}: signing: {self.reason}"


@dataclass(frozen=True, kw_only=True)
class ProvisionResult:
    sysid: int
    key_id: str
    link_id: int
    #: the timestamp sent in SETUP_SIGNING (10 µs ticks since 2015-01-01)
    initial_timestamp: int
    setup_sent: int
    #: correctly signed frames received from the vehicle by the end of the check
    signed_in: int
    #: MAV_RESULT of the signed REQUEST_MESSAGE
    ack_result: int
    #: link-clock seconds from the first SETUP_SIGNING to that ACK
    took_s: float

    @property
    def ack_name(self) -> str:
        return RESULT_NAMES.get(self.ack_result, str(self.ack_result))


async def provision_signing(link: VehicleLink, key: SigningKey, stamps: TimestampStore, *,
                            timeout_s: float = 10.0, link_id: int = 1,
                            copies: int = 3) -> ProvisionResult:
    """Put ``key`` on the link's vehicle and check that it signs with it (see the module
    docstring); ProvisionError otherwise."""
    clock, sysid, conn = link.clock, link.sysid, link.conn
    deadline = clock.now() + timeout_s
    try:
        await link.wait_for("heartbeat", lambda s: s.heartbeat_t_s is not None, timeout_s)
    except LinkTimeout as e:
        raise ProvisionError(sysid, f"no heartbeat from it within {timeout_s:g} s"
                             + (f" ({e.hint})" if e.hint else "")) from None
    if link.state.armed:
        raise ProvisionError(sysid, "refused: the vehicle is armed (autopilots take no key "
                             "while armed); disarm it first")
    said: list[str] = []

    def listen(frame: bytes) -> None:
        for msg in decode_datagram(frame)[0]:
            if msg.get_type() == "STATUSTEXT":
                said.append(_text(msg))

    previous = conn.signer
    link.frame_hooks.append(listen)
    try:
        start = clock.now()
        initial = stamps.next()
        setup = M.MAVLink_setup_signing_message(sysid, 1, list(key.secret), initial)
        for k in range(copies):
            if k:
                await clock.sleep_until(clock.now() + COPY_GAP_S)
            conn.send(link.codec.encode(setup))  # not link.send: the tlog must not get it
        signer = LinkSigner(key, stamps, link_id=link_id)
        conn.signer = signer
        try:
            await link.wait_for("signed frame", lambda s: signer.counters(sysid).signed > 0,
                                max(deadline - clock.now(), 0.0))
        except LinkTimeout:
            raise ProvisionError(sysid, _not_taken(link, signer, timeout_s, said)) from None
        result = await _signed_command(link, deadline, timeout_s)
    except BaseException:
        conn.signer = previous
        raise
    finally:
        link.frame_hooks.remove(listen)
    return ProvisionResult(sysid=sysid, key_id=key.key_id, link_id=link_id,
                           initial_timestamp=initial, setup_sent=copies,
                           signed_in=signer.counters(sysid).signed, ack_result=result,
                           took_s=clock.now() - start)


async def _signed_command(link: VehicleLink, deadline: float, timeout_s: float) -> int:
    """The MAV_RESULT of a signed REQUEST_MESSAGE(AUTOPILOT_VERSION) before ``deadline``."""
    clock = link.clock
    attempts = max(1, int((deadline - clock.now()) / COMMAND_TIMEOUT_S))
    try:
        await with_deadline(clock, link.commands.send(
            M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,),
            timeout_s=COMMAND_TIMEOUT_S, attempts=attempts), max(deadline, clock.now() + 0.1))
    except CommandRejected as e:  # an answer all the same: it acted on a signed command
        return e.result
    except (CommandTimeout, TimeoutError):
        raise ProvisionError(link.sysid, "its frames are signed with the key, but it answered "
                             f"no signed REQUEST_MESSAGE within {timeout_s:g} s") from None
    return M.MAV_RESULT_ACCEPTED


def _not_taken(link: VehicleLink, signer: LinkSigner, timeout_s: float,
               said: list[str]) -> str:
    c = signer.counters(link.sysid)
    seen = [f"{n} {what}" for n, what in ((c.unsigned, "unsigned"),
                                          (c.bad_signature, "wrongly signed"),
                                          (c.replayed, "replayed")) if n]
    text = (f"the vehicle did not take key {signer.key.key_id}: no frame signed with it "
            f"within {timeout_s:g} s of SETUP_SIGNING ("
            + (f"only {', '.join(seen)}" if seen else "nothing at all") + ")")
    if said:
        text += "; it said: " + " / ".join(repr(s) for s in list(dict.fromkeys(said))[-3:])
    if link.state.autopilot == M.MAV_AUTOPILOT_PX4:
        text += f"; {PX4_HINT}"
    return text


def _text(msg: M.MAVLink_message) -> str:
    text = msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "replace")
    return text.rstrip("\x00")
