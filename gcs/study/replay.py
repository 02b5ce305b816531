"""Any flight log in, the paper's run directory out (``gcs-swarm replay LOG.tlog --config FILE --out DIR``).

A log with the flight recorder's tick records (the bridge's, an agent's: ``recorder``) is re-run tick by tick
from them (``replay_recorded``): every setpoint reproduced to the wire's float32, or the first that differs
named. Any other log is replayed best effort from its telemetry, as follows.

A tlog (ours, MAVProxy's, QGroundControl's: 8-byte big-endian µs timestamps and raw packets, read with
pymavlink's log reader) is replayed message by message through the bridge's own ``Telemetry`` (the same unit
conversions, reordered packets dropped, the same scenario frame: ArduPilot's geodesy from the scenario origin
for every flavour, as the bridge guides; PX4's own projection is ~1 m/km away), within the envelope the bridge
flew (``flown``).

Where the log holds this project's setpoints (SET_POSITION_TARGET_LOCAL_NED, velocity + yaw, mask 2503, sent
to the vehicles by a ground station), each tick is one burst of them, one per commanded vehicle (``bursts``),
and the guidance is re-run at it (``formation.from_telemetry``) from the telemetry logged before it, the
vehicles commanded in it counting as fresh; the recorded setpoint (ψ = atan2(vn, ve), V = |v|) is compared
with the recomputed one (clipped to the speed band as the autopilot adapters clip it). The formation phase
starts one tick before the first moving setpoint (the bridge's t0). Without such setpoints (a flight guided
by something else) the ticks are a grid at the scenario's ``dt_s`` over the time every vehicle has a position,
and the neighbours are those the guidance would choose.

Clock: the log is stamped with the ground's wall clock; the bridge runs on vehicle time (``gcs.mavlink.clock``:
``time_scale`` × wall, paced to the vehicles), read back from the stamps of its TIMESYNC requests
(``ground_clock``), else rebuilt by the same ``Clock`` driven by the log's timestamps. The sample ages, and so
the prediction lead (``from_telemetry``'s ``predicted``), come from it: close to the bridge's, not equal; with
``predicted=False`` (a bridge flown with ``--no-predict``) the inputs are the bridge's exactly.

The trajectory records the last position heard from each vehicle at each tick (the live record keeps the
positions predicted for when the setpoint takes effect: flying the older samples on to one instant put
decelerating vehicles up to 2 m deeper into obstacles than vehicle_sim's truth). Its time axis is the rebuilt
clock.

Bad logs raise ``LogError`` (exit 2): a missing, truncated or damaged file, none of the wanted vehicles in it,
or positions far outside the scenario's frame.
"""
import math
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from . import formation, metrics, recorder, runlog
from .simulate import Flight
from ..guidance import geofence, safety
from ..guidance.control import Scheme
from ..guidance.model import State
from ..mavlink import autopilots
from ..mavlink.autopilots.base import velocity_yaw
from ..mavlink.clock import Clock
from ..mavlink.plausibility import Limits
from ..mavlink.telemetry import LocalFrame, Telemetry
from ..scenario import FAR_M, Scenario

VEL_YAW_MASK = 2503            # the bridge's velocity + yaw setpoint (gcs.mavlink.autopilots.base)
MAV_FRAME_LOCAL_NED = 1
MOVING_SETPOINT_M_S = 1e-3     # a slower setpoint is the bridge's hover while the others climb
SAME_HEADING_RAD = 1e-4        # float32 on the wire: ψ and V agree to ~1e-6; beyond these they differ
SAME_SPEED_M_S = 1e-4
CLOSING_PERIODS = 2.0          # the arrival tick comes within this many tick periods of the last setpoints
SAME_TICK_PERIODS = 0.9        # setpoints further apart than this many tick periods belong to different ticks
KEPT = ("HEARTBEAT", "GLOBAL_POSITION_INT", "TIMESYNC", "SET_POSITION_TARGET_LOCAL_NED", "PARAM_VALUE", "TUNNEL")
START_SLACK = 0.25             # the swarm starts within its start disc + this share of the course (else: wrong scenario)
NEARLY_EVERY = 0.9             # the recorded setpoints differ at this share of the ticks or more: the wrong scenario
JUDGED_TICKS = 10              # ... judged over at least this many ticks


class LogError(ValueError):
    """A log that cannot be replayed; the message says why."""


