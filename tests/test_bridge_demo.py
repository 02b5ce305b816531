"""``gcs-swarm demo`` as the README runs it: the bundled simulator and the bridge, 7 copters through the
embedded scenario 1 with the free-leader scheme; exit 0 and a complete run directory with its figure, an
earlier demo's outputs in it removed first; its flight.tlog reads in mavlogdump, and replays every setpoint sent
exactly (numpy held to its baseline SIMD), explains a tick (--at) and refuses another scenario."""
import json
import subprocess
import sys

import pytest

from bridge_harness import ENV, ROOT, assert_reproduced, replay_log
from gcs.study import replay_html


@pytest.mark.slow
def test_demo_flies_writes_the_run_directory_and_its_log_replays_every_setpoint(tmp_path):
    out = tmp_path / "demo"
    (out / "agent3").mkdir(parents=True)             # an earlier demo --agents' outputs, and a file of the user's
    for old in ("metrics.json", "truth.csv", "agent3.log", "agent3/metrics.json", "notes.txt"):
        (out / old).write_text("old\n")
    p = subprocess.Popen([sys.executable, "-m", "gcs", "demo", "--log", str(out), "--plain", "--speedup", "12"],
                         cwd=tmp_path, env=ENV, stdout=open(tmp_path / "demo.out", "w"), stderr=subprocess.STDOUT)
    try:
        code = p.wait(timeout=150)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    log = (tmp_path / "demo.out").read_text()
    assert code == 0, log[-3000:]
    outputs = ("flight.tlog", "trajectory.csv", "metrics.json", "scenario.yaml", "trajectories.png", "truth.csv") + (
        ("replay.html",) if replay_html.missing() is None else ())          # replay.html: the html extra
    for name in outputs:
        assert (out / name).stat().st_size > 0, name
    assert not (out / "agent3.log").exists() and not (out / "agent3").exists()
    assert (out / "notes.txt").read_text() == "old\n"
    last = log.strip().splitlines()[-1]
    assert last.startswith("demo: exit 0;") and all(name in last for name in outputs), last
    m = json.loads((out / "metrics.json").read_text())
    assert m["arrived"] and m["d_min"] > m["d_safety_m"] and m["scheme"] == "free-leader"
    assert "vehicle 1" in log and "arrived" in log
    assert "without signing" not in log                      # loopback
    assert log.count("PreArm: Need Position Estimate") == 1, log  # the swarm boots together: said once
    tlog = out / "flight.tlog"
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", str(tlog)], capture_output=True,
                          text=True, timeout=60, cwd=ROOT)
    # the flight recorder's TUNNEL messages: every message still reads in mavlogdump
    assert dump.returncode == 0 and "HEARTBEAT" in dump.stdout and "TUNNEL" in dump.stdout
    assert "BAD_DATA" not in dump.stdout
    # numpy on its baseline SIMD (no AVX2/FMA3 code paths) at the replay: the same setpoints to the bit
    stdout = assert_reproduced(tlog, tmp_path / "replay", extra=("--at", 68.6),
                               env={"NPY_DISABLE_CPU_FEATURES": "X86_V3"})
    at = stdout[stdout.index("\ntick "):]
    assert at.count("\nvehicle ") == 7 and at.count("safety filter: ") == 7 and "neighbours: " in at, at
    assert "reproduced" in at and "DIFFERS" not in at, at
    code, last, _ = replay_log(tlog, tmp_path / "wrong", ROOT / "configs" / "scenario3.yaml")
    assert code == 2 and "not this scenario's flight (--config)" in last, last


def test_the_demo_agents_last_lines_name_every_file_with_each_agents_as_one_pattern(tmp_path):
    from gcs.live import demo
    for name in ("metrics.json", "truth.csv", "vehicle_sim.log", "notes.txt", "agent.log", "agent2x.log"):
        (tmp_path / name).write_text("x\n")
    for n in (1, 2, 3, 5):
        (tmp_path / f"agent{n}.log").write_text("x\n")
        (tmp_path / f"agent{n}").mkdir()
        for name in ("agent.json", "flight.tlog") + (("metrics.json",) if n != 3 else ()):
            (tmp_path / f"agent{n}" / name).write_text("x\n")
    assert demo.listing(tmp_path).splitlines() == [
        f"in {tmp_path}/:",
        "  agent.log, agent2x.log, metrics.json, notes.txt, truth.csv, vehicle_sim.log",
        "  agentN.log, N = 1-3, 5: each agent's screen",
        "  agentN/, N = 1-3, 5: agent.json, flight.tlog, metrics.json (N = 1-2, 5)"]
    demo.clear(tmp_path)
    assert demo.listing(tmp_path) == f"in {tmp_path}/: agent.log, agent2x.log, notes.txt"


def test_demo_radio_flies_at_the_rates_that_fit_one_radio_unless_told_otherwise():
    import argparse
    from gcs.live import demo
    p = argparse.ArgumentParser()
    demo.add_arguments(p)
    assert demo.rates(p.parse_args([])) == (10.0, None)                       # the bridge's: positions at 10 Hz
    assert demo.rates(p.parse_args(["--radio", "57600"])) == (4.0, 2.0)      # a copter's setpoint every tick
    assert demo.rates(p.parse_args(["--radio", "57600", "--flavour", "arduplane"])) == (10.0, 5.0)
    assert demo.rates(p.parse_args(["--radio", "57600", "--rate", "6"])) == (6.0, None)
    assert demo.rates(p.parse_args(["--radio", "57600", "--position-rate", "3"])) == (4.0, 3.0)
