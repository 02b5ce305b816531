"""The long fuzz run of both receive paths (tests/test_fuzz_receive.py's properties, more frames).

    PYTHONPATH=. python benchmarks/fuzz_receive.py --frames 1000000             # per receive path
    PYTHONPATH=. python benchmarks/fuzz_receive.py --frames 1000000 --only vehicle_sim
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
    p.add_argument("--only", choices=("bridge", "vehicle_sim"), help="one receive path (default both)")
    a = p.parse_args()
    out = {}
    for name, run in (("bridge", run_bridge_fuzz), ("vehicle_sim", run_sim_fuzz)):
        if a.only not in (None, name):
            continue
        t = time.perf_counter()
        out[name] = {**run(a.frames, a.seed), "seconds": round(time.perf_counter() - t, 1)}
        print(name, out[name], flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
