"""Scenario files: obstacles, target, start area, arrival rule and guidance parameters, strictly parsed.

The schema is a contract other tools read: ``obstacles: [{center_m: [x, y], radius_m: r}]``,
``target: {position_m: [x, y], speed_m_s, heading_enu_deg}`` and the optional keep-in
``geofence: {polygon_m: [[x, y], ...], margin_m}``; x East, y North, metres.
"""
import dataclasses
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
import yaml

from . import config
from .guidance import geofence as fence_rule
from .config import ConfigError, check, field
from .guidance import Obstacles, Params
from .guidance.model import State

Point = tuple[float, float]
FAR_M = 5000.0                 # positions farther than this beyond every feature: another frame (a wrong origin)


@dataclass(frozen=True)
class Origin:
    """Geodetic origin of the local ENU frame (ArduPilot SITL's default site)."""

    lat_deg: float = field(-35.363261, minimum=-90, exclusive=False, maximum=90)
    lon_deg: float = field(149.165230, minimum=-180, exclusive=False, maximum=180)
    alt_m: float = 584.0


@dataclass(frozen=True)
class Obstacle:
    center_m: Point
    radius_m: float = field(minimum=0)


@dataclass(frozen=True)
class Target:
    """P^f at t = 0, moving at a constant speed and heading (ψ counter-clockwise from East)."""

    position_m: Point
    speed_m_s: float = field(0.0, minimum=0, exclusive=False)
    heading_enu_deg: float = 0.0

    def position_at(self, t_s):
        """P^f(t) for t (...) → (..., 2)."""
        psi = math.radians(self.heading_enu_deg)
        t = np.asarray(t_s, dtype=float)[..., None]
        return np.asarray(self.position_m) + self.speed_m_s * t * np.array([math.cos(psi), math.sin(psi)])


@dataclass(frozen=True)
class Start:
    """Seeded start: uniform in a disc sized to the swarm, or the listed positions."""

    center_m: Point
    spacing_m: float = field(40.0, minimum=0)              # disc area per vehicle is spacing²
    min_separation_m: float = field(20.0, minimum=0)       # every pair farther apart than this
    heading_spread_deg: float = field(30.0, minimum=0, exclusive=False, maximum=180)
    speed_m_s: Optional[float] = None                      # default: cruise speed
    positions_m: Optional[tuple[Point, ...]] = None


@dataclass(frozen=True)
class Arrival:
    """The paper leaves arrival open: the swarm centroid within radius_m of P^f, before time_limit_s."""

    radius_m: float = field(50.0, minimum=0)
    time_limit_s: float = field(600.0, minimum=0)


@dataclass(frozen=True)
class Geofence:
    """Keep-in polygon (an ArduPilot FENCE inclusion polygon) in the local ENU frame, m, either orientation;
    margin_m: how far inside the boundary the guidance starts steering back (default 2·V_max/ψ̇_max)."""

    polygon_m: tuple[Point, ...]
    margin_m: Optional[float] = field(None, minimum=0)


@dataclass(frozen=True)
class Scenario:
    name: str
    start: Start
    target: Target
    description: str = ""
    origin: Origin = Origin()
    altitude_m: float = field(30.0, minimum=0)              # formation altitude above home
    parameters: Params = Params()
    obstacles: tuple[Obstacle, ...] = ()
    arrival: Arrival = Arrival()
    topology: Optional[dict[int, tuple[int, ...]]] = None  # fixed scheme: follower id → 1 or 2 ids
    geofence: Optional[Geofence] = None                    # keep-in boundary (a departure: the paper has none)

    @property
    def obstacle_arrays(self) -> Obstacles:
        return Obstacles(np.array([o.center_m for o in self.obstacles], dtype=float).reshape(-1, 2),
                         np.array([o.radius_m for o in self.obstacles], dtype=float))

    def beyond_features_m(self, position_m) -> np.ndarray:
        """How far each position (…, 2) lies outside the box of the scenario's features (start, target, obstacles,
        fence), m; 0 inside. Far beyond (FAR_M): not this scenario's frame (a wrong ``origin:``)."""
        o = self.obstacle_arrays
        features = [np.asarray(self.target.position_m, float)[None], np.asarray(self.start.center_m, float)[None],
                    o.center_m - o.radius_m[:, None], o.center_m + o.radius_m[:, None]]
        if self.geofence is not None:
            features.append(np.asarray(self.geofence.polygon_m, float))
        box = np.vstack(features)
        p = np.asarray(position_m, float)
        outside = np.maximum(box.min(axis=0) - p, 0.0) + np.maximum(p - box.max(axis=0), 0.0)
        return np.hypot(outside[..., 0], outside[..., 1])

    @property
    def fence(self) -> Optional[fence_rule.Fence]:
        """The keep-in fence as arrays (polygon counter-clockwise, margin resolved), or None without one."""
        g = self.geofence
        if g is None:
            return None
        margin = g.margin_m if g.margin_m is not None else fence_rule.default_margin_m(
            self.parameters.speed_max_m_s, self.parameters.turn_rate_max_rad_s)
        return fence_rule.Fence(fence_rule.counter_clockwise(g.polygon_m), margin)


