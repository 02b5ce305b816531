"""ArduPlane and PX4 swarms, and one TCP link per vehicle (like SITL instances on 5760, 5770, …).

Same judgement and tolerances as test_bridge_arducopter (per scheme: arrival within 30 % free-leader,
20 % fixed-leader; d_mean within 35 % of the offline simulator flying the envelope the bridge flew, from the
simulator's ground truth), except the planes: five of them fly configs/fixed-wing.yaml (scenario 1 scaled for
12-20 m/s and ~13 °/s turns) on vehicle_sim's firmware-like ArduPlane (``--dynamics firmware``: GUIDED's
heading loop, the bank's lag, TECS), and their formation phase starts after a TAKEOFF-mode climb on the
initial headings at cruise speed (not from the seeded start), so their arrival time may differ by 35 %. The
planes fly at 10x: at 20x on a loaded 2-core machine the bridge's ticks came up to 3.8 periods apart (its log
says so) and two planes came to 44.8 m. Their arrival and d_mean are judged against the range of six offline
seeds (0-5), widened by the tolerances: one CI flight arrived at 592.7 s against seed 0's 438.0 s (+35.3 %),
while offline free-leader seeds span 377-471 s on the live rules and reached 617 s on the offline ones.
"""
from concurrent.futures import ProcessPoolExecutor

import pytest

from bridge_harness import ROOT, fly_and_judge, free_port, offline
from firmware_traces import plane_envelope
from gcs import scenario
from test_bridge_arducopter import LOITER, check_flight

PLANE_LOITER, PX4_LOITER = 12, (4 << 16) | (3 << 24)
FIXED_WING = ROOT / "configs" / "fixed-wing.yaml"


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["fixed-leader"])     # one plane flight (~65 s): the other schemes in benchmarks
def test_arduplane_swarm_flies_the_fixed_wing_scenario(procs, tmp_path, scheme):
    s = scenario.load(FIXED_WING)
    envelope = s.parameters.envelope.tighter(plane_envelope()).as_dict()
    firmware = ["--connect", f"udpin:127.0.0.1:{free_port()}", "--dynamics", "firmware"]
    with ProcessPoolExecutor(1) as pool:          # the offline seeds fly on the other core meanwhile
        seeds = pool.submit(offline, s, scheme, 5, envelope=envelope, seeds=range(6))
        code, log, live, _, modes, s = fly_and_judge(procs, tmp_path, "arduplane", scheme, speedup=10,
                                                     sim_links=firmware, config=FIXED_WING, vehicles=5,
                                                     timeout_s=200, offline_run=False)
        off, *spread = seeds.result()
    assert live["bridge"]["bridge"]["envelope"] == envelope       # the one the offline seeds flew
    check_flight(code, log, live, off, modes, s, hold_mode=PLANE_LOITER, arrival_tol=0.35, spread=spread)


@pytest.mark.slow
def test_px4_swarm_fixed_leader(procs, tmp_path):
    flight = fly_and_judge(procs, tmp_path, "px4", "fixed-leader", speedup=12, extra=("--setpoint-timeout", "2"))
    check_flight(*flight, hold_mode=PX4_LOITER)
    log = flight[1]
    assert all(f"vehicle {s}: COM_OF_LOSS_T set to 2 s" in log for s in range(1, 8)), log[-3000:]   # echoed


@pytest.mark.slow
def test_one_tcp_link_per_vehicle(procs, tmp_path):
    def connects(links):
        return [f"tcp:127.0.0.1:{link[-1][1]}" for link in links]
    check_flight(*fly_and_judge(procs, tmp_path, "arducopter", "free-leader", speedup=12, connects_for=connects,
                                sim_links=["--listen", "tcp", "--base-port", "0", "--dynamics", "paper"]),
                 hold_mode=LOITER)              # judged like offline: the vehicle the offline simulator flies
