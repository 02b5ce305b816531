"""Commands as real clients send them, over real UDP: every parameter a command does not use is NaN (as
MAVSDK sends them; COMMAND_INT's unused x/y are INT32_MAX), and each flavour reads them as its firmware does
(vehicle.py's module docstring; PX4 Commander/MavlinkReceiver, ArduPilot GCS_MAVLINK). A NaN where the
command needs a value is refused, never flown."""
import math

import pytest

from vehicle_sim_support import Sim, mavlink

ACCEPTED, FAILED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_DENIED
TEMP_REJECTED, UNSUPPORTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_UNSUPPORTED
NAN, UNUSED_XY = math.nan, 2**31 - 1
CUSTOM, ARMED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mavlink.MAV_MODE_FLAG_SAFETY_ARMED
ARM, MODE, TAKEOFF = (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_DO_SET_MODE,
                      mavlink.MAV_CMD_NAV_TAKEOFF)
INTERVAL, REQUEST = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_REQUEST_MESSAGE
RTL, LAND, REPOSITION = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_DO_REPOSITION
GPI, AUTOPILOT_VERSION = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION


def p(*used):
    """param1.. as given, every later one NaN."""
    return (*used, *[NAN] * (7 - len(used)))


def xy(*p1_to_p4, x=UNUSED_XY, y=UNUSED_XY, z=NAN):
    """COMMAND_INT params: p1..p4 as given (the rest NaN), x/y unused unless given."""
    return (*p(*p1_to_p4)[:4], x, y, z)


def streams_and_requests(sim, nan_interval_result):
    assert sim.command(1, INTERVAL, *p(GPI, 1e5)) == ACCEPTED
    assert sim.recv("GLOBAL_POSITION_INT", 1) is not None
    assert sim.command(1, INTERVAL, *p(GPI, NAN)) == nan_interval_result
    assert sim.command(1, INTERVAL, *p(NAN, 1e5)) == DENIED                  # which message: needed
    assert sim.command(1, REQUEST, *p(AUTOPILOT_VERSION)) == ACCEPTED
    assert sim.recv("AUTOPILOT_VERSION", 1) is not None


def arm_and_disarm_on_the_ground(sim):
    assert sim.command(1, ARM, *p(NAN)) == UNSUPPORTED                       # neither arm nor disarm
    assert sim.until_accepted(1, ARM, *p(1)) == ACCEPTED                    # param2 NaN: not forced
    assert sim.heartbeat(1, lambda m: m.base_mode & ARMED) is not None
    assert sim.command(1, ARM, *p(0)) == ACCEPTED
    assert sim.heartbeat(1, lambda m: not m.base_mode & ARMED) is not None


def lands_and_disarms(sim, land_mode):
    assert sim.command(1, LAND, *p()) == ACCEPTED                            # NaN lat/lon/alt: land here
    assert sim.heartbeat(1, lambda m: m.custom_mode == land_mode) is not None
    assert sim.heartbeat(1, lambda m: not m.base_mode & ARMED, sim_s=60) is not None


def test_arducopter_reads_nan_as_ardupilot_does():
    guided, rtl, land = 4, 6, 9
    sim = Sim("arducopter", 1, boot_s=1)
    try:
        streams_and_requests(sim, DENIED)                                    # (int32_t)NaN is undefined
        assert sim.until_accepted(1, MODE, *p(CUSTOM, guided)) == ACCEPTED   # once it has a position
        assert sim.heartbeat(1, lambda m: m.custom_mode == guided) is not None
        arm_and_disarm_on_the_ground(sim)
        assert sim.until_accepted(1, ARM, *p(1)) == ACCEPTED
        assert sim.command(1, TAKEOFF, *p()) == DENIED                       # no altitude
        assert sim.command(1, TAKEOFF, *p(NAN, NAN, NAN, NAN, NAN, NAN, 8.0)) == ACCEPTED
        assert sim.recv("GLOBAL_POSITION_INT", 1, lambda m: m.relative_alt > 7500, sim_s=20) is not None
        assert sim.command(1, mavlink.MAV_CMD_DO_CHANGE_SPEED, *p(NAN, 4.0)) == ACCEPTED
        assert sim.param(1, "WPNAV_SPEED").param_value == pytest.approx(400)
        here = sim.position(1)
        target = here.lat + 1350                                             # ~15 m north
        assert sim.command(1, REPOSITION, *xy(x=target, y=here.lon, z=12.0), is_int=True,
                           frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) == ACCEPTED   # speed, flags, yaw NaN
        assert sim.command(1, REPOSITION, *xy(z=12.0), is_int=True,
                           frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) == DENIED     # no x/y: needed
        there = sim.recv("GLOBAL_POSITION_INT", 1, lambda m: abs(m.lat - target) < 30 and m.relative_alt > 11500,
                         sim_s=30)
        assert there is not None
        assert sim.command(1, RTL, *p()) == ACCEPTED
        assert sim.heartbeat(1, lambda m: m.custom_mode == rtl) is not None
        lands_and_disarms(sim, land)
    finally:
        assert sim.close() == 0


