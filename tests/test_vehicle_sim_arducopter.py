"""ArduCopter conformance over real UDP, pymavlink as the ground station (mavlink-notes §1, §4–§6)."""
import math
import socket

import numpy as np
import pytest

from gcs import geodesy, scenario
from vehicle_sim_support import CONFIG, Sim, mavlink, speed_m_s

ACCEPTED, FAILED, DENIED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
GUIDED, LOITER, RTL, LAND, BRAKE, STABILIZE = 4, 5, 6, 9, 17, 0
VELOCITY_ONLY, POSITION_ONLY = 3527, 3576
N = 8


@pytest.fixture(scope="module")
def sim():
    s = Sim("arducopter", N)
    yield s
    assert s.close() == 0


def fly(sim, sysid, alt_m=10.0):
    sim.stream(sysid, 33, 10)
    sim.set_mode(sysid, GUIDED)
    assert sim.heartbeat(sysid, lambda m: m.custom_mode == GUIDED) is not None
    assert sim.arm(sysid) == ACCEPTED
    assert sim.command(sysid, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m) == ACCEPTED
    assert sim.recv("GLOBAL_POSITION_INT", sysid, lambda m: m.relative_alt > (alt_m - 0.5) * 1000, 30) is not None


def send_velocity(sim, sysid, vn, ve, vd=0.0, mask=VELOCITY_ONLY, frame=1):
    sim.mav.set_position_target_local_ned_send(0, sysid, 1, frame, mask, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0)


def test_every_vehicle_heartbeats_as_an_arducopter_from_component_1(sim):
    for sysid in range(1, N + 1):
        hb = sim.heartbeat(sysid)
        assert hb is not None, sysid
        assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == mavlink.MAV_STATE_STANDBY and hb.mavlink_version == 3


def test_start_positions_are_the_scenarios_seeded_start_through_ardupilot_geodesy(sim):
    sc = scenario.load(CONFIG)
    start = scenario.start_state(sc, N, 0)
    lat, lon = geodesy.ardupilot_latlon_from_ne(sc.origin.lat_deg, sc.origin.lon_deg,
                                                start.position_m[:, 1], start.position_m[:, 0])
    for sysid in (1, 4, N):
        assert sim.command(sysid, mavlink.MAV_CMD_REQUEST_MESSAGE, 33) == ACCEPTED
        m = sim.position(sysid)
        assert abs(m.lat - lat[sysid - 1] * 1e7) <= 1 and abs(m.lon - lon[sysid - 1] * 1e7) <= 1
        assert m.alt == pytest.approx(sc.origin.alt_m * 1000, abs=1) and m.relative_alt == 0


