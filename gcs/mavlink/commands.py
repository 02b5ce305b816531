"""COMMAND_LONG / COMMAND_INT with ACK tracking: the wait is registered *before* the send, so an ACK can't
be missed; no ACK within the timeout → resend with ``confirmation`` + 1; IN_PROGRESS waits for the final
result. A newer command of the same id to the same vehicle supersedes the pending one (latest wins)."""
import asyncio
import logging
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

log = logging.getLogger(__name__)

ACCEPTED, IN_PROGRESS = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS
NO_ACK = -1                                   # our own result: every try went unanswered
SUPERSEDED = -2                               # a newer command of the same id replaced this one
RESULT_NAMES = {k: v.name.replace("MAV_RESULT_", "") for k, v in mavlink.enums["MAV_RESULT"].items()
                if not v.name.endswith("ENUM_END")} | {NO_ACK: "NO_ACK", SUPERSEDED: "SUPERSEDED"}


def result_name(result: int) -> str:
    return RESULT_NAMES.get(result, str(result))


@dataclass
class Command:
    """One command to one vehicle; params p1..p7 (as COMMAND_INT, p5 p6 are x y ints and p7 z)."""

    sysid: int
    command: int
    params: tuple = (0, 0, 0, 0, 0, 0, 0)
    as_int: bool = False
    frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT


class Commands:
    """Pending commands keyed by (sysid, command id), resolved by COMMAND_ACK from that sysid."""

    def __init__(self, links, clock, timeout_s: float = 0.5, retries: int = 3, compid: int = 1):
        self.links, self.clock = links, clock
        self.timeout_s, self.retries, self.compid = timeout_s, retries, compid
        self.pending: dict[tuple, asyncio.Future] = {}
        self.sent = self.resent = 0

    def _encode(self, c: Command, confirmation: int):
        mav, p = self.links.mav, [float(x) for x in c.params] + [0.0] * (7 - len(c.params))
        if c.as_int:
            return mav.command_int_encode(c.sysid, self.compid, c.frame, c.command, 0, 0, *p[:4],
                                          int(p[4]), int(p[5]), p[6])
        return mav.command_long_encode(c.sysid, self.compid, c.command, confirmation, *p)

    async def send(self, c: Command, timeout_s: float | None = None, retries: int | None = None) -> int:
        """Send c and return the final MAV_RESULT (or NO_ACK / SUPERSEDED)."""
        if c.sysid <= 0:
            raise ValueError("commands always name their target system (never broadcast 0)")
        key = (c.sysid, c.command)
        old = self.pending.pop(key, None)
        if old is not None and not old.done():
            old.set_result(SUPERSEDED)
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        tries = 1 + (self.retries if retries is None else retries)
        future = asyncio.get_running_loop().create_future()
        self.pending[key] = future                # registered before the first send
        try:
            for attempt in range(tries):
                self.links.send(c.sysid, self._encode(c, attempt))
                self.sent += 1
                self.resent += attempt > 0
                wait_s = timeout_s
                while await self.clock.wait(future, wait_s):
                    if future.result() != IN_PROGRESS:
                        return future.result()
                    future = asyncio.get_running_loop().create_future()   # wait on for the final result
                    self.pending[key] = future
                    wait_s = 10 * timeout_s
            log.debug("vehicle %d: command %d unanswered after %d tries", c.sysid, c.command, tries)
            return NO_ACK
        finally:
            if self.pending.get(key) is future:
                del self.pending[key]

    def fire(self, c: Command) -> asyncio.Task:
        """Send in the background (tracked and retried all the same); the task returns the result."""
        return asyncio.get_running_loop().create_task(self.send(c))

    def on_ack(self, msg) -> None:
        future = self.pending.get((msg.get_srcSystem(), msg.command))
        if future is not None and not future.done():
            future.set_result(msg.result)
