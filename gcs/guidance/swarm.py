"""One guidance step for the whole swarm (Fig. 2): SAA → TFA → SCA → CAA, vectorised over vehicles.

Arrays in, arrays out: the same step serves the offline simulator and the MAVLink bridge. Leading
axes beyond the vehicle axis are runs flown side by side (same scenario, same scheme).
"""
import functools
import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from . import avoidance, awareness, control, geofence, neighbourhood, safety, tfa
from .angles import norm, wrap_2pi
from ..config import field
from .control import Scheme
from .envelope import Envelope
from .model import State


@dataclass(frozen=True)
class Params:
    """Table 1 and the constants the paper leaves open (defaults: Table 1 and paper-notes)."""

    d_desired_m: float = field(50.0, minimum=0)            # d̄
    d_safety_m: float = field(10.0, minimum=0)             # d_safety
    speed_ref_m_s: float = field(5.0, minimum=0)           # V_c = V_r
    speed_min_m_s: float = field(2.0, minimum=0, exclusive=False)  # V_min
    speed_max_m_s: float = field(12.0, minimum=0)          # V_max
    turn_rate_max_deg_s: float = field(60.0, minimum=0)    # ψ̇_max
    dt_s: float = field(0.1, minimum=0, maximum=10)        # Δt of Eq. 9
    k_tfa: float = field(1.0, minimum=0, exclusive=False)  # Eq. 6, followers and no-leader
    k_target: float = field(1.0, minimum=0, exclusive=False)  # Eq. 6, leaders and no-leader
    k_psi_1_s: float = field(2.0, minimum=0)               # Eq. 14
    k_v_1_s: float = field(1.0, minimum=0)                 # Eq. 15
    vehicle_radius_m: float = field(5.0, minimum=0, exclusive=False)  # R̄_j of Eq. 11
    # The airframe's accelerations (not in the paper; None: unlimited, Eq. 1 as written): envelope.Envelope
    lateral_accel_max_m_s2: float | None = field(None, minimum=0)       # a_lat: ψ̇ ≤ a_lat/V
    longitudinal_accel_max_m_s2: float | None = field(None, minimum=0)  # a_lon: |V̇| ≤ a_lon
    response_lag_s: float = field(0.0, minimum=0, exclusive=False)     # τ: the autopilot answers this late
    # The airframe can hover (a multirotor): it may slow to 0 and the safety filter's backup brakes to a stop;
    # the guidance's own commands keep V_min (not in the paper, whose vehicle never flies below V_min).
    # docs/bridge.md: safer on the firmware's velocity slew, but a stop can deadlock (a copter facing a keep-out)
    hovers: bool = False
    # Named departures from the literal paper (false = as written); docs/results.md says why.
    topology_two_neighbours: bool = False  # Sec. 5.1: vehicle 2 also follows a second vehicle
    avoid_distance_m: float | None = None  # Eq. 10–12 use this instead of d_safety (None: d_safety)
    obstacles_all_around: bool = False     # Eq. 10 without the half-plane T_i
    obstacle_slowdown: bool = False        # Eq. 13: V_min when turning > π/2 away from a fixed obstacle
    vehicles_closing_only: bool = False    # Eq. 11: only vehicles whose range is shrinking count
    obstacle_pairs: bool = False           # Eq. 12 on touching fixed obstacles (< 2 d_safety apart) at once
    single_neighbour_midpoint: bool = False  # Eq. 3 with one neighbour: midpoint of P_i, P_j, not the fictitious point's centroid
    safety_filter: bool = False            # the last stage: gcs/guidance/safety.py keeps d_safety, obstacles, fence
    safety_margin_m: float | None = field(None, minimum=0, exclusive=False)  # its margin (None: safety.divergence_m)
    safety_hold_steps: int = field(1, minimum=1, exclusive=False)  # a setpoint may be held this many Δt (live: 2)

    @property
    def turn_rate_max_rad_s(self) -> float:
        return float(np.radians(self.turn_rate_max_deg_s))

    @functools.cached_property
    def envelope(self) -> Envelope:
        """The airframe's envelope: Table 1's speed band (down to 0 for one that ``hovers``) and turn rate, the
        acceleration limits if given and the response lag."""
        inf = float("inf")
        return Envelope(0.0 if self.hovers else self.speed_min_m_s, self.speed_max_m_s, self.turn_rate_max_rad_s,
                        inf if self.lateral_accel_max_m_s2 is None else self.lateral_accel_max_m_s2,
                        inf if self.longitudinal_accel_max_m_s2 is None else self.longitudinal_accel_max_m_s2,
                        self.response_lag_s)

    def within(self, envelope: Envelope) -> "Params":
        """These parameters flying a (scalar) envelope instead: its speed band, turn rate, accelerations and lag.
        An envelope down to 0 is an airframe that ``hovers``; the guidance's commands keep V_min then."""
        def limit(x):
            return None if math.isinf(x) else float(x)
        turn, hovers = envelope.turn_rate_max_rad_s, float(envelope.speed_min_m_s) == 0.0
        return replace(self, speed_min_m_s=self.speed_min_m_s if hovers else float(envelope.speed_min_m_s),
                       hovers=hovers, speed_max_m_s=float(envelope.speed_max_m_s),
                       turn_rate_max_deg_s=(self.turn_rate_max_deg_s if turn == self.turn_rate_max_rad_s
                                            else float(np.degrees(turn))),
                       lateral_accel_max_m_s2=limit(envelope.lateral_accel_max_m_s2),
                       longitudinal_accel_max_m_s2=limit(envelope.longitudinal_accel_max_m_s2),
                       response_lag_s=float(envelope.response_lag_s))

    @functools.cached_property
    def safety_rules(self) -> safety.Rules:
        """The safety filter's rules: the envelope, d_safety, Δt, Eq. 14–15's gains and the margin (default:
        the backup's divergence over the held steps plus what the response lag's lead can miss)."""
        rules = safety.Rules(self.envelope, self.d_safety_m, 0.0, self.dt_s, self.k_psi_1_s, self.k_v_1_s,
                             self.safety_hold_steps)
        return rules._replace(margin_m=safety.divergence_m(rules) + safety.lag_margin_m(self.envelope)
                              if self.safety_margin_m is None else self.safety_margin_m)


