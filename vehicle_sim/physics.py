"""The simulated aircraft: every vehicle's flight controller inner loop and Eq. 1, one numpy step for all.

Each vehicle is told *what* to fly (``nav``: hold a course and speed, go to a point and stop, orbit a
point) and *how high* (a target altitude, or a climb rate). The navigation here turns that into a course
and speed setpoint; the autopilot's inner loop (``vehicle_sim.inner_loops``: the firmware's, or the paper's
Eq. 14–15) turns that into u_ψ, u_V, and ``gcs.guidance.model.step`` (Eq. 1) moves the aircraft within the
loop's envelope (a plane never below its stall speed in the air; a copter or anything on the ground down to 0).

No clocks, sockets or MAVLink here: the I/O loop calls :meth:`Swarm.step` from outside.
"""
from dataclasses import dataclass

import numpy as np

from gcs.guidance import model
from gcs.guidance.angles import wrap_2pi

from .inner_loops import HOVER_SPEED_M_S, PaperLoop

VELOCITY, GOTO, ORBIT = 0, 1, 2      # nav kinds
ORBIT_GAIN = 1.0                     # how hard an orbit converges on its circle (dimensionless)
GOTO_GAIN_1_S = 0.5                  # approach speed = gain · distance, capped at the commanded speed
ALT_GAIN_1_S = 1.0                   # climb rate = gain · altitude error, within the climb limits


@dataclass(frozen=True)
class Airframe:
    """The paper's vehicle (``PaperLoop``), SI units; the speeds are airspeeds. speed_min_m_s > 0: a plane,
    which cannot hover; climb and sink limits hold for every inner loop."""

    speed_min_m_s: float        # in the air (0 for a copter)
    speed_max_m_s: float
    turn_rate_max_rad_s: float
    climb_max_m_s: float
    sink_max_m_s: float
    k_psi_1_s: float
    k_v_1_s: float
    wind_drifts: bool           # a plane flies in the air mass; a copter's position loop cancels the wind