@dataclass
class Logged:
    """The log's messages that matter, in order: wall time s, message."""

    wall_s: np.ndarray
    messages: list
    vehicles: list               # sysids with positions, sorted


def read(path, sysids=None, allow_truncated: bool = False) -> Logged:
    """The messages of a tlog; LogError if it is truncated (unless allowed) or has none of ``sysids``."""
    path = Path(path)
    if not path.is_file():
        raise LogError(f"{path}: no such file")
    size = path.stat().st_size
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", notimestamps=False)
    wall, messages, good, end = [], [], 0, 0
    try:
        while True:
            msg = log.recv_msg()
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            good, end = good + 1, log.f.tell()
            if msg.get_type() in KEPT:
                wall.append(msg._timestamp)
                messages.append(msg)
    except Exception as e:                       # pymavlink raises many kinds on a damaged file
        raise LogError(f"{path}: unreadable after {good} messages ({e})") from e
    finally:
        log.close()
    if good == 0:
        raise LogError(f"{path}: no MAVLink message in {size} bytes (not a tlog?)")
    if end < size and not allow_truncated:
        raise LogError(f"{path}: truncated or damaged: the last {size - end} of {size} bytes hold no complete "
                       f"message (after {good} good ones; --allow-truncated replays those)")
    heard = sorted({m.get_srcSystem() for m in messages if m.get_type() == "GLOBAL_POSITION_INT"})
    if not heard:
        raise LogError(f"{path}: no GLOBAL_POSITION_INT from any vehicle")
    wanted = heard if sysids is None else sorted(set(sysids) & set(heard))
    if not wanted:
        raise LogError(f"{path}: none of the vehicles {_ids(sysids)} in the log; it has positions from "
                       f"{_ids(heard)} (--sysids)")
    return Logged(np.array(wall), messages, wanted)


def _ids(sysids) -> str:
    return ",".join(map(str, sorted(sysids)))


def time_scale(logged: Logged) -> float:
    """Vehicle seconds per wall second: the median over vehicles of Δtime_boot / Δwall over the log."""
    first, last = {}, {}
    for w, m in zip(logged.wall_s, logged.messages):
        if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() in logged.vehicles:
            first.setdefault(m.get_srcSystem(), (w, m.time_boot_ms * 1e-3))
            last[m.get_srcSystem()] = (w, m.time_boot_ms * 1e-3)
    ratios = [(last[s][1] - first[s][1]) / (last[s][0] - first[s][0]) for s in first
              if last[s][0] - first[s][0] > 0 and last[s][1] > first[s][1]]
    return float(np.median(ratios)) if ratios else 1.0


class _LogTime:
    """A loop-like clock for ``Clock``: the wall time of the message being replayed."""
    wall_s = 0.0

    def time(self) -> float:
        return self.wall_s


def vehicle_clock(logged: Logged, scale: float) -> np.ndarray:
    """The bridge's vehicle clock at each message: its own ``Clock`` (wall × scale, paced to the vehicles),
    driven by the log's wall clock and the positions' time_boot as they arrive."""
    wall = _LogTime()
    clock, heard = Clock(scale, loop=wall), {}
    now = np.empty(len(logged.messages))
    for k, (w, m) in enumerate(zip(logged.wall_s, logged.messages)):
        wall.wall_s = w
        if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() in logged.vehicles:
            heard[m.get_srcSystem()] = (m.time_boot_ms * 1e-3, clock.now())
            clock.pace([(sysid, boot, at) for sysid, (boot, at) in heard.items()])
        now[k] = clock.now()
    return now


def ground_clock(logged: Logged, scale: float) -> np.ndarray:
    """The ground station's clock at each message: the ts1 of its own TIMESYNC requests (the bridge stamps
    them with its vehicle clock, once a second), linear between them and beyond them at the end segments'
    rates; ``vehicle_clock`` when the log has fewer than two."""
    requests = [k for k, m in enumerate(logged.messages) if m.get_type() == "TIMESYNC" and m.tc1 == 0
                and m.get_srcSystem() not in logged.vehicles]
    if requests:
        sender = Counter(logged.messages[k].get_srcSystem() for k in requests).most_common(1)[0][0]
        requests = [k for k in requests if logged.messages[k].get_srcSystem() == sender]
    wall, stamp = logged.wall_s[requests], np.array([logged.messages[k].ts1 * 1e-9 for k in requests])
    if len(requests) < 2 or not (np.diff(wall) > 0).all():
        return vehicle_clock(logged, scale)
    w = logged.wall_s
    now = np.interp(w, wall, stamp)
    for end, a, b in ((w < wall[0], 0, 1), (w > wall[-1], -2, -1)):
        rate = (stamp[b] - stamp[a]) / (wall[b] - wall[a])
        now[end] = stamp[a if a == 0 else b] + (w[end] - wall[a if a == 0 else b]) * rate
    return now


