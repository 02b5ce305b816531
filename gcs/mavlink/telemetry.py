"""Per-sysid telemetry in SI units and the shared ENU frame; units are converted here, once.

Only the expected sysids are tracked; HEARTBEAT counts only from component 1 (the autopilot). Positions:
GLOBAL_POSITION_INT through the autopilot geodesy to ENU from the scenario origin. Out-of-range lat/lon/alt
is dropped and logged; nothing from a dropped message reaches the state. Every position then passes the
plausibility gate (``gcs.mavlink.plausibility``) against the vehicle's last accepted one: a time_boot_ms
that does not advance (a late or replayed report), a jump farther than the vehicle can fly or climb since
(a clock running ahead of ours buys no reach), an impossible ground speed, is refused, counted per vehicle
(``implausible``) and logged once per burst; an exact repeat is dropped. A vehicle whose fixes keep being
refused ages as if silent: it goes stale where it last really was.

Frozen telemetry (a vehicle whose time_boot_ms advances while its position does not, though it reports
moving faster than ``MOVING_M_S``: a moving vehicle must move, 0.1 s at 0.5 m/s is 5 cm, five times the
1e-7° resolution) is detected from the message timestamps: ``frozen`` is set and ``position_at`` keeps the
time of the last genuine sample, so the vehicle goes stale as if silent; it clears at the first changed
sample.
ψ from the ground velocity when moving (atan2(vn, ve)), else from the compass heading (ψ = π/2 − hdg).

Boot: an autopilot reports before it knows where it is (ArduPilot sends GLOBAL_POSITION_INT with lat = lon = 0
until its GPS fix, then a position its EKF does not yet use). ``waiting_for`` says what a vehicle still lacks for
a usable position: a fix (GPS_RAW_INT fix_type ≥ 3, where it reports one), an EKF using it
(EKF_STATUS_REPORT's absolute horizontal position, not constant-position mode, where it reports one), a
position at all. On the ground a position while GPS_RAW_INT says there is no fix is none (ArduPlane SITL
reports one from 2.8 s, 16,000 km from its field, until its fix at 8.3 s), and the first fix starts the
plausibility gate afresh. ``heard_at`` is the last message of any kind: the link is judged by it, not by
positions.

Link delay, as MAVROS and QGroundControl measure it: TIMESYNC requests (tc1 = 0, ts1 = our clock in ns)
are answered by ArduPilot and PX4 with their own time (tc1, ns since boot) and our ts1. The best (shortest)
round trip of the last ``TIMESYNC_WINDOW`` gives each vehicle's one-way delay (half of it) and the offset of
its clock from ours, so ``sample_age_s`` says how old a position is since the vehicle measured it, not only
since it arrived. Only replies to requests we sent, with a round trip within ``TIMESYNC_MAX_RTT_S``, count.
"""
import logging
import math
import struct
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .. import geodesy
from . import plausibility
from .refusals import Refusals

log = logging.getLogger(__name__)
MOVING_M_S = 0.5                 # below this ground speed the velocity says nothing about heading
ALT_RANGE_M = (-1000.0, 20000.0)  # AMSL: anything outside is garbage
UNKNOWN_HDG = 65535
TIMESYNC_WINDOW = 8              # replies kept per vehicle (1 Hz requests: the last 8 s)
TIMESYNC_MAX_RTT_S = 5.0
GPS_FIX_3D = 3
AIRSPEED_ESTIMATE_M_S, EAS2TAS_GAIN = 5.0, 0.1   # a plane's EAS2TAS from VFR_HUD: in the air, averaged
FAR_JUMP_M = 1000.0              # a refused position this far from the last: maybe another aircraft's
EKF_POS_HORIZ_ABS, EKF_CONST_POS_MODE, EKF_UNINITIALIZED = 16, 128, 1024    # ESTIMATOR_STATUS_FLAGS
FLIES_ON_TYPES = frozenset((mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_TYPE_FLAPPING_WING,
                            *range(mavlink.MAV_TYPE_VTOL_DUOROTOR, mavlink.MAV_TYPE_VTOL_RESERVED5 + 1),
                            mavlink.MAV_TYPE_VTOL_GYRODYNE))
REFUSAL_TEXTS = ("PreArm:", "Arm:", "Preflight Fail", "Arming denied")       # ArduPilot's and PX4's