class Swarm:
    """State and setpoints of N vehicles as arrays; positions ENU in m from the origin, altitude above it."""

    def __init__(self, airframe: Airframe, position_m, heading_rad, wind_m_s=(0.0, 0.0), loop=None):
        n = len(heading_rad)
        self.airframe = airframe
        self.loop = PaperLoop(airframe) if loop is None else loop
        self.t_s = 0.0
        self.position_m = np.array(position_m, dtype=float).reshape(n, 2)
        self.heading_rad = np.array(heading_rad, dtype=float)
        self.speed_m_s = np.zeros(n)
        self.alt_m = np.zeros(n)
        self.climb_m_s = np.zeros(n)
        self.turn_rate_rad_s = np.zeros(n)
        self.airborne = np.zeros(n, dtype=bool)
        self.wind_m_s = np.asarray(wind_m_s, dtype=float)
        # setpoints
        self.nav = np.full(n, VELOCITY)
        self.course_cmd_rad = self.heading_rad.copy()
        self.speed_cmd_m_s = np.zeros(n)
        self.turn_accel_m_s2 = np.full(n, np.nan)   # a course setpoint's lateral acceleration limit; NaN: none
        self.brake_m_s2 = np.full(n, np.inf)         # a go-to's deceleration on its approach
        self.target_m = self.position_m.copy()
        self.radius_m = np.full(n, 50.0)
        self.orbit_direction = np.full(n, -1.0)     # −1 clockwise (ArduPilot's default), +1 anticlockwise
        self.alt_target_m = np.zeros(n)
        self.climb_cmd_m_s = np.full(n, np.nan)     # NaN: hold alt_target_m

    @property
    def n(self) -> int:
        return len(self.heading_rad)

    def ground_velocity_m_s(self):
        """(N, 2) ENU velocity over the ground, wind included."""
        v = self.speed_m_s[:, None] * np.stack((np.cos(self.heading_rad), np.sin(self.heading_rad)), axis=-1)
        if self.airframe.wind_drifts:
            v = v + np.where(self.airborne[:, None], self.wind_m_s, 0.0)
        return v

    # --- setpoints (vehicle by vehicle, from the MAVLink side) ---
    def fly_velocity(self, i, course_rad, speed_m_s, turn_accel_m_s2=np.nan):
        self.nav[i], self.course_cmd_rad[i], self.speed_cmd_m_s[i] = VELOCITY, course_rad, speed_m_s
        self.turn_accel_m_s2[i] = turn_accel_m_s2

    def stop(self, i):
        """Brake to a hover (a plane cannot: it orbits where it is)."""
        if self.airframe.speed_min_m_s > 0:
            self.orbit(i, self.position_m[i], self.radius_m[i], self.speed_m_s[i])
        else:
            self.fly_velocity(i, self.heading_rad[i], 0.0)

    def go_to(self, i, target_m, speed_m_s, brake_m_s2=np.inf):
        """Fly to target_m and stop there, slowing down at most at brake_m_s2 (approach speed √(2·a·d))."""
        self.nav[i], self.target_m[i], self.speed_cmd_m_s[i] = GOTO, target_m, speed_m_s
        self.turn_accel_m_s2[i], self.brake_m_s2[i] = np.nan, brake_m_s2

    def orbit(self, i, center_m, radius_m, speed_m_s, direction=-1.0):
        self.nav[i], self.target_m[i], self.radius_m[i] = ORBIT, center_m, max(radius_m, 1.0)
        self.speed_cmd_m_s[i], self.orbit_direction[i] = speed_m_s, direction
        self.turn_accel_m_s2[i] = np.nan

    @property
    def orbiting(self) -> np.ndarray:
        """(N,) which vehicles circle a point (``orbit``: target_m, radius_m, orbit_direction)."""
        return self.nav == ORBIT

    def hold_altitude(self, i, alt_m):
        self.alt_target_m[i], self.climb_cmd_m_s[i] = alt_m, np.nan

    def climb_at(self, i, climb_m_s):
        self.climb_cmd_m_s[i] = climb_m_s

    # --- the inner loop and Eq. 1 ---
    def _course_and_speed(self):
        course, speed = self.course_cmd_rad.copy(), self.speed_cmd_m_s.copy()
        d = self.target_m - self.position_m
        dist = np.hypot(d[:, 0], d[:, 1])
        goto = self.nav == GOTO
        far = goto & (dist > 0.5)
        course[far] = np.arctan2(d[far, 1], d[far, 0])
        with np.errstate(invalid="ignore"):                  # inf · 0: unlimited braking at the point itself
            approach = np.where(dist[goto] > 0.0, np.sqrt(2.0 * self.brake_m_s2[goto] * dist[goto]), 0.0)
        speed[goto] = np.minimum(np.minimum(speed[goto], GOTO_GAIN_1_S * dist[goto]), approach)
        orbit = self.nav == ORBIT
        if orbit.any():
            out = np.arctan2(-d[orbit, 1], -d[orbit, 0])
            r = self.radius_m[orbit]
            course[orbit] = out + self.orbit_direction[orbit] * (
                0.5 * np.pi + np.arctan(ORBIT_GAIN * (dist[orbit] - r) / r))
        return course, speed

    def step(self, dt_s: float) -> None:
        """Advance every vehicle by dt_s of simulated time."""
        a, air = self.airframe, self.airborne
        u_psi, u_v, limits = self.loop.commands(self, *self._course_and_speed(), dt_s)
        new = model.step(model.State(self.position_m, self.heading_rad, self.speed_m_s), u_psi, u_v, dt_s, limits)
        position = np.where(air[:, None], new.position_m, self.position_m)
        if a.wind_drifts:
            position = position + np.where(air[:, None], self.wind_m_s * dt_s, 0.0)
        moving = air & (new.speed_m_s > HOVER_SPEED_M_S)
        self.turn_rate_rad_s = np.where(moving, np.clip(u_psi, -limits.turn_rate_max_rad_s,
                                                        limits.turn_rate_max_rad_s), 0.0)
        self.heading_rad = np.where(air, new.heading_rad, self.heading_rad)
        self.speed_m_s = np.where(air, new.speed_m_s, 0.0)
        self.position_m = position
        climb = np.where(np.isnan(self.climb_cmd_m_s), ALT_GAIN_1_S * (self.alt_target_m - self.alt_m),
                         self.climb_cmd_m_s)
        self.climb_m_s = np.where(air, np.clip(climb, -a.sink_max_m_s, a.climb_max_m_s), 0.0)
        self.alt_m = np.where(air, self.alt_m + self.climb_m_s * dt_s, 0.0)
        touchdown = air & (self.alt_m <= 0.0) & (self.climb_m_s < 0.0)
        self.airborne = air & ~touchdown
        self.alt_m[touchdown] = 0.0
        self.speed_m_s[touchdown] = 0.0
        self.climb_m_s[touchdown] = 0.0
        self.heading_rad = wrap_2pi(self.heading_rad)
        self.t_s += dt_s

    def take_off(self, i, alt_m, speed_m_s=0.0):
        """Leave the ground climbing to alt_m (a plane is launched at speed_m_s)."""
        self.airborne[i] = True
        self.speed_m_s[i] = max(speed_m_s, 0.0)
        self.hold_altitude(i, alt_m)
