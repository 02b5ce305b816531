"""A swarm on one telemetry radio: 10 copters through scenario 1 on one emulated 57.6 kbit/s SiK radio
(vehicle_sim --radio), the bridge fitting its traffic to it (--rate 4 --position-rate 2: docs/bridge.md, the link
budget). Judged from the ground truth over the whole flight; the radio drops at most a frame or two; the positions the guidance
used were young; what the bridge counted of the traffic and of the radio is in metrics.json."""
import re
from pathlib import Path

from bridge_harness import assert_safe_and_complete, fly_faulted

RADIO_BPS = 57600
VEHICLES = 10


def test_ten_copters_on_one_57_6_kbit_radio(procs, tmp_path):
    r = fly_faulted(procs, tmp_path, sim_extra=("--radio", RADIO_BPS), from_arming=False, vehicles=VEHICLES,
                    speedup=10, bridge_extra=("--rate", "4", "--position-rate", "2"), timeout_s=240)
    assert_safe_and_complete(r, min_setpoints=400 * VEHICLES)
    sim_log = Path(procs.procs[0].log_path).read_text()
    # logged (WARNING) only when a buffer dropped: at most a frame or two of the ground's, after a stall's burst
    dropped = [int(n) for n in re.findall(r"dropped (\d+) frames up, (\d+) down", sim_log) for n in n]
    assert sum(dropped) <= 2, sim_log[-2000:]
    traffic = r["bridge"]["bridge"]["traffic"]
    radio = traffic["radios"]["0"]
    assert radio["reports"] > 50 and radio["rssi"] == 200        # RADIO_STATUS from 51/68, about one a second
    assert traffic["position_age_s"]["p50"] < 0.5, traffic
    per_vehicle = traffic["per_vehicle"].values()
    total_b_s = sum(v["up_b_s"] + v["down_b_s"] for v in per_vehicle)
    assert 0 < total_b_s < 5584, traffic                          # within what the medium carries in turns