def next_round(logged: Logged, after: int) -> int | None:
    """The index just past the message by which every vehicle has sent a position since index ``after`` (when
    the bridge's next tick ran, ``gcs.live.ticks``); None if the log ends first."""
    waiting = set(logged.vehicles)
    for k in range(after + 1, len(logged.messages)):
        m = logged.messages[k]
        if m.get_type() == "GLOBAL_POSITION_INT":
            waiting.discard(m.get_srcSystem())
            if not waiting:
                return k + 1 if k + 1 < len(logged.messages) else None
    return None


@dataclass
class Burst:
    """One formation tick of the bridge in the log: its setpoints, one per commanded vehicle."""

    first: int                   # index of its first message
    setpoints: dict              # sysid → (ψ rad, V m/s) recorded


def heading_speed(m) -> tuple[float, float]:
    """(ψ rad, V m/s) of a velocity + yaw setpoint; at a stop the heading is the yaw sent with it."""
    speed = math.hypot(m.vx, m.vy)
    return (math.atan2(m.vx, m.vy) if speed > 0 else 0.5 * math.pi - m.yaw) % (2 * math.pi), speed


def _ours(logged: Logged, m, sysids) -> bool:
    """A velocity + yaw setpoint from a ground station to one of sysids."""
    return (m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and m.type_mask == VEL_YAW_MASK
            and m.coordinate_frame == MAV_FRAME_LOCAL_NED and m.target_system in sysids
            and m.get_srcSystem() not in logged.vehicles)


def bursts(logged: Logged) -> list[Burst]:
    """The bridge's ticks: runs of velocity + yaw setpoints, one per vehicle in increasing sysid order (as the
    bridge sends them), split where the sysid does not increase, or where a vehicle's message came between
    after a gap of most of a tick period (the usual spacing of one vehicle's setpoints; ticks are at least half
    a period apart): the bridge's own log has nothing between one tick's setpoints (however long the machine
    kept it from running), a relaying MAVProxy's log may. Hover bursts before the formation phase (every speed
    0) are left out."""
    found = [(k, m) for k, m in enumerate(logged.messages) if _ours(logged, m, logged.vehicles)]
    if not found:
        return []
    wall = logged.wall_s
    spacing = [np.diff([wall[k] for k, m in found if m.target_system == s]) for s in logged.vehicles]
    spacing = np.concatenate([d for d in spacing if d.size] or [np.zeros(1)])
    gap = SAME_TICK_PERIODS * float(np.median(spacing))
    out, last = [], -1
    for k, m in found:
        burst = out[-1] if out else None
        if (burst is None or m.target_system <= max(burst.setpoints)
                or (wall[k] - wall[last] > gap and any(x.get_srcSystem() in logged.vehicles
                                                       for x in logged.messages[last + 1:k]))):
            burst = Burst(k, {})
            out.append(burst)
        burst.setpoints[m.target_system] = heading_speed(m)
        last = k
    moving = [b for b in out if max(v for _, v in b.setpoints.values()) > MOVING_SETPOINT_M_S]
    return out[out.index(moving[0]):] if moving else []


def _kind(v):
    return autopilots.from_heartbeat(v.mav_type, v.autopilot) if v.mav_type is not None else None


def vehicle_envelope(v):
    """What a vehicle's parameters heard so far say it can do (its flavour from its HEARTBEAT), or None."""
    kind = _kind(v)
    return kind.envelope_from(v.params) if kind is not None else None


