"""Live flights of 7 ArduCopter-like vehicles (vehicle_sim) through scenario 1, one UDP link, every scheme.

Judged from the simulator's ground truth (truth.csv), not the bridge's belief: the swarm arrives; d_min >
d_safety from boot to arrival; no vehicle inside an obstacle; every vehicle reports LOITER afterwards (read
from the simulator by a separate connection). Tolerances against the offline simulator for the same seed,
honest about what differs (the live swarm starts from a hover at 0 m/s after its take-off, the offline one
at 5 m/s; telemetry is sampled at 10 Hz and a setpoint acts about one tick late): arrival time within 15 %,
d_mean within 25 %. The d_mean band is wide because the leader/follower switching and the obstacle splits
are discontinuous: repeated live runs of the same seed gave d_mean 57–77 m (offline 74.1 m) and arrival
122–136 s (offline 127.4 s). Measured values: docs/bridge.md.
"""
import pytest

from bridge_harness import Processes, fly_and_judge

LOITER = 5
ARRIVAL_REL_TOL, D_MEAN_REL_TOL = 0.15, 0.25


@pytest.fixture
def procs(tmp_path):
    p = Processes(tmp_path)
    yield p
    p.stop_all()


def check_flight(code, log, live, off, modes, s, hold_mode):
    print(f"\nlive t_arrival {live['t_arrival']} d_mean {live['d_mean']:.1f} d_min {live['d_min']:.1f} "
          f"clearance {live['clearance']:.1f} | offline {off['t_arrival_s']} {off['d_mean']:.1f} {off['d_min']:.1f}")
    assert code == 0, log[-3000:]
    assert live["t_arrival"] is not None, "no arrival in the ground truth"
    assert live["d_min"] > s.parameters.d_safety_m
    assert live["clearance"] > 0.0, "a vehicle entered an obstacle"
    assert modes == {i: hold_mode for i in range(1, 8)}
    assert abs(live["t_arrival"] - off["t_arrival_s"]) <= ARRIVAL_REL_TOL * off["t_arrival_s"], (live, off)
    assert abs(live["d_mean"] - off["d_mean"]) <= D_MEAN_REL_TOL * off["d_mean"], (live["d_mean"], off["d_mean"])


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["free-leader", "fixed-leader", "no-leader"])
def test_arducopter_swarm_arrives_safely_like_offline(procs, tmp_path, scheme):
    check_flight(*fly_and_judge(procs, tmp_path, "arducopter", scheme, speedup=12), hold_mode=LOITER)
