"""ArduPlane: TAKEOFF mode → arm (it launches and climbs by itself; out of TAKEOFF or disarmed before it is
airborne: back to that step) → GUIDED at altitude → GUIDED_CHANGE_HEADING
(course over ground, compass degrees in [0, 360)) and GUIDED_CHANGE_SPEED (airspeed) as COMMAND_INT,
tracked for their ACKs (a missing ACK: resent); sent when what the plane would fly changes, and every RESEND_S in
case one was lost (the targets hold in between): a heading command is not sent again while the last one asks the
same turn (``same_turn``), a speed command while it is within SPEED_DEADBAND_M_S.
Hold = LOITER.

The turn is asked as the guidance's model flies it (Eq. 14's u_ψ from the state the setpoint acts on), not as
a course for GUIDED to reach its own way (``turn_command``). GUIDED's heading loop banks GUIDED_P·(course
error) within the bank limit atan(a/g) that param3's lateral acceleration a sets: a = V·|u|/TURN_EFFICIENCY is
the bank of u's turn, and the course sent is led from the plane's own, on u's side, far enough that the loop
saturates at that bank. Sent as the guidance's course, the plane turned at ~40 % of the planned rate short of
saturation, and a course nearly behind it, planned as a turn one way from where the plane would be a response
lag later, was turned the other way from where it was (docs/bridge.md)."""
import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ...guidance.envelope import Envelope
from .base import GRAVITY_M_S2, Autopilot

RESEND_S = 2.0
HEADING_DEADBAND_DEG, SPEED_DEADBAND_M_S, TURN_ACCEL_DEADBAND_M_S2 = 1.0, 0.1, 0.05
# ArduPlane SITL 4.7 turned at ~70 % of the coordinated rate g·tanφ/V that GUIDED_CHANGE_HEADING's
# acceleration (param3) allows: asked for 5 m/s² at 15 m/s airspeed (19.1 °/s coordinated) it turned at a
# steady 13.2-13.3 °/s (../shared/data/ardupilot-sitl). The bridge plans with what is flown and asks for that
# much more.
TURN_EFFICIENCY = 0.7
# SITL's planes' bank follows its demand ~0.6 s late when a swarm flight's turn changes are replayed through
# vehicle_sim's plane open-loop, though RLL2SRV_TCONST says 0.25 s (0.25 s leaves SITL 2-4° further into the
# old turn 0.5 s on): the response lag is at least this.
BANK_LAG_S = 0.6
EAS2TAS_SAMPLES = 5                      # VFR_HUD reports heard in the air before the plane's EAS2TAS is trusted
MIN_HEADING_ACCEL_M_S2 = 0.05            # ArduPlane floors param3 here
LEAD_MIN_RAD, LEAD_MAX_RAD = math.radians(5.0), 0.5 * math.pi
TECS_CLMB_MAX_DEFAULT_M_S = 5.0
GUIDED_SWITCH_S = 2.0                    # at altitude, until GUIDED is in: a mode change or two over a lossy link
MIN_STEER_SPEED_M_S = 1.0                # below this (on the ground) the course asked is the guidance's own
TKOFF_DIST_DEFAULT_M, WP_LOITER_RAD_DEFAULT_M = 200.0, 80.0   # SITL's, where the plane did not say
# TAKEOFF's circle settles outside WP_LOITER_RAD: SITL's trace circled at 94 m for 80 m at 24 m/s
LOITER_FLOWN = 1.2


def compass_deg(psi_rad: float) -> float:
    deg = math.degrees(0.5 * math.pi - psi_rad) % 360.0
    return 0.0 if deg >= 360.0 else deg


