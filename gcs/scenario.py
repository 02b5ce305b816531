"""Scenario files: obstacles, target, start area, arrival rule and guidance parameters, strictly parsed.

The schema is a contract other tools read: ``obstacles: [{center_m: [x, y], radius_m: r}]`` and
``target: {position_m: [x, y], speed_m_s, heading_enu_deg}``; x East, y North, metres.
"""
import dataclasses
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import config
from .config import ConfigError, check, field
from .guidance import Obstacles, Params
from .model import State

Point = tuple[float, float]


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

    @property
    def obstacle_arrays(self) -> Obstacles:
        return Obstacles(np.array([o.center_m for o in self.obstacles], dtype=float).reshape(-1, 2),
                         np.array([o.radius_m for o in self.obstacles], dtype=float))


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
    return s


DEPARTURES = {"topology_two_neighbours": False, "avoid_distance_m": None, "obstacles_all_around": False,
              "obstacle_slowdown": False, "vehicles_closing_only": False}


def as_written(s: Scenario) -> Scenario:
    """The scenario with every named departure from the paper switched off (the paper as written)."""
    return dataclasses.replace(s, parameters=dataclasses.replace(s.parameters, **DEPARTURES))


def from_dict(data) -> Scenario:
    return _validate(config.parse(Scenario, data))


def load(path) -> Scenario:
    """Read and validate a scenario file; a bad file raises ConfigError naming the key path."""
    return from_dict(config.read_yaml(path))


def to_dict(s: Scenario) -> dict:
    return config.to_plain(s)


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
    else:
        position = _scatter(rng, n, np.array(start.center_m), start.spacing_m * math.sqrt(n / math.pi),
                            start.min_separation_m, obstacles, s.parameters.d_safety_m)
    target_bearing = np.arctan2(*(np.asarray(s.target.position_m) - position).T[::-1])
    spread = math.radians(start.heading_spread_deg)
    heading = np.mod(target_bearing + rng.uniform(-spread, spread, n), 2 * np.pi)
    speed = np.full(n, s.parameters.speed_ref_m_s if start.speed_m_s is None else start.speed_m_s)
    return State(position, heading, speed)


def _scatter(rng, n, center, radius_m, min_separation_m, obstacles: Obstacles, margin_m):
    """n points uniform in a disc, pairwise farther than min_separation_m, outside obstacles + margin."""
    points = np.empty((0, 2))
    for _ in range(200):
        r = radius_m * np.sqrt(rng.uniform(size=4 * n))
        a = rng.uniform(0, 2 * np.pi, size=4 * n)
        for c in center + np.stack((r * np.cos(a), r * np.sin(a)), axis=-1):
            clear = np.all(np.linalg.norm(obstacles.center_m - c, axis=-1) > obstacles.radius_m + margin_m)
            if clear and (len(points) == 0 or np.min(np.linalg.norm(points - c, axis=-1)) > min_separation_m):
                points = np.vstack((points, c))
                if len(points) == n:
                    return points
    raise ConfigError("start", f"cannot place {n} vehicles {min_separation_m} m apart in the start area "
                               f"(radius {radius_m:.0f} m): raise start.spacing_m")
