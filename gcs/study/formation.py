"""One formation tick from telemetry, as plain arrays: the same guidance step as ``gcs.study.simulate``; flown live
(``gcs.live.mission``) and re-run from a flight log (``gcs.study.replay``).

Vehicles whose telemetry is stale get no setpoint and leave the mesh; the others avoid them as circular
obstacles covering where they may be (``ghosts``: a chain of circles along their last velocity's path from
the last known position, up to a horizon after which an autopilot's own guided timeout has stopped it).
When a stale vehicle is heard again it rejoins.

The fixed scheme's graph (``FixedGraph``) is rebuilt at every tick over the fresh vehicles, in their order,
from their positions at the start of the formation phase, by the rule of Sec. 5.1: the first fresh vehicle
leads (vehicle 1 while it is heard; if it falls silent, vehicle 2 takes over, and vehicle 1 resumes when
heard again), the second follows it (and, with ``topology_two_neighbours``, its nearest other vehicle), every
other its two nearest among the fresh vehicles before it. With every vehicle fresh this is the preassigned
graph; a silent vehicle leaves no follower with a single neighbour, which would spiral around the fictitious
point as the paper-notes reading of vehicle 2 does. A graph the scenario file gives (``topology``) is kept
as written, a stale neighbour leaving its slot empty and the first fresh vehicle leading. Every follower
follows vehicles before it only (vehicle 2 also its nearest other), so no cycle is left without a leader.
"""
import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from ..guidance import model, safety, tracking
from .. import guidance
from ..guidance.awareness import NONE
from ..guidance.control import Scheme
from ..guidance import Obstacles
from ..guidance.model import State
from ..scenario import Scenario, topology_indices


class Tick(NamedTuple):
    """What the guidance asked at one tick, over all N vehicles (stale rows: no setpoint)."""

    fresh: np.ndarray          # (N,) bool: commanded this tick
    heading_rad: np.ndarray    # (N,) ψ^TTA, NaN where stale
    speed_m_s: np.ndarray      # (N,) V^TTA, NaN where stale
    neighbors: np.ndarray      # (N, 2) full indices, −1 empty
    leader: np.ndarray         # (N,) bool
    turn_rate_rad_s: np.ndarray  # (N,) u_ψ of Eq. 14 (0 where stale), as the offline record keeps it
    filtered: safety.Report | None = None   # (N,) each: what the safety filter changed (stale rows: nothing)
    # (N,) Eq. 1's heading and speed one step Δt into the setpoint's plan (NaN where stale): the velocity a
    # multirotor is told, so that its own slew flies the arc the safety filter checked, not a chord to the setpoint.
    # Only where the plan starts where the vehicle will be when it answers (``from_telemetry``: predicted through a
    # response lag τ > 0): told a plan from an older state, it would be pulled back to it; the paper's vehicle
    # (τ 0, Eq. 14–15 on board) flies the setpoint as the model does. None: tell the setpoint.
    plan_heading_rad: np.ndarray | None = None
    plan_speed_m_s: np.ndarray | None = None


class FixedGraph(NamedTuple):
    """The fixed scheme's graph: the scenario's table (N, 2) of full indices, or None for Sec. 5.1's rule
    over the positions start_m (N, 2) at the start of the formation phase."""

    table: np.ndarray | None
    start_m: np.ndarray
    two_neighbours: bool

    def over(self, idx) -> np.ndarray:
        """The graph among the fresh vehicles idx (K,), as (K, 2) indices into idx; idx[0] leads."""
        if self.table is None:
            return guidance.fixed_topology(self.start_m[idx], self.two_neighbours)
        remap = np.full(len(self.start_m) + 1, NONE)      # remap[-1] (NONE) stays NONE
        remap[idx] = np.arange(len(idx))
        topo = remap[self.table[idx]]
        topo[0] = NONE                                    # failover: the first fresh vehicle leads
        return topo


