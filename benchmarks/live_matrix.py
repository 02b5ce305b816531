"""The live flights of issue 15's "Done when", as a pytest file outside the CI suite (run by
benchmarks/live_vs_offline.py --matrix): ArduCopter through scenarios 1–4 × the three schemes (N = 7), ArduPlane
through configs/fixed-wing.yaml (N = 5, free and fixed leader), PX4 through scenario 1 (N = 7, the three
schemes), on vehicle_sim's firmware-like vehicle (its default; a multirotor swarm flies the stop backup). Each flight is recorded (``bridge_harness.record_run``) and judged from vehicle_sim's truth.csv:
0 separation violations and 0 obstacle entries; the arrival and d_mean beside the offline run are recorded,
not asserted.
"""
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from bridge_harness import fly_and_judge, free_port, record_run  # noqa: E402
from conftest import procs  # noqa: E402,F401

SCHEMES = ["free-leader", "fixed-leader", "no-leader"]
FLIGHTS = ([("arducopter", f"scenario{k}", scheme, 7) for k in range(1, 5) for scheme in SCHEMES]
           + [("arduplane", "fixed-wing", scheme, 5) for scheme in SCHEMES[:2]]
           + [("px4", "scenario1", scheme, 7) for scheme in SCHEMES])


@pytest.mark.parametrize("flavour,config,scheme,n", FLIGHTS, ids=["-".join(map(str, f)) for f in FLIGHTS])
def test_live_flight_is_safe(procs, tmp_path, flavour, config, scheme, n):  # noqa: F811
    plane = flavour == "arduplane"
    sim = ["--connect", f"udpin:127.0.0.1:{free_port()}"]
    path = ROOT / "configs" / f"{config}.yaml"
    code, log, live, off, _, s = fly_and_judge(procs, tmp_path, flavour, scheme, speedup=10 if plane else 12,
                                               sim_links=sim, config=path, vehicles=n,
                                               timeout_s=300 if plane else 200)
    record_run({"code": code, "t_arrival": live["t_arrival"], "d_mean": live["d_mean"], "d_min": live["d_min"],
                "clearance": live["clearance"], "offline_t_arrival": off["t_arrival_s"], "offline_d_mean": off["d_mean"],
                "offline_d_min": off["d_min"], "d_safety": s.parameters.d_safety_m})
    assert live["d_min"] > s.parameters.d_safety_m, live["d_min"]
    assert live["clearance"] > 0.0, live["clearance"]
