"""ArduPlane and PX4 swarms, and one TCP link per vehicle (like SITL instances on 5760, 5770, …).

Same judgement and tolerances as test_bridge_arducopter (per scheme: arrival within 30 % free-leader,
20 % fixed-leader; d_mean within 35 % of the offline simulator flying the envelope the bridge flew, from the
simulator's ground truth), except the planes: five of them fly configs/fixed-wing.yaml (scenario 1 scaled for
12-20 m/s and ~13 °/s turns), and their formation phase starts after a TAKEOFF-mode climb on the initial
headings at cruise speed (not from the seeded start), so their arrival time may differ by 25 %.
"""
import pytest

from bridge_harness import ROOT, fly_and_judge
from test_bridge_arducopter import LOITER, check_flight

PLANE_LOITER, PX4_LOITER = 12, (4 << 16) | (3 << 24)
FIXED_WING = ROOT / "configs" / "fixed-wing.yaml"


@pytest.mark.slow
@pytest.mark.xfail(strict=False, reason="issue 15, not yet safe: live planes on fixed-wing.yaml entered obstacle 3 "
                   "(9.7 m, 22 m, 57 m in three runs) while offline the same flights keep 5.0-5.2 m clear "
                   "(docs/bridge.md, issue 15's flights); the bridge's exit 3 reports it")
@pytest.mark.parametrize("scheme", ["free-leader", "fixed-leader"])
def test_arduplane_swarm_flies_the_fixed_wing_scenario(procs, tmp_path, scheme):
    check_flight(*fly_and_judge(procs, tmp_path, "arduplane", scheme, speedup=20, config=FIXED_WING, vehicles=5,
                                timeout_s=200), hold_mode=PLANE_LOITER, arrival_tol=0.25)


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
                                sim_links=["--listen", "tcp", "--base-port", "0"]), hold_mode=LOITER)