class Obstacles(NamedTuple):
    """Fixed circular obstacles: centres (M, 2) and radii (M,) in m; or per run, (..., M, 2) and (..., M)."""

    center_m: np.ndarray
    radius_m: np.ndarray


class Setpoints(NamedTuple):
    """What the guidance asks of each vehicle, and why."""

    heading_rad: np.ndarray   # ψ^TTA (..., N), [0, 2π)
    speed_m_s: np.ndarray     # V^TTA (..., N)
    neighbors: np.ndarray     # N_i (..., N, 2), indices nearer first, awareness.NONE when empty
    leader: np.ndarray        # (..., N) bool
    filtered: safety.Report | None = None  # what the safety filter changed (None: filter off)


def velocity(state: State):
    """Ground velocity V(cos ψ, sin ψ) of each vehicle, (..., N, 2) in m/s (Eq. 1)."""
    return state.speed_m_s[..., None] * np.stack((np.cos(state.heading_rad), np.sin(state.heading_rad)), axis=-1)


def fixed_topology(position_m, two_neighbours: bool = False) -> np.ndarray:
    """Preassigned graph of Sec. 5.1 from the positions at t = 0: vehicle 1 leads, vehicle i ≥ 3 follows
    its two nearest among 1..i−1. Vehicle 2 follows vehicle 1 alone (paper-notes' reading), or, with
    ``two_neighbours``, vehicle 1 and its nearest other vehicle ("followers are connected with two
    vehicles of the fleet"). position_m (..., N, 2) → (..., N, 2) indices."""
    n = position_m.shape[-2]
    distance = np.linalg.norm(position_m[..., None, :, :] - position_m[..., :, None, :], axis=-1)
    allowed = np.tri(n, k=-1, dtype=bool)
    if two_neighbours and n > 2:
        allowed[1, 2:] = True
        distance = distance.copy()
        distance[..., 1, 0] = -1.0                                   # vehicle 1 is always kept
    return awareness.two_nearest(distance, allowed)


