"""SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT → one plain setpoint in the simulator's ENU frame.

type_mask: a set bit means ignore the field; position, velocity, acceleration each come as a full set of
three axes (mavlink-notes §1). Anything invalid (unknown frame, NaN in a used field, a speed component over
1000 m/s, FORCE_SET with acceleration, nothing to use) is ``INVALID``: ArduCopter stops the vehicle.
"""
import math
from typing import NamedTuple, Optional

POS, VEL, ACC, FORCE = 0x007, 0x038, 0x1C0, 0x200
POSITION, VELOCITY, INVALID = "position", "velocity", "invalid"
LOCAL_FRAMES = {1, 7, 8, 9}                 # LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED
GLOBAL_AMSL, GLOBAL_RELATIVE, GLOBAL_TERRAIN = {0, 5}, {3, 6}, {10, 11}


class Setpoint(NamedTuple):
    kind: str
    position_m: Optional[tuple] = None      # ENU target (x East, y North) from the scenario origin
    alt_m: Optional[float] = None           # above home
    velocity_m_s: Optional[tuple] = None    # ENU (east, north)
    climb_m_s: float = 0.0


class Pose(NamedTuple):
    """Where the vehicle is: ENU position and boot position (EKF origin), altitude, compass yaw (rad)."""

    position_m: tuple
    ekf_origin_m: tuple
    alt_m: float
    yaw_rad: float
    home_amsl_m: float


def _used(msg, mask_bits, names):
    return [] if msg.type_mask & mask_bits == mask_bits else [getattr(msg, n) for n in names]


def _kind(msg, pos, vel, acc):
    if any(not math.isfinite(x) for x in pos + vel + acc):
        return INVALID
    if any(abs(x) > 1000.0 for x in vel) or (msg.type_mask & FORCE and acc):
        return INVALID
    if pos:
        return POSITION
    if vel or acc:
        return VELOCITY
    return INVALID


def _ned_to_enu(north, east):
    return east, north


def from_local_ned(msg, pose: Pose) -> Setpoint:
    pos = _used(msg, POS, ("x", "y", "z"))
    vel = _used(msg, VEL, ("vx", "vy", "vz"))
    acc = _used(msg, ACC, ("afx", "afy", "afz"))
    kind = _kind(msg, pos, vel, acc) if msg.coordinate_frame in LOCAL_FRAMES else INVALID
    if kind == INVALID:
        return Setpoint(INVALID)
    body = msg.coordinate_frame in (8, 9)
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)

    def rotate(x, y):           # body (forward, right) → NED (north, east)
        return (x * c - y * s, x * s + y * c) if body else (x, y)

    velocity, climb = None, 0.0
    if vel:
        velocity = _ned_to_enu(*rotate(vel[0], vel[1]))
        climb = -vel[2]
    elif kind == VELOCITY:      # acceleration only: hold the present velocity (not modelled further)
        velocity = (0.0, 0.0)
    if kind == VELOCITY:
        return Setpoint(VELOCITY, velocity_m_s=velocity, climb_m_s=climb)
    north, east = rotate(pos[0], pos[1])
    if msg.coordinate_frame == 1:
        base, alt = pose.ekf_origin_m, -pos[2]
    else:
        base, alt = pose.position_m, pose.alt_m - pos[2]
    return Setpoint(POSITION, (base[0] + east, base[1] + north), alt, velocity, climb)


def from_global_int(msg, pose: Pose, enu_of_latlon) -> Setpoint:
    pos = _used(msg, POS, ("lat_int", "lon_int", "alt"))
    vel = _used(msg, VEL, ("vx", "vy", "vz"))
    acc = _used(msg, ACC, ("afx", "afy", "afz"))
    frames = GLOBAL_AMSL | GLOBAL_RELATIVE | GLOBAL_TERRAIN
    kind = _kind(msg, pos, vel, acc) if msg.coordinate_frame in frames else INVALID
    if kind == INVALID:
        return Setpoint(INVALID)
    velocity = _ned_to_enu(vel[0], vel[1]) if vel else (0.0, 0.0)
    climb = -vel[2] if vel else 0.0
    if kind == VELOCITY:
        return Setpoint(VELOCITY, velocity_m_s=velocity, climb_m_s=climb)
    alt = pos[2] - pose.home_amsl_m if msg.coordinate_frame in GLOBAL_AMSL else pos[2]
    xy = enu_of_latlon(pos[0] * 1e-7, pos[1] * 1e-7)
    return Setpoint(POSITION, (float(xy[0]), float(xy[1])), alt, velocity if vel else None, climb)