def initial_topology(s: Scenario, scheme: Scheme, position_m) -> FixedGraph | None:
    """The fixed scheme's graph from the positions at the start of the formation phase; None otherwise."""
    if scheme is not Scheme.FIXED_LEADER:
        return None
    position_m = np.asarray(position_m, dtype=float)
    return FixedGraph(topology_indices(s, len(position_m)), position_m, s.parameters.topology_two_neighbours)


GHOST_CIRCLES = 4                  # circles along a silent vehicle's possible path
GHOST_SPREAD = 0.05                # a plane flying on: its place along and across its path, of its flight
FLOWN_ON_STEP_S = 0.5              # ... its turn onto the setpoint it was last told, in steps this long
GUID_TIMEOUT_DEFAULT_S = 3.0      # ArduCopter's: the last velocity setpoint is flown this long, then it brakes
BRAKING_S = 2.0                   # ... to a hover (< 0.5 m/s about 2 s later: mavlink-notes §8)
NOSE_S = GUID_TIMEOUT_DEFAULT_S + BRAKING_S   # a vehicle nobody guides is avoided this far along its nose at least


def ghost_horizon_s(setpoint_timeout_s: float | None = None, stale_s: float = 0.0) -> float:
    """How long a silent vehicle that can hover may fly on since its last sample: setpoints go on for stale_s
    (the bridge predicts it meanwhile), then its setpoint timeout (ArduCopter's default unless set), then
    BRAKING_S to a hover."""
    return stale_s + (setpoint_timeout_s or GUID_TIMEOUT_DEFAULT_S) + BRAKING_S


class Ghosts(NamedTuple):
    """Where each stale vehicle may be: a chain of circles per vehicle (rows of fresh vehicles are unused)."""

    center_m: np.ndarray       # (N, C, 2)
    radius_m: np.ndarray       # (N, C)


def ghosts(state: State, age_s, radius_m, horizon_s, lookahead_s: float = 0.0) -> Ghosts:
    """Circles covering every place a silent vehicle may reach until the guidance's plans end, from its last
    known state, each kept radius_m (d_safety) away.

    Until its setpoint timeout stops it, a silent vehicle flies its last command; it may also have stopped at
    any moment since. So, lookahead_s (the plans' span) from now, it is somewhere on the segment of length
    L = |V|·min(age + lookahead, horizon) from its last position P along its last velocity V: GHOST_CIRCLES
    circles centred evenly along the segment (at the middles of its equal parts), each of radius
    radius_m + L/(2·GHOST_CIRCLES), cover it with radius_m to spare. An aircraft that never stops (a plane) has
    an infinite horizon: its segment grows for as long as it is silent. They move with the vehicle's last motion
    and stay narrow across it, so a neighbour flying beside it is neither swallowed nor squeezed against an
    obstacle (one circle centred at P of radius R̄ + |V|·age swallowed neighbours, which then fled it into a
    real obstacle). radius_m and horizon_s scalars or (N,); non-finite ages (never heard) count as the horizon;
    an unknown velocity as standing still.
    """
    horizon = np.broadcast_to(np.asarray(horizon_s, dtype=float), np.shape(age_s))
    age = np.where(np.isfinite(age_s), np.asarray(age_s, dtype=float) + lookahead_s, horizon)
    reach_s = np.nan_to_num(np.clip(age, 0.0, horizon), posinf=0.0)    # never heard and never stops: no position
    flown = reach_s[:, None, None] * np.nan_to_num(guidance.velocity(state))[:, None, :]
    middles = (np.arange(GHOST_CIRCLES) + 0.5) / GHOST_CIRCLES                     # (C,)
    centre = state.position_m[:, None, :] + flown * middles[:, None]
    part = np.linalg.norm(flown[:, 0, :], axis=-1) / GHOST_CIRCLES                  # (N,)
    return Ghosts(centre, np.repeat((radius_m + part / 2)[:, None], GHOST_CIRCLES, axis=1))