def neighbours_used(scheme: Scheme, position_m, to_target_m, near: neighbourhood.Neighbours, topology=None):
    """N_i of each scheme, vehicle indices (..., N, 2), nearer first, NONE when empty.

    Fixed (Sec. 5.1): the preassigned pair, reordered so P_j is the nearer (Sec. 3). Free (Sec. 5.2):
    the two nearest visible (Eq. 4–5). No leader (Sec. 7): the two nearest, ahead and behind. When
    ``near`` holds only the nearest few, a row that finds fewer than two is searched over every vehicle.
    """
    if scheme is Scheme.FIXED_LEADER:
        if topology is None:
            raise ValueError("the fixed leader-follower scheme needs its preassigned topology")
        nb = np.broadcast_to(topology, position_m.shape[:-1] + (2,))
        d_nb = norm(awareness.gather(position_m, nb) - position_m[..., :, None, :])
        d_nb = np.where(nb == awareness.NONE, np.inf, d_nb)
        return np.where((d_nb[..., 1] < d_nb[..., 0])[..., None], nb[..., ::-1], nb)

    def nearest_two(candidates: neighbourhood.Neighbours, to_target):
        allowed = (awareness.visible(candidates.offset_m, to_target) if scheme is Scheme.FREE_LEADER
                   else np.ones(candidates.distance_m.shape, dtype=bool))
        slots = awareness.two_nearest(candidates.distance_m, allowed)
        return np.where(slots == awareness.NONE, awareness.NONE,
                        awareness.take(candidates.index, np.maximum(slots, 0)))

    nb = nearest_two(neighbourhood.nearest_few(near), to_target_m)
    if not near.complete:
        short = np.nonzero((nb == awareness.NONE).any(axis=-1))         # (run..., vehicle) of each short row
        if short[-1].size:
            offset = position_m[short[:-1]] - position_m[short][:, None, :]
            distance = norm(offset)
            distance[np.arange(short[-1].size), short[-1]] = np.inf
            index = np.broadcast_to(np.arange(position_m.shape[-2]), distance.shape)
            nb = nb.copy()
            nb[short] = nearest_two(neighbourhood.Neighbours(index, offset, distance, True), to_target_m[short])
    return nb


def step(state: State, target_m, obstacles: Obstacles, params: Params, scheme: Scheme,
         topology=None, vehicle_radius_m=None, fence: geofence.Fence | None = None) -> Setpoints:
    """Heading and speed references ψ^TTA, V^TTA for every vehicle (Sec. 4, 5), kept in the fence if one is
    given (``geofence.keep_in``) and, with ``safety_filter``, made safe (``safety.apply``) as the last stage.

    target_m (..., 2) is P^f now; topology (..., N, 2) is the preassigned graph of the fixed scheme
    (required for it; see ``fixed_topology``); vehicle_radius_m overrides R̄_j per vehicle (..., N),
    e.g. to grow the keep-out circle of a vehicle whose position is uncertain.
    """
    p, psi = state.position_m, state.heading_rad
    to_target = target_m[..., None, :] - p
    target_bearing = wrap_2pi(np.arctan2(to_target[..., 1], to_target[..., 0]))
    radius = np.broadcast_to(params.vehicle_radius_m if vehicle_radius_m is None else vehicle_radius_m,
                             psi.shape)
    sense = params.d_safety_m if params.avoid_distance_m is None else params.avoid_distance_m
    rules = params.safety_rules if params.safety_filter else None
    seen = float(np.max(radius, initial=0.0)) + sense
    near = neighbourhood.find(p, seen if rules is None else max(seen, safety.sensing_radius_m(rules)))
    nb = neighbours_used(scheme, p, to_target, near, topology)

    count = np.sum(nb != awareness.NONE, axis=-1)
    pair = awareness.gather(p, nb)
    p_j, p_k = pair[..., 0, :], pair[..., 1, :]
    p_k = np.where((count == 1)[..., None], tfa.fictitious_point(p, p_j, psi), p_k)
    desired = np.where((count == 0)[..., None], p,
                       tfa.desired_position(p, p_j, p_k, params.d_desired_m,
                                            fictitious=(count == 1) if params.single_neighbour_midpoint else None))

    has_nb = count > 0
    k_tfa, k_target = control.gains(scheme, has_nb, params.k_tfa, params.k_target)
    speeds = dict(speed_min_m_s=params.speed_min_m_s, speed_max_m_s=params.speed_max_m_s)
    psi_ref, v_ref = control.reference(p, psi, desired, has_nb, to_target, target_bearing, k_tfa, k_target,
                                       speed_ref_m_s=params.speed_ref_m_s, dt_s=params.dt_s, **speeds)

    threat = avoidance.nearest_threat(p, to_target, near, obstacles.center_m, obstacles.radius_m,
                                      radius, sense, all_around=params.obstacles_all_around,
                                      velocity_m_s=velocity(state) if params.vehicles_closing_only else None,
                                      pair_gap_m=2 * params.d_safety_m if params.obstacle_pairs else None)
    psi_tta, v_tta = avoidance.avoid(p, psi, psi_ref, v_ref, target_bearing, threat,
                                     d_safety_m=sense, obstacle_slowdown=params.obstacle_slowdown,
                                     **speeds)
    if fence is not None:
        psi_tta = geofence.keep_in(p, psi, psi_tta, fence)
    report = None
    if rules is not None:
        psi_tta, v_tta, report = safety.apply(state, psi_tta, v_tta, near, obstacles.center_m, obstacles.radius_m,
                                              fence, rules)
    leader = ~has_nb if scheme is not Scheme.NO_LEADER else np.zeros_like(has_nb)
    return Setpoints(psi_tta, v_tta, nb, leader, report)
