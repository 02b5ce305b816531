"""ArduPlane: TAKEOFF mode, GUIDED heading/speed/altitude targets that hold, DO_REPOSITION, loiter circles.

A plane never flies below AIRSPEED_MIN once in the air; with no RC the manual modes fly straight and level.
Course and airspeed are answered as ArduPlane does (``inner_loops.BankAndTecs``): bank-limited turns
(GUIDED heading PID GUIDED_P, ROLL_LIMIT_DEG, the bank lag SITL's flights show, not RLL2SRV_TCONST's; L1 with
NAVL1_PERIOD/NAVL1_DAMPING when navigating), TECS's airspeed demand (TECS_CLMB_MAX, TECS_SINK_MIN) within
AIRSPEED_MIN..AIRSPEED_MAX, equivalent airspeeds, the true one EAS2TAS faster.
"""
import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .. import setpoints
from ..boot import Timeline
from ..inner_loops import BankAndTecs
from ..params import INT8, INT16, Spec
from ..vehicle import ACCEPTED, CRITICAL, DENIED, FAILED
from .ardupilot import ArduPilot

NEEDS_POSITION = {"GUIDED", "LOITER", "RTL", "CIRCLE"}         # TAKEOFF is accepted at once (arming waits)
MIN_HEADING_ACCEL_M_S2 = 0.05     # GUIDED_CHANGE_HEADING's param3 is floored here, as ArduPlane does
STRAIGHT_AND_LEVEL = ("MANUAL", "STABILIZE", "FBWA", "FBWB", "CRUISE", "ACRO", "TRAINING")
AMSL_FRAMES = (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT)


