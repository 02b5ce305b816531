"""Faults in flight (issue items 1–7): vehicle_sim and gcs-swarm as separate processes over loopback, 5 copters,
scenario 1, free-leader unless named, 20× speed. Each run is judged from the simulator's ground truth over the
whole flight (d_min > d_safety, no vehicle in an obstacle), the mission completes (exit 0, the centroid of the
vehicles still reachable at the target), and every setpoint the bridge sent (its flight.tlog) is finite and
within the limits. Fault times count from each vehicle's first arming (``--faults-from-arming``): the
formation phase starts ~20 s after it and lasts ~150 s; each test checks, from the boot time the simulator
logged for the fault, that the fault fell inside it.
Numbers over repeated runs: docs/reliability.md; the stalled-ground and deaf-vehicle flights take their seed
from ``RUN_INDEX`` (benchmarks/reliability.py sets it), so that repeated runs fly further starts.
"""
import os
import signal
import time

import numpy as np
import pytest

from bridge_harness import (ROOT, assert_reproduced, assert_safe_and_complete, fly_faulted, free_port, read_tlog,
                            start_sim, stalls, vehicle_modes, wait_exit, wait_for_formation)

LOITER, GUIDED = 5, 4
HOLD = {"arducopter": LOITER, "px4": (4 << 16) | (3 << 24)}      # LOITER, AUTO.LOITER
FAULT_AT_S = 60.0                 # after arming
SEED = int(os.environ.get("RUN_INDEX", "0"))


def roles(run, sysid):
    """(formation t, role) of one vehicle from the bridge's trajectory.csv; "stale" for a row without a setpoint
    (the run contract writes it as a follower without neighbours, which a commanded vehicle never is)."""
    out = []
    with open(run / "trajectory.csv") as f:
        next(f)
        for line in f:
            cells = line.rstrip("\n").split(",")
            if int(cells[1]) == sysid:
                out.append((float(cells[0]), "stale" if cells[6] == "follower" and not cells[7] else cells[6]))
    return out


def in_formation(r, boot_s):
    return r["t0"] < boot_s < r["t0"] + r["t_arrival"]


@pytest.mark.slow
@pytest.mark.parametrize("fault", [
    pytest.param(["--loss", "0.3"], id="loss30"),
    pytest.param(["--latency", "0.1", "--jitter", "0.05"], id="latency100-jitter50"),
])
def test_link_faults_both_directions_keep_the_swarm_safe(procs, tmp_path, fault):
    r = fly_faulted(procs, tmp_path, sim_extra=fault)
    assert_safe_and_complete(r)
    assert r["modes"] == {i: LOITER for i in range(1, 6)}
    assert_reproduced(r["run"] / "flight.tlog", tmp_path / "replay")


@pytest.mark.slow
def test_silent_follower_is_avoided_where_it_may_be_and_the_rest_arrive(procs, tmp_path):
    r = fly_faulted(procs, tmp_path, sim_extra=["--silent", f"5@{FAULT_AT_S}"], arrival_ids={1, 2, 3, 4})
    assert_reproduced(r["run"] / "flight.tlog", tmp_path / "replay")
    assert_safe_and_complete(r)
    assert in_formation(r, r["events"][5, "silent"])
    history = roles(r["run"], 5)
    t_fault = r["events"][5, "silent"] - r["t0"]
    before = [role for t, role in history if t_fault - 3 < t < t_fault]
    assert before and set(before) == {"follower"}, before        # it was a follower when it fell silent
    assert {role for t, role in history if t > t_fault + 3} == {"stale"}
    assert {s: m for s, m in r["modes"].items() if s != 5} == {i: LOITER for i in range(1, 5)}


@pytest.mark.slow
def test_frozen_telemetry_is_detected_and_the_vehicle_told_to_hold(procs, tmp_path):
    r = fly_faulted(procs, tmp_path, sim_extra=["--freeze", f"4@{FAULT_AT_S}"], arrival_ids={1, 2, 3, 5})
    assert_safe_and_complete(r)
    assert in_formation(r, r["events"][4, "frozen"])
    assert "vehicle 4: telemetry frozen" in r["log"]
    tlog = read_tlog(r["run"] / "flight.tlog", ["GLOBAL_POSITION_INT", "SET_POSITION_TARGET_LOCAL_NED"])
    frozen_in = [ts for ts, m in tlog if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 4
                 and m.time_boot_ms >= r["events"][4, "frozen"] * 1000]
    # the first sample at or after the freeze is genuine; from the second on the values repeat
    detected = frozen_in[1]
    late = [m for ts, m in tlog if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and m.target_system == 4
            and ts > detected + 5e4]                             # + half a tick of wall time at 20×
    assert late and all(m.vx == 0.0 and m.vy == 0.0 for m in late), "vehicle 4 not told to hold after it froze"
    truth = np.genfromtxt(r["truth"], delimiter=",", skip_header=1, usecols=(0, 1, 5))
    mine = truth[truth[:, 1] == 4]
    assert (mine[mine[:, 0] > r["events"][4, "frozen"] + 10.0, 2] < 0.5).all()     # and it holds


