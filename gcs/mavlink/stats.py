"""Formation-loop timing for ``--stats FILE``: tick duration, lateness, telemetry-to-setpoint latency.

All in wall-clock seconds. One entry per formation tick (lists of floats) and one array per tick of the
fresh vehicles' latencies: from the receipt of each vehicle's newest GLOBAL_POSITION_INT to the end of
that tick's sends (an upper bound for every vehicle of the tick); ``newest_latency_s``: the same for each tick's
newest position only (the bridge's own part: the rest of a vehicle's latency is the wait for the swarm's
later positions); whether the tick was started by the telemetry (every awaited position in) or by the timer
fallback (gcs.mission). A tick is *late* when it starts more than ``late_fraction`` of the period after it was
due, or takes longer than the period. Nothing is kept unless ``--stats`` is given.
"""
import json

import numpy as np

LATE_FRACTION = 0.1


class Stats:
    def __init__(self, period_wall_s: float, late_fraction: float = LATE_FRACTION):
        self.period_s, self.late_s = period_wall_s, late_fraction * period_wall_s
        self.lateness, self.duration, self.latency, self.on_telemetry = [], [], [], []

    def tick(self, lateness_s: float, duration_s: float, latency_s=None, on_telemetry: bool = False) -> None:
        self.lateness.append(lateness_s)
        self.duration.append(duration_s)
        self.on_telemetry.append(bool(on_telemetry))
        if latency_s is not None and len(latency_s):
            self.latency.append(np.asarray(latency_s, dtype=float))

    def summary(self) -> dict:
        late = np.asarray(self.lateness)
        dur = np.asarray(self.duration)
        lat = np.concatenate(self.latency) if self.latency else np.zeros(0)
        newest = np.array([a.min() for a in self.latency])

        def pct(a, q):
            return float(np.percentile(a, q)) if len(a) else None

        n_late = int(np.count_nonzero((late > self.late_s) | (dur > self.period_s)))
        return {"ticks": len(late), "late_ticks": n_late, "late_fraction": n_late / len(late) if len(late) else None,
                "ticks_on_telemetry": sum(self.on_telemetry),
                "period_s": self.period_s, "late_threshold_s": self.late_s,
                "lateness_s": {"p50": pct(late, 50), "p99": pct(late, 99), "max": pct(late, 100)},
                "tick_duration_s": {"p50": pct(dur, 50), "p99": pct(dur, 99), "max": pct(dur, 100),
                                    "mean": float(dur.mean()) if len(dur) else None},
                "latency_s": {"p50": pct(lat, 50), "p99": pct(lat, 99), "max": pct(lat, 100), "samples": len(lat)},
                "newest_latency_s": {"p50": pct(newest, 50), "p99": pct(newest, 99), "max": pct(newest, 100)}}

    def write(self, path) -> None:
        with open(path, "w", encoding="utf-8") as f:
            json.dump(self.summary(), f, indent=2)
            f.write("\n")
