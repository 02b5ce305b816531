"""A lossy link from the first packet (issue 14): whole missions, launch included, with vehicle_sim's faults
from boot (not ``--faults-from-arming``), every flavour once: 30 % packet loss each way (ArduCopter, PX4); 200 ms
latency each way with 10 % loss each way (ArduPlane; one flight for both, to keep the suite short). 5 vehicles on the short course
(configs/short.yaml: one obstacle, a target 300 m away, 10 m altitude), 20× speed, the schemes taken in
turn. Judged from vehicle_sim's ground truth over the whole flight (d_min > d_safety, for planes up to
arrival as in test_bridge_flavours; no obstacle entered; the swarm at the target; every vehicle in its hold
mode after), and from the bridge: exit 0, no vehicle left out, its last line saying it arrived with the
rules kept.

Each case flies its own seed; ``RUN_INDEX`` (set by benchmarks/recorded_runs.py) moves every case to further
seeds, so that benchmarks/reliability.py measures many (docs/reliability.md).
"""
import os

import pytest

from bridge_harness import ROOT, assert_safe_and_complete, fly_faulted

SHORT = ROOT / "configs" / "short.yaml"
FAULTS = {"loss30": ["--loss", "0.3"], "latency200-loss10": ["--latency", "0.2", "--loss", "0.1"]}
FLAVOURS = ["arducopter", "arduplane", "px4"]
SCHEMES = ["free-leader", "fixed-leader", "no-leader"]
HOLD = {"arducopter": 5, "arduplane": 12, "px4": (4 << 16) | (3 << 24)}       # LOITER, LOITER, AUTO.LOITER
N = 5
# After arrival a plane circles its LOITER point (WP_LOITER_RAD, 60 m by default) on its own: on this short
# course a trailing plane's circle can reach back into the obstacle (the truth judges clearance to the end).
PLANE_LOITER_RADIUS_M = 30
# On a loaded machine vehicle_sim stalls: one run's longest gap was 7.8 simulated s (0.4 s of wall time at 20×),
# and the bridge, whose clock runs on at full scale while nothing is heard, took it for a lost link (5 s).
LINK_TIMEOUT = ["--link-timeout", "10"]
ALL = [(flavour, fault) for flavour in FLAVOURS for fault in FAULTS]      # each case's seed and scheme: its place
CASES = [("arducopter", "loss30"), ("arduplane", "latency200-loss10"), ("px4", "loss30")]   # each flavour once


def last_line(log: str) -> str:
    return [line for line in log.splitlines() if line.startswith("gcs-swarm: exit")][-1]


@pytest.mark.slow
@pytest.mark.parametrize("flavour,fault", CASES, ids=[f"{f}-{x}" for f, x in CASES])
def test_whole_mission_over_a_faulty_link_from_the_first_packet(procs, tmp_path, flavour, fault):
    k = ALL.index((flavour, fault))
    seed = k + len(ALL) * int(os.environ.get("RUN_INDEX", "0"))
    # the planes fly vehicle_sim's paper dynamics: this course is scenario 1's (d_safety 10 m, one 20 m obstacle),
    # far too small for ArduPlane's real 22 m/s cruise and 13 °/s turns (on it: 2.6 m apart, 18.8 m into the
    # obstacle); the firmware-like plane flies configs/fixed-wing.yaml (benchmarks/live_matrix.py)
    loiter = (["--param", f"WP_LOITER_RAD={PLANE_LOITER_RADIUS_M}", "--dynamics", "paper"] if flavour == "arduplane"
              else [])
    r = fly_faulted(procs, tmp_path, sim_extra=FAULTS[fault] + loiter, from_arming=False,
                    bridge_extra=LINK_TIMEOUT,
                    flavour=flavour, config=SHORT, scheme=SCHEMES[k % len(SCHEMES)], vehicles=N, seed=seed,
                    timeout_s=120)
    plane = flavour == "arduplane"
    assert_safe_and_complete(r, min_setpoints=0 if plane else 300, separation_until_arrival=plane)
    assert r["bridge"]["bridge"]["left_out"] == {}, r["log"][-3000:]
    assert r["modes"] == {i: HOLD[flavour] for i in range(1, N + 1)}
    line = last_line(r["log"])
    assert line.startswith("gcs-swarm: exit 0: arrived at t = ") and "rules kept" in line, line


