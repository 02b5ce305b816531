"""PX4 multicopter: main/sub custom modes, offboard with proof of life and its loss failsafe, AUTO.TAKEOFF,
bytewise int parameters of the declared type only, its own geodesy (azimuthal equidistant) and default stream table; velocity
answered from its documented defaults (MPC_XY_VEL_MAX, MPC_ACC_HOR, MPC_JERK_AUTO, MPC_XY_VEL_P_ACC)."""
import logging
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .. import telemetry as tm
from ..boot import Timeline
from ..inner_loops import VelocitySlew
from ..params import INT32, INT_TYPES, REAL32, Spec
from ..vehicle import ACCEPTED, CRITICAL, FORCE_DISARM, TEMP_REJECTED, Vehicle
from .multirotor import Multirotor

log = logging.getLogger(__name__)

def px4_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


MANUAL_INPUT = {"MANUAL", "ALTCTL", "POSCTL", "ACRO", "STABILIZED"}     # need RC, which the sim lacks
NOT_ARMABLE = {"AUTO.RTL", "AUTO.LAND", "AUTO.MISSION"}
OFFBOARD_LOSS = {3: "AUTO.RTL", 4: "AUTO.LAND", 5: "AUTO.LOITER"}      # else Hold (no RC for Position)
DATALINK_LOSS = {2: "AUTO.RTL", 3: "AUTO.LAND", 5: "AUTO.LAND", 6: "AUTO.LAND"}   # 1 and the rest: Hold