def flown_on(state: State, told, age_s, radius_m, lookahead_s: float, p) -> Ghosts:
    """Circles covering where a silent vehicle that flies on (a plane: it never stops) may be until the guidance's
    plans end: from its last known state, on the setpoint it was last told (ψ, V) (N,), as it flies it (Eq. 14–15
    and Eq. 1 within p's envelope: the turn onto it in steps of FLOWN_ON_STEP_S, then straight on), from
    (1 − GHOST_SPREAD)·age to (1 + GHOST_SPREAD)·(age + lookahead_s) s on and GHOST_SPREAD of the distance
    flown to either side (its own speed, the wind, the model's turn), each kept radius_m (d_safety) away. Its
    last velocity alone misses the turn and the speed it was told: a plane silenced in a 19° turn and told
    20 m/s at 16.5 was 260 m from that line 42 s on, and came within 13 m of a neighbour. → (N, C) circles."""
    env, n = p.envelope, len(age_s)
    early = (1.0 - GHOST_SPREAD) * np.asarray(age_s, dtype=float)
    late = (1.0 + GHOST_SPREAD) * (np.asarray(age_s, dtype=float) + lookahead_s)
    turn_s = min(float(late.max()), math.pi / env.turn_rate_max_rad_s + 3.0 / p.k_psi_1_s)
    flown, at = [state.position_m], state
    for _ in range(max(1, math.ceil(turn_s / FLOWN_ON_STEP_S))):
        at = model.track(at, told[0], told[1], FLOWN_ON_STEP_S, env, p.k_psi_1_s, p.k_v_1_s)
        flown.append(at.position_m)
    flown = np.stack(flown, axis=1)                                       # (N, K, 2) every FLOWN_ON_STEP_S
    end = flown.shape[1] - 1
    times = early[:, None] + (late - early)[:, None] * np.linspace(0.0, 1.0, GHOST_CIRCLES * 4 + 1)  # (N, M)
    k = np.minimum(times / FLOWN_ON_STEP_S, end)
    lo = np.floor(k).astype(int)
    hi = np.minimum(lo + 1, end)
    rows = np.arange(n)[:, None]
    w = (k - lo)[..., None]
    on = flown[rows, lo] * (1.0 - w) + flown[rows, hi] * w
    on += (np.maximum(times - end * FLOWN_ON_STEP_S, 0.0)[..., None]
           * guidance.velocity(at)[:, None, :])                            # straight on after the turn
    groups = [np.r_[g, min(g[-1] + 1, on.shape[1] - 1)]             # each up to the next one's first sample
              for g in np.array_split(np.arange(on.shape[1]), GHOST_CIRCLES)]
    centre = np.stack([on[:, g].mean(axis=1) for g in groups], axis=1)  # (N, C, 2)
    step = np.linalg.norm(np.diff(on, axis=1), axis=-1).max(axis=1)     # (N,) between samples
    reach = np.stack([np.linalg.norm(on[:, g] - centre[:, c, None], axis=-1).max(axis=1)
                      for c, g in enumerate(groups)], axis=1)            # (N, C)
    distance = np.linalg.norm(on[:, -1] - state.position_m, axis=-1)
    return Ghosts(centre, np.asarray(radius_m)[..., None] + reach + step[:, None] / 2
                  + GHOST_SPREAD * distance[:, None])


def predict(state: State, lead_s) -> State:
    """Where each vehicle will be when a setpoint computed now takes effect: its last position flown on at
    its last velocity for lead_s (N,) s (the age of the sample plus the delay up the link)."""
    lead = np.nan_to_num(np.asarray(lead_s, dtype=float))
    return state._replace(position_m=state.position_m + guidance.velocity(state) * lead[:, None])