class ArduPlane(Autopilot):
    name = "arduplane"
    modes = {"MANUAL": 0, "CIRCLE": 1, "STABILIZE": 2, "TRAINING": 3, "ACRO": 4, "FBWA": 5, "FBWB": 6,
             "CRUISE": 7, "AUTOTUNE": 8, "AUTO": 10, "RTL": 11, "LOITER": 12, "TAKEOFF": 13, "GUIDED": 15}
    guided_mode, hold_mode, rtl_mode, land_mode = "GUIDED", "LOITER", "RTL", "RTL"   # landing needs a mission
    hovers = False
    sent_heading_deg = sent_speed_m_s = None
    sent_turn_accel_m_s2 = 0.0
    heading_sent_at = speed_sent_at = -math.inf
    sent_alt_m = None
    # AIRSPEED_* and ROLL_LIMIT_DEG since 4.5; ARSPD_FBW_* and LIM_ROLL_CD (centidegrees) before
    slow_streams = Autopilot.slow_streams + (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, mavlink.MAVLINK_MSG_ID_VFR_HUD,
                                             mavlink.MAVLINK_MSG_ID_WIND)      # its EAS2TAS
    stops_data_streams = True              # SRn_* default to 1 Hz for every group
    eas2tas = 1.0                          # true / equivalent airspeed, fixed once airborne (``flown``)
    envelope_params = (("AIRSPEED_MIN", "ARSPD_FBW_MIN"), ("AIRSPEED_MAX", "ARSPD_FBW_MAX"),
                       ("ROLL_LIMIT_DEG", "LIM_ROLL_CD"), "TECS_SINK_MIN", "RLL2SRV_TCONST")
    flight_params = ("GUIDED_P", "AIRSPEED_CRUISE", "TECS_CLMB_MAX", "TKOFF_DIST", "WP_LOITER_RAD")

    @staticmethod
    def envelope(airspeed_min_m_s, airspeed_max_m_s, roll_limit, sink_min_m_s, roll_tconst_s):
        """Airspeed within AIRSPEED_MIN..AIRSPEED_MAX (a plane never flies slower); the turn the roll limit
        allows, as flown (TURN_EFFICIENCY · g·tanφ); speed changes no faster than TECS slows the plane at
        AIRSPEED_MAX (0.5·g·TECS_SINK_MIN/V, AP_TECS::_update_speed_demand), the slowest of its rates. Its
        response lag: the bank follows its demand with RLL2SRV_TCONST, and no sooner than BANK_LAG_S. The
        speeds are equivalent airspeeds, as the parameters say; ``flown`` turns them into ground speeds."""
        roll_deg = roll_limit / 100.0 if roll_limit > 90.0 else roll_limit      # LIM_ROLL_CD is centidegrees
        speed_max = max(airspeed_max_m_s, airspeed_min_m_s)
        return Envelope(airspeed_min_m_s, speed_max, math.inf,
                        TURN_EFFICIENCY * GRAVITY_M_S2 * math.tan(math.radians(roll_deg)),
                        0.5 * GRAVITY_M_S2 * sink_min_m_s / speed_max, max(roll_tconst_s, BANK_LAG_S))

    def flown(self, envelope):
        """A plane flies its true airspeed, EAS2TAS times the equivalent one it is asked and reports (SITL's
        field: 1.064): the guidance's speed band is AIRSPEED_MIN..MAX that much faster over the ground, and each
        speed asked is divided by it (``_send``). EAS2TAS as measured in the climb (``VehicleState.eas2tas``;
        1 when it was not heard), then fixed for the flight."""
        if self.state.eas2tas_samples >= EAS2TAS_SAMPLES:
            self.eas2tas = self.state.eas2tas
        k = self.eas2tas
        return Envelope(envelope.speed_min_m_s * k, envelope.speed_max_m_s * k, envelope.turn_rate_max_rad_s,
                        envelope.lateral_accel_max_m_s2, envelope.longitudinal_accel_max_m_s2,
                        envelope.response_lag_s)

    def launch_step(self, alt_m):
        armed, mode = self.believed()
        if mode != self.modes["TAKEOFF"]:
            return self.mode_step("TAKEOFF")
        return None if armed else self.arm_step()

    def takeoff(self, alt_m: float) -> tuple[float | None, float]:
        """TAKEOFF mode's flight until the bridge can steer the plane: (its airspeed, AIRSPEED_CRUISE, or None
        unheard; how long, s: the climb to 90 % of alt_m at TECS_CLMB_MAX, ArduPlane's 5 m/s unheard, and
        GUIDED_SWITCH_S for the mode change over the link)."""
        climb = self.state.params.get("TECS_CLMB_MAX") or TECS_CLMB_MAX_DEFAULT_M_S
        return self.state.params.get("AIRSPEED_CRUISE"), 0.9 * alt_m / climb + GUIDED_SWITCH_S

    def takeoff_loiter(self, position_m, heading_rad: float) -> tuple[np.ndarray, float]:
        """Where TAKEOFF mode, launched from position_m on heading_rad, circles until the bridge has the plane in
        GUIDED: (the loiter point TKOFF_DIST ahead, the radius flown round it, LOITER_FLOWN · WP_LOITER_RAD)."""
        params = self.state.params
        ahead = params.get("TKOFF_DIST") or TKOFF_DIST_DEFAULT_M
        radius = abs(params.get("WP_LOITER_RAD") or WP_LOITER_RAD_DEFAULT_M) * LOITER_FLOWN
        return np.asarray(position_m, dtype=float) + ahead * np.array([math.cos(heading_rad),
                                                                         math.sin(heading_rad)]), radius

    def course_command(self, heading_rad: float, speed_m_s: float) -> tuple[float, float]:
        """GUIDED_CHANGE_HEADING's course (rad) and param3 (m/s²) for GUIDED to reach the guidance's heading its
        own way, at the rate the guidance plans at the speed asked."""
        rate = float(self.limits.envelope.turn_rate_at(speed_m_s))
        return heading_rad, max(MIN_HEADING_ACCEL_M_S2, speed_m_s * rate / TURN_EFFICIENCY)

    def turn_command(self, heading_rad: float, speed_m_s: float, turn_rate_rad_s: float) -> tuple[float, float]:
        """GUIDED_CHANGE_HEADING's course (rad) and lateral acceleration (m/s², param3) for a turn at u =
        turn_rate_rad_s (within the envelope's rate at the plane's speed V): a = V·|u|/TURN_EFFICIENCY, the
        course led from the plane's (telemetry) by max(2·atan(a/g)/GUIDED_P, 5°), at most 90°, on u's side;
        u = 0: the guidance's heading, wings level. A plane that has not told its GUIDED_P (vehicle_sim's paper
        dynamics has no such loop: it flies Eq. 14 toward the course) or its course yet: ``course_command``."""
        psi, v = self.state.heading_rad, self.state.speed_m_s
        gain_cdeg = self.state.params.get("GUIDED_P")
        if not (gain_cdeg and math.isfinite(psi) and v >= MIN_STEER_SPEED_M_S and math.isfinite(turn_rate_rad_s)):
            return self.course_command(heading_rad, speed_m_s)
        limit = float(self.limits.envelope.turn_rate_at(v))
        u = min(max(turn_rate_rad_s, -limit), limit)
        accel = max(MIN_HEADING_ACCEL_M_S2, v * abs(u) / TURN_EFFICIENCY)
        if u == 0.0:
            return heading_rad, accel
        gain = math.radians(gain_cdeg / 100.0)                   # rad of bank per rad of course error
        lead = min(LEAD_MAX_RAD, max(LEAD_MIN_RAD, 2.0 * math.atan(accel / GRAVITY_M_S2) / gain))
        return (psi + math.copysign(lead, u)) % (2 * math.pi), accel

    def saturating_error_rad(self, accel_m_s2: float) -> float:
        """The course error from which the plane turns at its full rate for the command: GUIDED's loop banks
        GUIDED_P·error up to atan(a/g); without GUIDED_P (Eq. 14, ``course_command``) u_ψ = k_ψ·error saturates
        at the envelope's rate at its speed."""
        gain_cdeg = self.state.params.get("GUIDED_P")
        if gain_cdeg:
            return math.atan(accel_m_s2 / GRAVITY_M_S2) / math.radians(gain_cdeg / 100.0)
        return self._full_rate_rad_s() / self.limits.k_psi_1_s

    def _full_rate_rad_s(self) -> float:
        return float(self.limits.envelope.turn_rate_at(max(self.state.speed_m_s, MIN_STEER_SPEED_M_S)))

    def same_turn(self, course_rad: float, accel_m_s2: float) -> bool:
        """Whether the heading command last sent makes the plane fly what (course_rad, accel_m_s2) would, for as
        long as the safety filter holds a setpoint (``safety_hold_steps`` Δt): the same acceleration (param3, within
        TURN_ACCEL_DEADBAND_M_S2) and both courses on the same side of the plane's own, beyond the error at which
        it turns at its full rate (``saturating_error_rad``) by what it turns meanwhile, and within a quarter turn
        (so that the last cannot be read as a turn the other way). The turn then is the full one either way: the
        filter's check of the new command is the check of the old (Eq. 14 saturated)."""
        psi = self.state.heading_rad
        if (self.sent_heading_deg is None or not math.isfinite(psi)
                or abs(accel_m_s2 - self.sent_turn_accel_m_s2) > TURN_ACCEL_DEADBAND_M_S2):
            return False
        sent = math.remainder(math.radians(90.0 - self.sent_heading_deg) - psi, 2 * math.pi)
        new = math.remainder(course_rad - psi, 2 * math.pi)
        held_s = self.limits.safety_hold_steps * self.limits.dt_s
        turned = self._full_rate_rad_s() * held_s
        beyond = self.saturating_error_rad(accel_m_s2) + turned
        return sent * new > 0 and min(abs(sent), abs(new)) >= beyond and abs(sent) <= LEAD_MAX_RAD

    def _send(self, heading_rad, speed_m_s, alt_m, turn_rate_rad_s):
        now = self.clock.now()
        course_rad, accel = self.turn_command(heading_rad, speed_m_s, turn_rate_rad_s)
        heading = compass_deg(course_rad)
        if (self.sent_heading_deg is None or now - self.heading_sent_at >= RESEND_S
                or abs(accel - self.sent_turn_accel_m_s2) > TURN_ACCEL_DEADBAND_M_S2
                or (abs(math.remainder(heading - self.sent_heading_deg, 360.0)) > HEADING_DEADBAND_DEG
                    and not self.same_turn(course_rad, accel))):
            self.commands.fire(self.command(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING,
                                            mavlink.HEADING_TYPE_COURSE_OVER_GROUND, heading, accel, as_int=True))
            self.sent_heading_deg, self.sent_turn_accel_m_s2, self.heading_sent_at = heading, accel, now
        if (self.sent_speed_m_s is None or now - self.speed_sent_at >= RESEND_S
                or abs(speed_m_s - self.sent_speed_m_s) > SPEED_DEADBAND_M_S):
            accel = self.limits.envelope.longitudinal_accel_max_m_s2      # the guidance's a_lon, both ways
            self.commands.fire(self.command(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, speed_m_s / self.eas2tas,
                                            accel if math.isfinite(accel) else 0.0, as_int=True))
            self.sent_speed_m_s, self.speed_sent_at = speed_m_s, now
        if self.sent_alt_m != alt_m:
            self.commands.fire(self.command(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, 0, 0, 0, alt_m,
                                            as_int=True, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
            self.sent_alt_m = alt_m

    def send_setpoint(self, heading_rad, speed_m_s, alt_m, turn_rate_rad_s=0.0, plan=None):
        self._send(*self.safe(heading_rad, speed_m_s), alt_m, turn_rate_rad_s)