class PX4(Multirotor, Vehicle):
    name = "px4"
    mav_type = mavlink.MAV_TYPE_QUADROTOR
    autopilot = mavlink.MAV_AUTOPILOT_PX4
    projection = "px4"
    firmware_version = (1, 15, 0)
    extra_capabilities = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    bytewise_params = True
    sysid_param = "MAV_SYS_ID"
    modes = {"MANUAL": px4_mode(1), "ALTCTL": px4_mode(2), "POSCTL": px4_mode(3), "AUTO.TAKEOFF": px4_mode(4, 2),
             "AUTO.LOITER": px4_mode(4, 3), "AUTO.MISSION": px4_mode(4, 4), "AUTO.RTL": px4_mode(4, 5),
             "AUTO.LAND": px4_mode(4, 6), "ACRO": px4_mode(5), "OFFBOARD": px4_mode(6), "STABILIZED": px4_mode(7)}
    boot_mode = "AUTO.LOITER"
    default_stream_hz = {tm.SYS_STATUS: 1.0, tm.EXTENDED_SYS_STATE: 1.0, tm.GPS_RAW_INT: 1.0,
                         tm.GLOBAL_POSITION_INT: 5.0, tm.LOCAL_POSITION_NED: 1.0, tm.ATTITUDE: 10.0,
                         tm.VFR_HUD: 4.0, tm.SYSTEM_TIME: 1.0, tm.HOME_POSITION: 0.5}
    set_mode_ack_command = mavlink.MAV_CMD_DO_SET_MODE
    # not measured (no PX4 SITL here): a GPS fix after 5 s, GLOBAL_POSITION_INT only once the estimator has a
    # global position, arming accepted at 12 s (docs/vehicle_sim.md)
    boot_timeline = Timeline(
        armable_s=12.0, streams_s=0.0, position_s=8.0, fix_s=5.0, home_s=8.0, position_ok_s=8.0,
        texts=((12.0, "Ready for takeoff!"),), unfixed_positions=False,
        refusals=((12.0, ("Preflight Fail: No valid position estimate",)),))
    mode_not_armable_text = "Arming denied: mode not armable"
    disarm_refused_text = "Disarming denied: not landed"
    arm_failed_result = TEMP_REJECTED
    unused_interval_us = 0.0             # MavlinkReceiver: a NaN interval is neither < 0 nor > 0: default rate
    auto_disarm_param = "COM_DISARM_PRFLT"
    rtl_mode, land_mode = "AUTO.RTL", "AUTO.LAND"
    COMMANDS = {**Vehicle.COMMANDS, mavlink.MAV_CMD_NAV_TAKEOFF: "cmd_takeoff",
                mavlink.MAV_CMD_DO_REPOSITION: "cmd_do_reposition"}
    setpoint_heard_s = -math.inf
    takeoff_alt_m = None

    loop_class = VelocitySlew
    loop_params = ("MPC_XY_VEL_MAX", "MPC_ACC_HOR", "MPC_JERK_AUTO", "MPC_XY_VEL_P_ACC")

    @classmethod
    def make_param_specs(cls):
        """PX4's defaults: MPC_XY_VEL_MAX 12 (multicopter_position_control_limits_params), MPC_XY_CRUISE 5,
        MPC_ACC_HOR 3, MPC_JERK_AUTO 4 (multicopter_autonomous_params.c), MPC_XY_VEL_P_ACC 1.8."""
        return (Spec("MAV_SYS_ID", 1, INT32, 1, 250), Spec("COM_OF_LOSS_T", 1.0, minimum=0, maximum=60),
                Spec("COM_OBL_RC_ACT", 0, INT32, 0, 7), Spec("COM_DISARM_PRFLT", 10.0, minimum=-1, maximum=20),
                Spec("MIS_TAKEOFF_ALT", 2.5, minimum=0, maximum=1000), Spec("NAV_DLL_ACT", 0, INT32, 0, 6),
                Spec("COM_DL_LOSS_T", 10, INT32, 5, 300), Spec("RTL_RETURN_ALT", 60.0, minimum=0, maximum=1000),
                Spec("MPC_XY_CRUISE", 5.0, minimum=3, maximum=20), Spec("MPC_LAND_SPEED", 0.7, minimum=0.6, maximum=3),
                Spec("MPC_XY_VEL_MAX", 12.0, minimum=0, maximum=20), Spec("MPC_ACC_HOR", 3.0, minimum=2, maximum=15),
                Spec("MPC_JERK_AUTO", 4.0, minimum=1, maximum=80),
                Spec("MPC_XY_VEL_P_ACC", 1.8, minimum=1.2, maximum=5))

    @staticmethod
    def loop_settings(params):
        """Velocity cap MPC_XY_VEL_MAX, acceleration MPC_ACC_HOR, jerk MPC_JERK_AUTO, velocity-loop time
        constant 1/MPC_XY_VEL_P_ACC."""
        return dict(speed_max_m_s=params["MPC_XY_VEL_MAX"], accel_max_m_s2=params["MPC_ACC_HOR"],
                    jerk_max_m_s3=params["MPC_JERK_AUTO"], velocity_lag_s=1.0 / params["MPC_XY_VEL_P_ACC"])

    def rtl_alt_m(self):
        return self.params["RTL_RETURN_ALT"]

    def land_speed_m_s(self):
        return self.params["MPC_LAND_SPEED"]

    def cruise_m_s(self):
        return self.params["MPC_XY_CRUISE"]

    def base_mode(self):
        flags = super().base_mode() | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode_name.startswith("AUTO"):
            flags |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        elif self.mode_name == "OFFBOARD":
            flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        return flags

    def mode_from_do_set_mode(self, c):
        """Commander's (uint8_t) casts of p1 base mode, p2 main mode, p3 sub mode (NaN: 0, only AUTO has subs;
        AUTO with sub mode 0 is AUTO.MISSION)."""
        if not c.truncated(1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        main, sub = c.truncated(2), c.truncated(3, 0)
        return px4_mode(main, sub or (4 if main == 4 else 0))

    def arm_request(self, c):
        """Commander: lroundf(param1) 1 arms, 0 disarms, else UNSUPPORTED (NaN is undefined in C: UNSUPPORTED
        here); lroundf(param2) == 21196 forces, but a command from MAVLink (from_external) is always checked
        before arming, so it forces only a disarm."""
        action = c.rounded(1, -1)
        return (action, action == 0 and c.rounded(2, 0) == FORCE_DISARM) if action in (0, 1) else (None, False)

    def gcs_failsafe_settings(self):
        return self.params["NAV_DLL_ACT"] != 0, self.params["COM_DL_LOSS_T"], None

    def gcs_failsafe_action(self, t_s):
        self.set_mode(self.modes[DATALINK_LOSS.get(int(self.params["NAV_DLL_ACT"]), "AUTO.LOITER")], t_s)

    def offboard_signal(self, t_s) -> bool:
        return t_s - self.setpoint_heard_s <= self.params["COM_OF_LOSS_T"]

    def mode_allows_arming(self):
        return self.mode_name not in NOT_ARMABLE

    def set_mode(self, custom_mode, t_s):
        name = next((k for k, v in self.modes.items() if v == custom_mode), None)
        if name is None:
            return mavlink.MAV_RESULT_DENIED
        if name in MANUAL_INPUT or name == "AUTO.MISSION":
            self.statustext(f"Switching to {name} is currently not available", CRITICAL)
            return TEMP_REJECTED
        if not self.position_ok(t_s) or (name == "OFFBOARD" and not self.offboard_signal(t_s)):
            self.statustext(f"Switching to {name} is currently not available", CRITICAL)
            return TEMP_REJECTED
        result = super().set_mode(custom_mode, t_s)
        if result == ACCEPTED:
            self.offboard_fallback = False        # a mode asked for is the one intended from now on
        return result

    def enter_auto_loiter(self, t_s):
        self.hover()
        return ACCEPTED

    def enter_offboard(self, t_s):
        self.hover()
        if self.last_setpoint is not None:
            self.apply_setpoint(self.last_setpoint, t_s)
        return ACCEPTED

    def enter_auto_rtl(self, t_s):
        self.start_rtl(t_s)
        return ACCEPTED

    def enter_auto_land(self, t_s):
        self.start_land(t_s)
        return ACCEPTED

    def enter_auto_takeoff(self, t_s):
        self.hover()
        if self.takeoff_alt_m is None:
            self.takeoff_alt_m = self.params["MIS_TAKEOFF_ALT"]
        if self.airborne:                         # a take-off resent while climbing: climb on to it
            self.swarm.hold_altitude(self.i, self.takeoff_alt_m)
        return ACCEPTED

    last_setpoint = None

    def on_setpoint(self, msg, t_s):
        self.setpoint_heard_s, self.last_setpoint = t_s, msg      # proof of life, in any mode
        if self.mode_name == "OFFBOARD":
            self.apply_setpoint(msg, t_s)

    def cmd_takeoff(self, c, t_s):
        """Switch to AUTO.TAKEOFF; param7 is AMSL (NaN or below home: MIS_TAKEOFF_ALT)."""
        alt_amsl = c.p[6]
        self.takeoff_alt_m = (alt_amsl - self.home.alt_amsl_m if math.isfinite(alt_amsl)
                              and alt_amsl > self.home.alt_amsl_m else self.params["MIS_TAKEOFF_ALT"])
        return self.set_mode(self.modes["AUTO.TAKEOFF"], t_s)

    def cmd_do_reposition(self, c, t_s):
        """Commander: p2 flag CHANGE_MODE switches to AUTO.LOITER (refused: TEMPORARILY_REJECTED). Navigator, armed
        in AUTO.LOITER: p5/p6 lat/lon (NaN, COMMAND_INT's INT32_MAX: keep the target), p7 AMSL as sent whatever
        the frame (NaN: current), p1 speed (NaN or ≤ 0: MPC_XY_CRUISE); all three unused: stop here."""
        if c.truncated(2, 0) & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
            if self.set_mode(self.modes["AUTO.LOITER"], t_s) != ACCEPTED:
                return TEMP_REJECTED
        if not (self.armed and self.mode_name == "AUTO.LOITER"):
            return ACCEPTED
        s, i = self.swarm, self.i
        alt_m = c.value(7, self.home.alt_amsl_m + float(s.alt_m[i])) - self.home.alt_amsl_m
        speed_m_s = c.value(1, 0.0)
        if c.given(5) and c.given(6):
            scale = 1e-7 if c.is_int else 1.0
            xy = self.sensors.enu(c.p[4] * scale, c.p[5] * scale)
            self.fly_to((float(xy[0]), float(xy[1])), alt_m, speed_m_s if speed_m_s > 0 else self.cruise_m_s())
        elif c.given(7):
            s.hold_altitude(i, alt_m)
        else:
            self.hover()
        return ACCEPTED

    def update_flavour(self, t_s):
        s, i, mode = self.swarm, self.i, self.mode_name
        if mode == "AUTO.RTL":
            self.update_rtl(t_s)
        elif mode == "AUTO.TAKEOFF" and self.armed:
            if not self.airborne and self.takeoff_alt_m is not None:
                s.take_off(i, self.takeoff_alt_m)
            elif self.airborne and s.alt_m[i] >= self.takeoff_alt_m - 0.3:
                self.takeoff_alt_m = None
                self.set_mode(self.modes["AUTO.LOITER"], t_s)
        elif mode == "OFFBOARD" and not self.offboard_signal(t_s):
            self.offboard_lost(t_s)
        if self.offboard_fallback and self.armed and self.offboard_signal(t_s):
            log.warning("vehicle %d: setpoints again at %.2f s: back to OFFBOARD", self.sysid, t_s)
            self.set_mode(self.modes["OFFBOARD"], t_s)

    offboard_fallback = False     # in COM_OBL_RC_ACT's mode for want of setpoints: OFFBOARD is still intended

    def offboard_lost(self, t_s):
        """Commander's mode fallback (failsafe.cpp checkModeFallback): no setpoint within COM_OF_LOSS_T → the
        COM_OBL_RC_ACT mode at once (no COM_FAIL_ACT_T delay), "Failsafe activated"; the mode intended stays
        OFFBOARD, so the fallback clears and OFFBOARD resumes at the first setpoint again (WhenConditionClears),
        unless a mode was asked for meanwhile."""
        action = OFFBOARD_LOSS.get(int(self.params["COM_OBL_RC_ACT"]), "AUTO.LOITER")
        log.warning("vehicle %d: no setpoint since %.2f s (COM_OF_LOSS_T): holds at %.2f s (%s)", self.sysid,
                    self.setpoint_heard_s, t_s, action)
        self.statustext("Failsafe activated", CRITICAL)
        self.set_mode(self.modes[action], t_s)
        self.offboard_fallback = True

    def on_param_set(self, msg, t_s):
        """MavlinkParametersManager: only an INT32 for an int parameter, a REAL32 for a float one; else
        nothing set, nothing echoed."""
        spec = self.params.specs.get(msg.param_id)
        if spec is not None and msg.param_type != (INT32 if spec.type in INT_TYPES else REAL32):
            self.statustext(f"[pm] param types mismatch param: {msg.param_id}")
            return
        super().on_param_set(msg, t_s)
