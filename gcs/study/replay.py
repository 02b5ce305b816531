"""Any flight log in, the paper's run directory out (``gcs-swarm replay LOG.tlog --config FILE --out DIR``).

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

from . import formation, metrics, runlog
from .simulate import Flight
from ..guidance import geofence
from ..guidance.control import Scheme
from ..mavlink import autopilots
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
KEPT = ("HEARTBEAT", "GLOBAL_POSITION_INT", "TIMESYNC", "SET_POSITION_TARGET_LOCAL_NED", "PARAM_VALUE")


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


def bursts(logged: Logged) -> list[Burst]:
    """The bridge's ticks: runs of velocity + yaw setpoints, one per vehicle in increasing sysid order (as the
    bridge sends them), split where the sysid does not increase, or where a vehicle's message came between
    after a gap of most of a tick period (the usual spacing of one vehicle's setpoints; ticks are at least half
    a period apart): the bridge's own log has nothing between one tick's setpoints (however long the machine
    kept it from running), a relaying MAVProxy's log may. Hover bursts before the formation phase (every speed
    0) are left out."""
    found = [(k, m) for k, m in enumerate(logged.messages)
             if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and m.type_mask == VEL_YAW_MASK
             and m.coordinate_frame == MAV_FRAME_LOCAL_NED and m.target_system in logged.vehicles
             and m.get_srcSystem() not in logged.vehicles]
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
        speed = math.hypot(m.vx, m.vy)                   # at a stop the heading is the yaw sent with it
        burst.setpoints[m.target_system] = ((math.atan2(m.vx, m.vy) if speed > 0 else 0.5 * math.pi - m.yaw)
                                            % (2 * math.pi), speed)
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
    say (its flavour from its HEARTBEAT)."""
    kinds = {sysid: _kind(telemetry.vehicles[sysid]) for sysid in sysids}
    envelope = replace(s.parameters, hovers=s.parameters.hovers and all(k is not None and k.hovers
                                                                        for k in kinds.values())).envelope
    for sysid in sysids:
        own = vehicle_envelope(telemetry.vehicles[sysid])
        if own is not None:
            try:
                envelope = envelope.tighter(own)
            except ValueError:
                raise LogError(f"vehicle {sysid}'s speed band {own.speed_min_m_s:g}-{own.speed_max_m_s:g} m/s leaves "
                               "no speed in the scenario's: the bridge would not have flown it") from None
    return formation.live(replace(s, parameters=s.parameters.within(envelope)))


@dataclass
class Replay:
    scenario: Scenario            # as flown: within the vehicles' envelopes
    flight: Flight
    sysids: list
    time_scale: float
    boot_s: np.ndarray            # (T,) the newest time_boot heard at each tick (the vehicles' clock, s)
    setpoints: np.ndarray | None  # (R, 7) t, id, ψ recorded, ψ recomputed, V recorded, V recomputed, tick
    from_setpoints: bool          # the ticks are the bridge's (else a regular grid)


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


def replay(path, s: Scenario, scheme: Scheme, sysids=None, predicted: bool = True, stale_s: float = 1.5,
           ghost_horizon_s: float | None = None, scale: float | None = None,
           allow_truncated: bool = False) -> Replay:
    """Replay a tlog against scenario s (see the module's docstring)."""
    logged = read(path, sysids, allow_truncated)
    ghost_horizon_s = formation.ghost_horizon_s() if ghost_horizon_s is None else ghost_horizon_s
    frame = LocalFrame(s.origin.lat_deg, s.origin.lon_deg, "ardupilot")
    check_frame(logged, s, frame, path)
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
    rows, compared, topology = [], [], None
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
                s = flown(s, telemetry, vehicles)
                topology = formation.initial_topology(s, scheme, telemetry.arrays(vehicles)[0])
            t, boot = now[k] - t0, max(telemetry.vehicles[v].time_boot_s for v in vehicles)
            target = np.asarray(s.target.position_at(t), dtype=float)
            _, tick, _ = formation.from_telemetry(s, scheme, telemetry, vehicles, now[k], target, topology,
                                                  stale_s, ghost_horizon_s, predicted and burst is not None, fresh)
            rows.append((t, *telemetry.arrays(vehicles), tick, target, boot))
            if burst is not None:
                p = s.parameters
                for v, (psi, speed_rec) in burst.setpoints.items():
                    i = index[v]
                    compared.append((t, v, psi, tick.heading_rad[i] % (2 * math.pi), speed_rec,
                                     np.clip(tick.speed_m_s[i], p.envelope.speed_min_m_s, p.speed_max_m_s), len(rows)))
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
    flight = _flight(s, rows)
    return Replay(s, flight, vehicles, scale, np.array([r[6] for r in rows]),
                  np.array(compared, dtype=float).reshape(-1, 7) if ticks else None, bool(ticks))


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
    """Recorded against recomputed setpoints: counts, the largest differences and the first ticks that differ."""
    if r.setpoints is None:
        return None
    c = r.setpoints
    d_psi = np.abs(np.remainder(c[:, 3] - c[:, 2] + math.pi, 2 * math.pi) - math.pi)
    d_v = np.abs(c[:, 5] - c[:, 4])
    differ = (d_psi > SAME_HEADING_RAD) | (d_v > SAME_SPEED_M_S)
    first = [{"t_s": round(float(c[k, 0]), 3), "id": int(c[k, 1]), "heading_deg": round(math.degrees(d_psi[k]), 4),
              "speed_m_s": round(float(d_v[k]), 4)} for k in np.flatnonzero(differ)[:10]]
    return {"compared": int(len(c)), "ticks": int(len(np.unique(c[:, 6]))), "differ": int(differ.sum()),
            "max_heading_diff_deg": round(math.degrees(float(d_psi.max(initial=0.0))), 6),
            "max_speed_diff_m_s": round(float(d_v.max(initial=0.0)), 6),
            "tolerance": {"heading_rad": SAME_HEADING_RAD, "speed_m_s": SAME_SPEED_M_S}, "first_differing": first}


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


def write(out_dir, r: Replay, scheme: Scheme, log_path, figure: bool = True) -> dict:
    """The run directory (``runlog.write_run``, the scenario as flown) plus, in metrics.json, ``replay``: the
    log, the rule violations and the setpoint comparison; ``setpoints.csv`` with every recorded and recomputed
    setpoint."""
    out, s = Path(out_dir), r.scenario
    summary = runlog.write_run(out, r.flight, s, scheme, 0, figure=figure, replay_html=figure)
    summary.pop("seed")
    summary["replay"] = {"log": str(log_path), "sysids": r.sysids, "time_scale": round(r.time_scale, 4),
                         "ticks": "bridge setpoints" if r.from_setpoints else f"grid every {s.parameters.dt_s:g} s",
                         "time_boot_s": [round(float(r.boot_s[0]), 3), round(float(r.boot_s[-1]), 3)],
                         "violations": violations(r.flight, s), "setpoints": setpoint_summary(r)}
    runlog.write_metrics(out, summary)
    if r.setpoints is not None:
        np.savetxt(out / "setpoints.csv", r.setpoints[:, :6], delimiter=",", fmt=["%.3f", "%d"] + ["%.6f"] * 4,
                   header="t,id,psi_recorded,psi_recomputed,v_recorded,v_recomputed", comments="")
    return summary
