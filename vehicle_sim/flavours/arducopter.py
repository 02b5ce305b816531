"""ArduCopter: GUIDED setpoints with GUID_TIMEOUT, NAV_TAKEOFF, RTL/LAND/BRAKE, DISARM_DELAY, FS_GCS_ENABLE;
velocity answered as AC_PosControl does (WPNAV_SPEED, WPNAV_ACCEL, PSC_JERK_XY, PSC_VELXY_P, ANGLE_MAX)."""
import logging
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ..boot import Timeline
from ..inner_loops import GRAVITY_M_S2, VelocitySlew
from ..params import INT8, INT16, INT32, Spec
from ..vehicle import ACCEPTED, DENIED, FAILED, CRITICAL
from .ardupilot import ArduPilot
from .multirotor import Multirotor

NEEDS_POSITION = {"GUIDED", "LOITER", "RTL", "POSHOLD", "BRAKE", "SMART_RTL"}
NOT_ARMABLE = {"RTL", "LAND", "BRAKE", "AUTO", "CIRCLE", "SMART_RTL"}
TAKEOFF_MODES = {"GUIDED", "LOITER", "POSHOLD"}
FS_GCS_LANDS = {4, 5, 7}        # SmartRTL→Land, Land, Brake→Land; the rest return
log = logging.getLogger(__name__)