def flown(s: Scenario, telemetry: Telemetry, sysids) -> Scenario:
    """s as the bridge flies it from its formation start (``gcs.live.mission``): live (``formation.live``), and
    within the tighter of the scenario's envelope and each vehicle's, as the parameters it reported in the log
    say (its flavour from its HEARTBEAT), its setpoints checked held as long as the bridge checks them (10 Hz)."""
    kinds = {sysid: _kind(telemetry.vehicles[sysid]) for sysid in sysids}
    envelope = replace(s.parameters, hovers=all(k is not None and k.hovers for k in kinds.values())).envelope
    for sysid in sysids:
        own = vehicle_envelope(telemetry.vehicles[sysid])
        if own is not None:
            try:
                envelope = envelope.tighter(own)
            except ValueError:
                raise LogError(f"vehicle {sysid}'s speed band {own.speed_min_m_s:g}-{own.speed_max_m_s:g} m/s leaves "
                               "no speed in the scenario's: the bridge would not have flown it") from None
    return formation.live(replace(s, parameters=s.parameters.within(envelope)),
                          formation.hold_periods(k for k in kinds.values() if k is not None))


@dataclass
class Moment:
    """One tick as the replay re-ran it (``--at``)."""

    t: float                      # formation time s
    now: float                    # vehicle clock s
    columns: list                 # the vehicles' ids
    seen: State                   # what the guidance saw (predicted: ``from_telemetry``'s state)
    tick: formation.Tick
    age_s: np.ndarray             # (N,) since each position arrived
    lead_s: np.ndarray            # (N,) how far the prediction flew it on (0: not fresh)
    target_m: np.ndarray
    sent: dict                    # column → (ψ, V) recorded
    reproduced: dict              # column → the recorded setpoint reproduced (exactly, or within the tolerance)


@dataclass
class Replay:
    scenario: Scenario            # as flown: within the vehicles' envelopes
    flight: Flight
    sysids: list
    time_scale: float
    boot_s: np.ndarray            # (T,) the newest time_boot heard at each tick (the vehicles' clock, s)
    setpoints: np.ndarray | None  # (R, 8) t, id, ψ recorded, ψ recomputed, V recorded, V recomputed, tick, equal
    from_setpoints: bool          # the ticks are the bridge's (else a regular grid)
    scheme: Scheme
    recorded: bool = False        # re-run from the log's tick records (else best effort from its telemetry)
    moments: list = None          # Moment per tick


def _moment(t, now, columns, telemetry, seen, tick, target, predicted, stale_s, sent, reproduced) -> Moment:
    vs = [telemetry.vehicles[c] for c in columns]
    age = np.array([v.age_s(now) for v in vs])
    lead = np.where(tick.fresh & predicted, [min(v.sample_age_s(now) + (v.delay_s or 0.0), stale_s) for v in vs], 0.0)
    return Moment(t, now, list(columns), seen, tick, age, lead, target, sent, reproduced)


def check_frame(logged: Logged, s: Scenario, frame: LocalFrame, path) -> None:
    """LogError when some vehicle's positions lie far (FAR_M) outside the box of the scenario's features."""
    for sysid in logged.vehicles:
        lat_lon = np.array([(m.lat * 1e-7, m.lon * 1e-7) for m in logged.messages
                            if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == sysid
                            and (m.lat, m.lon) != (0, 0)])
        if not len(lat_lon):
            continue
        p = np.median(frame.enu(lat_lon[:, 0], lat_lon[:, 1]), axis=0)
        if s.beyond_features_m(p) > FAR_M:
            raise LogError(f"{path}: vehicle {sysid} flew about {np.linalg.norm(p) / 1000:.0f} km from the "
                           f"scenario's origin ({s.origin.lat_deg:.6f}, {s.origin.lon_deg:.6f}): not this "
                           f"scenario's frame (--config)")


def check_start(s: Scenario, position_m, path) -> None:
    """LogError when the swarm's centroid at its formation start lies outside the scenario's start disc by more
    than START_SLACK of the course: another scenario's flight."""
    p = np.asarray(position_m, dtype=float)
    p = p[np.isfinite(p).all(axis=1)]
    start = s.start
    centre = np.mean(start.positions_m, axis=0) if start.positions_m is not None else np.asarray(start.center_m, float)
    disc_m = start.spacing_m * math.sqrt(len(p) / math.pi) if start.positions_m is None else 0.0
    course_m = float(np.linalg.norm(np.asarray(s.target.position_at(0.0), float) - centre))
    off_m = float(np.linalg.norm(p.mean(axis=0) - centre)) if len(p) else 0.0
    if off_m > disc_m + START_SLACK * course_m:
        raise LogError(f"{path}: the swarm started {off_m:.0f} m from the scenario's start ({centre[0]:g}, "
                       f"{centre[1]:g}) m: not this scenario's flight (--config)")


