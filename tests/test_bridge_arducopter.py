"""Live flights of 7 ArduCopter-like vehicles (vehicle_sim) through scenario 1, one UDP link, every scheme.

Judged from the simulator's ground truth (truth.csv), not the bridge's belief. Tolerances against the
offline simulator for the same seed (honest: the live swarm starts from a hover at 0 m/s after a take-off,
the offline one at 5 m/s; telemetry is sampled at 10 Hz and setpoints act one tick late):
arrival time within 15 % (measured: free-leader +6 %), d_mean within 8 m (measured < 1 m).
"""
import pytest

from bridge_harness import Processes, fly_and_judge

HOLD = 5                     # ArduCopter LOITER
ARRIVAL_REL_TOL, D_MEAN_TOL_M = 0.15, 8.0


@pytest.fixture
def procs(tmp_path):
    p = Processes(tmp_path)
    yield p
    p.stop_all()


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["free-leader", "fixed-leader", "no-leader"])
def test_arducopter_swarm_arrives_safely_like_offline(procs, tmp_path, scheme):
    code, log, live, off, modes, s = fly_and_judge(procs, tmp_path, "arducopter", scheme, speedup=12)
    assert code == 0, log[-3000:]
    assert live["t_arrival"] is not None, "no arrival in the ground truth"
    assert live["d_min"] > s.parameters.d_safety_m
    assert live["clearance"] > 0.0, "a vehicle entered an obstacle"
    assert modes == {i: HOLD for i in range(1, 8)}
    assert abs(live["t_arrival"] - off["t_arrival_s"]) <= ARRIVAL_REL_TOL * off["t_arrival_s"], (live, off)
    assert abs(live["d_mean"] - off["d_mean"]) <= D_MEAN_TOL_M, (live["d_mean"], off["d_mean"])