def hover_course(state: State, envelope, told_rad) -> State:
    """The course of a multirotor in a hover is the one it was last told (told_rad (N,)), not its nose: below
    ``safety.STILL_M_S`` the telemetry's heading is the compass's, and a copter's velocity controller flies off a
    hover straight along the course it is given, whatever way it faces. The filter plans a still vehicle's moves
    from its heading, so from the nose it would find every move toward what binds it and keep it still for good
    (it tells a held vehicle the course it may leave by). Only where the envelope can hover (V_min = 0) and the
    told course is known."""
    still = (np.asarray(envelope.speed_min_m_s) == 0.0) & (state.speed_m_s < safety.STILL_M_S) & np.isfinite(told_rad)
    return state._replace(heading_rad=np.where(still, told_rad, state.heading_rad))


def step(s: Scenario, scheme: Scheme, state: State, fresh, target_m, topology: FixedGraph | None = None,
         ghost: Ghosts | None = None) -> Tick:
    """Guidance for the fresh vehicles of ``state`` (N vehicles, last known values) toward target_m (2,).

    ghost: the circles each stale vehicle is avoided as (its last position and R̄ when not given)."""
    p = s.parameters
    fresh = np.asarray(fresh, dtype=bool)
    n = len(fresh)
    idx = np.flatnonzero(fresh)
    base = s.obstacle_arrays
    if ghost is None:
        ghost = Ghosts(state.position_m[:, None, :], np.full((n, 1), p.vehicle_radius_m))
    centre, radius = ghost.center_m[~fresh].reshape(-1, 2), ghost.radius_m[~fresh].ravel()
    keep = np.isfinite(centre).all(axis=-1) & np.isfinite(radius)     # never heard: no position to avoid
    obstacles = Obstacles(np.vstack((base.center_m, centre[keep])), np.concatenate((base.radius_m, radius[keep])))
    heading, speed, plan_heading, plan_speed = (np.full(n, np.nan) for _ in range(4))
    neighbors, leader, turn = np.full((n, 2), NONE), np.zeros(n, dtype=bool), np.zeros(n)
    filtered = safety.Report.nothing(n) if p.safety_filter else None
    if len(idx) == 0:
        return Tick(fresh, heading, speed, neighbors, leader, turn, filtered, plan_heading, plan_speed)
    sub = State(state.position_m[idx], state.heading_rad[idx], state.speed_m_s[idx])
    topo = None if topology is None else topology.over(idx)
    sp = guidance.step(sub, np.asarray(target_m, dtype=float), obstacles, p, scheme, topo, fence=s.fence)
    u_psi, u_v = tracking.commands(sub.heading_rad, sub.speed_m_s, sp.heading_rad, sp.speed_m_s, k_psi=p.k_psi_1_s,
                                   k_v=p.k_v_1_s, turn_rate_max_rad_s=p.turn_rate_max_rad_s)
    planned = model.step(sub, u_psi, u_v, p.dt_s, p.envelope)
    heading[idx], speed[idx], leader[idx], turn[idx] = sp.heading_rad, sp.speed_m_s, sp.leader, u_psi
    plan_heading[idx], plan_speed[idx] = planned.heading_rad, planned.speed_m_s
    neighbors[idx] = np.where(sp.neighbors == NONE, NONE, idx[np.maximum(sp.neighbors, 0)])
    for whole, part in zip(filtered or (), sp.filtered or ()):
        whole[idx] = part
    return Tick(fresh, heading, speed, neighbors, leader, turn, filtered, plan_heading, plan_speed)


def plan_of(tick: Tick, k: int) -> tuple[float, float] | None:
    """Vehicle k's plan a step on (ψ, V), as floats, or None where the tick has none."""
    if tick.plan_heading_rad is None:
        return None
    return float(tick.plan_heading_rad[k]), float(tick.plan_speed_m_s[k])


def told(tick: Tick, k: int) -> tuple[float, float]:
    """What a multirotor k is told (``Autopilot.send_setpoint``): its plan a step on, else the setpoint."""
    return plan_of(tick, k) or (float(tick.heading_rad[k]), float(tick.speed_m_s[k]))