class ArduPlane(ArduPilot):
    name = "arduplane"
    # ArduPlane SITL from power-on (arduplane_boot.tlog): a position from 2.8 s, the GPS fix at 8.3 s, home at
    # 9.1 s, the EKF using GPS at 19.5 s, arming accepted at 22.7 s
    boot_timeline = Timeline(
        armable_s=22.65, streams_s=0.77, position_s=2.77, fix_s=8.27, home_s=9.13, position_ok_s=19.53,
        ekf=((1.77, 0x400), (10.53, 0x0), (11.27, 0xa7), (19.53, 0x33f)),
        texts=((0.75, "ArduPilot Ready"), (0.75, "AHRS: DCM active"), (2.43, "Airspeed 1 calibrated"),
               (8.09, "GPS 1: detected u-blox"), (9.29, "EKF3 IMU0 initialised"),
               (11.17, "EKF3 IMU0 tilt alignment complete"), (18.49, "EKF3 IMU0 origin set"),
               (19.51, "EKF3 IMU0 is using GPS")),
        refusals=((9.13, ("Arm: Accels inconsistent", "Arm: AHRS: waiting for home")),
                  (22.65, ("Arm: Gyros inconsistent",))))
    mav_type = mavlink.MAV_TYPE_FIXED_WING
    firmware_version = (4, 6, 2)
    modes = {"MANUAL": 0, "CIRCLE": 1, "STABILIZE": 2, "TRAINING": 3, "ACRO": 4, "FBWA": 5, "FBWB": 6,
             "CRUISE": 7, "AUTOTUNE": 8, "AUTO": 10, "RTL": 11, "LOITER": 12, "TAKEOFF": 13, "GUIDED": 15}
    boot_mode = "MANUAL"
    guided_modes = ("AUTO", "RTL", "LOITER", "GUIDED", "CIRCLE", "TAKEOFF")
    default_stream_hz = {m: 1.0 for group in ArduPilot.stream_groups.values() for m in group}   # SRn_* = 1
    rtl_mode = "RTL"
    gcs_failsafe_params = ("FS_GCS_ENABL", "FS_LONG_TIMEOUT")
    COMMANDS = {**ArduPilot.COMMANDS, mavlink.MAV_CMD_NAV_TAKEOFF: "cmd_nav_takeoff",
                mavlink.MAV_CMD_GUIDED_CHANGE_SPEED: "cmd_guided_change_speed",
                mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE: "cmd_guided_change_altitude",
                mavlink.MAV_CMD_GUIDED_CHANGE_HEADING: "cmd_guided_change_heading"}
    guided_course_rad = guided_speed_m_s = None
    speed_goal_m_s, speed_slew_m_s2, speed_slewed_at_s = None, math.inf, 0.0    # GUIDED_CHANGE_SPEED's slew
    guided_accel_m_s2 = MIN_HEADING_ACCEL_M_S2
    takeoff_start_m = takeoff_course_rad = None      # where and on which course TAKEOFF launched it

    loop_class = BankAndTecs
    loop_params = ("ROLL_LIMIT_DEG", "NAVL1_PERIOD", "NAVL1_DAMPING", "GUIDED_P", "TECS_CLMB_MAX", "TECS_SINK_MIN")

    @classmethod
    def paper_param_specs(cls, specs, scenario_params):
        """The paper's plane also flies the scenario's speed band and reference speed: its AIRSPEED_* say so."""
        p = scenario_params
        airspeeds = {"AIRSPEED_MIN": Spec("AIRSPEED_MIN", math.ceil(p.speed_min_m_s), INT16, 0, 100),
                     "AIRSPEED_MAX": Spec("AIRSPEED_MAX", math.floor(p.speed_max_m_s), INT16, 0, 100),
                     "AIRSPEED_CRUISE": Spec("AIRSPEED_CRUISE", p.speed_ref_m_s, minimum=0, maximum=100)}
        return tuple(airspeeds.get(s.name, s) for s in super().paper_param_specs(specs, scenario_params))

    @classmethod
    def make_param_specs(cls):
        """ArduPlane's defaults, as the SITL trace read them back (WP_LOITER_RAD 80 from SITL's defaults)."""
        return (Spec("SYSID_THISMAV", 1, INT16, 1, 255), Spec("SYSID_MYGCS", 255, INT16, 1, 255),
                Spec("FS_GCS_ENABL", 0, INT8, 0, 2), Spec("FS_LONG_TIMEOUT", 5.0, minimum=1, maximum=300),
                Spec("FS_LONG_ACTN", 0, INT8, 0, 3), Spec("AIRSPEED_MIN", 10, INT16, 5, 100),
                Spec("AIRSPEED_MAX", 30, INT16, 5, 100), Spec("AIRSPEED_CRUISE", 22.0, minimum=5, maximum=100),
                Spec("ROLL_LIMIT_DEG", 65.0, minimum=0, maximum=90), Spec("NAVL1_PERIOD", 15.0, minimum=1, maximum=60),
                Spec("NAVL1_DAMPING", 0.75, minimum=0.6, maximum=1.0), Spec("GUIDED_P", 5000.0, minimum=0),
                Spec("RLL2SRV_TCONST", 0.25, minimum=0.1, maximum=1.0),      # SITL's; the bank lags more
                Spec("TECS_CLMB_MAX", 5.0, minimum=0.1, maximum=20),
                Spec("TECS_SINK_MIN", 2.0, minimum=0.1, maximum=10),
                Spec("TKOFF_ALT", 50, INT16, 0, 1000), Spec("TKOFF_DIST", 200, INT16, 0, 500),
                Spec("TKOFF_LVL_ALT", 10, INT16, 0, 50), Spec("WP_LOITER_RAD", 80, INT16, -32767, 32767),
                Spec("RTL_ALTITUDE", 100.0, minimum=-1, maximum=32000))

    @staticmethod
    def loop_settings(params):
        """GUIDED_P is centidegrees of bank per radian of heading error."""
        return dict(speed_min_m_s=params["AIRSPEED_MIN"], speed_max_m_s=max(params["AIRSPEED_MAX"],
                                                                            params["AIRSPEED_MIN"]),
                    roll_limit_rad=math.radians(params["ROLL_LIMIT_DEG"]),
                    heading_p=math.radians(params["GUIDED_P"] / 100.0),
                    l1_period_s=params["NAVL1_PERIOD"], l1_damping=params["NAVL1_DAMPING"],
                    climb_max_m_s=params["TECS_CLMB_MAX"], sink_min_m_s=params["TECS_SINK_MIN"])

    def cruise_m_s(self):
        return self.guided_speed_m_s or self.params["AIRSPEED_CRUISE"]

    def loiter_here(self, center_m=None, radius_m=None):
        s, i = self.swarm, self.i
        r = radius_m if radius_m and radius_m > 0 else self.params["WP_LOITER_RAD"]
        s.orbit(i, s.position_m[i] if center_m is None else center_m, abs(r), self.cruise_m_s(),
                -1.0 if r > 0 else 1.0)

    def set_mode(self, custom_mode, t_s):
        name = next((k for k, v in self.modes.items() if v == custom_mode), None)
        if name in NEEDS_POSITION and self.armed and not self.position_ok(t_s):   # disarmed: any mode (set_mode)
            self.statustext("Mode change failed: requires position", CRITICAL)
            return FAILED
        if name != "GUIDED":
            self.guided_course_rad = self.guided_speed_m_s = self.speed_goal_m_s = None
        return super().set_mode(custom_mode, t_s)

    def _enter_straight(self, t_s):
        s, i = self.swarm, self.i
        s.fly_velocity(i, float(s.heading_rad[i]), self.params["AIRSPEED_CRUISE"])
        s.hold_altitude(i, float(s.alt_m[i]))
        return ACCEPTED

    enter_manual = enter_stabilize = enter_fbwa = enter_fbwb = enter_cruise = enter_acro = enter_training = \
        _enter_straight

    def _enter_loiter(self, t_s):
        self.loiter_here()
        self.swarm.hold_altitude(self.i, float(self.swarm.alt_m[self.i]))
        return ACCEPTED

    enter_loiter = enter_circle = enter_guided = _enter_loiter

    def enter_rtl(self, t_s):
        self.loiter_here(self.home.position_m)
        self.swarm.hold_altitude(self.i, self.params["RTL_ALTITUDE"])
        return ACCEPTED

    def enter_takeoff(self, t_s):
        if self.airborne:
            self.loiter_here()
            self.swarm.hold_altitude(self.i, max(self.params["TKOFF_ALT"], float(self.swarm.alt_m[self.i])))
        return ACCEPTED

    def update_flavour(self, t_s):
        """TAKEOFF as ArduPlane's ModeTakeoff flies it: launched on its heading, wings level below TKOFF_LVL_ALT;
        from there (or TKOFF_DIST out) it navigates to the loiter point TKOFF_DIST ahead of the launch on the
        course flown from it, at TKOFF_ALT, and circles it at WP_LOITER_RAD."""
        s, i = self.swarm, self.i
        if self.speed_goal_m_s is not None and self.guided_speed_m_s != self.speed_goal_m_s:
            self._slew_speed(t_s)
        if self.mode_name != "TAKEOFF":
            self.takeoff_start_m = None
            return
        if self.armed and not self.airborne:
            s.take_off(i, self.params["TKOFF_ALT"], self.params["AIRSPEED_CRUISE"])
            s.fly_velocity(i, float(s.heading_rad[i]), self.params["AIRSPEED_CRUISE"])
            self.takeoff_start_m, self.takeoff_course_rad = s.position_m[i].copy(), None
        elif self.takeoff_start_m is not None and self.takeoff_course_rad is None:
            out = s.position_m[i] - self.takeoff_start_m
            dist = self.params["TKOFF_DIST"]
            if s.alt_m[i] >= self.params["TKOFF_LVL_ALT"] or math.hypot(*out) >= dist:
                self.takeoff_course_rad = math.atan2(out[1], out[0]) if out.any() else float(s.heading_rad[i])
                c = self.takeoff_course_rad
                self.loiter_here(self.takeoff_start_m + dist * np.array([math.cos(c), math.sin(c)]))

    def gcs_failsafe_action(self, t_s):
        glide = int(self.params["FS_LONG_ACTN"]) == 2
        self.set_mode(self.modes["FBWA" if glide else "RTL"], t_s)

    def on_setpoint(self, msg, t_s):
        """Plane takes only the altitude of SET_POSITION_TARGET_GLOBAL_INT, in GUIDED; LOCAL_NED is ignored."""
        if self.mode_name != "GUIDED" or msg.get_type() != "SET_POSITION_TARGET_GLOBAL_INT":
            return
        if msg.type_mask & setpoints.POS != setpoints.POS and math.isfinite(msg.alt):
            amsl = msg.coordinate_frame in setpoints.GLOBAL_AMSL
            self.swarm.hold_altitude(self.i, msg.alt - self.home.alt_amsl_m if amsl else msg.alt)

    def cmd_nav_takeoff(self, c, t_s):
        return FAILED                             # NAV_TAKEOFF is for QuadPlane; use TAKEOFF mode

    def _apply_guided(self):
        s, i = self.swarm, self.i
        if self.guided_course_rad is not None:
            s.fly_velocity(i, self.guided_course_rad, self.cruise_m_s(), self.guided_accel_m_s2)
        else:
            s.speed_cmd_m_s[i] = self.cruise_m_s()

    def cmd_guided_change_speed(self, c, t_s):
        if self.mode_name != "GUIDED":
            return FAILED
        if int(c.p[0]) != 0:                      # airspeed only
            return DENIED
        if not self.params["AIRSPEED_MIN"] <= c.p[1] <= self.params["AIRSPEED_MAX"]:
            return FAILED
        self.speed_goal_m_s, self.guided_speed_m_s = float(c.p[1]), self.cruise_m_s()
        accel = abs(c.p[2]) if math.isfinite(c.p[2]) else 0.0
        self.speed_slew_m_s2, self.speed_slewed_at_s = (accel if accel > 0.0 else math.inf), t_s
        self._slew_speed(t_s)
        return ACCEPTED

    def _slew_speed(self, t_s):
        """GUIDED's target airspeed moves toward the commanded one at param3 m/s² (0: at once), as ArduPlane's
        guided_state.target_airspeed_accel."""
        rate, since = self.speed_slew_m_s2, self.speed_slewed_at_s
        step, self.speed_slewed_at_s = (math.inf if math.isinf(rate) else rate * (t_s - since)), t_s
        error = self.speed_goal_m_s - self.guided_speed_m_s
        self.guided_speed_m_s = (self.speed_goal_m_s if abs(error) <= step
                                 else self.guided_speed_m_s + math.copysign(step, error))
        self._apply_guided()

    def cmd_guided_change_heading(self, c, t_s):
        if self.mode_name != "GUIDED":
            return FAILED
        kind = int(c.p[0])
        if kind == mavlink.HEADING_TYPE_DEFAULT:  # cancel: back to loitering here
            self.guided_course_rad = None
            self.loiter_here()
            return ACCEPTED
        if kind not in (mavlink.HEADING_TYPE_COURSE_OVER_GROUND, mavlink.HEADING_TYPE_HEADING):
            return DENIED
        if not 0.0 <= c.p[1] < 360.0:
            return DENIED
        self.guided_course_rad = math.radians(90.0 - c.p[1])
        self.guided_accel_m_s2 = max(c.value(3, MIN_HEADING_ACCEL_M_S2), MIN_HEADING_ACCEL_M_S2)
        self._apply_guided()
        return ACCEPTED

    def cmd_guided_change_altitude(self, c, t_s):
        if self.mode_name != "GUIDED":
            return FAILED
        alt = float(c.p[6])
        if not math.isfinite(alt) or alt in (0.0, -1.0):
            return DENIED
        self.swarm.hold_altitude(self.i, alt - self.home.alt_amsl_m if c.is_int and c.frame in AMSL_FRAMES
                                 else alt)
        return ACCEPTED

    def reposition(self, target_m, alt_m, radius_m, t_s):
        self.guided_course_rad = None
        self.loiter_here(target_m, radius_m)
        self.swarm.hold_altitude(self.i, alt_m)
