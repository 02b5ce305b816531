"""ArduPlane conformance over real UDP (mavlink-notes §2, §8): TAKEOFF mode, GUIDED heading and speed,
DO_REPOSITION, the rejections, 1 Hz default streams, and a plane never below its minimum speed."""
import math

import numpy as np
import pytest

from vehicle_sim.inner_loops import EAS2TAS
from vehicle_sim_support import Sim, mavlink, speed_m_s

ACCEPTED, FAILED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
MANUAL, RTL, LOITER, TAKEOFF, GUIDED = 0, 11, 12, 13, 15
SPEED_MIN_M_S = 10.0         # ArduPlane's AIRSPEED_MIN default
N = 4
EARTH_M_PER_RAD = 6378137.0


def airspeed_m_s(gpi):
    """The equivalent airspeed a report's ground speed is, in still air (vehicle_sim.inner_loops.EAS2TAS)."""
    return speed_m_s(gpi) / EAS2TAS


@pytest.fixture(scope="module")
def sim():
    s = Sim("arduplane", N, "--dynamics", "firmware")
    yield s
    assert s.close() == 0


def launch(sim, sysid):
    sim.stream(sysid, 33, 10)
    sim.set_mode(sysid, TAKEOFF)
    assert sim.heartbeat(sysid, lambda m: m.custom_mode == TAKEOFF) is not None
    assert sim.arm(sysid) == ACCEPTED
    up = sim.recv("GLOBAL_POSITION_INT", sysid, lambda m: m.relative_alt > 45000, sim_s=30)
    assert up is not None
    sim.set_mode(sysid, GUIDED)
    assert sim.heartbeat(sysid, lambda m: m.custom_mode == GUIDED) is not None


def north_east_m(gpi, ref):
    """gpi's position in metres north and east of ref's (flat earth: a few hundred metres)."""
    return ((gpi.lat - ref.lat) * 1e-7 * EARTH_M_PER_RAD * math.pi / 180,
            (gpi.lon - ref.lon) * 1e-7 * EARTH_M_PER_RAD * math.pi / 180 * math.cos(math.radians(ref.lat * 1e-7)))


def course_deg(gpi):
    return math.degrees(math.atan2(gpi.vy, gpi.vx)) % 360


def test_heartbeat_is_an_arduplane_in_manual(sim):
    hb = sim.heartbeat(1)
    assert (hb.type, hb.autopilot, hb.custom_mode) == (mavlink.MAV_TYPE_FIXED_WING,
                                                       mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, MANUAL)


def test_a_plane_streams_at_1_hz_by_default(sim):
    first = sim.recv("GLOBAL_POSITION_INT", 4)
    stamps = [first.time_boot_ms]
    while stamps[-1] - stamps[0] < 5000:
        stamps.append(sim.recv("GLOBAL_POSITION_INT", 4).time_boot_ms)
    assert len(stamps) - 1 == pytest.approx(5, abs=1)


def test_nav_takeoff_fails_and_takeoff_mode_climbs_to_tkoff_alt_then_loiters(sim):
    assert sim.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 30) == FAILED    # QuadPlane only
    launch(sim, 1)
    assert sim.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == FAILED             # flying


def test_takeoff_mode_loiters_tkoff_dist_ahead_of_the_launch(sim):
    """As ArduPlane's ModeTakeoff (and SITL's trace): on its heading, then round the point TKOFF_DIST (here
    300 m) ahead of where it launched, not where it reached TKOFF_ALT (about 220 m out) nor over the field it
    launched from; on the circle AP_L1_Control's loiter flies: SITL's trace circled at 94 m for WP_LOITER_RAD
    80 at 24 m/s (vehicle_sim's orbit, before that law, at 117 m)."""
    sim.stream(3, 33, 10)
    assert sim.set_param(3, "TKOFF_DIST", 300).param_value == 300
    sim.set_mode(3, TAKEOFF)
    parked = sim.recv("GLOBAL_POSITION_INT", 3)
    course = math.radians(parked.hdg / 100.0)                                   # compass: x north, y east
    assert sim.arm(3) == ACCEPTED
    start = sim.recv("GLOBAL_POSITION_INT", 3, lambda m: speed_m_s(m) > 1.0)
    loiter = (300 * math.cos(course), 300 * math.sin(course))
    first = sim.recv("GLOBAL_POSITION_INT", 3, lambda m: m.time_boot_ms > start.time_boot_ms + 25000, sim_s=60)
    track = np.array([north_east_m(m, start) for m in [first] + [sim.recv("GLOBAL_POSITION_INT", 3)
                                                                  for _ in range(400)]])   # 40 s: > 1 circle
    a, b = np.c_[2 * track, np.ones(len(track))], (track ** 2).sum(axis=1)                 # the circle fitted
    x = np.linalg.lstsq(a, b, rcond=None)[0]
    centre, radius = x[:2], math.sqrt(x[2] + x[0] ** 2 + x[1] ** 2)
    assert math.dist(centre, loiter) < 25, (centre, loiter)
    assert 85 < radius < 100, radius
    assert np.hypot(*track.T).min() > 150


