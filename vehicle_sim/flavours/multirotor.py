"""What a multirotor does whichever autopilot flies it: hover, fly a setpoint, return and land."""
import logging
import math

from .. import setpoints

log = logging.getLogger(__name__)
ARRIVED_M = 1.0


class Multirotor:
    """Mixin for a Vehicle flavour whose airframe can hover. Needs ``rtl_alt_m()``, ``land_speed_m_s()``,
    ``cruise_m_s()`` and ``loop_settings()["accel_max_m_s2"]``; keeps ``rtl_phase`` (None, "climb", "return", "land") and ``setpoint_kind``."""

    rtl_phase = None
    setpoint_kind = None       # None (holding), "velocity" or "position"
    velocity_sent_s = -math.inf

    def hover(self, t_s=None):
        s, i = self.swarm, self.i
        s.stop(i)
        s.hold_altitude(i, float(s.alt_m[i]))
        self.rtl_phase, self.setpoint_kind = None, None

    def start_rtl(self, t_s):
        self.hover()
        self.rtl_phase = "climb" if self.airborne else None

    def start_land(self, t_s):
        self.hover()
        self.swarm.climb_at(self.i, -self.land_speed_m_s())

    def update_rtl(self, t_s):
        s, i = self.swarm, self.i
        if self.rtl_phase == "climb":
            target = max(self.rtl_alt_m(), float(s.alt_m[i]))
            s.hold_altitude(i, target)
            if s.alt_m[i] >= target - 0.5:
                self.rtl_phase = "return"
                self.go_to(self.home.position_m, self.cruise_m_s())
        elif self.rtl_phase == "return":
            if math.dist(s.position_m[i], self.home.position_m) < ARRIVED_M:
                self.rtl_phase = "land"
                s.stop(i)
                s.climb_at(i, -self.land_speed_m_s())

    def go_to(self, target_m, speed_m_s):
        """Fly to an ENU point and stop, braking at half the inner loop's acceleration limit (so that its jerk
        ramp and velocity lag fit in the stopping distance: < 1 m overshoot from 10 m/s at the defaults); the
        paper's vehicle, without one, as Eq. 1 brakes."""
        brake = (0.5 * self.loop_settings(self.params)["accel_max_m_s2"] if self.swarm.loop.reads_params
                 else float("inf"))
        self.swarm.go_to(self.i, target_m, speed_m_s, brake)

    def fly_to(self, target_m, alt_m, speed_m_s):
        """Fly to an ENU point and altitude above home, and hold there (position target: never times out)."""
        self.hover()
        self.go_to(target_m, speed_m_s)
        self.swarm.hold_altitude(self.i, alt_m)
        self.setpoint_kind = "position"

    def apply_setpoint(self, msg, t_s):
        """Fly a SET_POSITION_TARGET_*; an invalid one stops the vehicle (ArduCopter's rule)."""
        pose = self.pose()
        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            sp = setpoints.from_local_ned(msg, pose)
        else:
            sp = setpoints.from_global_int(msg, pose, self.sensors.enu)
        s, i = self.swarm, self.i
        if sp.kind == setpoints.INVALID:
            log.warning("vehicle %d: invalid setpoint, stopping", self.sysid)
            self.hover()
        elif sp.kind == setpoints.VELOCITY:
            east, north = sp.velocity_m_s
            speed = math.hypot(east, north)
            s.fly_velocity(i, math.atan2(north, east) if speed > 1e-3 else float(s.heading_rad[i]), speed)
            s.climb_at(i, sp.climb_m_s)
            self.setpoint_kind, self.velocity_sent_s = "velocity", t_s
        else:
            self.go_to(sp.position_m, self.cruise_m_s())
            s.hold_altitude(i, sp.alt_m)
            self.setpoint_kind = "position"
        self.rtl_phase = None
        return sp