def live(s: Scenario, periods: int = safety.LIVE_HOLD_STEPS, rate_hz: float | None = None) -> Scenario:
    """s as a live loop at rate_hz (default 1/Δt) flies it: the safety filter checks each setpoint held for up to
    ``periods`` periods (``hold_periods``), as long as a vehicle whose setpoint timeout the bridge sets flies one
    before its failsafe brakes it (``gcs.live.launch``; offline every setpoint is held exactly one), counted in
    the filter's steps of Δt and never fewer than periods: 2 at 10 Hz and Δt 0.1 s, 5 at 4 Hz (a loop slower
    than 1/Δt holds each setpoint longer than one step)."""
    p = s.parameters
    steps = periods if rate_hz is None else max(periods, math.ceil(periods / (rate_hz * p.dt_s) - 1e-9))
    return replace(s, parameters=replace(p, safety_hold_steps=max(p.safety_hold_steps, steps)))


def hold_periods(kinds) -> int:
    """The periods the filter checks each setpoint held for a swarm of these autopilots (adapters or their
    classes): ``safety.LIVE_HOLD_STEPS``, whose end each vehicle's own timeout brakes, or
    ``safety.UNTIMED_HOLD_STEPS`` if one has no timeout (ArduPlane flies its last heading on, so a late tick's
    setpoint is flown longer: one more period covers ticks up to 0.3 s apart at 10 Hz)."""
    untimed = any(k.setpoint_timeout_param is None for k in kinds)
    return safety.UNTIMED_HOLD_STEPS if untimed else safety.LIVE_HOLD_STEPS