def test_arduplane_reads_nan_as_ardupilot_does():
    takeoff_mode, guided, rtl = 13, 15, 11
    sim = Sim("arduplane", 1, "--dynamics", "firmware", boot_s=1)   # AIRSPEED_MIN 10 - MAX 30
    try:
        streams_and_requests(sim, DENIED)
        assert sim.command(1, ARM, *p(NAN)) == UNSUPPORTED
        assert sim.until_accepted(1, MODE, *p(CUSTOM, takeoff_mode)) == ACCEPTED
        assert sim.until_accepted(1, ARM, *p(1)) == ACCEPTED
        assert sim.recv("GLOBAL_POSITION_INT", 1, lambda m: m.relative_alt > 45000, sim_s=40) is not None
        assert sim.command(1, MODE, *p(CUSTOM, guided)) == ACCEPTED
        heading = mavlink.MAV_CMD_GUIDED_CHANGE_HEADING
        assert sim.command(1, heading, *xy(mavlink.HEADING_TYPE_COURSE_OVER_GROUND, 90.0), is_int=True) == ACCEPTED
        assert sim.command(1, heading, *xy(NAN, 90.0), is_int=True) == DENIED    # which kind: needed
        # NaN lateral acceleration is ArduPlane's floor 0.05 m/s² (a 0.3° bank): turn with one given
        assert sim.command(1, heading, *xy(mavlink.HEADING_TYPE_COURSE_OVER_GROUND, 90.0, 10.0), is_int=True) \
            == ACCEPTED
        assert sim.command(1, mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, *xy(0, 15.0), is_int=True) == ACCEPTED
        altitude = mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE
        assert sim.command(1, altitude, *xy(z=60.0), is_int=True, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) \
            == ACCEPTED
        assert sim.command(1, altitude, *xy(), is_int=True, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) == DENIED
        east = sim.recv("GLOBAL_POSITION_INT", 1, lambda m: m.vy > 700 and abs(m.vx) < 100, sim_s=30)
        assert east is not None                                              # course 090
        here = sim.position(1)
        assert sim.command(1, REPOSITION, *xy(x=here.lat + 9000, y=here.lon, z=70.0), is_int=True,
                           frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) == ACCEPTED   # NaN radius: WP_LOITER_RAD
        assert sim.command(1, RTL, *p()) == ACCEPTED
        assert sim.heartbeat(1, lambda m: m.custom_mode == rtl) is not None
    finally:
        assert sim.close() == 0


def test_px4_reads_nan_as_px4_does():
    loiter, land = (4 << 16) | (3 << 24), (4 << 16) | (6 << 24)
    sim = Sim("px4", 1, boot_s=1)
    try:
        streams_and_requests(sim, ACCEPTED)                                  # NaN interval: default rate
        arm_and_disarm_on_the_ground(sim)
        assert sim.until_accepted(1, ARM, *p(1)) == ACCEPTED
        assert sim.command(1, TAKEOFF, *p()) == ACCEPTED                     # NaN altitude: MIS_TAKEOFF_ALT
        assert sim.heartbeat(1, lambda m: m.custom_mode == loiter and m.base_mode & ARMED, sim_s=20) is not None
        assert sim.position(1).relative_alt == pytest.approx(2500, abs=400)
        assert sim.command(1, MODE, *p(CUSTOM, 4, NAN)) == TEMP_REJECTED      # sub mode NaN = 0: AUTO.MISSION
        for _ in range(5):                                                   # proof of life for OFFBOARD
            sim.mav.set_position_target_local_ned_send(0, 1, 1, 1, 2503, NAN, NAN, NAN, 0, 0, 0,
                                                       NAN, NAN, NAN, NAN, NAN)
            sim.recv("GLOBAL_POSITION_INT", 1, sim_s=0.3)
        assert sim.command(1, MODE, *p(CUSTOM, 6, NAN)) == ACCEPTED           # sub mode unused outside AUTO
        assert sim.command(1, MODE, *p(CUSTOM, 4, 3)) == ACCEPTED             # Hold, as MAVSDK's offboard stop
        here = sim.position(1)
        home_amsl_mm = here.alt - here.relative_alt
        goto = xy(NAN, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, x=here.lat + 3600, y=here.lon,
                  z=(home_amsl_mm + 5000) / 1000)                              # MAVSDK's goto_location: 40 m N
        assert sim.command(1, REPOSITION, *goto, is_int=True) == ACCEPTED    # speed NaN: MPC_XY_CRUISE
        en_route = sim.recv("GLOBAL_POSITION_INT", 1, lambda m: m.lat > here.lat + 450 and m.relative_alt > 4500,
                            sim_s=20)
        assert en_route is not None and en_route.vx > 100                   # heading north, up to 5 m
        assert sim.command(1, REPOSITION, *xy(NAN, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, z=math.inf),
                           is_int=True) == ACCEPTED                          # nothing finite given: stop here
        t0 = en_route.time_boot_ms
        stopped = sim.recv("GLOBAL_POSITION_INT", 1, lambda m: m.time_boot_ms > t0 + 5000, sim_s=10)
        assert abs(stopped.vx) < 30 and stopped.lat < here.lat + 3000       # short of the goto target
        assert stopped.relative_alt == pytest.approx(5000, abs=500)          # the goto's altitude (AMSL)
        assert sim.command(1, ARM, *p(0)) == TEMP_REJECTED                   # flying; NaN param2: not forced
        assert sim.command(1, RTL, *p()) == ACCEPTED
        lands_and_disarms(sim, land)
    finally:
        assert sim.close() == 0
