"""docs/bridge.md's "Measured" table: every live flight test (tests/test_bridge_arducopter.py,
test_bridge_flavours.py: 7 vehicles, scenario 1, seed 0, 12×) run --runs times, judged from the simulator's
ground truth against the offline simulator for the same seed.

    PYTHONPATH=. python benchmarks/live_vs_offline.py --runs 3 [--load 1] > table.md
    PYTHONPATH=. python benchmarks/live_vs_offline.py --matrix --runs 1 > matrix.md   # benchmarks/live_matrix.py

--matrix: issue 15's flights instead (ArduCopter scenarios 1–4 × three schemes, ArduPlane fixed-wing.yaml,
PX4 scenario 1), with d_safety beside d_min.
"""
import argparse

from recorded_runs import run_tests

TESTS = ["tests/test_bridge_arducopter.py", "tests/test_bridge_flavours.py"]
MATRIX = ["benchmarks/live_matrix.py"]


def span(values, fmt="{:.1f}"):
    values = [v for v in values if v is not None]
    if not values:
        return "–"
    lo, hi = min(values), max(values)
    return fmt.format(lo) if fmt.format(lo) == fmt.format(hi) else f"{fmt.format(lo)}–{fmt.format(hi)}"


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--load", type=int, default=0, help="busy-looping processes to run beside the tests")
    p.add_argument("--matrix", action="store_true", help="issue 15's flights (benchmarks/live_matrix.py)")
    a = p.parse_args()
    rows, failed = run_tests(MATRIX if a.matrix else TESTS, a.runs, a.load)
    print("| flight test | runs | arrival live / offline (s) | d_mean live / offline (m) | d_min live (m) | "
          "obstacle clearance live (m) | test failures |")
    print("|---|---|---|---|---|---|---|")
    for name, rs in rows.items():
        print(f"| `{name}` | {len(rs)} | {span(r['t_arrival'] for r in rs)} / {rs[0]['offline_t_arrival']:.1f} | "
              f"{span(r['d_mean'] for r in rs)} / {rs[0]['offline_d_mean']:.1f} | {span(r['d_min'] for r in rs)} | "
              f"{span(r['clearance'] for r in rs)} | {failed.get(name, 0)} |")


if __name__ == "__main__":
    main()