def from_telemetry(s: Scenario, scheme: Scheme, telemetry, sysids, now: float, target_m,
                   topology: FixedGraph | None, stale_s: float, ghost_horizon_s: float, predicted: bool = True,
                   fresh=None, guided=None, pending: model.Delay | None = None,
                   grounded=None, returning=None, loiters=None) -> tuple[State, Tick, bool]:
    """One tick from the last telemetry of ``sysids`` (a ``gcs.mavlink.telemetry.Telemetry``) at ``now``
    (vehicle clock): (the state seen, the tick, whether the swarm has arrived). The state seen is what the
    record and its rules judge: the telemetry, predicted (below) over its age and the uplink delay, never
    through the response lag, which only the guidance looks through.

    Fresh: heard within stale_s and not frozen, unless ``fresh`` (N,) is given (a replay: whom the log shows
    commanded); and, if ``guided`` (N,) is given, among those the bridge may command (the live mission: not
    left out, in their guided mode, or the ready planes before the formation). Stale vehicles are avoided as
    ``ghosts``; one not guided at all (a plane about to launch or climbing on its take-off heading, one out of
    its guided mode) along its nose at no less than the cruise speed for the whole horizon ahead, unless
    ``grounded`` (N,) says the bridge holds it on the ground (a plane not yet cleared to take off,
    ``gcs.guidance.departure``): avoided where it stands; and, where ``loiters`` (centres (N, 2), radii (N,), NaN
    for none) gives the circle a plane's TAKEOFF flies (``departure``), also as that disc, d_safety wider. With
    ``predicted`` the fresh ones are guided from where they will be when the setpoint takes effect: flown on
    over the sample's age plus the uplink delay (at most stale_s), through the setpoints given meanwhile if
    they are ``pending`` (``model.Delay.caught_up``: at 200 ms latency a braking plane flown on straight came
    out inside an obstacle the truth kept clear of), else at their last velocity (``predict``); then through
    the setpoints still pending in the autopilots' response lag, for the lag (``model.Delay.ahead``), as the
    offline simulator does. Arrival is judged on the measured positions of the fresh, and of those heard that
    ``returning`` (N,) says are out of their guided mode only until the ground catches up (PX4 held at its offboard
    timeout): without them, the few still guided in a flicker of holds could arrive for the swarm."""
    position, heading, speed = telemetry.arrays(sysids)
    vs = [telemetry.vehicles[k] for k in sysids]
    age = np.array([v.age_s(now) for v in vs])
    if fresh is None:
        fresh = telemetry.current(sysids, now, stale_s)
    ours = np.ones(len(vs), dtype=bool) if guided is None else np.asarray(guided, dtype=bool)
    fresh = np.asarray(fresh, dtype=bool)
    counted = fresh & (ours | (False if returning is None else np.asarray(returning, dtype=bool)))
    fresh = fresh & ours
    state = State(position, heading, speed)
    nose = np.where(ours, speed, np.maximum(speed, s.parameters.speed_ref_m_s))
    ahead = state._replace(speed_m_s=nose if grounded is None else np.where(grounded, 0.0, nose))
    p = s.parameters
    # kept d_safety away while they fly, over the guidance's plans; a parked plane only its body R̄
    radius = np.where(np.asarray(grounded if grounded is not None else False) & (ahead.speed_m_s == 0.0),
                      p.vehicle_radius_m, p.d_safety_m)
    horizon = np.where(ours & ~np.array([v.flies_on for v in vs], dtype=bool), ghost_horizon_s, np.inf)
    rules = p.safety_rules
    lookahead = p.response_lag_s + (rules.hold_steps + rules.steps) * p.dt_s
    ghost = ghosts(ahead, np.where(ours, age, np.maximum(age, NOSE_S)), radius, horizon, lookahead)
    told = (np.full(len(vs), np.nan),) * 2 if pending is None else pending.given()
    on = ~fresh & ours & np.isinf(horizon) & np.isfinite(told[0]) & np.isfinite(told[1]) & np.isfinite(age)
    if on.any():              # a silent plane: along what it was last told (the bridge keeps giving it that)
        path = flown_on(State(*(a[on] for a in state)), (told[0][on], told[1][on]), age[on], radius[on],
                        lookahead, p)
        ghost.center_m[on], ghost.radius_m[on] = path.center_m, path.radius_m
    if loiters is not None:
        centre = np.where(~ours[:, None], np.asarray(loiters[0], dtype=float), np.nan)
        ghost = Ghosts(np.concatenate((ghost.center_m, centre[:, None]), axis=1),
                       np.concatenate((ghost.radius_m, (np.asarray(loiters[1]) + radius)[:, None]), axis=1))
    if predicted:
        lead = np.where(fresh, [min(v.sample_age_s(now) + (v.delay_s or 0.0), stale_s) for v in vs], 0.0)
        state = (predict(state, lead) if pending is None else
                 pending.caught_up(state, now, lead, p.envelope, p.k_psi_1_s, p.k_v_1_s, p.dt_s))
    guided_from = state if pending is None else hover_course(state, p.envelope, pending.given()[0])
    lagged = predicted and pending is not None and p.response_lag_s > 0.0
    if lagged:
        guided_from = pending.ahead(guided_from, now, p.envelope, p.k_psi_1_s, p.k_v_1_s, p.dt_s)
    tick = step(s, scheme, guided_from, fresh, target_m, topology, ghost)
    if not lagged:            # a plan from now (or for a vehicle that answers at once) is not told: ``Tick``
        tick = tick._replace(plan_heading_rad=None, plan_speed_m_s=None)
    return state, tick, arrived(s, position, counted, target_m)


def arrived(s: Scenario, position_m, fresh, target_m) -> bool:
    """The scenario's rule (as gcs.simulate): the centroid of the (fresh) swarm within arrival.radius_m."""
    pts = np.asarray(position_m)[np.asarray(fresh, dtype=bool)]
    return len(pts) > 0 and float(np.linalg.norm(pts.mean(axis=0) - target_m)) <= s.arrival.radius_m
