"""A swarm on one telemetry radio: 10 copters through scenario 1 on one emulated 57.6 kbit/s SiK radio
(vehicle_sim --radio), the bridge fitting its traffic to it (--rate 4 --position-rate 2: docs/bridge.md, the link
budget). Judged from the ground truth over the whole flight; the vehicles' radios drop nothing, the ground's a few
frames in thousands at most; the positions the guidance used were young; what the bridge counted of the traffic
and of the radio is in metrics.json. The same copters at the bridge's 10 Hz defaults overflow the radio: frames
dropped, the ground radio's buffer near full, old positions."""
import json
import re
import signal
import time
from pathlib import Path

from bridge_harness import (assert_safe_and_complete, fly_faulted, free_port, start_bridge, start_sim, wait_exit,
                            wait_for_formation)

RADIO_BPS = 57600
VEHICLES = 10
FORMATION_WALL_S = 2.0            # of the formation at 10x before the interrupt


def test_ten_copters_on_one_57_6_kbit_radio(procs, tmp_path):
    r = fly_faulted(procs, tmp_path, sim_extra=("--radio", RADIO_BPS), from_arming=False, vehicles=VEHICLES,
                    speedup=10, bridge_extra=("--rate", "4", "--position-rate", "2"), timeout_s=240)
    assert_safe_and_complete(r, min_setpoints=400 * VEHICLES)
    sim_log = Path(procs.procs[0].log_path).read_text()
    # logged (WARNING) only when a buffer dropped: the vehicles' radios nothing (the downlink fits); the ground's a
    # few frames in thousands at most, of a burst after a stall of the loaded machine (1-3 in some runs; the
    # bridge's defaults drop about a thousand in 20 s, below)
    said = re.search(r"dropped (\d+) frames up, (\d+) down", sim_log)
    up, down = map(int, said.groups()) if said else (0, 0)
    assert down == 0 and up <= 0.001 * r["setpoints"], sim_log[-2000:]
    traffic = r["bridge"]["bridge"]["traffic"]
    radio = traffic["radios"]["0"]
    assert radio["reports"] > 50 and radio["rssi"] == 200        # RADIO_STATUS from 51/68, about one a second
    assert traffic["position_age_s"]["p50"] < 0.5, traffic
    per_vehicle = traffic["per_vehicle"].values()
    total_b_s = sum(v["up_b_s"] + v["down_b_s"] for v in per_vehicle)
    assert 0 < total_b_s < 5584, traffic                          # within what the medium carries in turns


def test_the_same_ten_copters_at_the_bridges_defaults_overflow_the_radio(procs, tmp_path):
    """Without the adaptation (10 Hz, positions at 10 Hz) the same 10 copters push more than the radio carries: its
    buffers drop frames and the positions the guidance flies on are old. Interrupted a few seconds into the
    formation, once that shows (the flight itself goes wherever the stale positions take it)."""
    port, run = free_port(), tmp_path / "run"
    sim, _ = start_sim(procs, "arducopter", ["--connect", f"udpin:127.0.0.1:{port}"], 10, tmp_path / "truth.csv",
                       vehicles=VEHICLES, extra=("--radio", RADIO_BPS))
    bridge = start_bridge(procs, [f"udpout:127.0.0.1:{port}"], "free-leader", 10, run, vehicles=VEHICLES,
                          extra=("--no-figure",))
    wait_for_formation(bridge, timeout_s=120)
    time.sleep(FORMATION_WALL_S)
    bridge.send_signal(signal.SIGINT)
    wait_exit(bridge, 60)
    sim.send_signal(signal.SIGTERM)
    wait_exit(sim, 20)
    sim_log = Path(sim.log_path).read_text()
    up, down = map(int, re.search(r"dropped (\d+) frames up, (\d+) down", sim_log).groups())
    traffic = json.loads((run / "metrics.json").read_text())["bridge"]["traffic"]
    assert up + down > 100, sim_log[-2000:]                       # the adapted flight: at most 2
    assert traffic["radios"]["0"]["lowest_txbuf"] < 20, traffic  # the ground radio said so, and was backed off
    ages = traffic["position_age_s"]
    assert ages["p50"] > 0.5 and ages["p90"] > 1.0, ages           # the adapted flight's p50: < 0.5 (0.27 measured)
