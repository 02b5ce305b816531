"""Safety filter: the last stage of a guidance step, keeping vehicles apart, out of obstacles and in the fence.

Not in the paper (a named departure, ``safety_filter``). The paper's avoidance (Eq. 10–13) acts on one threat
at a time; this filter takes its (ψ^TTA, V^TTA) per vehicle and passes it unchanged when it is safe, else the
admissible setpoint nearest to it. The rule is a *backup* safety filter (the discrete-time form of backup
control barrier functions; Gurriet et al. 2018, Chen et al. 2021), checked by rolling the closed loop forward
as DAIDALUS checks its (heading, speed) bands over a lookahead, and shared between the vehicles of a pair as the
Robotarium's barrier certificates and ORCA share an avoidance:

*Backup.* Every vehicle has one manoeuvre it can always fly: speed setpoint V_min, heading setpoint ψ + π/2
re-issued every step (a left turn at the envelope's rate min(ψ̇_max, a_lat/V), tightening as it slows: a loiter)
for an aircraft that cannot hover, heading held (braking straight to a stop) for one that can (V_min = 0).
Its path B(x) from state x is rolled out over H steps of Eq. 14–15 and Eq. 1 (the same tracking law and model as
the vehicle, ``model.track`` in closed form) and closed by a disc that holds all of its
future: the loiter's circle of curvature V/ψ̇(V) at step H (its centre moves by no more than the radius shrinks),
or the braking's remaining stopping distance.

*Admissible.* A setpoint c is admissible for vehicle i when its plan Π_i(c) — c for one step Δt, then the backup
— keeps, at every sample (segments between samples) and in the closing disc:
  · from each neighbour j's backup B(x_j), time-aligned, at least d_safety + margin (reciprocal: j checks its
    own plan against i's backup; each takes its share, and neither needs the other's command);
  · at least margin from every obstacle's surface, and margin inside the fence.
A constraint the backup already misses (a state the filter did not make: the start, a neighbour that broke the
rule, a vehicle nobody guided, e.g. while a ground station restarted) is relaxed: for a neighbour to "no worse
than the backup" (both sides of a pair relax alike, so neither outguesses the other); for an obstacle or the
fence, which do not move, to the best any candidate does: never deeper than now (every plan starts here), and
where only the future misses, the plan that misses least. A vehicle already inside one (flown there by its pilot,
or while nobody guided it) is judged by where its plans go from the next sample on, so the best is the way out:
it leaves, where "never deeper" let it slide round inside at the depth it was found. Where relaxed constraints pull apart, the candidate
that misses its thresholds least.

*Invariance.* If every vehicle flies an admissible setpoint, each one's backup at the next step is the tail of
the plan it checked, so it stays clear of obstacles and fence exactly (same model) and clear of every
neighbour's old backup; a neighbour's new backup differs from its old one by at most δ (the divergence of one
step of any command, ``divergence_m``), so pairs stay d_safety + margin − δ apart: margin ≥ δ keeps d_safety.
The gap: that backup is only within δ of admissible, and the relaxation for a neighbour then accepts any
candidate no worse than it, so two vehicles' backups may erode by up to δ a step; nothing bounds it but the
geometry. Measured (tests/test_safety.py, 12 vehicles each chasing its nearest neighbour, 20 runs of 60 s):
the backups' gap came to −1.62 m against δ = 2.38 m, separation ≥ 10.77 m. Requiring every candidate but the
backup to clear by min(g + δ, 0) (g the backups' gap) bounds it at −δ, but holds two copters head-on still for
good (each tangent gains less than δ), so it is not the rule.
Assumptions (where it can fail): every neighbour within the sensing radius runs the same rule on the same
envelope and its state is known (position, heading, speed); the vehicle flies Eq. 1 within the envelope (a wind
or a stale state eat the margin); obstacles do not move or grow; the swarm starts with room
for every backup. Then no vehicle is boxed in: its backup stays admissible, and the plans are held to leave room
for it (a fixed wing starts its loiter while its loiter circle still fits). The closing discs are time-free, so
two loiters side by side count as touching even when, in step, they never meet: a fixed-wing swarm started
closer than its loiter circle begins boxed in. docs/results.md measures what is left.

*A loop that falls behind* (``Rules.hold_steps`` k > 1, the live bridge: its next setpoint may come up to k
periods later): a setpoint is admissible only if each of its plans held for 1, …, k steps is, and δ is the
divergence of up to k steps. The argument above then holds for any hold up to k (each hold's backup is the
tail of a plan checked); a setpoint held longer flies a path nobody checked (``gcs.live.ticks``).

*A vehicle that answers late* (``Envelope.response_lag_s`` τ: a setpoint acts τ after it was given, as a dead
time, ``model.Delay``): the state given to the filter must be the one at which its command takes effect — now,
flown on through the setpoints still pending for τ (``model.Delay.ahead``; the offline simulator and the bridge
both do so, the bridge after leading each sample by its age and the uplink delay). The argument above then holds
unchanged, shifted by τ: the pending setpoints were admissible when given, and the state they lead to is the
one the previous step planned from. Offline it is exact (tests/test_safety.py: a lagging ring keeps d_safety
only so). A real autopilot answers like Eq. 1 delayed by τ only approximately; the default margin adds
``lag_margin_m`` = a_max·τ² for that (1.8 m for ArduCopter's defaults; docs/bridge.md measures what is left).

*A vehicle that can hover* (the stop backup) may leave in any direction, else a stop in front of a keep-out holds
it there for good (its headings lie within ±ψ̇_max/k_ψ of its own): it is also offered the tangent to what binds
it (of its constraints, the one its command misses most: the neighbour, the obstacle's centre, the fence's
nearest point), always counter-clockwise round it, so a pair both turn the same way round each other and no
vehicle dithers between sides. And while its command moves, a setpoint slower than ``STILL_M_S`` (a stop) ranks
after every admissible one that moves, the stops among themselves by how far their heading lies from the tangent:
it slides round what binds it at speed, or turns on the spot towards the tangent until it can. One held still
anyway (nothing that moves is admissible) is reported (``Report.held_still``; the bridge logs a hold over 3 s). A
loiter backup's vehicle (V_min > 0) is offered and ranked as before.

Cost: only vehicles with something within reach of their plan are checked, and only those whose command fails
search the candidates (``CANDIDATE_OFFSETS`` × speeds); no Python loop over vehicles or pairs.
Shapes: (..., N) per vehicle with leading run axes; neighbours as ``neighbourhood.Neighbours``.
"""
import functools
from typing import NamedTuple