def _validate_geofence(s: Scenario) -> None:
    """A simple polygon (so it encloses an area) of at least 3 vertices, holding the start centre and the target."""
    polygon = s.geofence.polygon_m
    check(len(polygon) >= 3, "geofence.polygon_m", f"must have at least 3 vertices, got {len(polygon)}")
    for k in range(len(polygon)):
        check(polygon[k] != polygon[k - 1], f"geofence.polygon_m[{k}]",
              f"repeats geofence.polygon_m[{(k - 1) % len(polygon)}]")
    crossing = fence_rule.crossing_edges(polygon)
    check(len(crossing) == 0, "geofence.polygon_m",
          "not a simple polygon: edges {} and {} cross or touch (edge k runs from vertex k to k + 1)".format(
              *(crossing[0] if len(crossing) else (0, 0))))
    for path, point in (("start.center_m", s.start.center_m), ("target.position_m", s.target.position_m)):
        check(bool(fence_rule.inside(np.array(point, dtype=float), np.array(polygon, dtype=float))), path,
              "outside geofence.polygon_m")


def _validate(s: Scenario) -> Scenario:
    p = s.parameters
    check(p.speed_min_m_s <= p.speed_ref_m_s <= p.speed_max_m_s, "parameters.speed_ref_m_s",
          f"must lie within [speed_min_m_s, speed_max_m_s] = [{p.speed_min_m_s}, {p.speed_max_m_s}]")
    check(p.d_desired_m > p.d_safety_m, "parameters.d_desired_m", f"must be > d_safety_m ({p.d_safety_m})")
    check(s.start.min_separation_m > p.d_safety_m, "start.min_separation_m",
          f"must be > parameters.d_safety_m ({p.d_safety_m})")
    if s.start.speed_m_s is not None:
        check(p.speed_min_m_s <= s.start.speed_m_s <= p.speed_max_m_s, "start.speed_m_s",
              f"must lie within [{p.speed_min_m_s}, {p.speed_max_m_s}]")
    for i, o in enumerate(s.obstacles):
        check(math.dist(o.center_m, s.target.position_m) > o.radius_m, "target.position_m",
              f"inside obstacles[{i}]")
        check(math.dist(o.center_m, s.start.center_m) > o.radius_m, "start.center_m", f"inside obstacles[{i}]")
    for follower, leaders in (s.topology or {}).items():
        path = f"topology[{follower}]"
        check(follower >= 2, path, "vehicle 1 is the leader and follows nobody")
        check(1 <= len(leaders) <= 2, path, "must list 1 or 2 vehicle ids")
        check(all(j >= 1 and j != follower for j in leaders), path, "ids must be >= 1 and not the follower")
    if s.geofence is not None:
        _validate_geofence(s)
    return s


DEPARTURES = {"topology_two_neighbours": False, "avoid_distance_m": None, "obstacles_all_around": False,
              "obstacle_slowdown": False, "vehicles_closing_only": False, "obstacle_pairs": False,
              "single_neighbour_midpoint": False, "safety_filter": False}


def as_written(s: Scenario) -> Scenario:
    """The scenario with every named departure from the paper switched off (the paper as written)."""
    return dataclasses.replace(s, parameters=dataclasses.replace(s.parameters, **DEPARTURES))


def from_dict(data) -> Scenario:
    return _validate(config.parse(Scenario, data))


def load(path) -> Scenario:
    """Read and validate a scenario file; a bad file raises ConfigError naming the key path."""
    return from_dict(config.read_yaml(path))