def test_guided_heading_and_speed_are_followed_and_hold_without_resend(sim):
    launch(sim, 2)
    assert sim.command(2, mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 90, 5, is_int=True) == ACCEPTED
    assert sim.command(2, mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 15) == ACCEPTED
    east = sim.recv("GLOBAL_POSITION_INT", 2, lambda m: abs(course_deg(m) - 90) < 5 and abs(airspeed_m_s(m) - 15) < 0.5,
                    sim_s=40)
    assert east is not None
    later = sim.recv("GLOBAL_POSITION_INT", 2, lambda m: m.time_boot_ms > east.time_boot_ms + 10000)
    assert abs(course_deg(later) - 90) < 2 and airspeed_m_s(later) == pytest.approx(15, abs=0.3)


def test_guided_speed_slews_at_the_acceleration_asked(sim):
    """GUIDED_CHANGE_SPEED's param3: the target airspeed moves at that many m/s² (TECS alone speeds the plane up
    at 0.5·g·TECS_CLMB_MAX/V, 1.6 m/s² at 15 m/s)."""
    if sim.heartbeat(1).custom_mode != GUIDED:
        launch(sim, 1)
    assert sim.command(1, mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 15) == ACCEPTED
    start = sim.recv("GLOBAL_POSITION_INT", 1, lambda m: abs(airspeed_m_s(m) - 15) < 0.3, sim_s=60)
    assert start is not None
    assert sim.command(1, mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 25, 0.5) == ACCEPTED
    later = sim.recv("GLOBAL_POSITION_INT", 1, lambda m: m.time_boot_ms > start.time_boot_ms + 8000)
    assert 16.0 < airspeed_m_s(later) < 19.5, airspeed_m_s(later)          # 0.5 m/s² for 8 s, the airspeed lagging
    assert sim.recv("GLOBAL_POSITION_INT", 1, lambda m: abs(airspeed_m_s(m) - 25) < 0.5, sim_s=60) is not None


def test_guided_commands_reject_like_arduplane(sim):
    launch(sim, 3)
    assert sim.command(3, mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 1, 8) == DENIED           # groundspeed
    assert sim.command(3, mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 50) == FAILED          # > AIRSPEED_MAX
    assert sim.command(3, mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 360) == DENIED
    assert sim.command(3, mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, 0, 0, 0, 0, is_int=True,
                       frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) == DENIED
    assert sim.command(3, mavlink.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, 0, 0, 60) == UNSUPPORTED   # as LONG
    gpi = sim.position(3)
    assert sim.command(3, mavlink.MAV_CMD_DO_REPOSITION, -1, 0, 40, 0, gpi.lat + 10000, gpi.lon, 60,
                       is_int=True, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) == ACCEPTED
    sim.set_mode(3, LOITER)
    assert sim.heartbeat(3, lambda m: m.custom_mode == LOITER)
    assert sim.command(3, mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 90) == FAILED        # not GUIDED
    assert sim.command(3, mavlink.MAV_CMD_DO_REPOSITION, -1, 0, 40, 0, gpi.lat, gpi.lon, 60,
                       is_int=True, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) == FAILED   # no CHANGE_MODE
    assert sim.command(3, mavlink.MAV_CMD_DO_REPOSITION, -1, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 40, 0,
                       gpi.lat, gpi.lon, 60, is_int=True, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT) == ACCEPTED
    assert sim.heartbeat(3, lambda m: m.custom_mode == GUIDED)


def test_a_plane_never_flies_below_its_minimum_speed(sim):
    if sim.heartbeat(2).custom_mode != GUIDED:
        launch(sim, 2)
    assert sim.command(2, mavlink.MAV_CMD_GUIDED_CHANGE_SPEED, 0, SPEED_MIN_M_S) == ACCEPTED
    assert sim.command(2, mavlink.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 270) == ACCEPTED
    speeds = [airspeed_m_s(sim.recv("GLOBAL_POSITION_INT", 2)) for _ in range(100)]
    assert min(speeds) >= SPEED_MIN_M_S - 0.05
    sim.set_mode(2, RTL)
    assert sim.heartbeat(2, lambda m: m.custom_mode == RTL)
    speeds = [airspeed_m_s(sim.recv("GLOBAL_POSITION_INT", 2)) for _ in range(50)]
    assert min(speeds) >= SPEED_MIN_M_S - 0.05


def test_plane_parameters_are_its_own(sim):
    assert sim.param(4, "AIRSPEED_MIN").param_value == SPEED_MIN_M_S
    assert sim.param(4, "FS_GCS_ENABL").param_value == 0
    assert sim.param(4, "TKOFF_ALT").param_value == 50
    assert (sim.param(4, "AIRSPEED_CRUISE").param_value, sim.param(4, "AIRSPEED_MAX").param_value) == (22, 30)


def test_takeoff_mode_is_accepted_before_a_position_estimate_but_arming_waits():
    s = Sim("arduplane", 1, boot_s=1000)
    try:
        s.set_mode(1, TAKEOFF)
        assert s.recv("COMMAND_ACK", 1, lambda m: m.command == 11).result == ACCEPTED
        assert s.heartbeat(1, lambda m: m.custom_mode == TAKEOFF) is not None
        assert s.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == FAILED
        s.set_mode(1, GUIDED)                     # disarmed, any mode is accepted, as SITL does
        assert s.recv("COMMAND_ACK", 1, lambda m: m.command == 11).result == ACCEPTED
    finally:
        assert s.close() == 0