import numpy as np

from . import geofence, model
from .angles import norm, wrap_2pi, wrap_pi
from .envelope import Envelope
from .neighbourhood import NONE, Neighbours

HORIZON_S = 2.0                 # backup rolled out this long before its closing disc
LIVE_HOLD_STEPS = 2             # a live loop checks each setpoint held up to this many periods (gcs.live.ticks)
UNTIMED_HOLD_STEPS = 3          # ... and this many where a vehicle has no setpoint timeout (ArduPlane) to bound it
STRIDE = 2                      # the checks sample every STRIDE-th step of it (segments in between)
# heading setpoints tried, relative to the vehicle's heading, in units of the heading error that saturates the
# turn rate (ψ̇_max / k_ψ, at most π/2): a larger error turns the same way at the full rate over the one step
# that counts
CANDIDATE_OFFSETS = (-1.0, -0.5, 0.0, 0.5, 1.0)
STILL_M_S = 0.5                 # a stop backup's vehicle given a setpoint slower than this is held still
FAST_TABLE = 2.0                # reach is tabled up to this × V_max (faster still: bounded as at it)


class Rules(NamedTuple):
    """What the filter needs of the scenario: the envelope, d_safety, the margin (m), the tracking gains and Δt,
    and how many steps a setpoint may be held before the next one comes (1 offline)."""

    envelope: Envelope
    d_safety_m: float
    margin_m: float
    dt_s: float
    k_psi_1_s: float
    k_v_1_s: float
    hold_steps: int = 1

    @property
    def steps(self) -> int:
        """H: the plan's backup steps, a multiple of STRIDE."""
        return STRIDE * max(1, int(np.ceil(HORIZON_S / self.dt_s / STRIDE - 1e-9)))


class Report(NamedTuple):
    """What the filter did to each vehicle's command (..., N)."""

    changed: np.ndarray            # bool: the paper's command was not admissible
    heading_change_rad: np.ndarray  # |ψ_out − ψ_paper|, [0, π]
    speed_change_m_s: np.ndarray    # V_out − V_paper
    boxed_in: np.ndarray           # bool: even the backup misses a constraint by more than the margin
    held_still: np.ndarray         # bool: slower than STILL_M_S and given a setpoint slower than it

    @classmethod
    def nothing(cls, shape) -> "Report":
        """A report of no change, arrays of ``shape``."""
        return cls(np.zeros(shape, bool), np.zeros(shape), np.zeros(shape), np.zeros(shape, bool),
                   np.zeros(shape, bool))


