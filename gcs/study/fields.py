"""Random obstacle fields (issue 16): K seeded variations of a scenario on ground it has never seen, so a
parameter set can be stressed before it is flown (``gcs-swarm sweep --random-fields K --field-seed S``).

A field keeps the scenario's parameters, start, target, arrival, topology and fence and gets new obstacles:
a count uniform in ``count``, each a circle of radius uniform in ``radius_m`` whose centre is uniform in the
band along the start → target line (from the start centre to the target, ``half_width_m`` either side of it).
Centres and radii are rounded to 0.1 m and every rule is checked on the rounded values. A field is flyable:

- start: every obstacle surface at least ``start_clearance_m`` outside the start disc of ``vehicles`` aircraft
  (radius spacing·√(N/π), ``scenario.start_state``; the farthest listed position when positions are listed);
- target: every surface at least ``target_clearance_m`` from the target (its position at t = 0);
- gaps: two obstacles either overlap (one compound obstacle, no slit between them; neither inside the other)
  or leave at least ``min_gap_m`` between their surfaces; nothing in between;
- fence: every centre inside the scenario's geofence, if it has one.

Placement is sequential rejection: each obstacle takes the first of a block of candidates that keeps the
rules with those already placed; a field that cannot be finished starts again, and a layout the options make
impossible raises ConfigError. The same (scenario, seed, index, options) gives the same field on any machine:
field k draws from ``np.random.default_rng((seed, k))`` (PCG64, platform independent, and independent of K),
and the layout uses only +, −, ×, ÷, √ and rounding, which IEEE 754 makes exact (no libm trigonometry).
"""
import argparse
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from .. import scenario
from ..config import ConfigError, check
from ..guidance import geofence
from ..scenario import Obstacle, Scenario

CANDIDATES = 256        # candidates drawn at once for one obstacle
RESTARTS = 200          # fresh starts of one field before the options are called impossible
ROUND_DECIMALS = 1      # 0.1 m


@dataclass(frozen=True)
class FieldOptions:
    """What a field may hold; None: a default from the scenario (``resolve``)."""

    count: tuple[int, int] = (3, 9)                 # obstacles per field, inclusive
    radius_m: tuple[float, float] = (10.0, 90.0)
    min_gap_m: Optional[float] = None               # default d̄ (one mesh edge)
    start_clearance_m: Optional[float] = None       # default d̄
    target_clearance_m: Optional[float] = None      # default arrival radius + d̄
    half_width_m: Optional[float] = None            # default a quarter of the start-target distance
    vehicles: int = 50                              # the largest swarm whose start disc must be clear


FLAGS = {"count": "--field-obstacles", "radius_m": "--field-radius", "min_gap_m": "--field-gap",
         "start_clearance_m": "--field-start-clearance", "target_clearance_m": "--field-target-clearance",
         "half_width_m": "--field-half-width", "vehicles": "--field-vehicles"}


def resolve(options: FieldOptions, s: Scenario) -> FieldOptions:
    """The options with every default filled from s; a bad value raises ConfigError naming its flag."""
    p = s.parameters
    distance = math.dist(s.start.center_m, s.target.position_m)
    o = dataclasses.replace(
        options,
        min_gap_m=p.d_desired_m if options.min_gap_m is None else options.min_gap_m,
        start_clearance_m=p.d_desired_m if options.start_clearance_m is None else options.start_clearance_m,
        target_clearance_m=(s.arrival.radius_m + p.d_desired_m if options.target_clearance_m is None
                            else options.target_clearance_m),
        half_width_m=0.25 * distance if options.half_width_m is None else options.half_width_m)
    low, high = o.count
    check(0 <= low <= high, FLAGS["count"], f"must be LOW-HIGH with 0 <= LOW <= HIGH, got {low}-{high}")
    low, high = o.radius_m
    check(0 < low <= high, FLAGS["radius_m"], f"must be LOW-HIGH with 0 < LOW <= HIGH, got {low}-{high}")
    for name in ("min_gap_m", "start_clearance_m", "target_clearance_m", "half_width_m"):
        value = getattr(o, name)
        check(math.isfinite(value) and value >= 0, FLAGS[name], f"must be >= 0 m, got {value}")
    check(o.vehicles >= 1, FLAGS["vehicles"], f"must be >= 1, got {o.vehicles}")
    check(distance > 0, "target.position_m", "the start centre and the target coincide: no band between them")
    return o


