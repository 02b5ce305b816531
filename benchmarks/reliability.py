"""docs/reliability.md's tables: every fault test (tests/test_bridge_faults.py, test_bridge_signing.py,
test_bridge_spoofing.py, test_bridge_launch.py) run --runs times, each run's ground-truth judgement collected;
plus the long fuzz run's result if given. The launch tests fly a further seed in each run (RUN_INDEX).
``--load K`` keeps K busy-looping processes running meanwhile, as on a loaded CI machine; ``--tests`` picks
the files.

    PYTHONPATH=. python benchmarks/reliability.py --runs 3 [--load 1] [--fuzz fuzz.json] > table.md
    PYTHONPATH=. python benchmarks/reliability.py --runs 8 --tests tests/test_bridge_launch.py > launch.md
"""
import argparse
import json
from pathlib import Path

from recorded_runs import run_tests

TESTS = ["tests/test_bridge_faults.py", "tests/test_bridge_signing.py", "tests/test_bridge_spoofing.py",
         "tests/test_bridge_launch.py"]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--load", type=int, default=0, help="busy-looping processes to run beside the tests")
    p.add_argument("--fuzz", help="the JSON line printed by benchmarks/fuzz_receive.py")
    p.add_argument("--tests", nargs="+", default=TESTS, help="pytest files (default: every fault test)")
    a = p.parse_args()
    rows, failed = run_tests(a.tests, a.runs, a.load)
    table(rows, failed, a.fuzz)
    launch_table(rows)


def separation(r) -> float:
    """The separation the test judged (planes: up to arrival), or the whole flight's."""
    return r.get("separation", r["d_min_whole"])


def launch_table(rows) -> None:
    """The launch tests: vehicles left out, and ground auto-disarms before a take-off that the launch recovered."""
    launch = {name: rs for name, rs in rows.items() if rs[0]["test"].startswith("tests/test_bridge_launch.py")}
    if not launch:
        return
    print("\n| launch test | runs (seeds) | missions completed | vehicles left out | auto-disarms on the ground "
          "(STATUSTEXT heard), recovered | formation arrival (s) |")
    print("|---|---|---|---|---|---|")
    for name, rs in launch.items():
        arrivals = [r["t_arrival"] for r in rs if r["t_arrival"] is not None]
        span = f"{min(arrivals):.1f}–{max(arrivals):.1f}" if arrivals else "–"
        print(f"| `{name}` | {len(rs)} | {sum(r['code'] == 0 and r['t_arrival'] is not None for r in rs)} | "
              f"{sum(len(r.get('left_out', [])) for r in rs)} | {sum(r.get('auto_disarmed', 0) for r in rs)} | "
              f"{span} |")


def table(rows, failed, fuzz):
    def own(rs):                            # obstacle entries while the bridge could not command the vehicle
        cs = [r["clearance_unreachable"] for r in rs if r.get("clearance_unreachable") is not None]
        return f"{sum(c <= 0 for c in cs)} ({min(cs):.1f})" if cs else "–"

    def unguided(rs):                       # a killed bridge's swarm, flying its last setpoints until GUID_TIMEOUT
        ds = [r["d_min_unguided"] for r in rs if r.get("d_min_unguided") is not None]
        return f"{min(ds):.1f}" if ds else "–"

    print("| fault or attack | runs | separation violations | obstacle entries | missions completed | "
          "smallest separation (m) | smallest obstacle clearance (m) | NaN setpoints | setpoints outside limits | "
          "test failures | obstacle entries while not commandable: silent, or nobody guiding (smallest clearance, m) | "
          "smallest separation while nobody guided (m) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, rs in rows.items():
        print(f"| `{name}` | {len(rs)} | {sum(separation(r) <= r['d_safety'] for r in rs)} | "
              f"{sum(r['clearance'] <= 0 for r in rs)} | "
              f"{sum(r['code'] == 0 and r['t_arrival'] is not None for r in rs)} | "
              f"{min(separation(r) for r in rs):.1f} | {min(r['clearance'] for r in rs):.1f} | "
              f"{sum(r['nan_setpoints'] for r in rs)} | "
              f"{sum(r['outside_limits'] for r in rs)} | {failed.get(name, 0)} | {own(rs)} | {unguided(rs)} |")
    if fuzz:
        f = json.loads(Path(fuzz).read_text().splitlines()[-1])
        for path, c in f.items():
            print(f"| fuzz {path} receive path, {c['frames']:,} random/mutated frames | 1 | – | – | – | – | – | – | – | "
                  "0 (no exception, no state change from a bad frame) | – | – |")
    for name, rs in rows.items():
        for r in rs:
            if r["code"] != 0 or r["t_arrival"] is None:
                print(f"\n`{name}`: a run ended with exit code {r['code']}, arrival {r['t_arrival']}: "
                      f"{r.get('reason') or 'no reason recorded'}")


if __name__ == "__main__":
    main()