@pytest.mark.slow
def test_silent_vehicle_comes_back_and_rejoins_the_mesh(procs, tmp_path):
    # silent ≈ 10-35 s into the formation, before the swarm reaches the first obstacle: silenced later, a copter
    # may fly on into it until its guided timeout and be found deep inside when heard again (a CI run: 22 m)
    start, end = 20.0, 45.0
    r = fly_faulted(procs, tmp_path, sim_extra=["--silent", f"5@{start}-{end}"])
    assert_safe_and_complete(r)
    silent, heard = r["events"][5, "silent"], r["events"][5, "heard"]
    assert in_formation(r, silent) and in_formation(r, heard)
    history = roles(r["run"], 5)
    assert "stale" in {role for t, role in history if silent - r["t0"] < t < heard - r["t0"]}
    assert {role for t, role in history if t > heard - r["t0"] + 3} <= {"leader", "follower"}
    assert r["modes"] == {i: LOITER for i in range(1, 6)}


@pytest.mark.slow
def test_fixed_leader_falls_silent_and_vehicle_2_takes_over(procs, tmp_path):
    r = fly_faulted(procs, tmp_path, scheme="fixed-leader", sim_extra=["--silent", f"1@{FAULT_AT_S}"],
                    arrival_ids={2, 3, 4, 5}, timeout_s=200)
    assert_safe_and_complete(r)
    assert in_formation(r, r["events"][1, "silent"])
    t_fault = r["events"][1, "silent"] - r["t0"]
    assert {role for t, role in roles(r["run"], 2) if t > t_fault + 3} == {"leader"}


STALLS_S = (0.5, 1.0, 3.0)        # vehicle time: a stalled ground, the bridge SIGSTOPped for this long at 20x


@pytest.mark.slow
@pytest.mark.parametrize("flavour", ["arducopter", "px4"])
def test_a_stalled_bridge_leaves_the_copters_to_their_timeout_and_keeps_the_rules(procs, tmp_path, flavour):
    """A machine too slow for its --time-scale, or a ground that stalls: the bridge stopped (SIGSTOP) for 0.5,
    1 and 3 s of vehicle time in the formation. Each copter flies its last setpoint until its own timeout, which
    the bridge set to the hold its safety filter checks (two periods), then brakes: the filter's backup
    (ArduCopter GUID_TIMEOUT, in GUIDED; PX4 COM_OF_LOSS_T, then Hold, COM_OBL_RC_ACT 5, and the bridge puts it
    back in OFFBOARD). The rules hold by the truth; the flight goes on; the log says it once and the summary
    and metrics.json count it (as the bridge's clock saw it: paced by the telemetry's backlog, it sees less of
    the stall than the vehicles)."""
    r = fly_faulted(procs, tmp_path, during=stalls(STALLS_S, 20), flavour=flavour, seed=SEED)
    assert_safe_and_complete(r)
    assert r["log"].count("between two formation ticks") == 1, r["log"][-3000:]
    bridge = r["bridge"]["bridge"]
    assert bridge["late_ticks"] >= 1 and bridge["setpoint_held_max_s"] > 0.2, bridge
    assert "late formation ticks: " in r["log"].splitlines()[-1], r["log"][-500:]
    assert len(r["brakes"]) == 5 and all(braked - last < 0.45 for last, braked in r["brakes"].values()), r["brakes"]
    assert r["modes"] == {i: HOLD[flavour] for i in range(1, 6)}
    if flavour == "px4":
        # each held in the stalls and flew OFFBOARD again; the bridge put back those it saw in Hold (a 0.5 s
        # stall may end before a 1 Hz heartbeat tells of it), the first time on the screen, and counted them
        assert all(f"vehicle {i}: setpoints again at" in r["sim_log"] for i in range(1, 6)), r["sim_log"][-3000:]
        regained = bridge["guided_regained"]
        assert regained and r["log"].count(": holding, back to OFFBOARD") == len(regained), regained
        print("regained:", regained, "holds:", r["sim_log"].count("(COM_OF_LOSS_T): holds at"))