def check_agreement(c: np.ndarray, exact: bool, path) -> None:
    """LogError when the recorded setpoints disagree with the recomputed ones at nearly every tick (NEARLY_EVERY of
    at least JUDGED_TICKS): from tick records, a tick disagrees where any setpoint is not reproduced exactly; best
    effort, where none is within the tolerance."""
    ticks = np.unique(c[:, 6])
    if len(ticks) < JUDGED_TICKS:
        return
    same = [c[c[:, 6] == k, 7] for k in ticks]
    bad = [not x.all() for x in same] if exact else [not x.any() for x in same]
    if np.mean(bad) >= NEARLY_EVERY:
        how = "are not reproduced" if exact else "are all unlike those recomputed"
        raise LogError(f"{path}: the setpoints sent {how} at {int(np.sum(bad)):,} of {len(ticks):,} ticks: not "
                       "this scenario's flight (--config)")


def replay(path, s: Scenario, scheme: Scheme | None = None, sysids=None, predicted: bool = True, stale_s: float = 1.5,
           ghost_horizon_s: float | None = None, scale: float | None = None,
           allow_truncated: bool = False) -> Replay:
    """Replay a tlog against scenario s (see the module's docstring): from its tick records where it has them
    (``recorder``; the options then are the log's), else best effort from its telemetry. scheme: the one flown
    (None: the log's, else free-leader)."""
    logged = read(path, sysids, allow_truncated)
    frame = LocalFrame(s.origin.lat_deg, s.origin.lon_deg, "ardupilot")
    check_frame(logged, s, frame, path)
    try:
        recording = recorder.read(logged.messages, frame)
    except recorder.RecordError as e:
        raise LogError(f"{path}: {e}") from None
    if recording is not None and recording.ticks:
        logged_scheme = Scheme(recording.start["scheme"])
        if scheme is not None and scheme is not logged_scheme:
            raise LogError(f"{path}: flown {logged_scheme.value} (its tick records), not {scheme.value} (--scheme)")
        return replay_recorded(path, logged, recording, s, time_scale(logged) if scale is None else scale)
    scheme = Scheme.FREE_LEADER if scheme is None else scheme
    if ghost_horizon_s is None:                  # the bridge's default: its setpoint timeout of two periods
        ghost_horizon_s = formation.ghost_horizon_s(safety.LIVE_HOLD_STEPS * s.parameters.dt_s, stale_s)
    scale = time_scale(logged) if scale is None else scale
    ticks = bursts(logged)
    telemetry = Telemetry(logged.vehicles, frame, Limits(s.parameters.envelope.speed_max_m_s))   # gated as live
    now = ground_clock(logged, scale)
    vehicles, index = logged.vehicles, {v: i for i, v in enumerate(logged.vehicles)}
    if ticks:
        at = [b.first for b in ticks]
        period = float(np.median(np.diff(now[at]))) if len(at) > 1 else s.parameters.dt_s
        t0 = now[at[0]] - period
        due = dict(zip(at, ticks))
        # the bridge's next tick saw the arrival: after every vehicle's next position, within CLOSING_PERIODS
        closing = (next_round(logged, at[-1]), now[at[-1]] + CLOSING_PERIODS * period)
    else:
        everyone = max(now[next(k for k, m in enumerate(logged.messages) if m.get_type() == "GLOBAL_POSITION_INT"
                                and m.get_srcSystem() == v)] for v in vehicles)
        grid = np.arange(everyone + 0.5 * s.parameters.dt_s, now[-1], s.parameters.dt_s)   # between samples
        due, t0, closing = dict.fromkeys(np.searchsorted(now, grid, side="right").tolist()), everyone, (None, 0.0)
    sent = {}                                                  # our TIMESYNC ts1 → the replay clock's
    rows, compared, moments, topology = [], [], [], None
    for k, msg in enumerate(logged.messages):
        heard = all(telemetry.vehicles[v].position_m is not None for v in vehicles)
        if closing[0] is not None and k >= closing[0] and heard:
            position = telemetry.arrays(vehicles)[0]
            if (formation.arrived(s, position, np.ones(len(vehicles), bool), s.target.position_at(now[k] - t0))
                    or now[k] >= closing[1] or k == len(logged.messages) - 1):
                due[k], closing = None, (None, 0.0)
        if k in due and heard:
            burst = due[k]
            fresh = None if burst is None else np.array([v in burst.setpoints for v in vehicles])
            if not rows:
                check_start(s, telemetry.arrays(vehicles)[0], path)
                s = flown(s, telemetry, vehicles)
                topology = formation.initial_topology(s, scheme, telemetry.arrays(vehicles)[0])
            t, boot = now[k] - t0, max(telemetry.vehicles[v].time_boot_s for v in vehicles)
            target = np.asarray(s.target.position_at(t), dtype=float)
            lead = predicted and burst is not None
            seen, tick, _ = formation.from_telemetry(s, scheme, telemetry, vehicles, now[k], target, topology,
                                                     stale_s, ghost_horizon_s, lead, fresh)
            rows.append((t, *telemetry.arrays(vehicles), tick, target, boot))
            sent, same = {}, {}
            if burst is not None:
                p = s.parameters
                for v, (psi, speed_rec) in burst.setpoints.items():
                    i = index[v]
                    told = formation.told(tick, i)
                    row = (t, v, psi, told[0] % (2 * math.pi), speed_rec,
                           np.clip(told[1], p.envelope.speed_min_m_s, p.speed_max_m_s), len(rows))
                    sent[v], same[v] = (psi, speed_rec), _within_tolerance(*row[2:6])
                    compared.append((*row, same[v]))
            moments.append(_moment(t, now[k], vehicles, telemetry, seen, tick, target, lead, stale_s, sent, same))
        src, kind = msg.get_srcSystem(), msg.get_type()
        if kind == "TIMESYNC" and src not in index:
            if msg.tc1 == 0:                                   # our request: the replay clock's stamp instead
                sent[msg.ts1] = telemetry.timesync_request(now[k])[1]
            continue
        if kind == "TIMESYNC" and msg.tc1 != 0:
            if msg.ts1 not in sent:
                continue                                       # an answer to somebody else
            msg.ts1 = sent[msg.ts1]
        if src in index:
            telemetry.handle(msg, now[k])
            if kind == "PARAM_VALUE":                          # the gate's V_max, as the bridge learnt it
                v = telemetry.vehicles[src]
                own = vehicle_envelope(v)
                v.speed_max_m_s = float(own.speed_max_m_s) if own is not None else v.speed_max_m_s
    if not rows:
        raise LogError(f"{path}: no time at which every vehicle ({_ids(vehicles)}) has a position")
    c = np.array(compared, dtype=float).reshape(-1, 8)
    check_agreement(c, False, path)
    return Replay(s, _flight(s, rows), vehicles, scale, np.array([r[6] for r in rows]), c if ticks else None,
                  bool(ticks), scheme, False, moments)


