"""The command protocol on a manual clock: retries, confirmation, ACK matching, results."""

from __future__ import annotations

import asyncio

import pytest
from link_helpers import from_vehicle, settle

from gcs.clock import ManualClock
from gcs.link.codec import M
from gcs.link.commands import CommandRejected, CommandSender, CommandTimeout

ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


def ack(command: int, result: int, *, target: int = 255, comp: int = 1):
    return from_vehicle(M.MAVLink_command_ack_message(command, result, 0, 0, target, 190),
                        compid=comp)


async def start(timeout_s: float = 1.0, attempts: int = 3):
    clock = ManualClock()
    sent: list = []
    cs = CommandSender(target_system=1, own_system=255, clock=clock, send=sent.append)
    task = asyncio.ensure_future(cs.send(ARM, (1,), timeout_s=timeout_s, attempts=attempts))
    await settle()
    return clock, sent, cs, task


def test_accepted_on_the_first_attempt():
    async def main():
        clock, sent, cs, task = await start()
        assert len(sent) == 1 and sent[0].confirmation == 0 and sent[0].param1 == 1.0
        assert sent[0].target_system == 1 and sent[0].target_component == 1
        assert cs.on_ack(ack(ARM, M.MAV_RESULT_ACCEPTED))
        await task
        assert cs.retries == 0

    asyncio.run(main())


def test_retries_on_the_clock_with_incremented_confirmation_then_times_out():
    async def main():
        clock, sent, cs, task = await start(timeout_s=1.0, attempts=3)
        clock.advance(0.9)
        await settle()
        assert len(sent) == 1  # no retry before the timeout
        for n in (2, 3):
            clock.advance(0.2 if n == 2 else 1.0)
            await settle()
            assert len(sent) == n
        assert [m.confirmation for m in sent] == [0, 1, 2]
        assert all(m.param1 == 1.0 and m.command == ARM for m in sent)
        clock.advance(1.0)
        await settle()
        with pytest.raises(CommandTimeout) as e:
            await task
        assert e.value.command == ARM and e.value.attempts == 3
        assert "COMPONENT_ARM_DISARM" in str(e.value)

    asyncio.run(main())


def test_a_lost_ack_is_recovered_by_the_retry():
    async def main():
        clock, sent, cs, task = await start()
        clock.advance(1.0)
        await settle()
        assert len(sent) == 2 and sent[1].confirmation == 1
        cs.on_ack(ack(ARM, M.MAV_RESULT_ACCEPTED))
        await task
        assert cs.retries == 1

    asyncio.run(main())


@pytest.mark.parametrize("result", [M.MAV_RESULT_DENIED, M.MAV_RESULT_TEMPORARILY_REJECTED,
                                    M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_FAILED])
def test_a_refusal_raises_command_rejected_with_command_and_result(result):
    async def main():
        clock, sent, cs, task = await start()
        cs.on_ack(ack(ARM, result))
        with pytest.raises(CommandRejected) as e:
            await task
        assert (e.value.command, e.value.result) == (ARM, result)
        assert "COMPONENT_ARM_DISARM rejected" in str(e.value)
        assert len(sent) == 1  # a refusal is an answer: no retry

    asyncio.run(main())


def test_acks_for_another_command_system_or_component_are_not_matched():
    async def main():
        clock, sent, cs, task = await start()
        assert not cs.on_ack(ack(M.MAV_CMD_NAV_TAKEOFF, M.MAV_RESULT_ACCEPTED))
        assert not cs.on_ack(ack(ARM, M.MAV_RESULT_ACCEPTED, target=42))
        assert not cs.on_ack(ack(ARM, M.MAV_RESULT_ACCEPTED, comp=100))
        await settle()
        assert not task.done() and cs.acks_unmatched == 3
        assert cs.on_ack(ack(ARM, M.MAV_RESULT_ACCEPTED, target=0))  # 0: not filled in
        await task

    asyncio.run(main())


def test_in_progress_extends_the_wait_without_resending():
    async def main():
        clock, sent, cs, task = await start(timeout_s=1.0)
        clock.advance(0.8)
        await settle()
        cs.on_ack(ack(ARM, M.MAV_RESULT_IN_PROGRESS))
        await settle()
        clock.advance(0.8)  # 1.6 s after sending, 0.8 s after IN_PROGRESS
        await settle()
        assert len(sent) == 1 and not task.done()
        cs.on_ack(ack(ARM, M.MAV_RESULT_ACCEPTED))
        await task

    asyncio.run(main())


def test_the_same_command_waits_for_the_one_in_flight():
    async def main():
        clock, sent, cs, first = await start()
        second = asyncio.ensure_future(cs.send(ARM, (0,), timeout_s=1.0))
        await settle()
        assert len(sent) == 1
        cs.on_ack(ack(ARM, M.MAV_RESULT_ACCEPTED))
        await first
        await settle()
        assert len(sent) == 2 and sent[1].param1 == 0.0
        cs.on_ack(ack(ARM, M.MAV_RESULT_ACCEPTED))
        await second

    asyncio.run(main())
