"""Each autopilot's inner loop: a course-and-speed setpoint → the u_ψ, u_V that Eq. 1 flies
(``gcs.guidance.model.step``).

One kinematic core for every vehicle (position, heading ψ, speed V of Eq. 1); what differs is how the
firmware answers a setpoint, from its own parameters (set per vehicle by the flavour, ``configure``):

- ``PaperLoop``: the paper's vehicle, Eq. 14–15 (``gcs.guidance.tracking``) within the scenario's limits.
- ``VelocitySlew``: a multicopter's position controller (ArduCopter AC_PosControl ``shape_vel_accel_xy``,
  PX4's jerk-limited setpoints): the velocity target slews toward the command with acceleration ≤ a_max
  and jerk ≤ j_max, and the vehicle follows that target through its velocity loop (time constant τ).
- ``BankAndTecs``: ArduPlane: a bank-limited course response (GUIDED heading PID, or L1 in navigation)
  and TECS's rate-limited airspeed demand.

All arrays (N,), vectorised over the vehicles; SI units, radians, ENU.
"""
import numpy as np

from gcs.guidance import model, tracking
from gcs.guidance.angles import wrap_pi

GRAVITY_M_S2 = 9.80665
HOVER_SPEED_M_S = 0.5       # below this a copter's velocity has no meaningful course (turn rate shown as 0)
TURN_PER_BANK = 0.7         # SITL's plane turns at 70 % of the coordinated rate g·tanφ/V (fitted to the trace)
AIRSPEED_LAG_S = 0.5
# The bank follows its demand with this lag, whatever RLL2SRV_TCONST says (SITL's 0.25 s): 0.6 s fits SITL's best
# when the turn changes of a whole swarm flight (shared flights/arduplane-fixed-wing-free-leader) are replayed
# through this loop open-loop; 0.25 s leaves SITL 2-4° further into the old turn 0.5 s on. The step trace,
# from wings level, cannot tell the two apart.
BANK_LAG_S = 0.6
THRUST_ACCEL_M_S2 = 0.7     # SITL's plane speeds up no faster (its thrust), whatever TECS asks
# Airspeeds (commanded, AIRSPEED_*, VFR_HUD) are equivalent airspeeds; the plane flies the true one, EAS2TAS
# times faster: SITL's planes flew 1.063-1.065 × their reported airspeed over the ground in 0.4-0.5 m/s of wind
# (its field at 584 m AMSL, every scenario's origin).
EAS2TAS = 1.064


def _unlimited(n):
    return np.full(n, np.inf)


class PaperLoop:
    """Eq. 14–15 within the scenario's limits: u_ψ = k_ψ[ψ^TTA − ψ] saturated at ψ̇_max,
    u_V = k_V(V^TTA − V); speed within [V_min, V_max] (V_min 0 for a copter or on the ground), turn rate
    within ±ψ̇_max (Eq. 1)."""

    reads_params = False                  # the paper's vehicle has no firmware parameters
    eas2tas = 1.0                         # its airspeed is its speed

    def __init__(self, airframe):
        self.airframe = airframe

    def commands(self, swarm, course_rad, speed_m_s, dt_s):
        a = self.airframe
        speed_min = np.where(swarm.airborne, a.speed_min_m_s, 0.0)
        speed = np.clip(speed_m_s, speed_min, a.speed_max_m_s)
        u_psi, u_v = tracking.commands(swarm.heading_rad, swarm.speed_m_s, course_rad, speed, k_psi=a.k_psi_1_s,
                                       k_v=a.k_v_1_s, turn_rate_max_rad_s=a.turn_rate_max_rad_s)
        return u_psi, u_v, model.Envelope(speed_min, a.speed_max_m_s, a.turn_rate_max_rad_s)


def sqrt_controller(error, p, second_order_limit):
    """AC_PosControl's sqrt_controller on (N, 2) errors: p·e near zero, √(2·L·(|e| − L/2p²)) beyond L/p²,
    so that the output's rate of change stays within L (here: jerk, for a velocity error)."""
    e = np.hypot(error[:, 0], error[:, 1])
    linear = second_order_limit / p**2
    out = np.where(e <= linear, p * e, np.sqrt(2.0 * second_order_limit * np.maximum(e - 0.5 * linear, 0.0)))
    return error * np.where(e > 0, out / np.where(e > 0, e, 1.0), 0.0)[:, None]


def limit_length(vectors, length):
    n = np.hypot(vectors[:, 0], vectors[:, 1])
    return vectors * np.minimum(1.0, length / np.maximum(n, 1e-12))[:, None]


