"""``gcs-swarm replay`` on real flight logs: one live flight (vehicle_sim, MAVProxy relaying it, the bridge on
MAVProxy's --out, all real processes over loopback UDP) leaves two tlogs, the bridge's flight.tlog and
MAVProxy's own; both replay to metrics within 1 m of vehicle_sim's ground truth. The bridge's log, re-run from
its tick records, gives every setpoint it sent exactly; MAVProxy's (no records) is replayed best effort and
says so (the bridge flies with --no-predict, so its telemetry is most of the inputs)."""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from gcs import cli
from bridge_harness import (SCENARIO1, Processes, free_port, read_tlog, read_truth, start_bridge, start_sim,
                            wait_exit)

N, SPEEDUP = 5, 10


def _mavproxy():
    pytest.importorskip("MAVProxy")
    script = shutil.which("mavproxy.py", path=os.path.dirname(sys.executable) + os.pathsep + os.environ["PATH"])
    if script is None:
        pytest.skip("mavproxy.py not installed")
    return script


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    script = _mavproxy()
    tmp = tmp_path_factory.mktemp("replay_flight")
    procs = Processes(tmp)
    truth, run = tmp / "truth.csv", tmp / "run"
    sim_port, bridge_port = free_port(), free_port()
    try:
        # the paper's vehicle: this flight is for the replay (with the firmware copter and the stop backup a
        # copter once froze touching obstacle 1, 0.0 m clear, and the swarm never arrived: docs/bridge.md)
        start_sim(procs, "arducopter", ["--connect", f"udpin:127.0.0.1:{sim_port}", "--dynamics", "paper"], SPEEDUP,
                  truth, vehicles=N)
        mavproxy = subprocess.Popen(
            [sys.executable, script, f"--master=udpout:127.0.0.1:{sim_port}", f"--out=udpout:127.0.0.1:{bridge_port}",
             "--default-modules=link", "--streamrate=-1", "--daemon", f"--state-basedir={tmp}",
             f"--logfile={tmp / 'mavproxy.tlog'}"],
            stdin=subprocess.DEVNULL, stdout=open(tmp / "mavproxy.out", "w"), stderr=subprocess.STDOUT, cwd=tmp)
        procs.procs.append(mavproxy)
        bridge = start_bridge(procs, [f"udpin:127.0.0.1:{bridge_port}"], "free-leader", SPEEDUP, run, vehicles=N,
                              extra=("--no-predict", "--no-figure"))
        code = wait_exit(bridge, 120)
        assert code == 0, bridge.log_path.read_text()[-3000:]
    finally:
        procs.stop_all()                            # vehicle_sim flushes truth.csv, MAVProxy its tlog
    return tmp, run, truth


def replay(tmp, log, name, *extra):
    out = tmp / name
    assert cli.main(["replay", str(log), "--config", str(SCENARIO1), "--out", str(out), "--no-figure", *extra]) == 0
    return json.loads((out / "metrics.json").read_text())


DENSE_S = 0.2     # the log's positions at most this far apart (vehicle s): the truth between them is no surprise


def truth_over(truth, m, instants=None):
    """d_min and the smallest obstacle clearance in the ground truth over the replay's span (vehicle clock);
    with instants (vehicle s), at those times."""
    from gcs import scenario
    from gcs.study import metrics
    t, pos = read_truth(truth)
    start, end = m["replay"]["time_boot_s"]
    if instants is None:
        pos = pos[(t >= start) & (t <= end)]
    else:                                           # linear between the truth's rows
        pos = np.stack([[np.interp(instants, t, pos[:, i, c]) for c in (0, 1)] for i in range(pos.shape[1])])
        pos = pos.transpose(2, 0, 1)
    o = scenario.load(SCENARIO1).obstacle_arrays
    return np.nanmin(metrics.pair_extremes(pos)[0]), metrics.obstacle_clearance(pos, o.center_m, o.radius_m).min()


