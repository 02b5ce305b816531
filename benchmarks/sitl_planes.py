"""Planes on real firmware against vehicle_sim's (docs/bridge.md, "From power-on"): the bridge flies 3 ArduPlane
SITL instances through configs/fixed-wing.yaml from power-on (tests/sitl.py: they need building, README), and
vehicle_sim's firmware-like plane (`--dynamics firmware`) through the same course, start and scheme. Each
flight is judged from its ground truth (SITL: a recorder on each instance's SERIAL1): exit code, arrival,
smallest separation up to arrival, smallest obstacle clearance, d_mean, and ``stalled_s``, the longest a
plane went without getting 100 m closer to the target before the arrival (a follower left circling).

    ARDUPILOT_SITL_DIR=/path/to/sitl PYTHONPATH=. python benchmarks/sitl_planes.py [--flights free-leader:0 …]
"""
import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from bridge_harness import ROOT, Processes, fly_faulted, read_truth  # noqa: E402
from sitl import fly  # noqa: E402

CONFIG = ROOT / "configs" / "fixed-wing.yaml"
N = 3
PROGRESS_M = 100.0
SPEEDUP = 5                      # both at SITL's: the bridge's loop no busier for one than for the other


def stalled_s(r) -> float:
    """The longest stretch of the formation, before arrival, in which some plane got no PROGRESS_M closer to the
    target."""
    t, pos = read_truth(r["truth"])
    end = r["t0"] + (r["t_arrival"] if r["t_arrival"] is not None else np.inf)
    keep = (t >= r["t0"]) & (t <= end)
    t, pos = t[keep], pos[keep]
    target = np.asarray(r["scenario"].target.position_m, float)
    worst = 0.0
    for d in np.linalg.norm(pos - target, axis=-1).T:                   # each plane's distance to the target
        for i in range(0, len(t), 10):
            later = np.flatnonzero(d[i:] < d[i] - PROGRESS_M)
            if len(later) == 0:                                         # within PROGRESS_M of its closest
                break
            worst = max(worst, float(t[i + later[0]] - t[i]))
    return worst


def summary(source, scheme, seed, r):
    return {"source": source, "scheme": scheme, "seed": seed, "code": r["code"], "t_arrival": r["t_arrival"],
            "d_min_m": round(r["d_min"], 1), "clearance_m": round(r["clearance"], 1), "d_mean_m": round(r["d_mean"], 1),
            "stalled_s": round(stalled_s(r), 1)}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--flights", nargs="+", default=["free-leader:0", "fixed-leader:0", "free-leader:1"],
                   metavar="SCHEME:SEED")
    p.add_argument("--only", choices=("sitl", "vehicle_sim"))
    a = p.parse_args()
    for flight in a.flights:
        scheme, _, seed = flight.partition(":")
        for source in ("sitl", "vehicle_sim"):
            if a.only not in (None, source):
                continue
            tmp = Path(tempfile.mkdtemp())
            procs = Processes(tmp)
            try:
                if source == "sitl":
                    r = fly(procs, tmp, "arduplane", CONFIG, N, scheme, int(seed), speedup=SPEEDUP)
                else:
                    r = fly_faulted(procs, tmp, flavour="arduplane", config=CONFIG, vehicles=N, scheme=scheme,
                                    seed=int(seed), speedup=SPEEDUP, from_arming=False, timeout_s=900,
                                    sim_extra=["--dynamics", "firmware"])
            finally:
                procs.stop_all()
            print(json.dumps(summary(source, scheme, int(seed), r)), flush=True)


if __name__ == "__main__":
    main()
