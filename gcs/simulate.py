"""Offline simulator: the guidance step, the tracking law and the vehicle model in a loop (Fig. 2).

Several runs of one scenario and scheme (different seeds) fly side by side as one batch of arrays.
"""
from dataclasses import dataclass

import numpy as np

from . import geofence, guidance, model, scenario, tracking
from .control import Scheme
from .scenario import Scenario


@dataclass
class Flight:
    """A recorded flight, one row per control step; ids are array index + 1."""

    t_s: np.ndarray           # (T,)
    position_m: np.ndarray    # (T, N, 2) ENU
    heading_rad: np.ndarray   # (T, N) ψ, [0, 2π)
    speed_m_s: np.ndarray     # (T, N)
    neighbors: np.ndarray     # (T, N, 2) indices used that step, −1 empty
    leader: np.ndarray        # (T, N) bool
    turn_rate_rad_s: np.ndarray  # (T, N) commanded u_ψ
    target_m: np.ndarray      # (T, 2)
    arrived: bool
    t_arrival_s: float | None


def fly(s: Scenario, scheme: Scheme, n: int, seed: int) -> Flight:
    """One run: n vehicles from the seeded start until arrival or the time limit."""
    return fly_batch(s, scheme, n, [seed])[0]


def fly_batch(s: Scenario, scheme: Scheme, n: int, seeds) -> list[Flight]:
    """Runs for several seeds at once, vectorised across runs; each is cut at its own arrival."""
    p, dt = s.parameters, s.parameters.dt_s
    starts = [scenario.start_state(s, n, seed) for seed in seeds]
    state = model.State(*(np.stack(a) for a in zip(*starts)))
    b = len(starts)
    topology = None
    if scheme is Scheme.FIXED_LEADER:
        given = scenario.topology_indices(s, n)
        topology = (guidance.fixed_topology(state.position_m, p.topology_two_neighbours) if given is None
                    else np.broadcast_to(given, (b, n, 2)))
    obstacles, fence = s.obstacle_arrays, s.fence
    steps = int(round(s.arrival.time_limit_s / dt)) + 1
    rec = {k: np.empty((steps, b) + shape, dtype)
           for k, shape, dtype in (("position", (n, 2), float), ("heading", (n,), float), ("speed", (n,), float),
                                   ("neighbors", (n, 2), np.int16), ("leader", (n,), bool), ("turn", (n,), float))}
    end = np.full(b, steps - 1)
    arrived = np.zeros(b, dtype=bool)
    t = np.arange(steps) * dt
    target = s.target.position_at(t)
    k = 0
    for k in range(steps):
        tgt = np.broadcast_to(target[k], (b, 2))
        now = (np.linalg.norm(state.position_m.mean(axis=-2) - tgt, axis=-1) <= s.arrival.radius_m) & ~arrived
        sp = geofence.apply(fence, state, guidance.step(state, tgt, obstacles, p, scheme, topology))
        u_psi, u_v = tracking.commands(state.heading_rad, state.speed_m_s, sp.heading_rad, sp.speed_m_s,
                                       k_psi=p.k_psi_1_s, k_v=p.k_v_1_s, turn_rate_max_rad_s=p.turn_rate_max_rad_s)
        for key, value in (("position", state.position_m), ("heading", state.heading_rad),
                           ("speed", state.speed_m_s), ("neighbors", sp.neighbors), ("leader", sp.leader),
                           ("turn", u_psi)):
            rec[key][k] = value
        end[now] = k
        arrived |= now
        if arrived.all():
            break
        state = model.step(state, u_psi, u_v, dt, p.limits)
    return [Flight(t[:e + 1], rec["position"][:e + 1, r], rec["heading"][:e + 1, r], rec["speed"][:e + 1, r],
                   rec["neighbors"][:e + 1, r].astype(int), rec["leader"][:e + 1, r], rec["turn"][:e + 1, r],
                   target[:e + 1], bool(arrived[r]), float(t[e]) if arrived[r] else None)
            for r, e in enumerate(end)]