def check_against_truth(m, truth, log):
    """The issue's bar: d_min and clearance within 1 m of the truth's. vehicle_sim samples every vehicle at
    once, so the truth at the logged samples' instants is what the log can tell (1 m of it, always); the
    whole truth is, where the log's positions are dense (a CPU-starved simulator, or a ground station asking
    for slower streams, leaves gaps in which a close approach is never reported)."""
    sampled = np.array([msg.time_boot_ms * 1e-3 for _, msg in read_tlog(log, ["GLOBAL_POSITION_INT"])
                        if msg.get_srcSystem() == 1])
    start, end = m["replay"]["time_boot_s"]
    inside = sampled[(sampled >= start) & (sampled <= end)]
    gap = float(np.diff(inside).max())
    got = (m["d_min"], m["min_obstacle_clearance_m"])
    at_samples, whole = truth_over(truth, m, inside), truth_over(truth, m)
    print({"replay": got, "truth at the samples": at_samples, "truth": whole, "largest gap s": gap})
    assert np.abs(np.subtract(got, at_samples)).max() <= 1.0
    if gap <= DENSE_S:
        assert np.abs(np.subtract(got, whole)).max() <= 1.0
    assert m["vehicles"] == N and m["arrived"]
    # the rules the replay finds broken are the ones the truth breaks (clear of the 1 m the frames allow)
    broken = m["replay"]["violations"]
    for rule, margin in (("separation", at_samples[0] - m["d_safety_m"]), ("obstacle_entry", at_samples[1])):
        if abs(margin) > 1.0:
            assert (broken[rule]["ticks"] > 0) == (margin < 0), (rule, margin, broken)


@pytest.mark.slow
def test_replay_of_the_bridge_log_matches_truth_and_recomputes_its_setpoints(flight):
    tmp, run, truth = flight
    m = replay(tmp, run / "flight.tlog", "replay_bridge", "--no-predict")
    check_against_truth(m, truth, run / "flight.tlog")
    sp = m["replay"]["setpoints"]
    bridge_ticks = len(np.genfromtxt(run / "trajectory.csv", delimiter=",", skip_header=1, usecols=0)) // N
    print(sp)
    assert m["replay"]["ticks"] == "tick records" and sp["exact"]
    # a tick sends nothing when it sees the arrival (the last) or every vehicle stale (a starved simulator)
    assert 0 <= bridge_ticks - 1 - sp["ticks"] <= 0.01 * bridge_ticks
    assert sp["compared"] >= N * sp["ticks"] * 0.95           # a vehicle stale at a tick gets no setpoint
    assert sp["differ"] == 0, sp["first_differing"]
    rows = (tmp / "replay_bridge" / "trajectory.csv").read_text().splitlines()
    assert rows[0] == "t,id,x,y,psi,v,role,neighbors" and len(rows) == 1 + N * (sp["ticks"] + 1)


@pytest.mark.slow
def test_a_tlog_written_by_mavproxy_replays(flight, capsys):
    tmp, run, truth = flight
    log = tmp / "mavproxy.tlog"
    assert log.stat().st_size > 0
    m = replay(tmp, log, "replay_mavproxy", "--no-predict")
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith("replay: best effort (no tick records")
    check_against_truth(m, truth, log)
    sp = m["replay"]["setpoints"]
    print(sp)
    # MAVProxy logs the vehicles' messages as it relays them, a little before the bridge read them: at many
    # ticks the telemetry the replay guides from is the bridge's, and so are the setpoints. The live safety
    # filter, whose pick among its candidates jumps with its input, acts often early in the formation: 65 % of
    # the setpoints equal in a run on the idle machine, 39 % in one during the full suite (77 % when it checked
    # one period): at least a quarter must be
    assert m["replay"]["ticks"] == "bridge setpoints" and sp["ticks"] > 0
    assert sp["differ"] <= 0.75 * sp["compared"], sp
