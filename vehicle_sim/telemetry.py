"""Telemetry: which messages a vehicle streams at what rate, and how each is built from its state.

Rates follow the autopilot: ArduPilot streams groups set by REQUEST_DATA_STREAM (SRn_* defaults: copter 0,
plane 1 Hz) and any message by SET_MESSAGE_INTERVAL; PX4 has its own default table and only honours
SET_MESSAGE_INTERVAL. Units are converted here, once, from SI to the wire.
"""
import math
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink

SYS_STATUS, SYSTEM_TIME, GPS_RAW_INT, ATTITUDE = 1, 2, 24, 30
LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD = 32, 33, 74
AUTOPILOT_VERSION, WIND, EKF_STATUS_REPORT, HOME_POSITION, EXTENDED_SYS_STATE = 148, 168, 193, 242, 245
GRAVITY_M_S2 = 9.80665
SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS)
PREARM = 0x10000000          # MAV_SYS_STATUS_PREARM_CHECK


class Kinematics(NamedTuple):
    """What the vehicle's sensors report (GPS noise included, maybe frozen); SI units, NED velocities."""

    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    north_m: float
    east_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    yaw_rad: float            # NED yaw = compass heading, (−π, π]
    roll_rad: float
    yaw_rate_rad_s: float
    airspeed_m_s: float


class Streams:
    """Per-message intervals: group/default rates, overridden by SET_MESSAGE_INTERVAL."""

    def __init__(self, default_hz: dict, groups: dict):
        self.groups = groups                  # REQUEST_DATA_STREAM id → message ids
        self.base_hz = dict(default_hz)
        self.override_s: dict[int, float] = {}
        self.next_due: dict[int, float] = {}
        self._reschedule(0.0)

    def interval_s(self, msg_id: int):
        if msg_id in self.override_s:
            return self.override_s[msg_id] if self.override_s[msg_id] > 0 else None
        hz = self.base_hz.get(msg_id, 0.0)
        return 1.0 / hz if hz > 0 else None

    def set_interval(self, msg_id: int, interval_us: float, t_s: float) -> None:
        """SET_MESSAGE_INTERVAL: −1 stop, 0 back to the default, else the interval in µs."""
        if interval_us == 0:
            self.override_s.pop(msg_id, None)
        else:
            self.override_s[msg_id] = -1.0 if interval_us < 0 else interval_us * 1e-6
        self._reschedule(t_s)

    def set_group(self, stream_id: int, hz: float, t_s: float) -> None:
        """REQUEST_DATA_STREAM: a group (0 = all) at hz (0 = stop)."""
        ids = {m for g in self.groups.values() for m in g} if stream_id == 0 else self.groups.get(stream_id, ())
        for m in ids:
            self.base_hz[m] = hz
            self.override_s.pop(m, None)
        self._reschedule(t_s)

    def _reschedule(self, t_s: float) -> None:
        ids = set(self.base_hz) | set(self.override_s)
        self.next_due = {m: t_s for m in ids if self.interval_s(m) is not None}
        self.next_any_s = min(self.next_due.values(), default=math.inf)

    def due(self, t_s: float):
        """Message ids due at t_s (each rescheduled one interval on, never bunching after a stall)."""
        if t_s < self.next_any_s:
            return []
        out = []
        for m, due in self.next_due.items():
            if due <= t_s:
                out.append(m)
                self.next_due[m] = max(due + self.interval_s(m), t_s)
        self.next_any_s = min(self.next_due.values(), default=math.inf)
        return out


def _cdeg(rad: float) -> int:
    return int(round(math.degrees(rad) % 360.0 * 100)) % 36000


