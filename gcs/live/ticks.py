"""When the live formation tick runs: it follows the telemetry (``rate`` Hz of vehicle time).

A tick starts as soon as every vehicle in rhythm (a new position within the last ``RHYTHM_PERIODS`` periods)
has delivered a new position since the previous tick, so a position does not wait up to a period for a
free-running timer. With each vehicle at its own phase (real autopilots) it fires at the last one's arrival.
Two bounds: ticks are at least ``FLOOR`` of a period apart (a burst split by the timer does not double-tick),
and at most ``FALLBACK`` periods (a silent vehicle never stalls the loop; exactly one period would race the
burst it waits for, whose arrival jitters; with no vehicle in rhythm the timer alone runs, at one period).
A vehicle that falls silent is waited for at one or two ticks, then no more until it is heard again.
A machine too slow for its ``--time-scale`` falls behind: ``HeldSetpoints`` says so.
"""
import asyncio

FLOOR, FALLBACK = 0.5, 1.25       # the tick spacing's bounds, in periods
RHYTHM_PERIODS = 2.0              # a vehicle heard within this many periods is waited for at the next tick


class TickSchedule:
    def __init__(self, clock, sysids, rate_hz: float):
        self.clock, self.sysids, self.dt = clock, sysids, 1.0 / rate_hz
        self._awaited = set()                     # sysids whose new position the next tick still waits for
        self._positions_at = None                 # vehicle time the last of them arrived
        self._positions_in = None                 # future the pump waits on: True when they are in, False: timer

    def heard(self, sysid: int, now: float) -> bool:
        """A new position from sysid arrived at now; True when the tick it completes is due now (the links
        then stop reading, so that the tick starts before the rest of the socket's backlog is parsed)."""
        if sysid not in self._awaited:
            return False
        self._awaited.remove(sysid)
        if self._awaited:
            return False
        self._positions_at = now
        if self._positions_in is not None and not self._positions_in.done():
            self._positions_in.set_result(True)
            return True
        return False

    def expect(self, vehicles, now: float) -> tuple[bool, bool]:
        """At a tick: (whether the telemetry started it, whether the next one waits for anybody: every
        vehicle heard within RHYTHM_PERIODS periods). vehicles: sysid → VehicleState."""
        started_by_telemetry = self._positions_at is not None
        self._awaited = {s for s in self.sysids if vehicles[s].age_s(now) <= RHYTHM_PERIODS * self.dt}
        self._positions_at = None
        return started_by_telemetry, bool(self._awaited)

    async def wait(self, now: float, due: float, waiting: bool) -> float:
        """Wait for the next tick: the awaited positions in (not before FLOOR periods after this tick), or
        FALLBACK periods after this one was due (one period with nothing to wait for); when it was due.
        A plain future, resolved by the message handler or a timer: the pump runs in the loop's next
        iteration (an Event's wait under wait_for would take several, each reading the sockets dry)."""
        dt = self.dt
        floor = now + FLOOR * dt
        fallback = max(due + (FALLBACK if waiting else 1.0) * dt, floor)
        await self.clock.sleep_until(floor)
        if self._positions_at is None:
            loop = asyncio.get_running_loop()
            future = self._positions_in = loop.create_future()
            timer = loop.call_later(self.clock.wall(fallback - self.clock.now()),
                                    lambda: future.done() or future.set_result(False))
            try:
                if not await future:
                    return fallback
            finally:
                timer.cancel()
                self._positions_in = None
        return max(floor, min(self._positions_at, fallback))


class HeldSetpoints:
    """How long each formation tick's setpoints were held until the next one (vehicle time). The live safety
    filter checks a setpoint held for up to ``hold_steps`` periods (``formation.live``), as long as each vehicle's
    own setpoint timeout lets it fly one before its failsafe (the backup) takes over; a tick later than that (an
    overloaded machine at a high ``--time-scale``: up to 3.8 periods at 20x beside two busy processes) left the
    vehicles to their failsafe meanwhile. Late ticks are counted; the first is returned to be said."""

    def __init__(self, rate_hz: float, hold_steps: int):
        self.dt, self.hold_steps, self.last, self.longest_s, self.late = 1.0 / rate_hz, hold_steps, None, 0.0, 0
        self.late_at = -float("inf")              # the last late tick
        self.gap_s = 0.0                          # how long the last tick's predecessor was held

    def tick(self, now: float) -> float | None:
        """A formation tick at now: the gap since the previous one when it is the first late one, else None."""
        gap, self.last = now - (now if self.last is None else self.last), now
        self.gap_s = gap
        self.longest_s = max(self.longest_s, gap)
        if gap <= self.hold_steps * self.dt + 1e-9:
            return None
        self.late += 1
        self.late_at = now
        return gap if self.late == 1 else None


class HeldStill:
    """How long the safety filter has held each vehicle still (``safety.Report.held_still``: slower than
    ``safety.STILL_M_S`` and told to stay so), vehicle time. A vehicle held longer than ``note_s`` is returned once,
    to be said; it starts again when it moves."""

    def __init__(self, note_s: float = 3.0):
        self.note_s, self.since, self.noted, self.longest_s = note_s, {}, set(), {}

    def tick(self, t_s: float, sysids, held) -> list[tuple[int, float]]:
        """A formation tick at t_s: each vehicle's held_still flag (bool, as sysids) → (sysid, seconds held) of the
        vehicles held longer than note_s for the first time this hold."""
        out = []
        for s, h in zip(sysids, held):
            if not h:
                self.since.pop(s, None), self.noted.discard(s)
                continue
            held_s = t_s - self.since.setdefault(s, t_s)
            self.longest_s[s] = max(self.longest_s.get(s, 0.0), held_s)
            if held_s > self.note_s and s not in self.noted:
                self.noted.add(s)
                out.append((s, held_s))
        return out
