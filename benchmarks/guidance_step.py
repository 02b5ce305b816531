"""Cost of one guidance step against swarm size: k-nearest neighbourhood vs the all-pairs baseline.

    python benchmarks/guidance_step.py [--sizes 10,100,1000,10000] [--scheme free-leader] [--cluster] [--filter]
                                       [--hovers]

Vehicles on a jittered hexagonal mesh at d̄ (the formation the guidance keeps), a few obstacles, the
target far ahead. Each figure is the best of several repeats on one core; the ratio is the baseline's
time over ours, measured in the same run. The baseline is skipped where its N×N arrays would not fit.
--cluster also times the same mesh with 40 of its vehicles packed within 20 m of each other (as they
bunch around an obstacle in flight: 39 others inside each one's threat radius), against the spread mesh.
--filter times the step with the safety filter on (the scenario files' setting) beside it off: the filter's
cost per step is the difference; the baseline column is then skipped. --hovers flies a swarm that can hover
(``Params.hovers``: the filter's backup a stop, its tangent candidates and ranking). These figures are CPU time of the
process (time.process_time), not wall clock: on a shared machine the wall clock counts the neighbours.
"""
import argparse
import time
from dataclasses import replace

import numpy as np

from gcs import guidance
from gcs.guidance import neighbourhood
from gcs.guidance.control import Scheme
from gcs.guidance import Obstacles, Params
from gcs.guidance.model import State

BASELINE_MAX = 3000            # all-pairs arrays of 3000² × 2 doubles are ~140 MB each


def mesh(n: int, spacing_m: float, seed: int = 0) -> State:
    side = int(np.ceil(np.sqrt(n)))
    i, j = np.divmod(np.arange(n), side)
    rng = np.random.default_rng(seed)
    p = np.column_stack((j * spacing_m + (i % 2) * spacing_m / 2, i * spacing_m * np.sqrt(3) / 2))
    p += rng.normal(0, spacing_m / 10, p.shape)
    return State(p, np.full(n, np.pi / 4) + rng.normal(0, 0.3, n), np.full(n, 5.0))


def cluster(state: State, packed: int = 40, radius_m: float = 10.0, seed: int = 1) -> State:
    """The mesh with its first ``packed`` vehicles moved into a disc of radius_m at the mesh's middle."""
    p = state.position_m.copy()
    rng = np.random.default_rng(seed)
    angle, r = rng.uniform(0, 2 * np.pi, packed), radius_m * np.sqrt(rng.uniform(0, 1, packed))
    p[:packed] = p[len(p) // 2] + r[:, None] * np.column_stack((np.cos(angle), np.sin(angle)))
    return State(p, state.heading_rad, state.speed_m_s)


def best_of(fn, budget_s: float = 1.0, repeat_max: int = 50, clock=time.perf_counter) -> float:
    times = []
    start = time.perf_counter()
    while len(times) < repeat_max and (not times or time.perf_counter() - start < budget_s):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10,100,1000,10000")
    parser.add_argument("--scheme", default=Scheme.FREE_LEADER.value, choices=[s.value for s in Scheme])
    parser.add_argument("--cluster", action="store_true", help="also time a dense cluster of 40 in the mesh")
    parser.add_argument("--filter", action="store_true", help="time the step with the safety filter on and off")
    parser.add_argument("--hovers", action="store_true", help="a swarm that can hover (the filter's backup a stop)")
    args = parser.parse_args()
    scheme = Scheme(args.scheme)
    params = Params(avoid_distance_m=30.0, vehicle_radius_m=15.0, obstacles_all_around=True,
                    obstacle_slowdown=True, vehicles_closing_only=True, topology_two_neighbours=True,
                    obstacle_pairs=True, hovers=args.hovers)
    if args.filter:
        return compare_filter([int(x) for x in args.sizes.split(",")], scheme, params, args.cluster)
    obstacles = Obstacles(np.array([[300.0, 300.0], [900.0, 500.0], [500.0, 1200.0]]), np.array([60.0, 90.0, 40.0]))
    print(f"{'N':>7} {'case':>8} {'ours ms':>9} {'all-pairs ms':>13} {'ratio':>7} {'ours us/vehicle':>16}"
          + (f" {'cluster/spread':>15}" if args.cluster else ""))
    for n in (int(x) for x in args.sizes.split(",")):
        spread = mesh(n, params.d_desired_m)
        target = spread.position_m.mean(axis=0) + 1e5
        cases = [("spread", spread)] + ([("cluster", cluster(spread))] if args.cluster and n > 40 else [])
        first = None
        for name, state in cases:
            topology = guidance.fixed_topology(state.position_m, True) if scheme is Scheme.FIXED_LEADER else None
            ours = best_of(lambda: guidance.step(state, target, obstacles, params, scheme, topology))
            base = None
            if n <= BASELINE_MAX:
                saved, neighbourhood.ALL_PAIRS_MAX = neighbourhood.ALL_PAIRS_MAX, 10 ** 9
                base = best_of(lambda: guidance.step(state, target, obstacles, params, scheme, topology))
                neighbourhood.ALL_PAIRS_MAX = saved
            first = first or ours
            ratio = f"{base / ours:7.1f}" if base else "      -"
            base_ms = f"{base * 1e3:13.2f}" if base else f"{'(too big)':>13}"
            print(f"{n:7d} {name:>8} {ours * 1e3:9.2f} {base_ms} {ratio} {ours / n * 1e6:16.1f}"
                  + (f" {ours / first:15.2f}" if args.cluster else ""), flush=True)


def compare_filter(sizes, scheme: Scheme, params: Params, with_cluster: bool) -> None:
    """The step with the safety filter off and on, and how many vehicles it checked and changed."""
    on = replace(params, safety_filter=True)
    obstacles = Obstacles(np.array([[300.0, 300.0], [900.0, 500.0], [500.0, 1200.0]]), np.array([60.0, 90.0, 40.0]))
    print(f"{'N':>7} {'case':>8} {'off ms':>8} {'on ms':>8} {'filter ms':>10} {'on/off':>7} {'changed':>8}")
    for n in sizes:
        spread = mesh(n, params.d_desired_m)
        target = spread.position_m.mean(axis=0) + 1e5
        for name, state in [("spread", spread)] + ([("cluster", cluster(spread))] if with_cluster and n > 40 else []):
            topology = guidance.fixed_topology(state.position_m, True) if scheme is Scheme.FIXED_LEADER else None
            off = best_of(lambda: guidance.step(state, target, obstacles, params, scheme, topology), clock=time.process_time)
            t_on = best_of(lambda: guidance.step(state, target, obstacles, on, scheme, topology), clock=time.process_time)
            changed = int(guidance.step(state, target, obstacles, on, scheme, topology).filtered.changed.sum())
            print(f"{n:7d} {name:>8} {off * 1e3:8.2f} {t_on * 1e3:8.2f} {(t_on - off) * 1e3:10.2f} {t_on / off:7.2f}"
                  f" {changed:8d}", flush=True)


if __name__ == "__main__":
    main()
