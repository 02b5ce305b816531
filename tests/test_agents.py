"""One guidance agent per aircraft (gcs-swarm agent) over the swarm bus, as separate OS processes: vehicle_sim
``--listen tcp`` (one TCP port per vehicle), one agent per vehicle with no bus flag (they find each other by
Zenoh's scouting), and ``gcs-swarm watch`` recording from the bus. Judged from vehicle_sim's ground truth.

Two faulted flights on configs/short.yaml (about 40 s of formation) carry the fault cases between them:
- fixed-leader at 30 % loss on the bus: the leader's agent SIGKILLed mid-flight (its vehicle brakes on its
  own guided timeout, another leads, the rest arrive) and one of two watchers SIGKILLed (nothing changes);
- free-leader: an agent SIGKILLed mid-flight and restarted, which rejoins the formation and arrives.
"""
import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from bridge_harness import (ENV, ROOT, Processes, assert_reproduced, judge, read_truth, start_agent, start_swarm,
                            wait_exit)
from conftest import needs_bus
from gcs import scenario
from gcs.live import swarmbus

SHORT = ROOT / "configs" / "short.yaml"
SPEEDUP = 8
REJOIN_SPEEDUP = 4                # a restarted agent's Python takes seconds to start: the course must outlast them
N = 5
D_SAFETY_M = 10.0


