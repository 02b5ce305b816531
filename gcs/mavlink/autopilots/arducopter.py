"""ArduCopter: GUIDED → arm → NAV_TAKEOFF right after the arm (a copter armed on the ground disarms itself
after DISARM_DELAY: then back to the arm) → SET_POSITION_TARGET_LOCAL_NED velocity + yaw (mask 2503) every
tick, GUID_TIMEOUT set to the hold the safety filter checks (two ticks): a late tick, a lost packet or a dead
ground and it brakes. Hold = LOITER."""
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ...guidance.envelope import Envelope
from .base import GRAVITY_M_S2, Autopilot, Step


class ArduCopter(Autopilot):
    name = "arducopter"
    modes = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
             "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13, "POSHOLD": 16, "BRAKE": 17, "SMART_RTL": 21}
    guided_mode, hold_mode, rtl_mode, land_mode = "GUIDED", "LOITER", "RTL", "LAND"
    setpoint_timeout_param = "GUID_TIMEOUT"          # then brakes to a hover, still in GUIDED
    timeout_brakes = True
    slow_streams = Autopilot.slow_streams + (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT,)
    stops_data_streams = True
    envelope_params = ("WPNAV_SPEED", "WPNAV_ACCEL", "ANGLE_MAX", "PSC_JERK_XY", "PSC_VELXY_P")

    @staticmethod
    def envelope(wpnav_speed_cm_s, wpnav_accel_cm_s2, angle_max_cdeg, jerk_m_s3, vel_p_1_s):
        """GUIDED velocity targets are capped at WPNAV_SPEED and slewed at WPNAV_ACCEL (AC_PosControl, as set by
        mode_guided.cpp), within the lean ANGLE_MAX allows; it can hover (V_min 0) and has no turn-rate limit
        of its own: a velocity turn is an acceleration, ψ̇ ≤ a/V. Its response lag: the jerk-limited slew
        reaches full acceleration after a/PSC_JERK_XY, the velocity loop follows with 1/PSC_VELXY_P."""
        accel = min(wpnav_accel_cm_s2 / 100.0, GRAVITY_M_S2 * math.tan(math.radians(angle_max_cdeg / 100.0)))
        each = accel / math.sqrt(2.0)          # Eq. 1 turning and braking at once stays within the copter's |a|
        return Envelope(0.0, wpnav_speed_cm_s / 100.0, math.inf, each, each, accel / jerk_m_s3 + 1.0 / vel_p_1_s)

    def launch_step(self, alt_m):
        armed, mode = self.believed()
        if mode != self.modes["GUIDED"]:
            return self.mode_step("GUIDED")
        if not armed:
            return self.arm_step()
        return Step("takeoff", self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m))
