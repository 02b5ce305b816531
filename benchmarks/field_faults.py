"""Field faults over many seeds and every flavour: a pytest file outside the CI suite, run by
benchmarks/reliability.py, which sets RUN_INDEX (each run's seed) and prints the table of docs/reliability.md:

    PYTHONPATH=. python benchmarks/reliability.py --runs 10 --tests benchmarks/field_faults.py > faults.md
    PYTHONPATH=. python benchmarks/reliability.py --runs 3 \
        --tests "benchmarks/field_faults.py::test_field_fault_keeps_the_rules[arduplane-stall]"

Five vehicles, free leader, vehicle_sim's default firmware-like dynamics; copters and PX4 through scenario 1 at
20×, planes through configs/fixed-wing.yaml at 10×. Each flight is judged from vehicle_sim's truth as the CI's
fault tests judge theirs (``assert_safe_and_complete``: d_min > d_safety, for planes up to arrival; no obstacle
entered by a vehicle the bridge could command; arrival; every setpoint finite and within limits):
- stall: the bridge SIGSTOPped in the formation for 0.5, 1 and 3 s of vehicle time;
- deaf: vehicle 4 deaf (reports on, hears nothing) from the formation on, for good;
- pilot: vehicle 4 flown by its pilot from then on, keeping the velocity it had, for 30 s;
- silent: vehicle 4 silent from then on, for good (a plane flies on where nobody sees it).
"""
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from bridge_harness import assert_safe_and_complete, fly_faulted, stalls  # noqa: E402
from conftest import procs  # noqa: E402,F401

SEED = int(os.environ.get("RUN_INDEX", "0"))
FLAVOURS = ("arducopter", "px4", "arduplane")
# after the first arming: in the formation phase (copters form ~20 s after it, planes ~40 s)
FAULT_AT_S = {"arducopter": 60.0, "px4": 60.0, "arduplane": 90.0}
FAULTS = {"stall": (), "deaf": ("--deaf", "4@{at}"), "pilot": ("--pilot", "4@{at}-{end}"),
          "silent": ("--silent", "4@{at}")}
CASES = [(flavour, fault) for flavour in FLAVOURS for fault in FAULTS]


@pytest.mark.parametrize("flavour,fault", CASES, ids=[f"{f}-{x}" for f, x in CASES])
def test_field_fault_keeps_the_rules(procs, tmp_path, flavour, fault):  # noqa: F811
    plane = flavour == "arduplane"
    speedup = 10 if plane else 20
    at = FAULT_AT_S[flavour]
    sim_extra = [arg.format(at=at, end=at + 30) for arg in FAULTS[fault]]
    r = fly_faulted(procs, tmp_path, flavour=flavour, speedup=speedup, seed=SEED, timeout_s=400 if plane else 200,
                    config=ROOT / "configs" / ("fixed-wing.yaml" if plane else "scenario1.yaml"),
                    sim_extra=sim_extra, during=stalls((0.5, 1.0, 3.0), speedup) if fault == "stall" else None,
                    arrival_ids={1, 2, 3, 5} if fault in ("deaf", "silent") else None)
    assert_safe_and_complete(r, min_setpoints=0 if plane else 300, separation_until_arrival=plane)
