"""``gcs-swarm`` with a defect in its formation tick: from_telemetry raises from its Kth call on.

    python -m tests.failing_tick K [gcs-swarm arguments]

For test_bridge_faults: a tick that keeps failing must hold every vehicle and stop the mission, not leave
each flying its last setpoint (a plane for ever)."""
import runpy
import sys

from gcs.study import formation

FAIL_FROM = int(sys.argv.pop(1))
real, calls = formation.from_telemetry, 0


def failing(*args, **kwargs):
    global calls
    calls += 1
    if calls >= FAIL_FROM:
        raise ValueError("a defect")
    return real(*args, **kwargs)


formation.from_telemetry = failing
sys.argv[0] = "gcs"
runpy.run_module("gcs", run_name="__main__", alter_sys=True)
