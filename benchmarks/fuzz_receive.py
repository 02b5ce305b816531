"""The long fuzz run of both receive paths (tests/test_fuzz_receive.py's properties, more frames).

    PYTHONPATH=. python benchmarks/fuzz_receive.py --frames 500000     # per path: 1,000,000 in all
"""
import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_fuzz_receive import run_bridge_fuzz, run_sim_fuzz  # noqa: E402


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=500_000, help="per receive path")
    p.add_argument("--seed", type=int, default=7)
    a = p.parse_args()
    out = {}
    for name, run in (("bridge", run_bridge_fuzz), ("vehicle_sim", run_sim_fuzz)):
        t = time.perf_counter()
        out[name] = {**run(a.frames, a.seed), "seconds": round(time.perf_counter() - t, 1)}
        print(name, out[name], flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
