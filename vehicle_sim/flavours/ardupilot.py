"""What ArduCopter and ArduPlane share: heartbeat flags, SRn stream groups, SET_MODE's ACK, DO_REPOSITION."""
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .. import telemetry as tm
from ..vehicle import ACCEPTED, DENIED, FAILED, FORCE_ARM, FORCE_DISARM, UNSUPPORTED, Vehicle

# REQUEST_DATA_STREAM ids → what ArduPilot sends in that group (the subset simulated here)
STREAM_GROUPS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (tm.SYS_STATUS, tm.GPS_RAW_INT),
    mavlink.MAV_DATA_STREAM_POSITION: (tm.GLOBAL_POSITION_INT, tm.LOCAL_POSITION_NED),
    mavlink.MAV_DATA_STREAM_EXTRA1: (tm.ATTITUDE,),
    mavlink.MAV_DATA_STREAM_EXTRA2: (tm.VFR_HUD,),
    mavlink.MAV_DATA_STREAM_EXTRA3: (tm.SYSTEM_TIME, tm.EXTENDED_SYS_STATE, tm.EKF_STATUS_REPORT, tm.WIND),
}
GUIDED_FLAG = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
STABILIZE_FLAG = mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED


class ArduPilot(Vehicle):
    autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    projection = "ardupilot"
    stream_groups = STREAM_GROUPS
    set_mode_ack_command = mavlink.MAVLINK_MSG_ID_SET_MODE     # ArduPilot ACKs SET_MODE with id 11
    guided_modes = ()                                           # modes with GUIDED_ENABLED in base_mode
    announces_home = True
    COMMANDS = {**Vehicle.COMMANDS, mavlink.MAV_CMD_DO_REPOSITION: "cmd_do_reposition"}

    def base_mode(self) -> int:
        flags = super().base_mode() | STABILIZE_FLAG
        return flags | (GUIDED_FLAG if self.mode_name in self.guided_modes else 0)

    def prearm_text(self, refusal):
        return "PreArm: " + refusal.removeprefix("Arm: ")

    def on_request_data_stream(self, msg, t_s):
        hz = msg.req_message_rate if msg.start_stop else 0
        self.streams.set_group(msg.req_stream_id, float(hz), t_s)

    def gcs_failsafe_settings(self):
        enable, timeout = self.gcs_failsafe_params
        return self.params[enable] != 0, self.params[timeout], int(self.params["SYSID_MYGCS"])

    def arm_request(self, c):
        """GCS_MAVLINK::handle_command_component_arm_disarm: param1 exactly 1 arms, exactly 0 disarms (NaN:
        UNSUPPORTED); param2 2989 or 21196 forces arming, 21196 forces disarming (NaN: not forced)."""
        if c.p[0] == 1.0:
            return 1, c.p[1] in (FORCE_ARM, FORCE_DISARM)
        return (0, c.p[1] == FORCE_DISARM) if c.p[0] == 0.0 else (None, False)

    def cmd_do_reposition(self, c, t_s):
        """COMMAND_INT only (as COMMAND_LONG: UNSUPPORTED); GUIDED, or the CHANGE_MODE flag, else FAILED.
        Needs x, y, z (INT32_MAX or NaN: DENIED, as location_from_command_t); p2 flags NaN: none."""
        if not c.is_int:
            return UNSUPPORTED
        lat_deg, lon_deg = c.p[4] * 1e-7, c.p[5] * 1e-7
        if not (abs(lat_deg) <= 90 and abs(lon_deg) <= 180 and math.isfinite(c.p[6])):
            return DENIED
        if not (c.truncated(2, 0) & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE or self.mode_name == "GUIDED"):
            return FAILED
        if self.mode_name != "GUIDED" and self.set_mode(self.modes["GUIDED"], t_s) != ACCEPTED:
            return FAILED
        alt_m = c.p[6] - self.home.alt_amsl_m if c.frame in (0, 5) else c.p[6]
        xy = self.sensors.enu(lat_deg, lon_deg)
        self.reposition((float(xy[0]), float(xy[1])), alt_m, c.p[2], t_s)
        return ACCEPTED

    def reposition(self, target_m, alt_m, radius_m, t_s):
        raise NotImplementedError