def _within_tolerance(psi_rec, psi, speed_rec, speed) -> bool:
    d_psi = abs(math.remainder(psi - psi_rec, 2 * math.pi))
    return d_psi <= SAME_HEADING_RAD and abs(speed - speed_rec) <= SAME_SPEED_M_S


def replay_recorded(path, logged: Logged, rec: recorder.Recording, s: Scenario, scale: float) -> Replay:
    """Every recorded tick re-run from its record (``recorder``): the same ``from_telemetry`` on the states,
    options and parameters the tick had, its catch-up given what the tick gave; each velocity + yaw setpoint
    the tick sent (between its record and the next) compared to the recomputed one as the adapter puts it on
    the wire (``velocity_yaw``, float32)."""
    st, columns = rec.start, rec.columns
    s = formation.live(replace(s, parameters=rec.parameters()))
    scheme, pending, p = Scheme(st["scheme"]), rec.pending(), s.parameters
    wire = {sysid: k for k, sysid in enumerate(st["sysids"]) if sysid is not None}
    setpoints = [(k, m) for k, m in enumerate(logged.messages) if _ours(logged, m, wire)]
    flying = {m.target_system for k, m in setpoints if k > rec.ticks[0].index}
    wire = {sysid: k for sysid, k in wire.items() if sysid in flying}     # an ArduPlane's are COMMAND_INTs
    check_start(s, rec.ticks[0].telemetry.arrays(columns)[0], path)
    rows, compared, moments, at = [], [], [], 0
    for n, tk in enumerate(rec.ticks):
        target = np.asarray(s.target.position_at(tk.t), dtype=float)
        topology = None if tk.graph is None else formation.initial_topology(s, scheme, tk.graph)
        seen, tick, arrived = formation.from_telemetry(s, scheme, tk.telemetry, columns, tk.now, target, topology,
                                                       st["stale_s"], st["ghost_horizon_s"], st["predicted"],
                                                       guided=tk.guided, pending=pending)
        if pending is not None and tk.gave is not None:
            pending.give(tk.now, *tk.gave)
        end = rec.ticks[n + 1].index if n + 1 < len(rec.ticks) else len(logged.messages)
        sent = {}
        while at < len(setpoints) and setpoints[at][0] < end:
            k, m = setpoints[at]
            at += 1
            if k > tk.index:
                sent[m.target_system] = m
        recorded, same = {}, {}
        for sysid, i in wire.items():
            m = sent.get(sysid)
            hover = m is not None and not tick.fresh[i] and m.vx == m.vy == 0     # what a frozen vehicle is told
            if hover or m is None and (arrived or not tick.fresh[i]):              # the arrival tick sends none
                continue
            told = formation.told(tick, i)
            psi = told[0] % (2 * math.pi) if tick.fresh[i] else math.nan
            speed = float(min(max(told[1], p.envelope.speed_min_m_s), p.speed_max_m_s))
            wanted = np.float32(velocity_yaw(psi, speed))
            psi_rec, speed_rec = heading_speed(m) if m is not None else (math.nan, math.nan)
            equal = m is not None and bool((wanted == np.float32((m.vx, m.vy, m.yaw))).all())
            recorded[columns[i]], same[columns[i]] = (psi_rec, speed_rec), equal
            compared.append((tk.t, sysid, psi_rec, psi, speed_rec, speed if tick.fresh[i] else math.nan, n, equal))
        position, heading, speed_m_s = tk.telemetry.arrays(columns)
        boot = max((v.time_boot_s for v in tk.telemetry.vehicles.values() if v.time_boot_s is not None),
                   default=math.nan)
        rows.append((tk.t, position, heading, speed_m_s, tick, target, boot))
        moments.append(_moment(tk.t, tk.now, columns, tk.telemetry, seen, tick, target, st["predicted"],
                               st["stale_s"], recorded, same))
    c = np.array(compared, dtype=float).reshape(-1, 8)
    check_agreement(c, True, path)
    return Replay(s, _flight(s, rows), columns, scale, np.array([r[6] for r in rows]), c, True, scheme, True, moments)


