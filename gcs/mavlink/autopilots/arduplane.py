"""ArduPlane: TAKEOFF mode → arm (it launches and climbs by itself; out of TAKEOFF or disarmed before it is
airborne: back to that step) → GUIDED at altitude → GUIDED_CHANGE_HEADING
(course over ground, compass degrees in [0, 360)) and GUIDED_CHANGE_SPEED (airspeed) as COMMAND_INT,
tracked for their ACKs; resent when they change or once a second (the targets hold in between).
Hold = LOITER."""
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .base import Autopilot

RESEND_S = 1.0
HEADING_DEADBAND_DEG, SPEED_DEADBAND_M_S = 1.0, 0.1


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
    heading_sent_at = speed_sent_at = -math.inf
    sent_alt_m = None

    def launch_step(self, alt_m):
        armed, mode = self.believed()
        if mode != self.modes["TAKEOFF"]:
            return self.mode_step("TAKEOFF")
        return None if armed else self.arm_step()

    def _send(self, heading_rad, speed_m_s, alt_m):
        now = self.clock.now()
        heading = compass_deg(heading_rad)
        if (self.sent_heading_deg is None or now - self.heading_sent_at >= RESEND_S
                or abs(math.remainder(heading - self.sent_heading_deg, 360.0)) > HEADING_DEADBAND_DEG):
            accel = max(0.05, speed_m_s * self.limits.turn_rate_max_rad_s)     # bank for ψ̇_max at V
            self.commands.fire(self.command(mavlink.MAV_CMD_GUIDED_CHANGE_HEADING,
                                            mavlink.HEADING_TYPE_COURSE_OVER_GROUND, heading, accel, as_int=True))
            self.sent_heading_deg, self.heading_sent_at = heading, now
        if (self.sent_speed_m_s is None or now - self.speed_sent_at >= RESEND_S
                or abs(speed_m_s - self.sent_speed_m_s) > SPEED_DEADBAND_M_S):
            self.commands.fire(self.command(mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, speed_m_s, 0, as_int=True))
            self.sent_speed_m_s, self.speed_sent_at = speed_m_s, now
        if self.sent_alt_m != alt_m:
            self.commands.fire(self.command(mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, 0, 0, 0, alt_m,
                                            as_int=True, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
            self.sent_alt_m = alt_m

    def send_setpoint(self, heading_rad, speed_m_s, alt_m):
        self._send(*self.safe(heading_rad, speed_m_s), alt_m)
