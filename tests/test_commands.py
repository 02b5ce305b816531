"""Commands and the ground clock (gcs/mavlink/commands.py, clock.py): an ACK registered before the send, retries
with confirmation, a newer command superseding a pending one, a clock that follows a slowed simulator."""
import asyncio

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.clock import Clock
from gcs.mavlink.commands import ACCEPTED, NO_ACK, SUPERSEDED, Command, Commands


class _AckingLinks:
    """Answers every command at once, inside send(): only a wait registered before the send sees it."""

    def __init__(self, result=ACCEPTED, answer=True):
        self.mav = mavlink.MAVLink(None, 254, 190)
        self.result, self.answer, self.commands, self.sent = result, answer, None, []

    def send(self, sysid, msg):
        self.sent.append(msg)
        if self.answer:
            ack = mavlink.MAVLink_command_ack_message(msg.command, self.result)
            ack._header = mavlink.MAVLink_header(ack.id, srcSystem=sysid, srcComponent=1)
            self.commands.on_ack(ack)
        return True


def _commands(links):
    async def run(coro_factory):
        c = Commands(links, Clock(100.0), timeout_s=0.5, retries=2)
        links.commands = c
        return await coro_factory(c)
    return run


def test_ack_arriving_during_the_send_is_not_missed():
    links = _AckingLinks()
    result = asyncio.run(_commands(links)(lambda c: c.send(Command(3, 400, (1,)))))
    assert result == ACCEPTED and len(links.sent) == 1 and links.sent[0].target_system == 3


def test_unanswered_command_is_retried_with_confirmation_then_gives_up():
    links = _AckingLinks(answer=False)
    result = asyncio.run(_commands(links)(lambda c: c.send(Command(2, 400, (1,)))))
    assert result == NO_ACK and [m.confirmation for m in links.sent] == [0, 1, 2]


class _FakeLoop:
    def __init__(self):
        self.t = 0.0

    def time(self):
        return self.t


def test_ground_clock_follows_a_slowed_simulator_but_runs_on_when_nothing_is_heard():
    loop = _FakeLoop()
    clock = Clock(20.0, loop, lead_s=0.5)
    boot = 100.0
    for _ in range(200):                       # 10 wall s in which the simulator manages 100 s, not 200
        loop.t += 0.05
        boot += 0.5
        clock.pace([(1, boot, clock.now()), (2, boot - 3.0, clock.now() - 5.0)])   # 2: silent, not pacing
    # paced from the first sample (ground 1.0, boot 100.5) on: the vehicle's 99.5 s since, plus the lead
    assert clock.now() == pytest.approx(1.0 + 99.5 + 0.5)
    assert clock.held_back_s == pytest.approx(200.0 - 101.0)
    before = clock.now()
    loop.t += 1.0                               # a lost link: nothing heard for 1 wall s = 20 vehicle s
    clock.pace([(1, boot, before)])
    assert clock.now() - before == pytest.approx(20.0)


def test_real_time_clock_is_never_paced():
    loop = _FakeLoop()
    clock = Clock(1.0, loop)
    loop.t = 10.0
    clock.pace([(1, 0.5, clock.now())])
    loop.t = 20.0
    clock.pace([(1, 0.6, clock.now())])
    assert clock.now() == 20.0


def test_newer_command_supersedes_the_pending_one_and_broadcast_is_refused():
    links = _AckingLinks(answer=False)

    async def both(c):
        first = asyncio.ensure_future(c.send(Command(2, 43002, (0, 10))))
        await asyncio.sleep(0)
        second = asyncio.ensure_future(c.send(Command(2, 43002, (0, 20))))
        await asyncio.sleep(0)
        with pytest.raises(ValueError):
            await c.send(Command(0, 400, (1,)))
        return await first, await second
    first, second = asyncio.run(_commands(links)(both))
    assert first == SUPERSEDED and second == NO_ACK
