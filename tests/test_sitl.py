"""The bridge flies real ArduPilot (SITL) from power-on: 5 ArduCopter instances through scenario 1 and 3
ArduPlane instances through configs/fixed-wing.yaml (free leader), the bridge started together with them and,
separately, 10 s before them (their TCP ports not listening yet). Judged from an independent recorder on each
instance's second serial port (tests/sitl.py), as the vehicle_sim flights are: exit 0, arrival, separation
above d_safety (planes: up to arrival, after which they circle their LOITER points), no obstacle entered.

Skipped where SITL is not installed (CI has none): tests/sitl.py says where it is looked for; the README
("Flying ArduPilot SITL") how to build it."""
import time

import pytest

from bridge_harness import ROOT, judge, start_bridge, wait_exit
from sitl import Sitl, free_base_port, sitl_binary, urls

SPEEDUP = 5
CASES = {"arducopter": (ROOT / "configs" / "scenario1.yaml", 5), "arduplane": (ROOT / "configs" / "fixed-wing.yaml", 3)}


@pytest.mark.slow
@pytest.mark.parametrize("bridge_first_s", [0.0, 10.0], ids=["together", "bridge-first"])
@pytest.mark.parametrize("flavour", sorted(CASES))
def test_the_bridge_flies_sitl_from_power_on(procs, tmp_path, flavour, bridge_first_s):
    binary, why = sitl_binary(flavour)
    if binary is None:
        pytest.skip(why)
    from gcs import scenario
    config, n = CASES[flavour]
    s = scenario.load(config)
    run, truth, base = tmp_path / "run", tmp_path / "truth.csv", free_base_port(n)

    def bridge():
        return start_bridge(procs, urls(base, n), "free-leader", SPEEDUP, run, vehicles=n, config=config,
                            extra=("--wait", "300", "--no-figure"))
    sitl = None
    try:
        if bridge_first_s:
            gcs = bridge()
            time.sleep(bridge_first_s / SPEEDUP)
            sitl = Sitl(flavour, s, n, 0, SPEEDUP, tmp_path, base)
        else:
            sitl = Sitl(flavour, s, n, 0, SPEEDUP, tmp_path, base)
            gcs = bridge()
        sitl.record(truth)
        code = wait_exit(gcs, 900)
    finally:
        if sitl is not None:
            sitl.stop()
    log = gcs.log_path.read_text()
    live = judge(truth, run, s)
    print({k: live[k] for k in ("t_arrival", "d_min", "d_min_whole", "clearance", "d_mean")})
    assert code == 0, log[-3000:]
    assert "Traceback" not in log
    assert live["t_arrival"] is not None
    assert live["d_min" if flavour == "arduplane" else "d_min_whole"] > s.parameters.d_safety_m, live
    assert live["clearance"] > 0.0, live
