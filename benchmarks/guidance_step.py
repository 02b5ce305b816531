"""Cost of one guidance step against swarm size: k-nearest neighbourhood vs the all-pairs baseline.

    python benchmarks/guidance_step.py [--sizes 10,100,1000,10000] [--scheme free-leader]

Vehicles on a jittered hexagonal mesh at d̄ (the formation the guidance keeps), a few obstacles, the
target far ahead. Each figure is the best of several repeats on one core; the ratio is the baseline's
time over ours, measured in the same run. The baseline is skipped where its N×N arrays would not fit.
"""
import argparse
import time

import numpy as np

from gcs import guidance, neighbourhood
from gcs.control import Scheme
from gcs.guidance import Obstacles, Params
from gcs.model import State

BASELINE_MAX = 3000            # all-pairs arrays of 3000² × 2 doubles are ~140 MB each


def mesh(n: int, spacing_m: float, seed: int = 0) -> State:
    side = int(np.ceil(np.sqrt(n)))
    i, j = np.divmod(np.arange(n), side)
    rng = np.random.default_rng(seed)
    p = np.column_stack((j * spacing_m + (i % 2) * spacing_m / 2, i * spacing_m * np.sqrt(3) / 2))
    p += rng.normal(0, spacing_m / 10, p.shape)
    return State(p, np.full(n, np.pi / 4) + rng.normal(0, 0.3, n), np.full(n, 5.0))


def best_of(fn, budget_s: float = 1.0, repeat_max: int = 50) -> float:
    times = []
    start = time.perf_counter()
    while len(times) < repeat_max and (not times or time.perf_counter() - start < budget_s):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10,100,1000,10000")
    parser.add_argument("--scheme", default=Scheme.FREE_LEADER.value, choices=[s.value for s in Scheme])
    args = parser.parse_args()
    scheme = Scheme(args.scheme)
    params = Params(avoid_distance_m=30.0, vehicle_radius_m=15.0, obstacles_all_around=True,
                    obstacle_slowdown=True, vehicles_closing_only=True, topology_two_neighbours=True)
    obstacles = Obstacles(np.array([[300.0, 300.0], [900.0, 500.0], [500.0, 1200.0]]), np.array([60.0, 90.0, 40.0]))
    print(f"{'N':>7} {'ours ms':>9} {'all-pairs ms':>13} {'ratio':>7} {'ours us/vehicle':>16}")
    for n in (int(x) for x in args.sizes.split(",")):
        state = mesh(n, params.d_desired_m)
        target = state.position_m.mean(axis=0) + 1e5
        topology = guidance.fixed_topology(state.position_m, True) if scheme is Scheme.FIXED_LEADER else None
        ours = best_of(lambda: guidance.step(state, target, obstacles, params, scheme, topology))
        base = None
        if n <= BASELINE_MAX:
            saved, neighbourhood.ALL_PAIRS_MAX = neighbourhood.ALL_PAIRS_MAX, 10 ** 9
            base = best_of(lambda: guidance.step(state, target, obstacles, params, scheme, topology))
            neighbourhood.ALL_PAIRS_MAX = saved
        ratio = f"{base / ours:7.1f}" if base else "      -"
        base_ms = f"{base * 1e3:13.2f}" if base else f"{'(too big)':>13}"
        print(f"{n:7d} {ours * 1e3:9.2f} {base_ms} {ratio} {ours / n * 1e6:16.1f}")


if __name__ == "__main__":
    main()