class Path(NamedTuple):
    """A rolled-out plan: samples (..., S) as x + iy in m, one per step from now, and the disc (centre (...)
    x + iy, radius (...) m) holding everything after the last sample."""

    points: np.ndarray
    centre: np.ndarray
    radius_m: np.ndarray

    def take(self, index) -> "Path":
        return Path(self.points[index], self.centre[index], self.radius_m[index])


def _z(position_m):
    """Positions (..., 2) m as x + iy (...)."""
    return position_m[..., 0] + 1j * position_m[..., 1]


def _turning_backup(rules: Rules) -> bool:
    """A loiter (V_min > 0) or a straight stop (an aircraft that can hover)."""
    return rules.envelope.speed_min_m_s > 0.0


def backup_setpoint(heading_rad, rules: Rules):
    """The backup's setpoints (ψ, V) from the current heading: (ψ + π/2, V_min) for a loiter, (ψ, 0) to stop."""
    turn = 0.5 * np.pi if _turning_backup(rules) else 0.0
    return wrap_2pi(heading_rad + turn), np.full(np.shape(heading_rad), rules.envelope.speed_min_m_s)


def _commanded_turn_rad_s(rules: Rules) -> float:
    """ω_c: the backup's commanded turn rate, Eq. 14 on a heading error of π/2 (0 when stopping)."""
    return min(rules.envelope.turn_rate_max_rad_s, rules.k_psi_1_s * 0.5 * np.pi) if _turning_backup(rules) else 0.0


@functools.lru_cache(maxsize=64)
def _unlimited_profile(rules: Rules, steps: int):
    """Without acceleration limits the backup's shape depends on the start speed V_0 only through the speed error
    e_0 = V_0 − V_min, linearly: points = P_0 + e^{iψ_0}·(V_min·A + e_0·B), A and B (S + 1,) complex; and the turn
    rate is ω_c throughout. → A, B, the factor q^S left of e_0 at the end, ω_c."""
    dt, omega = rules.dt_s, _commanded_turn_rad_s(rules)
    q = max(0.0, 1.0 - rules.k_v_1_s * dt) ** np.arange(steps + 1)
    turn = dt * np.sinc(0.5 * omega * dt / np.pi) * np.exp(1j * omega * dt * (np.arange(steps) + 0.5))
    a = np.concatenate(([0.0], np.cumsum(turn)))
    b = np.concatenate(([0.0], np.cumsum(0.5 * (q[1:] + q[:-1]) * turn)))
    return a, b, q[-1], omega


