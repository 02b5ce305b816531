"""PX4 multicopter: arm → NAV_TAKEOFF (AUTO.TAKEOFF, param7 AMSL) right after it (COM_DISARM_PRFLT disarms a
vehicle left on the ground: then back to the arm) → stream setpoints (proof of life) →
OFFBOARD → velocity + yaw (mask 2503) every tick. custom_mode = main << 16 | sub << 24. Hold = AUTO.LOITER."""
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ...guidance.envelope import Envelope
from .base import Autopilot, Step

PROOF_OF_LIFE_S = 1.0            # setpoints streamed this long before asking for OFFBOARD


def px4_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


class PX4(Autopilot):
    name = "px4"
    modes = {"MANUAL": px4_mode(1), "ALTCTL": px4_mode(2), "POSCTL": px4_mode(3), "AUTO.READY": px4_mode(4, 1),
             "AUTO.TAKEOFF": px4_mode(4, 2), "AUTO.LOITER": px4_mode(4, 3), "AUTO.MISSION": px4_mode(4, 4),
             "AUTO.RTL": px4_mode(4, 5), "AUTO.LAND": px4_mode(4, 6), "ACRO": px4_mode(5),
             "OFFBOARD": px4_mode(6), "STABILIZED": px4_mode(7)}
    guided_mode, hold_mode, rtl_mode, land_mode = "OFFBOARD", "AUTO.LOITER", "AUTO.RTL", "AUTO.LAND"
    streams_before_guided, proof_of_life_s = True, PROOF_OF_LIFE_S
    # at COM_OF_LOSS_T its offboard-loss mode fallback: COM_OBL_RC_ACT 5, Hold (a multicopter brakes and holds its
    # position), left for OFFBOARD again at the next setpoint (commander failsafe.cpp) or when asked
    setpoint_timeout_param, timeout_params = "COM_OF_LOSS_T", {"COM_OBL_RC_ACT": 5}
    timeout_brakes, timeout_action, lost_guided_mode = True, "holds", "AUTO.LOITER"
    int_params_bytewise = True
    # PX4's own default table streams these on a telemetry link (ATTITUDE at 10 Hz on a "normal" one)
    unused_streams = (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_VFR_HUD,
                      mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
                      mavlink.MAVLINK_MSG_ID_SYS_STATUS)
    envelope_params = ("MPC_XY_VEL_MAX", "MPC_ACC_HOR", "MPC_JERK_AUTO", "MPC_XY_VEL_P_ACC")

    @staticmethod
    def envelope(vel_max_m_s, acc_hor_m_s2, jerk_m_s3, vel_p_1_s):
        """Horizontal velocity within MPC_XY_VEL_MAX (every velocity-controlled mode), planned at the
        acceleration MPC_ACC_HOR (default 3 m/s²; an offboard velocity step may be answered harder, up to the
        tilt limit, which only leaves more margin); it can hover. Its response lag: full acceleration after
        MPC_ACC_HOR/MPC_JERK_AUTO, then the velocity loop's 1/MPC_XY_VEL_P_ACC."""
        each = acc_hor_m_s2 / math.sqrt(2.0)   # Eq. 1 turning and braking at once stays within the copter's |a|
        return Envelope(0.0, vel_max_m_s, math.inf, each, each, acc_hor_m_s2 / jerk_m_s3 + 1.0 / vel_p_1_s)

    def mode_params(self, name):
        custom = self.modes[name]
        return (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, (custom >> 16) & 0xFF, (custom >> 24) & 0xFF, 0, 0, 0, 0)

    def launch_step(self, alt_m):
        if not self.believed()[0]:
            return self.arm_step()
        home_amsl_m = self.state.alt_amsl_m - self.state.alt_rel_m
        return Step("takeoff", self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                                            home_amsl_m + alt_m))

    async def enter_guided(self, deadline_s, on_refusal=None):
        await self.clock.sleep(self.proof_of_life_s)
        await super().enter_guided(deadline_s, on_refusal)