def test_a_copter_streams_nothing_but_heartbeat_until_asked(sim):
    sim.drain()
    seen = set()
    hb = 0
    while hb < 3:
        m = sim.recv(["HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "SYS_STATUS", "VFR_HUD", "GPS_RAW_INT"], 8)
        assert m is not None
        seen.add(m.get_type())
        hb += m.get_type() == "HEARTBEAT"
    assert seen == {"HEARTBEAT"}


def test_set_message_interval_gives_the_requested_rate_and_minus_one_stops_it(sim):
    assert sim.stream(7, 30, 5) == ACCEPTED                 # ATTITUDE at 5 Hz
    first = sim.recv("ATTITUDE", 7)
    stamps = [first.time_boot_ms]
    while stamps[-1] - stamps[0] < 4000:
        stamps.append(sim.recv("ATTITUDE", 7).time_boot_ms)
    assert len(stamps) - 1 == pytest.approx(20, abs=2)
    assert sim.command(7, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1) == ACCEPTED
    sim.drain()
    assert sim.heartbeat(7) and sim.heartbeat(7)
    sim.drain()
    assert sim.recv("ATTITUDE", 7, sim_s=2) is None
    assert sim.command(7, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1e5) == DENIED


def test_request_data_stream_turns_on_an_ardupilot_group(sim):
    sim.mav.request_data_stream_send(6, 1, mavlink.MAV_DATA_STREAM_POSITION, 4, 1)
    gpi = sim.recv("GLOBAL_POSITION_INT", 6)
    lpn = sim.recv("LOCAL_POSITION_NED", 6)
    assert gpi is not None and lpn is not None
    assert sim.recv("ATTITUDE", 6, sim_s=2) is None          # another group stays off


def test_mode_changes_by_set_mode_and_do_set_mode_with_ardupilot_results(sim):
    sim.set_mode(5, GUIDED)
    ack = sim.recv("COMMAND_ACK", 5, lambda m: m.command == mavlink.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == ACCEPTED
    assert sim.heartbeat(5, lambda m: m.custom_mode == GUIDED).base_mode & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert sim.command(5, mavlink.MAV_CMD_DO_SET_MODE, flags, LOITER) == ACCEPTED
    assert sim.heartbeat(5, lambda m: m.custom_mode == LOITER) is not None
    assert sim.command(5, mavlink.MAV_CMD_DO_SET_MODE, flags, 99) == FAILED        # no such mode
    assert sim.command(5, mavlink.MAV_CMD_DO_SET_MODE, flags, 3) == FAILED         # AUTO without a mission
    assert sim.command(5, mavlink.MAV_CMD_DO_SET_MODE, flags, STABILIZE) == ACCEPTED


def test_takeoff_is_refused_unless_armed_landed_and_guided(sim):
    sim.set_mode(4, GUIDED)
    assert sim.heartbeat(4, lambda m: m.custom_mode == GUIDED)
    assert sim.command(4, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == FAILED      # disarmed
    assert sim.command(4, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10, is_int=True,
                       frame=mavlink.MAV_FRAME_GLOBAL) == DENIED                         # only frame 3
    fly(sim, 4, 8.0)
    assert sim.command(4, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20) == FAILED      # already flying
    assert sim.command(4, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == FAILED               # disarm in the air
    hb = sim.heartbeat(4)
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_velocity_setpoint_is_followed_then_brakes_after_guid_timeout(sim):
    fly(sim, 1)
    for _ in range(40):                                      # 4 s of simulated time at 10 Hz (sim.recv paces)
        send_velocity(sim, 1, 3.0, 0.0)
        last = sim.recv("GLOBAL_POSITION_INT", 1)
    assert last.vx == pytest.approx(300, abs=15) and abs(last.vy) < 15
    t_last = last.time_boot_ms
    still = sim.recv("GLOBAL_POSITION_INT", 1, lambda m: m.time_boot_ms > t_last + 2500)
    assert speed_m_s(still) > 2.7                           # keeps the velocity for GUID_TIMEOUT (3 s)
    braked = sim.recv("GLOBAL_POSITION_INT", 1, lambda m: m.time_boot_ms > t_last + 6500)
    assert speed_m_s(braked) < 0.5
    assert sim.heartbeat(1).custom_mode == GUIDED


def test_nan_setpoint_stops_the_vehicle_and_loiter_ignores_setpoints(sim):
    fly(sim, 2)
    for _ in range(60):
        send_velocity(sim, 2, 0.0, 4.0)
        m = sim.recv("GLOBAL_POSITION_INT", 2)
    assert m.vy == pytest.approx(400, abs=20)
    send_velocity(sim, 2, math.nan, 4.0)
    t0 = m.time_boot_ms
    stopped = sim.recv("GLOBAL_POSITION_INT", 2, lambda m: m.time_boot_ms > t0 + 2500)
    assert speed_m_s(stopped) < 0.5                           # well before GUID_TIMEOUT would act
    sim.set_mode(2, LOITER)
    assert sim.heartbeat(2, lambda m: m.custom_mode == LOITER)
    for _ in range(20):
        send_velocity(sim, 2, 4.0, 0.0)
        m = sim.recv("GLOBAL_POSITION_INT", 2)
    assert speed_m_s(m) < 0.3


def test_position_target_in_local_ned_is_flown_from_the_ekf_origin(sim):
    fly(sim, 3)
    sim.stream(3, 32, 10)
    sim.mav.set_position_target_local_ned_send(0, 3, 1, 1, POSITION_ONLY, 15.0, -10.0, -12.0, 0, 0, 0,
                                               0, 0, 0, 0, 0)
    near = sim.recv("LOCAL_POSITION_NED", 3, lambda m: math.hypot(m.x - 15, m.y + 10) < 1.0 and abs(m.z + 12) < 0.5,
                    sim_s=40)
    assert near is not None
    assert sim.command(3, mavlink.MAV_CMD_DO_SET_MODE, 1, BRAKE) == ACCEPTED


def test_land_disarms_on_touchdown_and_rtl_refuses_arming(sim):
    if not sim.heartbeat(4).base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
        fly(sim, 4, 8.0)
    assert sim.command(4, mavlink.MAV_CMD_NAV_LAND) == ACCEPTED
    assert sim.heartbeat(4, lambda m: m.custom_mode == LAND) is not None
    assert sim.heartbeat(4, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, sim_s=30) is not None
    assert sim.command(4, mavlink.MAV_CMD_REQUEST_MESSAGE, 245) == ACCEPTED
    assert sim.recv("EXTENDED_SYS_STATE", 4).landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    sim.set_mode(4, RTL)
    assert sim.heartbeat(4, lambda m: m.custom_mode == RTL)
    assert sim.command(4, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == FAILED
    assert sim.recv("STATUSTEXT", 4, lambda m: m.text.startswith("Arm:")) is not None


def test_an_armed_copter_left_on_the_ground_disarms_after_disarm_delay(sim):
    sim.set_mode(5, GUIDED)
    assert sim.arm(5) == ACCEPTED
    sim.command(5, mavlink.MAV_CMD_REQUEST_MESSAGE, 2)
    t_arm = sim.recv("SYSTEM_TIME", 5).time_boot_ms
    assert sim.heartbeat(5).base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    disarmed = sim.heartbeat(5, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, sim_s=20)
    assert disarmed is not None
    sim.command(5, mavlink.MAV_CMD_REQUEST_MESSAGE, 2)
    assert 9000 <= sim.recv("SYSTEM_TIME", 5).time_boot_ms - t_arm <= 12500


def test_parameters_list_read_and_set_take_effect(sim):
    sim.drain()
    sim.mav.param_request_list_send(6, 1)
    first = sim.recv("PARAM_VALUE", 6)
    values = {first.param_id: first}
    while len(values) < first.param_count:
        m = sim.recv("PARAM_VALUE", 6)
        values[m.param_id] = m
    assert {"SYSID_THISMAV", "GUID_TIMEOUT", "DISARM_DELAY", "FS_GCS_ENABLE"} <= set(values)
    assert sorted(m.param_index for m in values.values()) == list(range(first.param_count))
    assert values["SYSID_THISMAV"].param_value == 6 and values["GUID_TIMEOUT"].param_value == pytest.approx(3.0)
    assert values["FS_GCS_ENABLE"].param_value == 0                       # GCS failsafe off by default
    sim.mav.param_set_send(6, 1, b"DISARM_DELAY", 2, mavlink.MAV_PARAM_TYPE_INT8)
    assert sim.recv("PARAM_VALUE", 6, lambda m: m.param_id == "DISARM_DELAY").param_value == 2
    sim.set_mode(6, GUIDED)
    assert sim.arm(6) == ACCEPTED
    sim.command(6, mavlink.MAV_CMD_REQUEST_MESSAGE, 2)
    t_arm = sim.recv("SYSTEM_TIME", 6).time_boot_ms
    sim.heartbeat(6, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, sim_s=10)
    sim.command(6, mavlink.MAV_CMD_REQUEST_MESSAGE, 2)
    assert sim.recv("SYSTEM_TIME", 6).time_boot_ms - t_arm < 5000


def test_gcs_heartbeat_failsafe_is_a_parameter_off_by_default(sim):
    fly(sim, 7, 6.0)
    fly(sim, 8, 6.0)
    sim.mav.param_set_send(7, 1, b"FS_GCS_ENABLE", 1, mavlink.MAV_PARAM_TYPE_INT8)
    assert sim.recv("PARAM_VALUE", 7, lambda m: m.param_id == "FS_GCS_ENABLE").param_value == 1
    for _ in range(20):                                       # 2 s of GCS heartbeats, then silence
        sim.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        sim.recv("GLOBAL_POSITION_INT", 7)           # paces the loop at the 10 Hz stream
    hb = sim.heartbeat(7, lambda m: m.custom_mode == RTL, sim_s=15)
    assert hb is not None and hb.system_status == mavlink.MAV_STATE_CRITICAL
    assert sim.heartbeat(8).custom_mode == GUIDED


def test_autopilot_version_and_home_position_on_request(sim):
    assert sim.command(3, mavlink.MAV_CMD_REQUEST_MESSAGE, 148) == ACCEPTED
    v = sim.recv("AUTOPILOT_VERSION", 3)
    assert v.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert v.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    assert v.flight_sw_version >> 24 == 4
    assert sim.command(3, mavlink.MAV_CMD_REQUEST_MESSAGE, 242) == ACCEPTED
    home = sim.recv("HOME_POSITION", 3)
    sim.command(3, mavlink.MAV_CMD_REQUEST_MESSAGE, 33)
    assert home is not None and abs(home.latitude) > 0


def test_bad_input_never_crashes_it(sim):
    port = sim.ready["links"][0][-1][1]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = np.random.default_rng(1)
    for size in (1, 7, 300, 2000):
        sock.sendto(rng.bytes(size), ("127.0.0.1", port))
    sock.sendto(b"\xfd\x09\x00\x00\x00\xff\xbe\x4c\x00\x00garbage", ("127.0.0.1", port))
    sock.close()
    assert sim.command(2, 183, 1, 1500) == UNSUPPORTED                        # DO_SET_SERVO: not simulated
    sim.mav.command_long_send(42, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert sim.recv("COMMAND_ACK", cond=lambda m: m.command == 400, sim_s=2) is None   # not ours: ignored
    assert sim.command(2, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, math.nan) == UNSUPPORTED   # neither 1 nor 0
    assert sim.heartbeat(2) is not None and sim.proc.poll() is None


def test_arming_is_refused_with_the_firmwares_texts_until_booted():
    s = Sim("arducopter", 1, boot_s=1000)
    try:
        assert s.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == FAILED
        assert s.recv("STATUSTEXT", 1, lambda m: m.text.startswith("Arm: ")) is not None
        s.set_mode(1, GUIDED)                     # disarmed, any mode is accepted (Copter::set_mode), as SITL does
        assert s.recv("COMMAND_ACK", 1, lambda m: m.command == 11).result == ACCEPTED
        assert s.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989) == ACCEPTED   # forced
    finally:
        assert s.close() == 0


def test_global_int_position_and_body_frame_velocity(sim):
    sim.set_mode(3, GUIDED)
    assert sim.heartbeat(3, lambda m: m.custom_mode == GUIDED) is not None
    here = sim.position(3)
    target_lat = here.lat + 100          # 1e-5 deg ≈ 1.1 m per 10 → ~11 m north
    sim.mav.set_position_target_global_int_send(0, 3, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY,
                                                target_lat, here.lon, 14.0, 0, 0, 0, 0, 0, 0, 0, 0)
    there = sim.recv("GLOBAL_POSITION_INT", 3, lambda m: abs(m.lat - target_lat) < 10 and abs(m.lon - here.lon) < 10
                     and abs(m.relative_alt - 14000) < 500, sim_s=40)
    assert there is not None
    for _ in range(50):                  # 2 m/s forward in the body frame: along the current heading
        send_velocity(sim, 3, 2.0, 0.0, frame=mavlink.MAV_FRAME_BODY_NED)
        m = sim.recv("GLOBAL_POSITION_INT", 3)
    course = math.atan2(m.vy, m.vx)
    assert speed_m_s(m) == pytest.approx(2.0, abs=0.15)
    assert abs(math.remainder(course - math.radians(m.hdg / 100), 2 * math.pi)) < 0.05