@pytest.mark.slow
def test_a_vehicle_never_heard_is_left_out_and_the_others_fly_the_mission(procs, tmp_path):
    """Vehicle 4 is silent from boot (seed 0 puts it at the back of the start, so that nobody flies over it
    on the ground: the truth is 2-D): after --wait (which covers the others' boot, 41.5 s) the formation flies
    without it."""
    r = fly_faulted(procs, tmp_path, sim_extra=["--loss", "0.1", "--silent", "4@0"],
                    bridge_extra=["--wait", "60", *LINK_TIMEOUT], from_arming=False, config=SHORT, vehicles=N, seed=0, arrival_ids={1, 2, 3, 5}, timeout_s=120)
    assert_safe_and_complete(r, min_setpoints=300)
    assert r["bridge"]["bridge"]["sysids"] == [1, 2, 3, 5] and "4" in r["bridge"]["bridge"]["left_out"]
    assert r["modes"] == {i: HOLD["arducopter"] for i in (1, 2, 3, 5)}
    line = last_line(r["log"])
    assert line.startswith("gcs-swarm: exit 0: arrived at t = ") and "left out: 4" in line, line


@pytest.mark.slow
def test_copters_that_disarm_before_their_take_off_are_armed_again(procs, tmp_path):
    """DISARM_DELAY 1 s (ArduCopter's default is 10) over 30 % loss and 100 ms latency each way: an arm whose ACK
    is lost, resent and answered takes the take-off past the delay, so copters disarm on the ground; the launch,
    following their state, arms them again until each climbs."""
    r = fly_faulted(procs, tmp_path, sim_extra=["--loss", "0.3", "--latency", "0.1", "--param", "DISARM_DELAY=1"],
                    bridge_extra=LINK_TIMEOUT, from_arming=False, config=SHORT, vehicles=N, seed=1, timeout_s=150)
    assert_safe_and_complete(r, min_setpoints=300)
    assert r["bridge"]["bridge"]["left_out"] == {} and r["modes"] == {i: HOLD["arducopter"] for i in range(1, N + 1)}
    print("auto-disarmed on the ground:", r["log"].count(": Auto disarmed"))


@pytest.mark.slow
def test_a_px4_out_of_offboard_while_silent_is_put_back_and_all_arrive(procs, tmp_path):
    """Vehicle 3 falls silent 25 s after arming for 5 s (in the formation phase): no setpoint reaches it, so at
    COM_OF_LOSS_T (set at preflight) its offboard failsafe holds it (COM_OBL_RC_ACT 5: AUTO.LOITER). Heard again,
    its loss was the silence's, not a pilot's: the bridge streams it the stop setpoint and puts it back in
    OFFBOARD; it rejoins and all five arrive."""
    r = fly_faulted(procs, tmp_path, flavour="px4", sim_extra=["--silent", "3@25-30"], bridge_extra=LINK_TIMEOUT,
                    config=SHORT, vehicles=N, seed=2, timeout_s=150)
    assert_safe_and_complete(r, min_setpoints=300)
    assert r["t0"] < r["events"][3, "heard"] < r["t0"] + r["t_arrival"], (r["t0"], r["events"])
    assert "vehicle 3: offboard lost after " in r["log"], r["log"][-3000:]
    assert r["bridge"]["bridge"]["guided_regained"].get("3", 0) >= 1
    assert "vehicle 3: setpoints again at" in r["sim_log"] and r["modes"][3] == HOLD["px4"]