def _start_radius_m(s: Scenario, vehicles: int) -> float:
    if s.start.positions_m is not None:
        return max(math.dist(s.start.center_m, q) for q in s.start.positions_m[:vehicles])
    return s.start.spacing_m * math.sqrt(vehicles / math.pi)


def _round(x):
    return np.round(x, ROUND_DECIMALS)


def _fits(center, radius, placed_c, placed_r, o: FieldOptions, start, start_r, target, polygon):
    """Which candidates (C, 2), (C,) keep every rule with the placed obstacles (P, 2), (P,): (C,) bool.
    Squared distances only (exact IEEE arithmetic; no square root is needed to compare)."""
    def d2(a, b):
        d = a - b
        return d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    need_start = start_r + o.start_clearance_m + radius
    need_target = o.target_clearance_m + radius
    ok = (radius >= o.radius_m[0]) & (radius <= o.radius_m[1])
    ok &= (d2(center, start) >= need_start * need_start) & (d2(center, target) >= need_target * need_target)
    if polygon is not None:
        ok &= geofence.inside(center, polygon)
    if len(placed_r):
        dd = d2(center[:, None], placed_c[None])                                    # (C, P)
        touch = radius[:, None] + placed_r[None]
        inner = radius[:, None] - placed_r[None]
        apart = touch + o.min_gap_m
        overlap = (dd <= touch * touch) & (dd > inner * inner)
        ok &= ((dd >= apart * apart) | overlap).all(axis=1)
    return ok


def field(s: Scenario, seed: int, index: int, options: FieldOptions = FieldOptions()) -> Scenario:
    """Field ``index`` of ``seed`` from scenario s: s with new obstacles, named fieldNNN (module docstring)."""
    o = resolve(options, s)
    rng = np.random.default_rng((seed, index))
    start, target = np.array(s.start.center_m, dtype=float), np.array(s.target.position_m, dtype=float)
    axis = target - start
    length = math.sqrt(axis[0] * axis[0] + axis[1] * axis[1])
    along, across = axis / length, np.array([-axis[1], axis[0]]) / length
    start_r = _start_radius_m(s, o.vehicles)
    polygon = None if s.fence is None else s.fence.polygon_m
    for _ in range(RESTARTS):
        count = int(rng.integers(o.count[0], o.count[1], endpoint=True))
        placed_c, placed_r = np.empty((0, 2)), np.empty(0)
        while len(placed_r) < count:
            a = rng.uniform(0.0, length, CANDIDATES)
            c = rng.uniform(-o.half_width_m, o.half_width_m, CANDIDATES)
            center = _round(start + a[:, None] * along + c[:, None] * across)
            radius = _round(rng.uniform(o.radius_m[0], o.radius_m[1], CANDIDATES))
            ok = np.flatnonzero(_fits(center, radius, placed_c, placed_r, o, start, start_r, target, polygon))
            if not ok.size:
                break
            placed_c, placed_r = np.vstack((placed_c, center[ok[0]])), np.append(placed_r, radius[ok[0]])
        else:
            obstacles = tuple(Obstacle((float(x), float(y)), float(r)) for (x, y), r in zip(placed_c, placed_r))
            return scenario.from_dict(scenario.to_dict(dataclasses.replace(
                s, name=f"field{index:03d}", obstacles=obstacles,
                description=f"Random field {index} of --field-seed {seed} from {s.name}: {count} obstacles "
                            f"(gcs-swarm sweep --random-fields).")))
    raise ConfigError(FLAGS["count"], f"cannot lay out {o.count[0]}-{o.count[1]} obstacles of radius "
                                      f"{o.radius_m[0]}-{o.radius_m[1]} m by the gap and clearance rules in "
                                      f"{RESTARTS} tries: fewer or smaller obstacles, smaller gaps or clearances, "
                                      "or a wider --field-half-width")


