"""Simulated time: runs at most ``speedup`` times faster than the wall clock; time_boot_ms is simulated time.

As in ArduPilot SITL, ``speedup`` is a ceiling, not a promise: simulated time never advances more than
``max_step_s`` between two readings, so when the process is starved of CPU (a loaded machine) the vehicles'
time runs slower instead of jumping ahead, and no vehicle ever flies blind through a gap the ground
station could not see. ``lost_s`` says how much simulated time was given up that way.
"""
import time


class SimClock:
    def __init__(self, speedup: float = 1.0, max_step_s: float = float("inf"), wall=time.monotonic):
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        if not max_step_s > 0:
            raise ValueError(f"max_step_s must be > 0, got {max_step_s}")
        self.speedup, self.max_step_s = float(speedup), float(max_step_s)
        self._wall = wall
        self._wall0 = wall()
        self._last_s = 0.0
        self.lost_s = 0.0
        self.largest_stall_s = 0.0                 # the longest gap between two readings, simulated seconds

    def now_s(self) -> float:
        """Simulated seconds since boot: never more than max_step_s past the previous reading."""
        t = (self._wall() - self._wall0) * self.speedup
        gap = t - self._last_s
        self.largest_stall_s = max(self.largest_stall_s, gap)
        if gap > self.max_step_s:                  # starved: slow down rather than jump
            self._wall0 += (gap - self.max_step_s) / self.speedup
            self.lost_s += gap - self.max_step_s
            t = self._last_s + self.max_step_s
        self._last_s = max(self._last_s, t)
        return t

    def wall_s_until(self, sim_t_s: float) -> float:
        """Wall seconds from now until simulated time sim_t_s (≥ 0)."""
        return max(0.0, (sim_t_s - (self._wall() - self._wall0) * self.speedup) / self.speedup)