def to_dict(s: Scenario) -> dict:
    """The scenario as plain data for YAML; no ``geofence`` key without a fence (files as before fences)."""
    data = config.to_plain(s)
    if s.geofence is None:
        del data["geofence"]
    return data


def to_yaml(s: Scenario) -> str:
    """The scenario file of s (``load`` reads it back as s)."""
    return yaml.safe_dump(to_dict(s), sort_keys=False)


def topology_indices(s: Scenario, n: int):
    """The scenario's fixed graph as 0-based (N, 2) indices (−1 empty), or None for the default."""
    if s.topology is None:
        return None
    table = np.full((n, 2), -1)
    for follower in range(2, n + 1):
        leaders = s.topology.get(follower)
        check(leaders is not None, "topology", f"vehicle {follower} has no neighbours assigned")
        check(all(j <= n for j in leaders), f"topology[{follower}]", f"ids must be <= {n} vehicles")
        table[follower - 1, :len(leaders)] = np.array(leaders) - 1
    return table


MIN_VEHICLES = 3          # the smallest triangular mesh: the TFA forms triangles (Sec. 3); Sec. 6 flies 3 to 20


def start_state(s: Scenario, n: int, seed: int) -> State:
    """Seeded start (Sec. 6): every pair farther apart than start.min_separation_m (> d_safety), clear
    of obstacles, random positions and headings (so not a mesh in equilibrium), flying at start speed."""
    check(n >= 1, "vehicles", f"must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    start, obstacles = s.start, s.obstacle_arrays
    if start.positions_m is not None:
        check(n <= len(start.positions_m), "start.positions_m",
              f"{len(start.positions_m)} positions for {n} vehicles")
        position = np.array(start.positions_m[:n], dtype=float)
        gap = np.where(np.tri(n, dtype=bool), np.inf, np.linalg.norm(position[None] - position[:, None], axis=-1))
        i, j = np.unravel_index(np.argmin(gap), gap.shape)
        check(n < 2 or gap[i, j] > s.parameters.d_safety_m, f"start.positions_m[{j}]",
              f"within d_safety_m ({s.parameters.d_safety_m}) of start.positions_m[{i}]")
        for k, o in enumerate(s.obstacles):
            inside = np.linalg.norm(position - o.center_m, axis=1) <= o.radius_m
            check(not inside.any(), f"start.positions_m[{int(np.argmax(inside))}]", f"inside obstacles[{k}]")
        if s.geofence is not None:
            outside = ~fence_rule.inside(position, s.fence.polygon_m)
            check(not outside.any(), f"start.positions_m[{int(np.argmax(outside))}]", "outside geofence.polygon_m")
    else:
        position = _scatter(rng, n, np.array(start.center_m), start.spacing_m * math.sqrt(n / math.pi),
                            start.min_separation_m, obstacles, s.parameters.d_safety_m, s.fence)
    target_bearing = np.arctan2(*(np.asarray(s.target.position_m) - position).T[::-1])
    spread = math.radians(start.heading_spread_deg)
    heading = np.mod(target_bearing + rng.uniform(-spread, spread, n), 2 * np.pi)
    speed = np.full(n, s.parameters.speed_ref_m_s if start.speed_m_s is None else start.speed_m_s)
    return State(position, heading, speed)


def _scatter(rng, n, center, radius_m, min_separation_m, obstacles: Obstacles, margin_m, fence=None):
    """n points uniform in a disc, pairwise farther than min_separation_m, outside obstacles + margin and,
    with a fence (geofence.Fence), inside it."""
    points = np.empty((0, 2))
    for _ in range(200):
        r = radius_m * np.sqrt(rng.uniform(size=4 * n))
        a = rng.uniform(0, 2 * np.pi, size=4 * n)
        for c in center + np.stack((r * np.cos(a), r * np.sin(a)), axis=-1):
            clear = np.all(np.linalg.norm(obstacles.center_m - c, axis=-1) > obstacles.radius_m + margin_m)
            clear = clear and (fence is None or bool(fence_rule.inside(c, fence.polygon_m)))
            if clear and (len(points) == 0 or np.min(np.linalg.norm(points - c, axis=-1)) > min_separation_m):
                points = np.vstack((points, c))
                if len(points) == n:
                    return points
    raise ConfigError("start", f"cannot place {n} vehicles {min_separation_m} m apart in the start area "
                               f"(radius {radius_m:.0f} m): raise start.spacing_m")
