"""The slow-drift spoof (docs/reliability.md): a fake that flies within the envelope, which the plausibility
gate cannot refuse. No signing; the forger sits on the path (tests/spoofing.py: SpoofingRelay) and drifts one
vehicle's reported position away at DRIFT m/s (toward the north-west, from its first report), two ways:

- inject: its forgeries go beside the real reports (300 datagrams/s), each just after the last real one;
- rewrite: it replaces the real reports it forwards (a router that rewrites what passes through it).

Each run flies scenario 1 with 5 copters at 20× and is judged from vehicle_sim's ground truth: smallest
separation and obstacle clearance, the mission's outcome, and how far the bridge's view of any vehicle got from
where it truly was.

    PYTHONPATH=. python benchmarks/spoofing.py --runs 2 [--drift 3] > drift.jsonl
"""
import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from bridge_harness import Processes  # noqa: E402
from spoofing import fly_spoofed, view_against_truth  # noqa: E402

DRIFTED = 3


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=2)
    p.add_argument("--drift", type=float, default=3.0, help="m/s")
    a = p.parse_args()
    for mode in ("inject", "rewrite"):
        for seed in range(a.runs):
            tmp = Path(tempfile.mkdtemp())
            procs = Processes(tmp)
            try:
                r, relay = fly_spoofed(procs, tmp, seed=seed, drift_m_s=a.drift, drifted=[DRIFTED],
                                       rewrite=mode == "rewrite")
            finally:
                procs.stop_all()
            step, jump, off = view_against_truth(r)
            bridge = r["bridge"]["bridge"]
            print(json.dumps({"mode": mode, "seed": seed, "drift_m_s": a.drift, "forged": relay.sent["positions"],
                              "code": r["code"], "reason": bridge.get("reason", ""), "t_arrival": r["t_arrival"],
                              "d_min_m": round(r["d_min_whole"], 1), "clearance_m": round(r["clearance"], 1),
                              "off_truth_m": round(off, 1), "jump_m": round(jump, 1),
                              "implausible_fixes": bridge["implausible_fixes"]}), flush=True)


if __name__ == "__main__":
    main()