def build(v, msg_id: int, t_s: float, k: Kinematics):
    """The message msg_id of vehicle v at simulated time t_s, or None if it cannot say yet."""
    mav, boot_ms = v.mav, int(t_s * 1000) & 0xFFFFFFFF
    ground_m_s = math.hypot(k.vn_m_s, k.ve_m_s)
    alt_amsl_m = v.origin.alt_m + k.alt_rel_m
    boot = v.boot
    fix = boot.fix(t_s)
    if msg_id == SYS_STATUS:
        health = SENSORS if fix else SENSORS & ~mavlink.MAV_SYS_STATUS_SENSOR_GPS
        health |= PREARM if boot.armable(t_s) else 0
        return mav.sys_status_encode(SENSORS | PREARM, SENSORS | PREARM, health, 200, 12600, 1000, 90,
                                     0, 0, 0, 0, 0, 0)
    if msg_id == SYSTEM_TIME:
        return mav.system_time_encode(0, boot_ms)
    if msg_id == GPS_RAW_INT:
        if not fix:
            return mav.gps_raw_int_encode(int(t_s * 1e6), 0, 0, 0, 0, 65535, 65535, 0, 0, 0)
        return mav.gps_raw_int_encode(int(t_s * 1e6), 3, int(k.lat_deg * 1e7), int(k.lon_deg * 1e7),
                                      int(alt_amsl_m * 1000), 80, 120, int(ground_m_s * 100),
                                      _cdeg(math.atan2(k.ve_m_s, k.vn_m_s)) if ground_m_s > 0.2 else 0, 12)
    if msg_id == ATTITUDE:
        return mav.attitude_encode(boot_ms, k.roll_rad, 0.0, k.yaw_rad, 0.0, 0.0, k.yaw_rate_rad_s)
    if msg_id == LOCAL_POSITION_NED:
        if not boot.position_ok(t_s):
            return None
        return mav.local_position_ned_encode(boot_ms, k.north_m, k.east_m, -k.alt_rel_m, k.vn_m_s, k.ve_m_s,
                                             k.vd_m_s)
    if msg_id == GLOBAL_POSITION_INT:
        known = boot.position(t_s)
        if not (known or boot.timeline.unfixed_positions):
            return None
        lat_e7, lon_e7 = (int(k.lat_deg * 1e7), int(k.lon_deg * 1e7)) if known else (0, 0)
        return mav.global_position_int_encode(boot_ms, lat_e7, lon_e7,
                                              int(alt_amsl_m * 1000), int(k.alt_rel_m * 1000),
                                              int(k.vn_m_s * 100), int(k.ve_m_s * 100), int(k.vd_m_s * 100),
                                              _cdeg(k.yaw_rad))
    if msg_id == VFR_HUD:
        return mav.vfr_hud_encode(k.airspeed_m_s, ground_m_s, int(round(math.degrees(k.yaw_rad))) % 360,
                                  50 if v.armed else 0, alt_amsl_m, -k.vd_m_s)
    if msg_id == EXTENDED_SYS_STATE:
        return mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, v.landed_state())
    if msg_id == WIND:                    # ArduPilot's: where it comes from (deg), its speed
        east, north = v.swarm.wind_m_s
        return mav.wind_encode(math.degrees(math.atan2(-east, -north)) % 360.0, math.hypot(east, north), 0.0)
    if msg_id == EKF_STATUS_REPORT:
        flags = boot.ekf_flags(t_s)
        return None if flags is None else mav.ekf_status_report_encode(flags, 0.1, 0.1, 0.1, 0.1, 0.0)
    if msg_id == HOME_POSITION:
        if not boot.home(t_s):
            return None
        h = v.home
        return mav.home_position_encode(int(h.lat_deg * 1e7), int(h.lon_deg * 1e7), int(h.alt_amsl_m * 1000),
                                        h.north_m, h.east_m, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(t_s * 1e6))
    if msg_id == AUTOPILOT_VERSION:
        major, minor, patch = v.firmware_version
        caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | v.extra_capabilities)
        return mav.autopilot_version_encode(caps, (major << 24) | (minor << 16) | (patch << 8) | 255, 0, 0, 0,
                                            [0] * 8, [0] * 8, [0] * 8, 0, 0, v.sysid)
    return None


def roll_for_turn(speed_m_s: float, turn_rate_rad_s: float) -> float:
    """Coordinated-turn bank: tan φ = V·ψ̇/g; ψ̇ anticlockwise (left) is a negative roll."""
    return -math.atan(speed_m_s * turn_rate_rad_s / GRAVITY_M_S2)


SENDABLE = {SYS_STATUS, SYSTEM_TIME, GPS_RAW_INT, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD,
            EXTENDED_SYS_STATE, HOME_POSITION, AUTOPILOT_VERSION, EKF_STATUS_REPORT, WIND}