class ArduCopter(Multirotor, ArduPilot):
    name = "arducopter"
    # ArduCopter SITL from power-on (arducopter_boot.tlog): lat = lon = 0 until the GPS fix at 9 s, home at
    # 19 s, the EKF using GPS at 40.8 s, arming accepted at 41.5 s
    boot_timeline = Timeline(
        armable_s=41.51, streams_s=1.54, position_s=9.04, fix_s=9.04, home_s=19.03, position_ok_s=40.80,
        ekf=((2.55, 0x400), (4.54, 0x0), (5.05, 0xa7), (40.80, 0x33f)),
        texts=((0.93, "Barometer 1 calibration complete"), (1.45, "ArduPilot Ready"), (1.45, "AHRS: DCM active"),
               (3.45, "EKF3 IMU0 initialised"), (3.46, "AHRS: EKF3 active"),
               (4.81, "EKF3 IMU0 tilt alignment complete"), (4.90, "EKF3 IMU0 MAG0 initial yaw alignment complete"),
               (8.83, "GPS 1: detected u-blox"), (19.03, "EKF3 IMU0 origin set"), (40.62, "EKF3 IMU0 is using GPS")),
        refusals=((5.05, ("Arm: Need Alt Estimate", "Arm: EKF attitude is bad", "Arm: AHRS: waiting for home")),
                  (19.03, ("Arm: AHRS: waiting for home",)), (41.51, ("Arm: Need Position Estimate",))))
    mav_type = mavlink.MAV_TYPE_QUADROTOR
    firmware_version = (4, 6, 2)
    modes = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
             "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13, "POSHOLD": 16, "BRAKE": 17, "SMART_RTL": 21}
    boot_mode = "STABILIZE"
    guided_modes = ("AUTO", "RTL", "LOITER", "GUIDED", "CIRCLE", "POSHOLD", "BRAKE", "SMART_RTL")
    default_stream_hz = {}                  # SRn_* all 0: nothing but HEARTBEAT until asked
    auto_disarm_param = "DISARM_DELAY"
    rtl_mode, land_mode = "RTL", "LAND"
    gcs_failsafe_params = ("FS_GCS_ENABLE", "FS_GCS_TIMEOUT")
    COMMANDS = {**ArduPilot.COMMANDS, mavlink.MAV_CMD_NAV_TAKEOFF: "cmd_takeoff",
                mavlink.MAV_CMD_DO_CHANGE_SPEED: "cmd_change_speed"}

    loop_class = VelocitySlew
    loop_params = ("WPNAV_ACCEL", "ANGLE_MAX", "PSC_JERK_XY", "PSC_VELXY_P")

    @classmethod
    def paper_param_specs(cls, specs, scenario_params):
        """The paper's copter flies at most the scenario's V_max, its go-to speed too: WPNAV_SPEED says so."""
        speed = Spec("WPNAV_SPEED", 100.0 * scenario_params.speed_max_m_s, minimum=20, maximum=2000)
        return tuple(speed if s.name == "WPNAV_SPEED" else s for s in super().paper_param_specs(specs, scenario_params))

    @classmethod
    def make_param_specs(cls):
        """ArduCopter's defaults (WPNAV_*, PSC_* and ANGLE_MAX as the SITL trace read them back)."""
        return (Spec("SYSID_THISMAV", 1, INT16, 1, 255), Spec("SYSID_MYGCS", 255, INT16, 1, 255),
                Spec("GUID_TIMEOUT", 3.0, minimum=0.1, maximum=5.0), Spec("DISARM_DELAY", 10, INT8, 0, 127),
                Spec("FS_GCS_ENABLE", 0, INT8, 0, 7), Spec("FS_GCS_TIMEOUT", 5.0, minimum=2, maximum=120),
                Spec("RTL_ALT", 1500, INT32, 30, 300000), Spec("LAND_SPEED", 50, INT16, 30, 200),
                Spec("WPNAV_SPEED", 1000, minimum=20, maximum=2000), Spec("WPNAV_ACCEL", 250, minimum=50, maximum=500),
                Spec("PSC_JERK_XY", 5.0, minimum=1, maximum=20), Spec("PSC_VELXY_P", 2.0, minimum=0.1, maximum=6),
                Spec("ANGLE_MAX", 3000, INT16, 1000, 8000))

    @staticmethod
    def loop_settings(params):
        """Velocity cap WPNAV_SPEED, acceleration WPNAV_ACCEL (within the lean angle ANGLE_MAX allows), jerk
        PSC_JERK_XY, velocity-loop time constant 1/PSC_VELXY_P; cm → m."""
        tilt_accel = GRAVITY_M_S2 * math.tan(math.radians(params["ANGLE_MAX"] / 100.0))
        return dict(speed_max_m_s=params["WPNAV_SPEED"] / 100.0,
                    accel_max_m_s2=min(params["WPNAV_ACCEL"] / 100.0, tilt_accel),
                    jerk_max_m_s3=params["PSC_JERK_XY"], velocity_lag_s=1.0 / params["PSC_VELXY_P"])

    def rtl_alt_m(self):
        return self.params["RTL_ALT"] / 100.0

    def land_speed_m_s(self):
        return self.params["LAND_SPEED"] / 100.0

    def cruise_m_s(self):
        return self.params["WPNAV_SPEED"] / 100.0

    def mode_allows_arming(self):
        return self.mode_name not in NOT_ARMABLE

    def set_mode(self, custom_mode, t_s):
        name = next((k for k, v in self.modes.items() if v == custom_mode), None)
        if name in NEEDS_POSITION and self.armed and not self.position_ok(t_s):   # disarmed: any mode (set_mode)
            self.statustext("Mode change failed: requires position", CRITICAL)
            return FAILED
        return super().set_mode(custom_mode, t_s)

    # modes: without RC sticks every manual mode holds a hover
    def _enter_hover(self, t_s):
        self.hover()
        return ACCEPTED

    enter_stabilize = enter_alt_hold = enter_loiter = enter_poshold = enter_brake = enter_guided = _enter_hover

    def enter_rtl(self, t_s):
        self.start_rtl(t_s)
        return ACCEPTED

    enter_smart_rtl = enter_rtl

    def enter_land(self, t_s):
        self.start_land(t_s)
        return ACCEPTED

    def gcs_failsafe_action(self, t_s):
        action = int(self.params["FS_GCS_ENABLE"])
        self.set_mode(self.modes["LAND" if action in FS_GCS_LANDS else "RTL"], t_s)

    timed_out = False                         # braked at GUID_TIMEOUT, no velocity setpoint since

    def update_flavour(self, t_s):
        if self.mode_name in ("RTL", "SMART_RTL"):
            self.update_rtl(t_s)
        if (self.mode_name == "GUIDED" and self.setpoint_kind == "velocity"
                and t_s - self.velocity_sent_s > self.params["GUID_TIMEOUT"]):
            log.warning("vehicle %d: no velocity setpoint since %.2f s (GUID_TIMEOUT): brakes at %.2f s",
                        self.sysid, self.velocity_sent_s, t_s)
            self.hover()                      # targets to zero: brake to a hover, stay in GUIDED
            self.timed_out = True

    def on_setpoint(self, msg, t_s):
        if self.mode_name == "GUIDED":          # otherwise silently dropped
            self.apply_setpoint(msg, t_s)
            if self.timed_out and self.setpoint_kind == "velocity":
                log.warning("vehicle %d: velocity setpoints again at %.2f s", self.sysid, t_s)
                self.timed_out = False

    def cmd_takeoff(self, c, t_s):
        """param7 m above home; as COMMAND_INT only frame 3 (else DENIED); FAILED unless armed, landed,
        in a takeoff mode and the target above the current altitude."""
        if c.is_int and c.frame != mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT:
            return DENIED
        alt_m = float(c.p[6])
        if not math.isfinite(alt_m):
            return DENIED
        if not self.armed or self.airborne or self.mode_name not in TAKEOFF_MODES or alt_m <= 0:
            return FAILED
        self.hover()
        self.swarm.take_off(self.i, alt_m)
        return ACCEPTED

    def cmd_change_speed(self, c, t_s):
        if not (math.isfinite(c.p[1]) and c.p[1] > 0):
            return FAILED
        self.params.set("WPNAV_SPEED", c.p[1] * 100)
        return ACCEPTED

    def reposition(self, target_m, alt_m, radius_m, t_s):
        self.fly_to(target_m, alt_m, self.cruise_m_s())