@pytest.mark.slow
def test_killed_bridge_restarts_and_attaches_to_the_airborne_swarm(procs, tmp_path):
    def kill_and_restart(sim, bridge, url, start):
        wait_for_formation(bridge)
        # ≈ 10 s of formation flight, the swarm still far from the obstacles: killed later, a copter flying its
        # last setpoint blind until GUID_TIMEOUT, then braking, may enter one, which no ground station undoes
        time.sleep(0.5)
        bridge.send_signal(signal.SIGKILL)
        wait_exit(bridge, 10)
        time.sleep(1.0)                                          # ≈ 20 s alone: GUID_TIMEOUT brakes them
        assert vehicle_modes(url, list(range(1, 6)), timeout_s=5.0) == {i: GUIDED for i in range(1, 6)}
        (bridge.log_path).rename(bridge.log_path.with_suffix(".first"))
        return start()

    r = fly_faulted(procs, tmp_path, during=kill_and_restart, killed=True)
    assert_safe_and_complete(r, min_setpoints=300)
    # meanwhile each held by its own failsafe: GUID_TIMEOUT, which the bridge set to two periods (the firmware's
    # default is 3 s), after the last setpoint it braked to a hover
    timeout_s = 0.2
    assert sorted(r["brakes"]) == [1, 2, 3, 4, 5], r["brakes"]
    assert all(timeout_s <= braked - last < timeout_s + 0.5 and braked < r["t0"]
               for last, braked in r["brakes"].values()), r["brakes"]
    assert r["log"].count("attaching without take-off") == 5
    sent = read_tlog(r["run"] / "flight.tlog", ["COMMAND_LONG", "COMMAND_INT"])
    commands = {m.command for _, m in sent if m.get_srcSystem() == 254}
    assert not commands & {400, 22}, commands                    # never armed nor took off again
    assert r["modes"] == {i: LOITER for i in range(1, 6)}


@pytest.mark.slow
def test_a_deaf_vehicle_is_found_avoided_and_told_to_hold(procs, tmp_path):
    """Vehicle 4 goes deaf mid-formation (reports on, hears nothing: it flies its last setpoint until
    GUID_TIMEOUT, then hovers): the bridge finds it by its motion, says so once, avoids it as a vehicle nobody
    steers and tells it to hold; the others keep d_safety from it and from each other by the truth and arrive;
    metrics.json counts it to the end (another found meanwhile, as a neighbour dodging it may be on a busy host, has
    obeyed again by then)."""
    r = fly_faulted(procs, tmp_path, speedup=10, timeout_s=300, arrival_ids={1, 2, 3, 5},
                    sim_extra=["--deaf", f"4@{FAULT_AT_S}"], seed=SEED)
    assert_safe_and_complete(r)
    assert r["log"].count("vehicle 4: flies ") == 1 and "uncontrolled" in r["log"], r["log"][-3000:]
    spans = r["bridge"]["bridge"]["uncontrolled"]
    assert spans["4"][-1][1] is None and all(s[-1][1] is not None for k, s in spans.items() if k != "4"), spans


@pytest.mark.slow
def test_a_formation_tick_that_keeps_failing_holds_every_vehicle_and_stops(procs, tmp_path):
    """A defect in the tick (tests/failing_tick.py: from_telemetry raises from its 60th call, in the formation):
    its traceback logged once, and ten failures in a row stop the mission, every vehicle told to hold (LOITER),
    exit 1 naming it; before, the bridge logged a traceback every tick for good while each vehicle flew its last
    setpoint."""
    port, short = free_port(), ROOT / "configs" / "short.yaml"
    start_sim(procs, "arducopter", ["--connect", f"udpin:127.0.0.1:{port}"], 20, tmp_path / "truth.csv", vehicles=3,
              config=short)
    bridge = procs.start("gcs_swarm", ["tests.failing_tick", 60, "--connect", f"udpout:127.0.0.1:{port}",
                                       "--config", short, "--scheme", "free-leader", "--vehicles", 3,
                                       "--log", tmp_path / "run", "--time-scale", 20, "--plain", "--no-figure"])
    code = wait_exit(bridge, 120)
    log = bridge.log_path.read_text()
    assert code == 1, log[-3000:]
    assert "formation phase" in log and log.count("Traceback") == 1, log[-3000:]
    assert "stopped: the formation tick failed 10 times in a row (ValueError: a defect)" in log, log[-3000:]
    assert vehicle_modes(f"udpout:127.0.0.1:{port}", [1, 2, 3]) == {i: LOITER for i in (1, 2, 3)}