class LocalFrame:
    """lat/lon ↔ ENU metres about the scenario origin with one autopilot's formulas (gcs.geodesy)."""

    def __init__(self, lat_deg: float, lon_deg: float, projection: str = "ardupilot"):
        self.lat_deg, self.lon_deg = lat_deg, lon_deg
        self._to_ne, self._to_latlon = geodesy.PROJECTIONS[projection]
        self._scalar = projection == "ardupilot"

    def enu(self, lat_deg, lon_deg) -> np.ndarray:
        if self._scalar and type(lat_deg) is float and type(lon_deg) is float:   # one message: no numpy calls
            north, east = geodesy.ardupilot_ne_from_latlon_one(lat_deg, lon_deg, self.lat_deg, self.lon_deg)
            return np.array((east, north))
        north, east = self._to_ne(lat_deg, lon_deg, self.lat_deg, self.lon_deg)
        return np.stack((east, north), axis=-1)

    def latlon(self, east_m, north_m):
        return self._to_latlon(self.lat_deg, self.lon_deg, north_m, east_m)


@dataclass
class VehicleState:
    sysid: int
    # HEARTBEAT
    mav_type: int | None = None
    autopilot: int | None = None
    base_mode: int = 0
    custom_mode: int | None = None
    system_status: int = 0
    heartbeat_at: float | None = None          # vehicle-clock seconds on the ground when last heard
    heard_at: float | None = None              # the last message of any kind
    # GLOBAL_POSITION_INT
    position_m: np.ndarray | None = None        # ENU (2,)
    alt_rel_m: float = math.nan
    alt_amsl_m: float = math.nan
    velocity_ne_m_s: tuple = (0.0, 0.0)
    heading_rad: float = math.nan               # ψ, counter-clockwise from East
    speed_m_s: float = 0.0
    time_boot_s: float | None = None
    position_at: float | None = None            # ground clock when the last position arrived
    fix: plausibility.Fix | None = None         # the last position the gate accepted
    # a plane's true / equivalent airspeed (VFR_HUD airspeed, WIND), averaged in the air
    eas2tas: float = 1.0
    eas2tas_samples: int = 0
    wind_ne_m_s: tuple = (0.0, 0.0)
    # boot: GPS_RAW_INT, EKF_STATUS_REPORT (None: not reported)
    gps_fix_type: int | None = None
    ekf_flags: int | None = None
    # misc
    landed_state: int = 0
    status_text: str = ""
    status_at: float | None = None
    refusal_text: str = ""                      # the last PreArm/Arm/Preflight Fail text: why it will not arm
    dropped: int = 0
    far_jumps: int = 0                          # positions refused for lying more than FAR_JUMP_M away
    frozen: bool = False                        # values repeat while the timestamps advance
    sample: tuple | None = None                 # last raw (lat, lon, alt, vx, vy) for freeze detection
    counts: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)  # PARAM_VALUE: name → the last value heard
    speed_max_m_s: float | None = None          # what its own parameters say it may fly (the gate's V_max)
    # TIMESYNC: (round trip s, vehicle clock − ours s) of the last replies
    timesync: deque = field(default_factory=lambda: deque(maxlen=TIMESYNC_WINDOW))

    @property
    def flies_on(self) -> bool:
        """An aircraft that cannot stop (HEARTBEAT type fixed wing, flapping wing or a VTOL): left alone, it flies on."""
        return self.mav_type in FLIES_ON_TYPES

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & 128)       # MAV_MODE_FLAG_SAFETY_ARMED

    def age_s(self, now: float) -> float:
        """Since the last position arrived; never negative: the paced clock may have been held back since (a
        negative age predicted positions backwards, 40 m in one loaded run)."""
        return math.inf if self.position_at is None else max(now - self.position_at, 0.0)

    def waiting_for(self) -> str | None:
        """What the vehicle lacks for a usable position (None: it has one), in a ground station's words."""
        if self.gps_fix_type is not None and self.gps_fix_type < GPS_FIX_3D:
            return f"GPS fix (fix type {self.gps_fix_type})"
        if self.position_m is None:
            return "a position (it reports none, or lat = lon = 0)"
        f = self.ekf_flags
        if f is not None and (not f & EKF_POS_HORIZ_ABS or f & (EKF_CONST_POS_MODE | EKF_UNINITIALIZED)):
            return f"its EKF to use GPS (EKF flags 0x{f:x})"
        return None

    @property
    def delay_s(self) -> float | None:
        """One-way link delay: half the best recent TIMESYNC round trip (None before any reply)."""
        return min(self.timesync)[0] / 2 if self.timesync else None

    def sample_age_s(self, now: float) -> float:
        """How long ago the vehicle measured its last position (since it arrived, without TIMESYNC)."""
        if not self.timesync or self.time_boot_s is None or self.frozen:
            return self.age_s(now)
        offset, arrived = min(self.timesync)[1], self.age_s(now)    # measured before it arrived, ≤ 1 round trip
        return min(max(now - (self.time_boot_s - offset), arrived), arrived + 2 * self.delay_s)


