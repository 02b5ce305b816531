"""Telemetry-to-setpoint latency over loopback: vehicle_sim (5 copters at 5×) sends every position in one
burst per period; the bridge's formation tick follows the burst (gcs.mission) instead of a timer of its own
phase. Judged from the bridge's ``--stats``: most ticks are started by the telemetry (the structural property:
a free-running timer starts none). The latency itself is wall-clock time, which a loaded machine stretches at
will: it is printed, and measured in benchmarks/bridge_capacity.py (docs/performance.md), not asserted."""
import json
import signal
import time

import pytest

from bridge_harness import free_port, start_bridge, start_sim, wait_exit, wait_for_formation

SPEEDUP, N = 5, 5


@pytest.mark.slow
def test_formation_tick_follows_the_telemetry_burst(procs, tmp_path):
    port = free_port()
    sim, _ = start_sim(procs, "arducopter", ["--connect", f"udpin:127.0.0.1:{port}"], SPEEDUP,
                       tmp_path / "truth.csv", vehicles=N, extra=("--boot-s", "1"))
    stats = tmp_path / "stats.json"
    bridge = start_bridge(procs, [f"udpout:127.0.0.1:{port}"], "free-leader", SPEEDUP, tmp_path / "run", vehicles=N,
                          extra=("--no-figure", "--stats", stats))
    wait_for_formation(bridge, 60)
    time.sleep(3.0)                                            # 15 s of formation flight: ~150 ticks
    bridge.send_signal(signal.SIGTERM)
    wait_exit(bridge, 60)
    s = json.loads(stats.read_text())
    print("\n", {k: s.get(k) for k in ("ticks", "ticks_on_telemetry", "late_ticks", "latency_s")})
    assert s["ticks"] >= 50, s
    assert s.get("ticks_on_telemetry", 0) >= 0.5 * s["ticks"], s