def backup(state: model.State, rules: Rules, steps: int, stride: int = 1) -> Path:
    """The backup's path from ``state`` over ``steps`` steps of Δt, in closed form (no loop over time), as
    ``model.step`` flies Eq. 14–15's commands for ``backup_setpoint``: the speed error e to V_min shrinks by
    min(k_V·e, a_lon)·Δt per step, the heading turns at min(ω_c, a_lat/V̄) (``_commanded_turn_rad_s``), the
    position follows each step's exact arc. The closing disc: the loiter's circle of curvature at the end (left),
    or half the remaining stopping distance ahead. → points at steps ..., steps − stride, steps (from 0 or
    more), (..., ⌊steps/stride⌋ + 1)."""
    keep = np.arange(steps, -1, -stride)[::-1]
    env, dt, k_v = rules.envelope, rules.dt_s, rules.k_v_1_s
    v0 = np.maximum(state.speed_m_s, env.speed_min_m_s)         # above V_max: slowing at a_lon, as model.step
    e0 = v0 - env.speed_min_m_s
    p0, a = _z(state.position_m), env.longitudinal_accel_max_m_s2
    if np.isinf(a) and np.isinf(env.lateral_accel_max_m_s2):
        shape_a, shape_b, q_end, omega = _unlimited_profile(rules, steps)
        psi = state.heading_rad + omega * dt * steps
        points = p0[..., None] + np.exp(1j * state.heading_rad)[..., None] * (
            env.speed_min_m_s * shape_a[keep] + e0[..., None] * shape_b[keep])
        e_end = e0 * q_end
        rate_end = omega
    else:
        n = np.arange(steps + 1)
        q = max(0.0, 1.0 - k_v * dt)
        e0 = e0[..., None]
        if np.isinf(a):
            e = e0 * q ** n
        else:                                    # |u_V| = a_lon until k_V·e ≤ a_lon, then geometric
            n0 = np.maximum(np.ceil((e0 - a / k_v) / (a * dt)), 0.0)
            e = np.where(n <= n0, np.maximum(e0 - a * dt * n, 0.0),
                         np.maximum(e0 - a * dt * n0, 0.0) * q ** np.maximum(n - n0, 0.0))
        mean = env.speed_min_m_s + 0.5 * (e[..., 1:] + e[..., :-1])
        omega = np.minimum(_commanded_turn_rad_s(rules), env.turn_rate_at(mean))             # (..., S)
        turned = dt * np.cumsum(omega, axis=-1)
        course = state.heading_rad[..., None] + turned - 0.5 * omega * dt
        moves = mean * dt * np.sinc(0.5 * omega * dt / np.pi) * np.exp(1j * course)
        points = np.concatenate((p0[..., None], p0[..., None] + np.cumsum(moves, axis=-1)), axis=-1)[..., keep]
        psi, e_end = state.heading_rad + turned[..., -1], e[..., -1]
        rate_end = np.minimum(_commanded_turn_rad_s(rules), env.turn_rate_at(env.speed_min_m_s + e_end))
    ahead = np.exp(1j * psi)
    if _turning_backup(rules):                   # the circle of curvature at the end, to the left
        radius = (env.speed_min_m_s + e_end) / rate_end
        return Path(points, points[..., -1] + 1j * radius * ahead, radius)
    rest = e_end * (2.0 - min(k_v * dt, 1.0)) / (2.0 * k_v) + (0.0 if np.isinf(a) else e_end ** 2 / (2 * a))
    return Path(points, points[..., -1] + 0.5 * rest * ahead, 0.5 * rest)


def _from_now(state: model.State, path: Path) -> Path:
    return path._replace(points=np.concatenate((_z(state.position_m)[..., None], path.points), axis=-1))


def plans(state: model.State, psi_sp, v_sp, rules: Rules, stride: int = 1):
    """Π(c) for each hold 1, …, ``rules.hold_steps``: the setpoints (ψ, V) (..., N) held for that many steps of
    Eq. 14–15 and Eq. 1, then the backup over H = ``rules.steps`` steps; samples now and at steps hold,
    hold + stride, ..., hold + H, time-aligned with ``backup_now`` of the same lead. → (hold, Path) in turn."""
    env, held = rules.envelope, state
    for hold in range(1, rules.hold_steps + 1):
        held = model.track(held, psi_sp, v_sp, rules.dt_s, env, rules.k_psi_1_s, rules.k_v_1_s)
        yield hold, _from_now(state, backup(held, rules, rules.steps, stride))