class Telemetry:
    """sysid → VehicleState for the expected sysids; everything else is ignored (and counted)."""

    def __init__(self, expected, frame: LocalFrame, limits: plausibility.Limits = plausibility.Limits(), clock=None):
        """limits: the envelope the plausibility gate holds positions to (default: no speed limit); clock: our
        time for the gate (default: the ``now`` given to ``handle``; the bridge's is ``Clock.unpaced``)."""
        self.expected = set(expected)
        self.frame = frame
        self.limits, self.clock = limits, clock
        self.vehicles = {s: VehicleState(s) for s in sorted(self.expected)}
        self.ignored = 0
        self.implausible = Refusals("GLOBAL_POSITION_INT")
        self.on_statustext = None               # callback(sysid, severity, text)
        self._timesync_sent = deque(maxlen=TIMESYNC_WINDOW)   # ts1 of our recent requests

    def timesync_request(self, now: float) -> tuple[int, int]:
        """(tc1, ts1) of a TIMESYNC request stamped with our clock; its replies are then accepted."""
        ts1 = int(now * 1e9)
        self._timesync_sent.append(ts1)
        return 0, ts1

    def handle(self, msg, now: float) -> VehicleState | None:
        v = self.vehicles.get(msg.get_srcSystem())
        if v is None:
            self.ignored += 1
            return None
        kind = msg.get_type()
        v.counts[kind] = v.counts.get(kind, 0) + 1
        v.heard_at = now
        handler = getattr(self, "_" + kind.lower(), None)
        if handler is not None:
            try:
                handler(v, msg, now)
            except (ValueError, TypeError, OverflowError) as e:
                v.dropped += 1
                log.warning("vehicle %d: dropped bad %s (%s)", v.sysid, kind, e)
        return v

    def _heartbeat(self, v, msg, now):
        if msg.get_srcComponent() != 1 or msg.type == 6:        # autopilot only, not a GCS
            return
        v.mav_type, v.autopilot = msg.type, msg.autopilot
        v.base_mode, v.custom_mode, v.system_status = msg.base_mode, msg.custom_mode, msg.system_status
        v.heartbeat_at = now

    def _global_position_int(self, v, msg, now):
        t = msg.time_boot_ms * 1e-3
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        vn, ve = msg.vx * 0.01, msg.vy * 0.01
        alt_amsl, alt_rel = msg.alt * 1e-3, msg.relative_alt * 1e-3
        if (lat, lon) == (0.0, 0.0) or (v.gps_fix_type is not None and v.gps_fix_type < GPS_FIX_3D and not v.armed):
            v.dropped += 1                                       # no fix yet
            return
        if not (abs(lat) <= 90 and abs(lon) <= 180 and ALT_RANGE_M[0] <= alt_amsl <= ALT_RANGE_M[1]
                and ALT_RANGE_M[0] <= alt_rel <= ALT_RANGE_M[1]):
            v.dropped += 1
            log.info("vehicle %d: dropped GLOBAL_POSITION_INT out of range (lat %s lon %s alt %s)", v.sysid,
                     lat, lon, alt_amsl)
            return
        sample = (msg.lat, msg.lon, msg.alt, msg.vx, msg.vy)
        if t == v.time_boot_s and sample == v.sample:
            v.dropped += 1                                       # the same report twice
            return
        position = self.frame.enu(lat, lon)
        heard = self.clock() if self.clock else now
        fix = plausibility.Fix(t, heard, float(position[0]), float(position[1]), alt_rel, math.hypot(vn, ve))
        limits = self.limits
        if v.speed_max_m_s is not None and v.speed_max_m_s > limits.speed_max_m_s:
            limits = limits._replace(speed_max_m_s=v.speed_max_m_s)      # a plane cruising above the scenario's
        why = plausibility.refusal(v.fix, fix, limits)
        if why is not None:
            self.implausible.add(v.sysid, now, why)
            if v.fix is not None and math.hypot(fix.east_m - v.fix.east_m, fix.north_m - v.fix.north_m) > FAR_JUMP_M:
                v.far_jumps += 1
            return
        v.fix = fix
        frozen = sample == v.sample and math.hypot(vn, ve) >= MOVING_M_S
        if frozen != v.frozen:
            log.warning("vehicle %d: telemetry %s at time_boot %.1f s", v.sysid,
                        "frozen (position repeats while moving)" if frozen else "moving again", t)
        v.frozen, v.sample, v.time_boot_s = frozen, sample, t
        if frozen:
            return                                               # nothing new: the data keeps ageing
        v.position_at = now
        v.position_m = position
        v.alt_rel_m, v.alt_amsl_m = alt_rel, alt_amsl
        v.velocity_ne_m_s = (vn, ve)
        v.speed_m_s = fix.speed_m_s
        if v.speed_m_s >= MOVING_M_S:
            v.heading_rad = math.atan2(vn, ve) % (2 * math.pi)
        elif msg.hdg != UNKNOWN_HDG:
            v.heading_rad = (0.5 * math.pi - math.radians(msg.hdg * 0.01)) % (2 * math.pi)

    def _timesync(self, v, msg, now):
        if msg.tc1 == 0 or msg.ts1 not in self._timesync_sent:
            return                                               # a request to us, or not an answer to ours
        rtt = now - msg.ts1 * 1e-9
        if 0.0 <= rtt <= TIMESYNC_MAX_RTT_S:
            v.timesync.append((rtt, msg.tc1 * 1e-9 - (msg.ts1 * 1e-9 + rtt / 2)))

    def _param_value(self, v, msg, now):
        name = msg.param_id if isinstance(msg.param_id, str) else bytes(msg.param_id).decode("ascii", "replace")
        value = msg.param_value
        if v.autopilot == mavlink.MAV_AUTOPILOT_PX4 and msg.param_type == mavlink.MAV_PARAM_TYPE_INT32:
            value = struct.unpack("<i", struct.pack("<f", value))[0]     # PX4: an int's bytes in the float
        if not math.isfinite(value):
            raise ValueError(f"{name} = {value}")
        v.params[name.rstrip("\x00")] = float(value)

    def _gps_raw_int(self, v, msg, now):
        fixed = msg.fix_type >= GPS_FIX_3D
        if fixed and not (v.gps_fix_type or 0) >= GPS_FIX_3D and not v.armed:
            v.fix, v.far_jumps = None, 0            # what it reported before its fix was no GPS's
        v.gps_fix_type = int(msg.fix_type)

    def _ekf_status_report(self, v, msg, now):
        v.ekf_flags = int(msg.flags)

    def _wind(self, v, msg, now):
        """WIND: the direction it comes from (deg) and its speed: the air's velocity is the opposite way."""
        toward = math.radians(msg.direction)
        v.wind_ne_m_s = (-msg.speed * math.cos(toward), -msg.speed * math.sin(toward))

    def _vfr_hud(self, v, msg, now):
        """In the air (above AIRSPEED_ESTIMATE_M_S), the ratio of the true airspeed (ground velocity less the wind)
        to the equivalent one reported, averaged (EAS2TAS_GAIN)."""
        if not msg.airspeed > AIRSPEED_ESTIMATE_M_S or v.position_m is None:
            return
        true = math.hypot(v.velocity_ne_m_s[0] - v.wind_ne_m_s[0], v.velocity_ne_m_s[1] - v.wind_ne_m_s[1])
        gain = max(EAS2TAS_GAIN, 1.0 / (v.eas2tas_samples + 1))
        v.eas2tas += gain * (true / msg.airspeed - v.eas2tas)
        v.eas2tas_samples += 1

    def _extended_sys_state(self, v, msg, now):
        v.landed_state = msg.landed_state

    def _statustext(self, v, msg, now):
        text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
        v.status_text, v.status_at = text.rstrip("\x00"), now
        if v.status_text.startswith(REFUSAL_TEXTS):
            v.refusal_text = v.status_text
        if self.on_statustext:
            self.on_statustext(v.sysid, msg.severity, v.status_text)

    # --- the swarm as arrays, in sysid order ---
    def current(self, sysids, now: float, stale_s: float) -> np.ndarray:
        """(N,) bool: whose telemetry is current at now, heard within stale_s and not frozen."""
        vs = [self.vehicles[s] for s in sysids]
        return np.array([v.age_s(now) <= stale_s and not v.frozen for v in vs], dtype=bool).reshape(len(vs))

    def arrays(self, sysids):
        """(position (N, 2), ψ (N,), V (N,)) of the given sysids from their last telemetry."""
        vs = [self.vehicles[s] for s in sysids]
        position = np.array([v.position_m for v in vs], dtype=float).reshape(len(vs), 2)
        heading = np.array([v.heading_rad if math.isfinite(v.heading_rad) else 0.0 for v in vs])
        speed = np.array([v.speed_m_s for v in vs])
        return position, heading, speed