def _flight(s: Scenario, rows) -> Flight:
    t = np.array([r[0] for r in rows])
    position = np.stack([r[1] for r in rows])
    pick = [np.stack([getattr(r[4], k) for r in rows]) for k in ("neighbors", "leader", "turn_rate_rad_s")]
    target = np.stack([r[5] for r in rows])
    inside = np.linalg.norm(position.mean(axis=1) - target, axis=-1) <= s.arrival.radius_m
    arrived = bool(inside.any())
    return Flight(t, position, np.stack([r[2] for r in rows]), np.stack([r[3] for r in rows]), pick[0].astype(int),
                  pick[1], pick[2], target, arrived, float(t[np.argmax(inside)]) if arrived else None)


def setpoint_summary(r: Replay) -> dict | None:
    """Recorded against recomputed setpoints: counts, the largest differences and the first that differ (exactly,
    from tick records; else beyond the tolerance)."""
    if r.setpoints is None:
        return None
    c = r.setpoints
    d_psi = np.abs(np.remainder(c[:, 3] - c[:, 2] + math.pi, 2 * math.pi) - math.pi)
    d_v = np.abs(c[:, 5] - c[:, 4])
    differ = c[:, 7] == 0
    first = [{"tick": int(c[k, 6]), "t_s": round(float(c[k, 0]), 3), "id": int(c[k, 1]),
              "heading_sent_deg": _deg(c[k, 2]), "heading_recomputed_deg": _deg(c[k, 3]),
              "speed_sent_m_s": _round(c[k, 4]), "speed_recomputed_m_s": _round(c[k, 5])}
             for k in np.flatnonzero(differ)[:10]]
    out = {"compared": int(len(c)), "ticks": int(len(np.unique(c[:, 6]))), "reproduced": int((~differ).sum()),
           "differ": int(differ.sum()), "exact": r.recorded,
           "max_heading_diff_deg": round(math.degrees(float(np.nanmax(d_psi, initial=0.0))), 6),
           "max_speed_diff_m_s": round(float(np.nanmax(d_v, initial=0.0)), 6), "first_differing": first}
    if not r.recorded:
        out["tolerance"] = {"heading_rad": SAME_HEADING_RAD, "speed_m_s": SAME_SPEED_M_S}
    return out