class VelocitySlew:
    """A multicopter answering velocity setpoints: the command, capped at speed_max, is reached through a
    velocity target shaped as AC_PosControl::shape_vel_accel_xy does (acceleration toward the command from
    sqrt_controller with k = j_max/a_max, length ≤ a_max, changing by ≤ j_max·dt), which the vehicle follows
    with its velocity loop's time constant τ (v̇ = (v_target − v)/τ).

    The acceleration a = v̇ enters Eq. 1 as V̇ = a·t, ψ̇ = a·n/V, in their exact finite-step form
    (V, ψ ← length and direction of v + a·dt), which stays defined at V = 0: the heading jumps to the new
    velocity's direction, as a copter reverses through a hover.
    """

    reads_params = True
    eas2tas = 1.0

    def __init__(self, n, speed_max_m_s, accel_max_m_s2, jerk_max_m_s3, velocity_lag_s):
        self.speed_max_m_s = np.full(n, float(speed_max_m_s))
        self.accel_max_m_s2 = np.full(n, float(accel_max_m_s2))
        self.jerk_max_m_s3 = np.full(n, float(jerk_max_m_s3))
        self.velocity_lag_s = np.full(n, float(velocity_lag_s))
        self.target_velocity_m_s = np.zeros((n, 2))     # the shaped target and its acceleration
        self.target_accel_m_s2 = np.zeros((n, 2))

    def configure(self, i, speed_max_m_s, accel_max_m_s2, jerk_max_m_s3, velocity_lag_s):
        self.speed_max_m_s[i], self.accel_max_m_s2[i] = speed_max_m_s, accel_max_m_s2
        self.jerk_max_m_s3[i], self.velocity_lag_s[i] = jerk_max_m_s3, velocity_lag_s

    def commands(self, swarm, course_rad, speed_m_s, dt_s):
        speed = np.clip(speed_m_s, 0.0, self.speed_max_m_s)
        command = speed[:, None] * np.stack((np.cos(course_rad), np.sin(course_rad)), axis=-1)
        v = swarm.speed_m_s[:, None] * np.stack((np.cos(swarm.heading_rad), np.sin(swarm.heading_rad)), axis=-1)
        a_max, j_max = self.accel_max_m_s2, self.jerk_max_m_s3
        wanted = limit_length(sqrt_controller(command - self.target_velocity_m_s, j_max / a_max, j_max), a_max)
        accel = self.target_accel_m_s2 + limit_length(wanted - self.target_accel_m_s2, j_max * dt_s)
        target = self.target_velocity_m_s + accel * dt_s
        grounded = ~swarm.airborne[:, None]
        self.target_accel_m_s2 = np.where(grounded, 0.0, accel)
        self.target_velocity_m_s = np.where(grounded, 0.0, target)
        follow = np.minimum(1.0, dt_s / self.velocity_lag_s)[:, None]
        new_v = v + (self.target_velocity_m_s - v) * follow
        new_speed = np.hypot(new_v[:, 0], new_v[:, 1])
        new_course = np.where(new_speed > 1e-6, np.arctan2(new_v[:, 1], new_v[:, 0]), swarm.heading_rad)
        u_psi = wrap_pi(new_course - swarm.heading_rad) / dt_s
        u_v = (new_speed - swarm.speed_m_s) / dt_s
        n = swarm.n
        return u_psi, u_v, model.Envelope(np.zeros(n), _unlimited(n), _unlimited(n))


