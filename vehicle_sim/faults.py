"""Faults, deterministic from the seed: packet loss and delay per direction, vehicles that fall silent,
vehicles that go deaf (report on, hear nothing), vehicles a pilot flies (their own course and speed, whatever
they are told), vehicles whose telemetry freezes, GPS glitches (the reported position jumps away, then back),
vehicles that never get a GPS fix (their boot stops short of it). Times are simulated seconds: of boot, or, with ``from_arming``, since each
vehicle first armed (so a fault lands at the same point of a mission however long the ground station took
to start)."""
from collections import deque
from dataclasses import dataclass, field

from typing import NamedTuple

import numpy as np

GLITCH_S = 1.0                 # a GPS glitch's default length


class Pilot(NamedTuple):
    """A pilot's window (simulated s) and what it flies: compass heading (deg) and speed (m/s), or None for
    both: the velocity the vehicle had when the pilot took over."""

    start_s: float
    end_s: float
    heading_deg: float | None = None
    speed_m_s: float | None = None


@dataclass(frozen=True)
class Faults:
    loss: float = 0.0                      # probability a packet is lost, each direction
    latency_s: float = 0.0
    jitter_s: float = 0.0                  # extra delay uniform in [0, jitter_s], order kept
    silent_s: dict = field(default_factory=dict)      # sysid → (start, end) it sends and hears nothing
    deaf_s: dict = field(default_factory=dict)        # sysid → (start, end) it hears nothing, reports on
    pilot: dict = field(default_factory=dict)         # sysid → Pilot: it flies its own command
    freeze_at_s: dict = field(default_factory=dict)   # sysid → time its telemetry values freeze
    glitch_s: dict = field(default_factory=dict)      # sysid → (start, end) of a GPS glitch
    glitch_m: float = 200.0                # how far the glitched position jumps (seeded direction)
    from_arming: bool = False              # the times above count from each vehicle's first arming
    no_fix: frozenset = frozenset()        # sysids that never get a GPS fix

    def __post_init__(self):
        if not 0.0 <= self.loss <= 1.0:
            raise ValueError(f"loss must be within [0, 1], got {self.loss}")
        if self.latency_s < 0 or self.jitter_s < 0:
            raise ValueError("latency and jitter must be >= 0")


def parse_event(text: str) -> tuple[int, float]:
    """``"3@120"`` → (sysid 3, at 120 s)."""
    sysid, _, at = text.partition("@")
    try:
        return int(sysid), float(at)
    except ValueError:
        raise ValueError(f"expected SYSID@SECONDS, got {text!r}") from None


def parse_window(text: str) -> tuple[int, float, float]:
    """``"3@120"`` → (3, 120, inf): from 120 s on; ``"3@120-150"`` → (3, 120, 150): back at 150 s."""
    sysid, _, span = text.partition("@")
    start, dash, end = span.partition("-")
    try:
        window = int(sysid), float(start), float(end) if dash else float("inf")
    except ValueError:
        raise ValueError(f"expected SYSID@START or SYSID@START-END, got {text!r}") from None
    if not window[2] > window[1]:
        raise ValueError(f"{text!r}: the end must come after the start")
    return window


def parse_pilot(text: str) -> tuple[int, Pilot]:
    """``"3@120-150:90,8"`` → (3, Pilot(120, 150, 90°, 8 m/s)); without ``:…`` the velocity it had at 120 s."""
    span, colon, command = text.partition(":")
    heading, comma, speed = command.partition(",")
    try:
        sysid, start, end = parse_window(span)
        if not colon:
            return sysid, Pilot(start, end)
        heading_deg, speed_m_s = float(heading), float(speed)
    except ValueError:
        raise ValueError(f"expected SYSID@START[-END][:HEADING_DEG,SPEED_M_S] (end after start), got {text!r}") \
            from None
    if not (comma and 0.0 <= heading_deg < 360.0 and speed_m_s >= 0.0):
        raise ValueError(f"{text!r}: the heading must be within [0, 360) degrees and the speed >= 0 m/s")
    return sysid, Pilot(start, end, heading_deg, speed_m_s)


class Channel:
    """One direction of one link: drops packets with probability ``loss`` and delays the rest in order."""

    def __init__(self, faults: Faults, rng: np.random.Generator):
        self.faults, self.rng = faults, rng
        self.queue = deque()         # (due sim time, payload, extra)
        self._last_due_s = 0.0
        self.dropped = 0

    @property
    def passthrough(self) -> bool:
        f = self.faults
        return f.loss == 0 and f.latency_s == 0 and f.jitter_s == 0

    def push(self, t_s: float, payload, extra=None) -> bool:
        """Queue payload sent at t_s; False if it was lost."""
        f = self.faults
        if f.loss > 0 and self.rng.random() < f.loss:
            self.dropped += 1
            return False
        delay = f.latency_s + (self.rng.uniform(0.0, f.jitter_s) if f.jitter_s > 0 else 0.0)
        self._last_due_s = max(self._last_due_s, t_s + delay)
        self.queue.append((self._last_due_s, payload, extra))
        return True

    def pop_due(self, t_s: float):
        while self.queue and self.queue[0][0] <= t_s:
            yield self.queue.popleft()[1:]

    @property
    def next_due_s(self) -> float:
        return self.queue[0][0] if self.queue else float("inf")
