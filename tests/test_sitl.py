"""The bridge flies real ArduPilot (SITL) from power-on: 5 ArduCopter instances through scenario 1 and 3
ArduPlane instances through configs/fixed-wing.yaml (free leader), the bridge started together with them and,
separately, 10 s before them (their TCP ports not listening yet). Judged from an independent recorder on each
instance's second serial port (tests/sitl.py), as the vehicle_sim flights are: exit 0, arrival, separation
above d_safety (planes: up to arrival, after which they circle their LOITER points), no obstacle entered.

Skipped where SITL is not installed (CI has none): tests/sitl.py says where it is looked for; the README
("Flying ArduPilot SITL") how to build it."""
import pytest

from bridge_harness import ROOT
from sitl import fly, sitl_binary

CASES = {"arducopter": (ROOT / "configs" / "scenario1.yaml", 5), "arduplane": (ROOT / "configs" / "fixed-wing.yaml", 3)}


@pytest.mark.slow
@pytest.mark.parametrize("bridge_first_s", [0.0, 10.0], ids=["together", "bridge-first"])
@pytest.mark.parametrize("flavour", sorted(CASES))
def test_the_bridge_flies_sitl_from_power_on(procs, tmp_path, flavour, bridge_first_s):
    binary, why = sitl_binary(flavour)
    if binary is None:
        pytest.skip(why)
    config, n = CASES[flavour]
    r = fly(procs, tmp_path, flavour, config, n, bridge_first_s=bridge_first_s)
    print({k: r[k] for k in ("code", "t_arrival", "d_min", "d_min_whole", "clearance", "d_mean")})
    assert r["code"] == 0, r["log"][-3000:]
    assert "Traceback" not in r["log"]
    assert r["t_arrival"] is not None
    assert r["d_min" if flavour == "arduplane" else "d_min_whole"] > r["scenario"].parameters.d_safety_m, r
    assert r["clearance"] > 0.0, r