def generate(s: Scenario, k: int, seed: int, options: FieldOptions = FieldOptions()) -> list[Scenario]:
    """K fields of one seed: field000 … field{K-1}; field i is the same whatever K."""
    check(k >= 1, "--random-fields", f"must be >= 1, got {k}")
    check(seed >= 0, "--field-seed", f"must be >= 0, got {seed}")
    return [field(s, seed, i, options) for i in range(k)]


def write(directory, fields) -> list[Path]:
    """Each field's scenario file DIR/fieldNNN.yaml (``gcs-swarm simulate --config`` flies it). A file already
    there must hold the same field (a resumed sweep), else ConfigError: the directory holds another seed's."""
    directory = Path(directory)
    texts = {directory / f"{f.name}.yaml": scenario.to_yaml(f) for f in fields}
    for path, text in texts.items():
        check(not path.exists() or path.read_text(encoding="utf-8") == text, "--field-seed",
              f"{path} holds another field (another seed, options or base scenario): use another --out")
    directory.mkdir(parents=True, exist_ok=True)
    for path, text in texts.items():
        path.write_text(text, encoding="utf-8")
    return list(texts)


def _range(kind):
    """argparse type for LOW-HIGH (or one value): a (low, high) pair of ``kind``."""
    def parse(text: str):
        try:
            low, _, high = text.partition("-")
            pair = (kind(low), kind(high or low))
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be LOW-HIGH or one value, got {text!r}") from None
        if not (math.isfinite(pair[0]) and math.isfinite(pair[1])):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        return pair
    return parse


def add_arguments(parser) -> None:
    """The field options of ``gcs-swarm sweep`` (defaults in FieldOptions and ``resolve``)."""
    d = FieldOptions()
    g = parser.add_argument_group("random obstacle fields (with --random-fields K)")
    g.add_argument("--random-fields", type=int, metavar="K", help="fly K seeded random fields of --config instead "
                   "of the scenario files; each fieldNNN.yaml is written to OUT/fields/")
    g.add_argument("--field-seed", type=int, default=0, metavar="S", help="seed of the fields (default 0)")
    g.add_argument("--config", default="configs/scenario1.yaml", help="the scenario whose parameters, start and "
                   "target the fields keep (default configs/scenario1.yaml)")
    g.add_argument(FLAGS["count"], type=_range(int), default=d.count, metavar="LOW-HIGH",
                   help="obstacles per field (default 3-9)")
    g.add_argument(FLAGS["radius_m"], type=_range(float), default=d.radius_m, metavar="LOW-HIGH",
                   help="obstacle radius, m (default 10-90)")
    g.add_argument(FLAGS["min_gap_m"], type=float, metavar="M",
                   help="two obstacles overlap or leave at least M between surfaces (default d_desired_m)")
    g.add_argument(FLAGS["start_clearance_m"], type=float, metavar="M",
                   help="obstacles at least M outside the start disc of --field-vehicles (default d_desired_m)")
    g.add_argument(FLAGS["target_clearance_m"], type=float, metavar="M",
                   help="obstacles at least M from the target (default arrival radius_m + d_desired_m)")
    g.add_argument(FLAGS["half_width_m"], type=float, metavar="M", help="centres at most M either side of the "
                   "start-target line (default a quarter of its length)")
    g.add_argument(FLAGS["vehicles"], type=int, default=None, metavar="N",
                   help="the start disc kept clear is N aircraft's (default the largest of --sizes, at least 50)")


def options(args, sizes) -> FieldOptions:
    """FieldOptions from ``add_arguments``' arguments; the start disc kept clear holds the largest swarm flown."""
    vehicles = args.field_vehicles if args.field_vehicles is not None else max(50, *sizes)
    check(vehicles >= max(sizes), FLAGS["vehicles"], f"must be >= the largest of --sizes ({max(sizes)})")
    return FieldOptions(count=args.field_obstacles, radius_m=args.field_radius, min_gap_m=args.field_gap,
                        start_clearance_m=args.field_start_clearance, target_clearance_m=args.field_target_clearance,
                        half_width_m=args.field_half_width, vehicles=vehicles)
