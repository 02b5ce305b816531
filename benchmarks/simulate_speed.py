"""How many times faster than real time the offline simulator flies a scenario (file writing included).

    python benchmarks/simulate_speed.py [--config configs/scenario1.yaml] [--vehicles 20] [--repeat 3]
    python benchmarks/simulate_speed.py --config configs/wide.yaml --vehicles 1000 --repeat 1 --schemes free-leader --metrics-only

--metrics-only skips trajectory.csv and the figure (at N = 1000 the CSV alone is millions of rows) and
prints what the flight kept: arrival, d_min, smallest obstacle clearance.
"""
import argparse
import tempfile
import time
from pathlib import Path

from gcs.study import metrics, runlog, simulate
from gcs import scenario
from gcs.guidance.control import Scheme

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs" / "scenario1.yaml"))
    parser.add_argument("--vehicles", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--schemes", default=",".join(x.value for x in Scheme))
    parser.add_argument("--metrics-only", action="store_true")
    args = parser.parse_args()
    if args.metrics_only:
        return metrics_only(args)
    s = scenario.load(args.config)
    print(f"{s.name}, {args.vehicles} vehicles, seed {args.seed}, best of {args.repeat}")
    print(f"{'scheme':<14}{'flight s':>9}{'fly s':>8}{'+files s':>9}{'+figure s':>10}{'x real time (files)':>21}")
    for scheme in (Scheme(x) for x in args.schemes.split(",")):
        best = None
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                flight = simulate.fly(s, scheme, args.vehicles, args.seed)
                t1 = time.perf_counter()
                runlog.write_run(out, flight, s, scheme, args.seed, figure=False)
                t2 = time.perf_counter()
                runlog.write_run(out, flight, s, scheme, args.seed, figure=True)
                t3 = time.perf_counter()
            sample = (t1 - t0, t2 - t0, t2 - t0 + (t3 - t2))
            best = sample if best is None or sample[1] < best[1] else best
        duration = flight.t_s[-1]
        print(f"{scheme.value:<14}{duration:9.1f}{best[0]:8.2f}{best[1]:9.2f}{best[2]:10.2f}{duration / best[1]:21.0f}")


def metrics_only(args) -> None:
    s = scenario.load(args.config)
    print(f"{s.name}, {args.vehicles} vehicles, seed {args.seed}")
    for scheme in (Scheme(x) for x in args.schemes.split(",")):
        t0 = time.perf_counter()
        flight = simulate.fly(s, scheme, args.vehicles, args.seed)
        t1 = time.perf_counter()
        m = metrics.summary(flight, s, scheme, args.seed)
        t2 = time.perf_counter()
        speed = flight.t_s[-1] / (t1 - t0)
        print(f"{scheme.value}: flight {flight.t_s[-1]:.1f} s simulated in {t1 - t0:.1f} s "
              f"({speed:.{1 if speed < 10 else 0}f}x real time, {len(flight.t_s)} steps, "
              f"{(t1 - t0) / len(flight.t_s) * 1e3:.1f} ms a step), metrics {t2 - t1:.1f} s; arrived {m['arrived']}, "
              f"d_min {m['d_min']:.1f} m, obstacle clearance {m['min_obstacle_clearance_m']:.1f} m")


if __name__ == "__main__":
    main()