def wait_for_line(p, text, timeout_s=90.0) -> float:
    """Wall time the process's log first shows text."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if text in p.log_path.read_text():
            return time.monotonic()
        assert p.poll() is None, p.log_path.read_text()[-3000:]
        time.sleep(0.05)
    raise AssertionError(f"no {text!r} within {timeout_s} s:\n{p.log_path.read_text()[-3000:]}")


def speeds_after(truth_csv, sysid, boot_s):
    t, pos = read_truth(truth_csv)
    k = t >= boot_s
    v = np.linalg.norm(np.diff(pos[:, sysid - 1], axis=0), axis=-1) / np.diff(t)
    return t[1:][k[1:]] - boot_s, v[k[1:]]


def test_a_state_survives_the_bus_encoding_and_garbage_is_dropped():
    st = swarmbus.State(3, "formation", 1.7e9, 12.5, (10.0, -4.25), 10.0, 1.0, 5.5, 1.7e9 - 3, (1.0, 2.0), 9.0, (1, 2),
                        True, -0.2, False, None)
    back = swarmbus.decode(swarmbus.encode(st), {1, 2, 3})
    assert back.id == 3 and back.position_m == (10.0, -4.25) and back.neighbours == (1, 2) and back.leader
    env = swarmbus.State(2, "ready", 1.7e9, 1.0, (0.0, 0.0), 10.0, 0.0, 0.0, envelope=(2.0, 12.0, 1.0, math.inf, 3.0))
    assert swarmbus.decode(swarmbus.encode(env), {2}).envelope == (2.0, 12.0, 1.0, math.inf, 3.0)
    for garbage in (b"", b"\xff\x00", b"[]", b'{"id": 3}', swarmbus.encode(st._replace(id=9)),
                    swarmbus.encode(st).replace(b'"h":1.0', b'"h":NaN'), swarmbus.encode(st._replace(phase="x")),
                    swarmbus.encode(st).replace(b'"p":[10.0,-4.25]', b'"p":[1]')):
        assert swarmbus.decode(garbage, {1, 2, 3}) is None, garbage


@needs_bus
@pytest.mark.slow
def test_fixed_leader_over_a_lossy_bus_survives_its_leaders_agent_and_a_watcher_killed(tmp_path):
    procs, truth, s = Processes(tmp_path), tmp_path / "truth.csv", scenario.load(SHORT)
    try:
        _, agents, watchers, _ = start_swarm(procs, tmp_path, SHORT, "fixed-leader", SPEEDUP, N, ("A", "B"),
                                             ["--bus-loss", 0.3])
        started = wait_for_line(agents[2], "formation phase")
        time.sleep(max(0.0, started + 8.0 / SPEEDUP - time.monotonic()))     # 8 s into the formation
        agents[1].send_signal(signal.SIGKILL)
        watchers[0].send_signal(signal.SIGKILL)
        killed_wall = time.monotonic()
        codes = {k: wait_exit(p, 120) for k, p in agents.items() if k != 1}
        assert wait_exit(watchers[1], 30) == 0, watchers[1].log_path.read_text()[-2000:]
    finally:
        procs.stop_all()
    assert set(codes.values()) == {0}, codes
    j = judge(truth, tmp_path / "watchB", s, arrival_ids=range(2, N + 1), unreachable={1: (0.0, math.inf)})
    kill_boot = j["t0"] + 8.0 + (killed_wall - started - 8.0 / SPEEDUP) * SPEEDUP
    print(f"\nfixed-leader, leader killed: t_arrival {j['t_arrival']} d_min {j['d_min']:.1f} clearance "
          f"{j['clearance']:.1f}; killed at boot ~{kill_boot:.1f}")
    assert j["t_arrival"] is not None and j["t_arrival"] < s.arrival.time_limit_s
    assert j["d_min"] >= D_SAFETY_M and j["clearance"] >= 0.0
    assert_reproduced(tmp_path / "agent2" / "flight.tlog", tmp_path / "replay2", SHORT)   # its own log, its own vehicle
    # its vehicle flew its last setpoint for GUID_TIMEOUT (0.2 s, as its agent set it), then braked to a hover
    # (about 2 s from 10 m/s; the kill's instant known to ~1 s of vehicle time here, and 2 s more for the brake's
    # tail)
    after, v = speeds_after(truth, 1, kill_boot)
    assert v[after > 1.0 + 0.2 + 2.0 + 2.0].max() < 0.5, v
    # another vehicle led once vehicle 1 fell silent
    rows = np.genfromtxt(tmp_path / "watchB" / "trajectory.csv", delimiter=",", skip_header=1, dtype=str)
    late = rows[rows[:, 0].astype(float) > kill_boot - j["t0"] + 3.0]
    leaders = set(late[late[:, 6] == "leader", 1].astype(int))
    assert leaders and 1 not in leaders, leaders


@needs_bus
@pytest.mark.slow
def test_a_killed_agent_restarted_mid_flight_rejoins_and_the_swarm_arrives(tmp_path):
    procs, truth, s = Processes(tmp_path), tmp_path / "truth.csv", scenario.load(SHORT)
    try:
        links, agents, (watcher,), name = start_swarm(procs, tmp_path, SHORT, "free-leader", REJOIN_SPEEDUP, N)
        wait_for_line(agents[3], "formation phase")
        agents[3].send_signal(signal.SIGKILL)
        agents[3].wait(timeout=10)
        again = start_agent(procs, tmp_path, links, 3, SHORT, "free-leader", name, REJOIN_SPEEDUP, N, tag="again")
        codes = {k: wait_exit(p, 120) for k, p in {**agents, 3: again}.items()}
        assert wait_exit(watcher, 30) == 0, watcher.log_path.read_text()[-2000:]
    finally:
        procs.stop_all()
    log = again.log_path.read_text()
    assert "attaching without take-off" in log and "joining the formation started by another agent" in log, log[-3000:]
    assert set(codes.values()) == {0}, codes
    for k in (1, 2, 4, 5):                       # each agent's --log: the swarm as it heard it, a truthful last line
        m = json.loads((tmp_path / f"agent{k}" / "metrics.json").read_text())
        assert m["arrived"] and m["agent"]["exit_code"] == 0 and m["agent"]["vehicle_id"] == k, m
        assert (tmp_path / f"agent{k}" / "trajectory.csv").stat().st_size > 0
        last = agents[k].log_path.read_text().strip().splitlines()[-1]
        assert last.startswith("gcs-swarm: exit 0: arrived at t = ") and "rules kept (d_min" in last, last
    j = judge(truth, tmp_path / "watch", s, unreachable={3: (0.0, math.inf)})
    print(f"\nfree-leader, agent 3 restarted: t_arrival {j['t_arrival']} d_min {j['d_min']:.1f} "
          f"clearance {j['clearance']:.1f}")
    assert j["t_arrival"] is not None and j["d_min"] >= D_SAFETY_M and j["clearance"] >= 0.0


@needs_bus
@pytest.mark.parametrize("argv", [
    ["agent", "--connect", "tcp:127.0.0.1:1", "--id", "9", "--vehicles", "7", "--config", str(SHORT)],
    ["agent", "--connect", "tcp:127.0.0.1:1", "--bus-loss", "1.5", "--config", str(SHORT)],
    ["agent", "--connect", "tcp:127.0.0.1:1", "--sysids", "1,2", "--config", str(SHORT)],
    ["watch", "--config", str(SHORT), "--rate", "0"],
])
def test_bad_agent_and_watch_options_exit_2_before_any_link_opens(argv, capsys):
    from gcs import cli
    assert cli.main(argv) == 2
    assert "error:" in capsys.readouterr().err


@needs_bus
def test_a_watch_that_hears_nobody_waits_in_wall_seconds_and_says_so_in_one_line(tmp_path):
    """Nothing on the bus: the agents' processes are still starting, which takes wall time whatever the
    vehicles' speed-up; the watch ends at --wait, one line, exit 1, nothing written."""
    p = subprocess.run([sys.executable, "-m", "gcs", "watch", "--config", str(SHORT), "--vehicles", "3",
                        "--swarm-name", f"nobody-{tmp_path.name}", "--time-scale", "100", "--silence", "1",
                        "--wait", "2", "--log", str(tmp_path / "w"), "--plain"],
                       capture_output=True, text=True, timeout=60, env=ENV, cwd=tmp_path)
    assert p.returncode == 1, p.stdout + p.stderr
    assert p.stdout.strip().splitlines()[-1] == ("gcs-swarm watch: exit 1: no formation heard (nothing heard "
                                                 "within 2 s); nothing written"), p.stdout
    assert "Traceback" not in p.stderr and not (tmp_path / "w").exists()