class BankAndTecs:
    """ArduPlane's answer to a course and an airspeed.

    Course: the bank demand is GUIDED's heading PID, φ_d = P·η within ±min(ROLL_LIMIT, atan(a_lat/g)) where
    a_lat is the GUIDED_CHANGE_HEADING's acceleration limit (``swarm.turn_accel_m_s2``; NaN: navigating, where
    L1 asks a = 4πζV/T·sin η, η within ±90°, within ±ROLL_LIMIT); the bank follows φ_d with the roll time
    constant, and the course turns at ψ̇ = TURN_PER_BANK·g·tanφ/V.
    The bank follows φ_d with BANK_LAG_S.
    Airspeed: TECS's demand moves toward the command at most 0.5·g·TECS_CLMB_MAX/V faster and
    0.5·g·TECS_SINK_MIN/V slower per second (AP_TECS::_update_speed_demand), within
    [AIRSPEED_MIN, AIRSPEED_MAX]; the airspeed follows it with AIRSPEED_LAG_S. Those are equivalent airspeeds:
    V, the true airspeed, is EAS2TAS times each.
    """

    reads_params = True
    eas2tas = EAS2TAS

    def __init__(self, n, speed_min_m_s, speed_max_m_s, roll_limit_rad, heading_p, l1_period_s,
                 l1_damping, climb_max_m_s, sink_min_m_s):
        self.speed_min_m_s, self.speed_max_m_s = np.full(n, float(speed_min_m_s)), np.full(n, float(speed_max_m_s))
        self.roll_limit_rad, self.heading_p = np.full(n, float(roll_limit_rad)), np.full(n, float(heading_p))
        self.l1_period_s = np.full(n, float(l1_period_s))
        self.l1_damping = np.full(n, float(l1_damping))
        self.climb_max_m_s, self.sink_min_m_s = np.full(n, float(climb_max_m_s)), np.full(n, float(sink_min_m_s))
        self.bank_rad = np.zeros(n)
        self.speed_demand_m_s = np.zeros(n)
        self.flying = np.zeros(n, dtype=bool)

    def configure(self, i, speed_min_m_s, speed_max_m_s, roll_limit_rad, heading_p, l1_period_s,
                  l1_damping, climb_max_m_s, sink_min_m_s):
        self.speed_min_m_s[i], self.speed_max_m_s[i] = speed_min_m_s, speed_max_m_s
        self.roll_limit_rad[i], self.heading_p[i] = roll_limit_rad, heading_p
        self.l1_period_s[i], self.l1_damping[i] = l1_period_s, l1_damping
        self.climb_max_m_s[i], self.sink_min_m_s[i] = climb_max_m_s, sink_min_m_s

    def commands(self, swarm, course_rad, speed_m_s, dt_s):
        air = swarm.airborne
        launched = air & ~self.flying
        self.flying = air.copy()
        self.speed_demand_m_s = np.where(launched | ~air, swarm.speed_m_s, self.speed_demand_m_s)
        self.bank_rad = np.where(air, self.bank_rad, 0.0)
        v = np.maximum(swarm.speed_m_s, 1.0)
        eta = wrap_pi(course_rad - swarm.heading_rad)
        guided = np.isfinite(swarm.turn_accel_m_s2)
        guided_limit = np.minimum(self.roll_limit_rad,
                                  np.arctan(np.where(guided, swarm.turn_accel_m_s2, 0.0) / GRAVITY_M_S2))
        l1_accel = self._l1_accel(v, eta)
        orbit = swarm.orbiting & ~guided
        if orbit.any():
            l1_accel = np.where(orbit, self._loiter_accel(swarm, v), l1_accel)
        demand = np.where(guided, np.clip(self.heading_p * eta, -guided_limit, guided_limit),
                          np.clip(np.arctan(l1_accel / GRAVITY_M_S2), -self.roll_limit_rad, self.roll_limit_rad))
        self.bank_rad = self.bank_rad + (demand - self.bank_rad) * min(1.0, dt_s / BANK_LAG_S)
        u_psi = np.where(air, TURN_PER_BANK * GRAVITY_M_S2 * np.tan(self.bank_rad) / v, 0.0)
        lo, hi = self.speed_min_m_s * EAS2TAS, self.speed_max_m_s * EAS2TAS
        command = np.clip(speed_m_s * EAS2TAS, lo, hi)
        faster = np.minimum(0.5 * GRAVITY_M_S2 * self.climb_max_m_s / v, THRUST_ACCEL_M_S2)
        slower = 0.5 * GRAVITY_M_S2 * self.sink_min_m_s / v
        self.speed_demand_m_s = np.where(air, self.speed_demand_m_s + np.clip(
            command - self.speed_demand_m_s, -slower * dt_s, faster * dt_s), self.speed_demand_m_s)
        u_v = (self.speed_demand_m_s - swarm.speed_m_s) / AIRSPEED_LAG_S
        return u_psi, u_v, model.Envelope(np.where(air, lo, 0.0), hi, _unlimited(swarm.n))

    def _l1_accel(self, v, eta):
        """L1's lateral acceleration a = 4πζV/T·sin η (m/s², + to the left), η within ±90°."""
        return 4.0 * np.pi * self.l1_damping / self.l1_period_s * v * np.sin(np.clip(eta, -0.5 * np.pi, 0.5 * np.pi))

    def _loiter_accel(self, swarm, v):
        """AP_L1_Control::update_loiter's lateral acceleration (m/s², + to the left) round each vehicle's
        circle: PD on the radial error and velocity (ω = 2π/NAVL1_PERIOD: ω², 2ζω) plus the centripetal
        V_t²/max(r/2, r + e), in the orbit's direction; outside the circle, L1's capture toward its centre
        (4πζV/T·sin ν, ν the bearing of the centre off the velocity, within ±90°) while that asks for the
        smaller turn in the orbit's direction. With the 70 % turn per bank the circle settles outside r:
        SITL's trace circled at 94 m for WP_LOITER_RAD 80 at 24 m/s (this law: 95 m)."""
        rel = swarm.position_m - swarm.target_m
        dist = np.maximum(np.hypot(rel[:, 0], rel[:, 1]), 1e-6)
        ox, oy = rel[:, 0] / dist, rel[:, 1] / dist
        ux, uy = np.cos(swarm.heading_rad), np.sin(swarm.heading_rad)
        capture = self._l1_accel(v, np.arctan2(uy * ox - ux * oy, -(ux * ox + uy * oy)))
        d, r = swarm.orbit_direction, swarm.radius_m
        v_out, v_tangent = v * (ux * ox + uy * oy), d * v * (uy * ox - ux * oy)
        e = dist - r
        omega = 2.0 * np.pi / self.l1_period_s
        pd = omega * omega * e + 2.0 * self.l1_damping * omega * v_out
        pd = np.where((v_out > 0.0) & (v_tangent < 0.0), np.maximum(pd, 0.0), pd)   # flying the wrong way
        circle = d * (pd + v_tangent ** 2 / np.maximum(0.5 * r, r + e))
        return np.where((e > 0.0) & (d * capture < d * circle), capture, circle)
