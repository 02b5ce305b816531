"""Simulated time: runs ``speedup`` times faster than the wall clock; time_boot_ms is simulated time."""
import time


class SimClock:
    def __init__(self, speedup: float = 1.0, wall=time.monotonic):
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self.speedup = float(speedup)
        self._wall = wall
        self._wall0 = wall()

    def now_s(self) -> float:
        """Simulated seconds since boot."""
        return (self._wall() - self._wall0) * self.speedup

    def wall_s_until(self, sim_t_s: float) -> float:
        """Wall seconds from now until simulated time sim_t_s (≥ 0)."""
        return max(0.0, (sim_t_s - self.now_s()) / self.speedup)
