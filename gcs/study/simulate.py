"""Offline simulator: the guidance step, the tracking law and the vehicle model in a loop (Fig. 2).

Several runs of one scenario and scheme (different seeds) fly side by side as one batch of arrays.
"""
from dataclasses import dataclass

import numpy as np

from ..guidance import model, safety, tracking
from .. import guidance, scenario
from ..guidance.control import Scheme
from ..scenario import Scenario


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
    filtered: safety.Report | None = None   # (T, N) each: what the safety filter changed (None: filter off)


def fly(s: Scenario, scheme: Scheme, n: int, seed: int) -> Flight:
    """One run: n vehicles from the seeded start until arrival or the time limit."""
    return fly_batch(s, scheme, n, [seed])[0]


def fly_batch(s: Scenario, scheme: Scheme, n: int, seeds) -> list[Flight]:
    """Runs for several seeds at once, vectorised across runs; each is cut at its own arrival."""
    return fly_runs([(s, seed) for seed in seeds], scheme, n)


def batchable(a: Scenario, b: Scenario) -> bool:
    """Whether runs of a and b can fly in one batch (``fly_runs``): the same guidance parameters, time limit
    and fence; start, target, obstacles, arrival radius and topology may differ."""
    return (a.parameters, a.arrival.time_limit_s, a.geofence) == (b.parameters, b.arrival.time_limit_s, b.geofence)


_FAR_M = 1e9     # padding obstacles' centre distance, m


def _obstacles(scenarios) -> guidance.Obstacles:
    """The runs' fixed obstacles: (M, 2), (M,) when every run has the same, else per run (B, M, 2), (B, M)
    padded to the most with circles of radius 0 far away (never within d_safety, so never a threat)."""
    arrays = [s.obstacle_arrays for s in scenarios]
    first = arrays[0]
    if all(np.array_equal(a.center_m, first.center_m) and np.array_equal(a.radius_m, first.radius_m) for a in arrays):
        return first
    m = max(len(a.radius_m) for a in arrays)
    center, radius = np.full((len(arrays), m, 2), _FAR_M), np.zeros((len(arrays), m))
    for r, a in enumerate(arrays):
        center[r, :len(a.radius_m)], radius[r, :len(a.radius_m)] = a.center_m, a.radius_m
    return guidance.Obstacles(center, radius)


def fly_runs(runs, scheme: Scheme, n: int) -> list[Flight]:
    """Runs (scenario, seed) of n vehicles at once, vectorised across runs, each cut at its own arrival.
    The scenarios must be ``batchable``; each run keeps its own start, target, obstacles and arrival radius."""
    scenarios = [s for s, _ in runs]
    s = scenarios[0]
    if not all(batchable(s, other) for other in scenarios[1:]):
        raise ValueError("runs of one batch need the same parameters, time limit and geofence")
    p, dt = s.parameters, s.parameters.dt_s
    starts = [scenario.start_state(sc, n, seed) for sc, seed in runs]
    state = model.State(*(np.stack(a) for a in zip(*starts)))
    b = len(starts)
    topology = None
    if scheme is Scheme.FIXED_LEADER:
        given = [scenario.topology_indices(sc, n) for sc in scenarios]
        default = (guidance.fixed_topology(state.position_m, p.topology_two_neighbours)
                   if any(g is None for g in given) else None)
        topology = np.stack([default[r] if g is None else g for r, g in enumerate(given)])
    obstacles, fence = _obstacles(scenarios), s.fence
    radius = np.array([sc.arrival.radius_m for sc in scenarios])
    steps = int(round(s.arrival.time_limit_s / dt)) + 1
    rec = {k: np.empty((steps, b) + shape, dtype)
           for k, shape, dtype in (("position", (n, 2), float), ("heading", (n,), float), ("speed", (n,), float),
                                   ("neighbors", (n, 2), np.int16), ("leader", (n,), bool), ("turn", (n,), float))}
    if p.safety_filter:
        rec.update(safety.Report.nothing((steps, b, n))._asdict())
    end = np.full(b, steps - 1)
    arrived = np.zeros(b, dtype=bool)
    t = np.arange(steps) * dt
    target = np.stack([sc.target.position_at(t) for sc in scenarios], axis=1)       # (T, B, 2)
    flying = np.arange(b)       # the runs still in the air; an arrived run leaves the arrays (same values)
    delay = model.Delay(state, p.response_lag_s)
    k = 0
    for k in range(steps):
        rows = slice(None) if len(flying) == b else flying
        tgt = target[k, rows]
        now = np.linalg.norm(state.position_m.mean(axis=-2) - tgt, axis=-1) <= radius
        effect = delay.ahead(state, t[k], p.envelope, p.k_psi_1_s, p.k_v_1_s, dt)   # where a setpoint given now acts
        sp = guidance.step(effect, tgt, obstacles, p, scheme, topology, fence=fence)
        delay.give(t[k], sp.heading_rad, sp.speed_m_s)
        psi_sp, v_sp = delay.in_effect(t[k])
        u_psi, u_v = tracking.commands(state.heading_rad, state.speed_m_s, psi_sp, v_sp,
                                       k_psi=p.k_psi_1_s, k_v=p.k_v_1_s, turn_rate_max_rad_s=p.turn_rate_max_rad_s)
        for key, value in (("position", state.position_m), ("heading", state.heading_rad),
                           ("speed", state.speed_m_s), ("neighbors", sp.neighbors), ("leader", sp.leader),
                           ("turn", u_psi)):
            rec[key][k, rows] = value
        for key, value in zip(safety.Report._fields, sp.filtered or ()):
            rec[key][k, rows] = value
        if now.any():
            end[flying[now]] = k
            arrived[flying[now]] = True
            if now.all():
                break
            keep = ~now
            flying, radius, state = flying[keep], radius[keep], model.State(*(a[keep] for a in state))
            u_psi, u_v = u_psi[keep], u_v[keep]
            delay.keep(keep)
            topology = None if topology is None else topology[keep]
            if obstacles.center_m.ndim > 2:
                obstacles = guidance.Obstacles(obstacles.center_m[keep], obstacles.radius_m[keep])
        state = model.step(state, u_psi, u_v, dt, p.envelope)
    return [Flight(t[:e + 1], rec["position"][:e + 1, r], rec["heading"][:e + 1, r], rec["speed"][:e + 1, r],
                   rec["neighbors"][:e + 1, r].astype(int), rec["leader"][:e + 1, r], rec["turn"][:e + 1, r],
                   target[:e + 1, r], bool(arrived[r]), float(t[e]) if arrived[r] else None,
                   safety.Report(*(rec[k][:e + 1, r] for k in safety.Report._fields)) if p.safety_filter else None)
            for r, e in enumerate(end)]