def _deg(x) -> float | None:
    return None if math.isnan(x) else round(math.degrees(float(x)), 6)


def _round(x) -> float | None:
    return None if math.isnan(x) else round(float(x), 6)


def last_line(r: Replay) -> str:
    """The replay's verdict in one line: how many setpoints it reproduced and the first that differs."""
    sp = setpoint_summary(r)
    if sp is None:
        return (f"replay: best effort (no tick records and no setpoints of this project in the log): the guidance "
                f"on a grid every {r.scenario.parameters.dt_s:g} s, nothing to compare")
    counts = f"{sp['reproduced']:,} of {sp['compared']:,} setpoints"
    if r.recorded and not sp["compared"]:
        return (f"replay: {len(r.moments):,} ticks re-run from their records; no velocity + yaw setpoint to compare "
                "(ArduPlane's are heading and speed commands)")
    if r.recorded:
        line = f"replay: {counts} reproduced"
    else:
        line = (f"replay: best effort (no tick records in the log: somebody else's, MAVProxy's or QGroundControl's): "
                f"{counts} within {SAME_HEADING_RAD:g} rad and {SAME_SPEED_M_S:g} m/s of those sent")
    if sp["first_differing"]:
        d = sp["first_differing"][0]
        line += (f"; the first that differs: tick {d['tick']} (t = {d['t_s']:.2f} s), vehicle {d['id']}: "
                 f"sent {_said(d['heading_sent_deg'], d['speed_sent_m_s'])}, "
                 f"recomputed {_said(d['heading_recomputed_deg'], d['speed_recomputed_m_s'])}")
    return line


def _said(heading_deg, speed_m_s) -> str:
    return "none" if heading_deg is None else f"ψ {heading_deg:.6f}° V {speed_m_s:.6f} m/s"


def violations(flight: Flight, s: Scenario) -> dict:
    """The safety rules over the replayed ticks: separation (a pair within d_safety), obstacle entries (a
    vehicle inside an obstacle) and, with a fence, leaving it: how many ticks broke each and when first."""
    p, pos, t = s.parameters, flight.position_m, flight.t_s
    d_min_t, _ = metrics.pair_extremes(pos)
    o = s.obstacle_arrays
    rules = {"separation": d_min_t <= p.d_safety_m,
             "obstacle_entry": metrics.obstacle_clearance(pos, o.center_m, o.radius_m) < 0.0}
    if s.fence is not None:
        rules["geofence_exit"] = (geofence.signed_distance_m(pos, s.fence.polygon_m) < 0.0).any(axis=1)
    return {name: {"ticks": int(broken.sum()), "first_t_s": round(float(t[np.argmax(broken)]), 3) if broken.any()
                   else None} for name, broken in rules.items()}


def write(out_dir, r: Replay, log_path, figure: bool = True) -> dict:
    """The run directory (``runlog.write_run``, the scenario as flown) plus, in metrics.json, ``replay``: the
    log, the rule violations and the setpoint comparison; ``setpoints.csv`` with every recorded and recomputed
    setpoint."""
    out, s = Path(out_dir), r.scenario
    summary = runlog.write_run(out, r.flight, s, r.scheme, 0, figure=figure, replay_html=figure)
    summary.pop("seed")
    summary["replay"] = {"log": str(log_path), "sysids": r.sysids, "time_scale": round(r.time_scale, 4),
                         "ticks": ("tick records" if r.recorded else "bridge setpoints" if r.from_setpoints
                                   else f"grid every {s.parameters.dt_s:g} s"),
                         "time_boot_s": [round(float(r.boot_s[0]), 3), round(float(r.boot_s[-1]), 3)],
                         "violations": violations(r.flight, s), "setpoints": setpoint_summary(r)}
    runlog.write_metrics(out, summary)
    if r.setpoints is not None:
        np.savetxt(out / "setpoints.csv", r.setpoints[:, [0, 1, 2, 3, 4, 5, 7]], delimiter=",",
                   fmt=["%.3f", "%d"] + ["%.6f"] * 4 + ["%d"],
                   header="t,id,psi_recorded,psi_recomputed,v_recorded,v_recomputed,reproduced", comments="")
    return summary