def backup_now(state: model.State, rules: Rules, stride: int = 1, lead: int = 1) -> Path:
    """The backup from now over H + lead steps, sampled as ``plans`` held for lead steps."""
    path = backup(state, rules, rules.steps + lead, stride)
    return _from_now(state, path._replace(points=path.points[..., -(rules.steps // stride + 1):]))


def lag_margin_m(envelope: Envelope) -> float:
    """The margin for a vehicle that answers late (m): the state the filter is given is the one predicted for
    when the command takes effect (``model.Delay.ahead``: the pending setpoints flown through Eq. 14–15 and 1 for
    τ), exact offline; a real autopilot flies those τ only approximately as Eq. 1 does, and at most a_max
    (``Envelope.max_accel_m_s2``) away from it strays ½·a_max·τ² from the prediction; a pair twice that."""
    return float(envelope.max_accel_m_s2() * envelope.response_lag_s ** 2)


def reach_m(path: Path, start_m):
    """How far from start_m (..., 2) the path and its closing disc go (...)."""
    start = _z(start_m)
    return np.maximum(np.abs(path.points - start[..., None]).max(axis=-1), np.abs(path.centre - start) + path.radius_m)


@functools.lru_cache(maxsize=32)
def divergence_m(rules: Rules) -> float:
    """δ: how far a backup path moves when up to ``hold_steps`` steps of any setpoint come first (a full turn
    either way or none; V_min, the current speed or V_max), at the worst of a few speeds across the band (m): the
    margin that keeps the pairs' invariance (module docstring). The closing discs count by centre shift plus
    radius change."""
    env = rules.envelope
    turn, speed = np.meshgrid([-0.999 * np.pi, 0.0, 0.999 * np.pi], [env.speed_min_m_s, np.nan, env.speed_max_m_s])
    v0 = np.linspace(env.speed_min_m_s, env.speed_max_m_s, 5)[:, None]
    shape = (v0.size, turn.size)
    state = model.State(np.zeros(shape + (2,)), np.zeros(shape), np.broadcast_to(v0, shape).copy())
    v_sp = np.where(np.isnan(speed.ravel()), state.speed_m_s, speed.ravel())
    worst = 0.0
    for hold, then in plans(state, np.broadcast_to(turn.ravel(), shape), v_sp, rules):
        now = backup_now(state, rules, lead=hold)
        spread = np.abs(then.points - now.points).max(axis=-1)
        disc = np.abs(then.centre - now.centre) + np.abs(then.radius_m - now.radius_m)
        worst = max(worst, float(np.max(np.maximum(spread, disc))))
    return worst


@functools.lru_cache(maxsize=32)
def sensing_radius_m(rules: Rules) -> float:
    """How far a vehicle must see its neighbours for the filter (m): a plan (held steps at V_max, then a backup
    from V_max, the longest) and a neighbour's backup from V_max, d_safety + margin apart."""
    env = rules.envelope
    state = model.State(np.zeros((1, 2)), np.zeros(1), np.full(1, env.speed_max_m_s))
    longest = float(reach_m(backup(state, rules, rules.steps + rules.hold_steps), state.position_m)[0])
    return env.speed_max_m_s * rules.dt_s * rules.hold_steps + 2.0 * longest + rules.d_safety_m + rules.margin_m


def _segments_min(rel):
    """Smallest distance from the origin to the polyline rel (..., S) x + iy (segments between samples) → (...)."""
    a, d = rel[..., :-1], np.diff(rel, axis=-1)
    dd = d.real * d.real + d.imag * d.imag
    t = np.clip(-(a.real * d.real + a.imag * d.imag) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
    return np.abs(a + t * d).min(axis=-1)


def _polyline_min(rel, need_m: float, step_m: float):
    """``_segments_min`` of rel (..., S), computed exactly only where it may be below need_m: elsewhere the
    samples' smallest distance, which exceeds it by at most half a step (a segment's nearest point lies within
    half its length, ≤ step_m, of an end)."""
    near = np.sqrt((rel.real * rel.real + rel.imag * rel.imag).min(axis=-1))
    check = near - 0.5 * step_m < need_m
    if check.any():
        near[check] = _segments_min(rel[check])
    return near


def _pair_gaps(own: Path, other: Path, need_m: float, step_m: float):
    """g of a pair: the smallest of the time-aligned distance over the samples and the closing discs' gap,
    minus need_m; step_m bounds how far apart two samples of their relative path lie. Paths broadcast → (...)."""
    along = _polyline_min(own.points - other.points, need_m, step_m)
    ends = np.abs(own.centre - other.centre) - own.radius_m - other.radius_m
    return np.minimum(along, ends) - need_m


def _obstacle_gaps(own: Path, centre, radius_m, margin_m: float, step_m: float):
    """g of a vehicle and an obstacle (centre x + iy): the path's and closing disc's clearance of its surface
    minus the margin; step_m bounds the distance between two samples. A plan starting inside the obstacle counts
    from its next sample on: how deep it goes from here, not how deep it is now."""
    rel = own.points - centre[..., None]
    need = np.broadcast_to(radius_m + margin_m, rel.shape[:-1])
    along = _polyline_min(rel, need, step_m)
    inside = np.abs(rel[..., 0]) < np.broadcast_to(radius_m, need.shape)
    if inside.any():
        along[inside] = _polyline_min(rel[inside][:, 1:], need[inside], step_m)
    ends = np.abs(own.centre - centre) - own.radius_m
    return np.minimum(along, ends) - radius_m - margin_m


def _fence_gaps(own: Path, fence: geofence.Fence, margin_m: float):
    """g of a vehicle and the fence: the samples' and closing disc's depth inside the polygon minus the margin;
    a plan starting outside it counts from its next sample on (as ``_obstacle_gaps``)."""
    xy = np.stack((own.points.real, own.points.imag), axis=-1)
    depth = geofence.signed_distance_m(xy, fence.polygon_m)
    along = np.where(depth[..., 0] < 0.0, depth[..., 1:].min(axis=-1), depth.min(axis=-1))
    ends = geofence.signed_distance_m(np.stack((own.centre.real, own.centre.imag), axis=-1), fence.polygon_m)
    return np.minimum(along, ends - own.radius_m) - margin_m


@functools.lru_cache(maxsize=32)
def _backup_reach_table(rules: Rules):
    """Speeds (G,) across the band and on to FAST_TABLE × V_max (a vehicle faster than its band), and an upper
    bound (G,) of the backup's reach from each (m, made monotone)."""
    env = rules.envelope
    speeds = np.concatenate((np.linspace(env.speed_min_m_s, env.speed_max_m_s, 65),
                             env.speed_max_m_s * np.linspace(1.0, FAST_TABLE, 17)[1:]))
    state = model.State(np.zeros((speeds.size, 2)), np.zeros(speeds.size), speeds)
    reach = reach_m(backup(state, rules, rules.steps + rules.hold_steps), state.position_m)
    return speeds, np.maximum.accumulate(reach) + 1e-6


def reach_bounds_m(speed_m_s, rules: Rules):
    """Upper bounds (m) of how far from now a vehicle at speed V (...) gets on any plan (the held steps of any
    setpoint, then the backup) and on its backup, from ``_backup_reach_table`` at the speed it may reach."""
    env, k = rules.envelope, rules.hold_steps
    speeds, reach = _backup_reach_table(rules)
    v = np.clip(speed_m_s, env.speed_min_m_s, FAST_TABLE * env.speed_max_m_s)
    dv = min(env.longitudinal_accel_max_m_s2, rules.k_v_1_s * (env.speed_max_m_s - env.speed_min_m_s)) * rules.dt_s
    at = lambda x: reach[np.minimum(np.searchsorted(speeds, x), speeds.size - 1)]   # noqa: E731
    fast = np.maximum(np.minimum(v + k * dv, env.speed_max_m_s), v)
    return k * fast * rules.dt_s + at(fast), at(v)


class _Screen(NamedTuple):
    """The constraints that can bind over the horizon, flattened rows r = run·N + i: pairs (own row, other
    row), obstacles (own row, centre (P, 2), radius (P,)) and the rows near the fence."""

    pair_own: np.ndarray
    pair_other: np.ndarray
    obstacle_own: np.ndarray
    obstacle_center_m: np.ndarray
    obstacle_radius_m: np.ndarray
    fence_own: np.ndarray


def _screen(state: model.State, near: Neighbours, obstacle_center_m, obstacle_radius_m, fence, rules: Rules):
    """Every constraint within reach (``reach_bounds_m``): the rest hold whatever any vehicle does. The state
    is flattened to rows (R,); near's rows (R, K); obstacles (M, ·) shared or (B, M, ·) per run."""
    n = near.index.shape[-2]
    run = np.arange(state.speed_m_s.size) // n
    own_reach, backup_reach = reach_bounds_m(state.speed_m_s, rules)
    index = np.reshape(near.index, (run.size, -1))
    other = np.where(index == NONE, 0, run[:, None] * n + index)
    close = ((index != NONE) & np.isfinite(np.reshape(near.distance_m, index.shape))
             & (np.reshape(near.distance_m, index.shape)
                < own_reach[:, None] + backup_reach[other] + rules.d_safety_m + rules.margin_m))
    pair_own, slot = np.nonzero(close)
    centre, radius = obstacle_center_m, obstacle_radius_m
    if centre.ndim > 2:
        centre, radius = centre.reshape(-1, *centre.shape[-2:])[run], radius.reshape(-1, radius.shape[-1])[run]
    else:
        centre, radius = centre[None], radius[None]
    clear = norm(state.position_m[:, None, :] - centre) - radius                         # (R, M)
    obstacle_own, m = np.nonzero(clear < own_reach[:, None] + rules.margin_m)
    pick = (obstacle_own, m) if len(centre) > 1 else (np.zeros_like(m), m)
    fence_own = np.zeros(0, dtype=int)
    if fence is not None:
        depth = geofence.signed_distance_m(state.position_m, fence.polygon_m)
        fence_own = np.nonzero(depth < own_reach + rules.margin_m)[0]
    return _Screen(pair_own, other[pair_own, slot], obstacle_own, centre[pick], radius[pick], fence_own)


def _gaps(rows, paths: Path, screen: _Screen, theirs: Path, theirs_at, fence, rules: Rules):
    """The gaps g (``_pair_gaps`` and its twins for obstacles and fence) of the rows (U,) flying the plans
    ``paths`` (U, C, ...), for their screened constraints: → list of (owner (P,) index into rows, g (P, C),
    static: obstacles and fence, which do not answer, the constraint's point (P,) x + iy: the neighbour now,
    the obstacle's centre, the fence's nearest boundary point).
    theirs: the backups of the rows theirs_at maps to (R,) → index into theirs."""
    at = np.full(theirs_at.size, -1)
    at[rows] = np.arange(rows.size)
    out, step = [], STRIDE * rules.envelope.speed_max_m_s * rules.dt_s   # the longest stride of one vehicle

    u = at[screen.pair_own]
    keep = u >= 0
    if keep.any():
        other = theirs.take((theirs_at[screen.pair_other[keep]], None))
        out.append((u[keep], _pair_gaps(paths.take(u[keep]), other, rules.d_safety_m + rules.margin_m, 2 * step),
                    False, other.points[:, 0, 0]))
    u = at[screen.obstacle_own]
    keep = u >= 0
    if keep.any():
        centre = _z(screen.obstacle_center_m[keep])
        out.append((u[keep], _obstacle_gaps(paths.take(u[keep]), centre[:, None],
                                            screen.obstacle_radius_m[keep][:, None], rules.margin_m, step), True,
                    centre))
    u = at[screen.fence_own]
    keep = u >= 0
    if keep.any():
        start = paths.points[u[keep], 0, 0]
        edge = geofence.nearest_boundary_m(np.stack((start.real, start.imag), axis=-1), fence.polygon_m)
        out.append((u[keep], _fence_gaps(paths.take(u[keep]), fence, rules.margin_m), True, _z(edge)))
    return out


def _held_gaps(rows, wide: model.State, psi, v, screen: _Screen, theirs, theirs_at, fence, rules: Rules):
    """``_gaps`` of the rows (U,) flying the setpoints (U, C) from ``wide`` (their states, (U, C)), the least over
    the holds 1, …, k: each hold's plans against theirs[hold − 1] (the backups time-aligned with it)."""
    out = None
    for hold, paths in plans(wide, psi, v, rules, STRIDE):
        gaps = _gaps(rows, paths, screen, theirs[hold - 1], theirs_at, fence, rules)
        out = gaps if out is None else [(o, np.minimum(g, h), st, c) for (o, g, st, c), (_, h, _, _) in zip(out, gaps)]
    return out


def _candidates(state: model.State, psi_paper, v_paper, rules: Rules, tangent_rad=None):
    """Setpoints tried (U, C): index 0 the backup, then the paper's heading, the heading offsets (``CANDIDATE_
    OFFSETS``) and the tangent (U,) if given, each with the paper's speed, the current speed, V_min and V_max."""
    env = rules.envelope
    offsets = np.asarray(CANDIDATE_OFFSETS) * min(env.turn_rate_max_rad_s / rules.k_psi_1_s, 0.5 * np.pi)
    headings = np.concatenate((psi_paper[:, None], state.heading_rad[:, None] + offsets)
                              + (() if tangent_rad is None else (tangent_rad[:, None],)), axis=-1)  # (U, H)
    speeds = np.stack((v_paper, np.clip(state.speed_m_s, env.speed_min_m_s, env.speed_max_m_s),
                       np.full_like(v_paper, env.speed_min_m_s), np.full_like(v_paper, env.speed_max_m_s)), axis=-1)
    psi = np.repeat(headings, speeds.shape[-1], axis=-1)
    v = np.tile(speeds, headings.shape[-1])
    b_psi, b_v = backup_setpoint(state.heading_rad, rules)
    return np.concatenate((b_psi[:, None], wrap_2pi(psi)), axis=-1), np.concatenate((b_v[:, None], v), axis=-1)


def _tangents_rad(position_m, gaps, rows):
    """The heading counter-clockwise round what binds each of the rows (U,) (index into the gaps' owners): of
    its constraints (``_gaps`` of its command), the one its command misses most → (U,) rad."""
    owner = np.concatenate([o for o, *_ in gaps])
    missed = np.concatenate([g[:, 0] for _, g, *_ in gaps])
    point = np.concatenate([c for *_, c in gaps])
    order = np.lexsort((missed, owner))
    first = order[np.r_[True, owner[order][1:] != owner[order][:-1]]]            # each owner's least gap
    at = np.full(int(owner.max()) + 1, -1)
    at[owner[first]] = first
    return np.angle(1j * (_z(position_m) - point[at[rows]]))


def apply(state: model.State, psi_paper, v_paper, near: Neighbours, obstacle_center_m, obstacle_radius_m,
          fence: geofence.Fence | None, rules: Rules):
    """The admissible setpoints nearest to the paper's (ψ, V) (..., N) and what changed (``Report``).

    near: each vehicle's neighbours within ``sensing_radius_m`` (positions as offsets; their heading and speed
    from state); obstacles (M, 2), (M,) or per run (..., M, 2), (..., M); fence or None. Nearest: least
    |ψ − ψ_paper|/π + |V − V_paper|/(V_max − V_min) among the admissible candidates (``_candidates``).
    """
    shape = np.shape(psi_paper)
    s = model.State(np.reshape(state.position_m, (-1, 2)), np.ravel(state.heading_rad), np.ravel(state.speed_m_s))
    psi_in, v_in = np.ravel(psi_paper).astype(float), np.ravel(v_paper).astype(float)
    psi_out, v_out = psi_in.copy(), v_in.copy()
    changed, boxed = np.zeros(psi_in.size, dtype=bool), np.zeros(psi_in.size, dtype=bool)
    screen = _screen(s, near, obstacle_center_m, obstacle_radius_m, fence, rules)
    check = np.unique(np.concatenate((screen.pair_own, screen.obstacle_own, screen.fence_own)))
    if check.size:
        need = np.unique(screen.pair_other)
        theirs_at = np.full(psi_in.size, -1)
        theirs_at[need] = np.arange(need.size)
        them = model.State(*(a[need] for a in s))
        theirs = [backup_now(them, rules, STRIDE, hold) for hold in range(1, rules.hold_steps + 1)]
        first = model.State(*(a[check][:, None] for a in s))
        fails = np.zeros(check.size, dtype=bool)
        paper = _held_gaps(check, first, psi_in[check, None], v_in[check, None], screen, theirs, theirs_at, fence,
                           rules)
        for owner, gap, _, _ in paper:
            fails[owner[gap[:, 0] < 0.0]] = True
        rows = check[fails]
        changed[rows] = True
        if rows.size:
            sub = model.State(*(a[rows] for a in s))
            stop = not _turning_backup(rules)
            tangent = _tangents_rad(sub.position_m, paper, np.flatnonzero(fails)) if stop else None
            psi_c, v_c = _candidates(sub, psi_in[rows], v_in[rows], rules, tangent)          # (U, C)
            wide = model.State(*(np.repeat(a[:, None], psi_c.shape[-1], axis=1) for a in sub))
            worst = np.full(psi_c.shape, np.inf)          # per candidate: its least slack over the constraints
            for owner, gap, static, _ in _held_gaps(rows, wide, psi_c, v_c, screen, theirs, theirs_at, fence, rules):
                need = np.minimum(gap.max(axis=1, keepdims=True) if static else gap[:, :1], 0.0)  # relaxed if broken
                np.minimum.at(worst, owner, gap - need)
                boxed[rows[owner[gap[:, 0] < -rules.margin_m]]] = True
            env = rules.envelope
            cost = (np.abs(wrap_pi(psi_c - psi_in[rows, None])) / np.pi
                    + np.abs(v_c - v_in[rows, None]) / max(env.speed_max_m_s - env.speed_min_m_s, 1e-9))
            if stop:                  # a stop makes no progress: after every move, nearest the tangent first
                still = (v_c < STILL_M_S) & (v_in[rows, None] >= STILL_M_S)
                cost = np.where(still, 3.0 + np.abs(wrap_pi(psi_c - tangent[:, None])) / np.pi, cost)
            ok = worst >= 0.0
            pick = np.where(ok.any(axis=-1), np.argmin(np.where(ok, cost, np.inf), axis=-1), np.argmax(worst, axis=-1))
            psi_out[rows] = psi_c[np.arange(rows.size), pick]
            v_out[rows] = v_c[np.arange(rows.size), pick]
    held = (changed & (v_out < STILL_M_S) & (s.speed_m_s < STILL_M_S) if not _turning_backup(rules)
            else np.zeros_like(changed))
    report = Report(changed.reshape(shape), np.abs(wrap_pi(psi_out - psi_in)).reshape(shape),
                    (v_out - v_in).reshape(shape), boxed.reshape(shape), held.reshape(shape))
    return wrap_2pi(psi_out).reshape(shape), v_out.reshape(shape), report
