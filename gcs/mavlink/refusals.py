"""Frames refused for what they claim (an implausible fix, a foreign source): counted per vehicle and logged
once per burst, so that a flood of forgeries is visible in the log without filling it."""
import logging
import math

log = logging.getLogger(__name__)
BURST_GAP_S = 5.0              # this long without a refusal ends a burst


class Refusals:
    """``add(sysid, now, reason)``: count it; log it if it starts a burst (none for BURST_GAP_S before)."""

    def __init__(self, what: str, gap_s: float = BURST_GAP_S):
        self.what, self.gap_s = what, gap_s
        self.counts: dict[int, int] = {}
        self._last: dict[int, float] = {}

    def add(self, sysid: int, now: float, reason: str) -> None:
        n = self.counts[sysid] = self.counts.get(sysid, 0) + 1
        if now - self._last.get(sysid, -math.inf) > self.gap_s:
            log.warning("vehicle %d: %s refused: %s (%d so far; more within %g s are counted, not logged)",
                        sysid, self.what, reason, n, self.gap_s)
        self._last[sysid] = now
