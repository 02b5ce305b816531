"""PX4 conformance over real UDP (mavlink-notes §3): main/sub modes, offboard proof of life and its loss
failsafe, AUTO.TAKEOFF, bytewise parameters, PX4's own geodesy and default streams."""
import struct

import pytest

from gcs import geodesy, scenario
from vehicle_sim_support import CONFIG, Sim, mavlink, speed_m_s

ACCEPTED, TEMP_REJECTED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED
OFFBOARD, AUTO_TAKEOFF, AUTO_LOITER, AUTO_LAND = 393216, 33816576, (4 << 16) | (3 << 24), (4 << 16) | (6 << 24)
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
VELOCITY_YAW = 2503
N = 4


@pytest.fixture(scope="module")
def sim():
    s = Sim("px4", N)
    yield s
    assert s.close() == 0


def send_velocity(sim, sysid, vn, ve, vd=0.0):
    nan = float("nan")
    sim.mav.set_position_target_local_ned_send(0, sysid, 1, 1, VELOCITY_YAW, nan, nan, nan, vn, ve, vd,
                                               nan, nan, nan, 0.0, nan)


def take_off(sim, sysid):
    assert sim.until_accepted(sysid, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, float("nan")) == ACCEPTED
    assert sim.heartbeat(sysid, lambda m: m.custom_mode == AUTO_TAKEOFF) is not None
    assert sim.arm(sysid) == ACCEPTED
    assert sim.heartbeat(sysid, lambda m: m.custom_mode == AUTO_LOITER, sim_s=20) is not None
    assert sim.position(sysid).relative_alt == pytest.approx(2500, abs=400)       # MIS_TAKEOFF_ALT


def test_heartbeat_is_px4_and_streams_by_default(sim):
    hb = sim.heartbeat(1)
    assert (hb.autopilot, hb.custom_mode) == (mavlink.MAV_AUTOPILOT_PX4, AUTO_LOITER)
    assert sim.recv("GLOBAL_POSITION_INT", 1) is not None and sim.recv("ATTITUDE", 1) is not None


def test_start_positions_use_px4_geodesy(sim):
    sc = scenario.load(CONFIG)
    start = scenario.start_state(sc, N, 0)
    lat, lon = geodesy.px4_latlon_from_ne(sc.origin.lat_deg, sc.origin.lon_deg,
                                          start.position_m[:, 1], start.position_m[:, 0])
    m = sim.position(2)
    assert abs(m.lat - lat[1] * 1e7) <= 1 and abs(m.lon - lon[1] * 1e7) <= 1


def test_offboard_needs_proof_of_life_then_follows_velocity_and_fails_safe_on_loss(sim):
    take_off(sim, 1)
    assert sim.command(1, mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, 6, 0) == TEMP_REJECTED      # no setpoints yet
    for _ in range(15):
        send_velocity(sim, 1, 0.0, 0.0)
        sim.recv("GLOBAL_POSITION_INT", 1, sim_s=0.3)
    sim.set_mode(1, OFFBOARD)
    assert sim.recv("COMMAND_ACK", 1, lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE).result == ACCEPTED
    modes = set()
    for _ in range(40):
        send_velocity(sim, 1, 2.0, 0.0)
        m = sim.recv(["GLOBAL_POSITION_INT", "HEARTBEAT"], 1, sim_s=0.3)
        if m.get_type() == "HEARTBEAT":
            modes.add(m.custom_mode)
        else:
            last = m
    assert last.vx == pytest.approx(200, abs=20)
    assert modes == {OFFBOARD}
    assert sim.recv("STATUSTEXT", 1, lambda m: m.text == "Failsafe activated", sim_s=5) is not None
    lost = sim.heartbeat(1, lambda m: m.custom_mode != OFFBOARD, sim_s=5)          # COM_OF_LOSS_T 1 s
    assert lost.custom_mode == AUTO_LOITER                                         # COM_OBL_RC_ACT 0, no RC
    t0 = sim.position(1).time_boot_ms
    assert speed_m_s(sim.recv("GLOBAL_POSITION_INT", 1, lambda m: m.time_boot_ms > t0 + 4000)) < 0.3
    # a mode fallback: OFFBOARD is still the mode intended, so setpoints again resume it
    send_velocity(sim, 1, 0.0, 0.0)
    assert sim.heartbeat(1, lambda m: m.custom_mode == OFFBOARD, sim_s=3) is not None
    # lost again, then a mode asked for (Hold) is the one intended: setpoints no longer resume OFFBOARD
    assert sim.heartbeat(1, lambda m: m.custom_mode == AUTO_LOITER, sim_s=5) is not None
    assert sim.command(1, mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, 4, 3) == ACCEPTED
    for _ in range(5):
        send_velocity(sim, 1, 0.0, 0.0)
        assert sim.heartbeat(1).custom_mode == AUTO_LOITER


def test_manual_modes_without_rc_and_arming_before_position_are_temporarily_rejected():
    s = Sim("px4", 1, boot_s=1000)
    try:
        assert s.command(1, mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, 1, 0) == TEMP_REJECTED     # MANUAL
        assert s.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == TEMP_REJECTED
        assert s.recv("STATUSTEXT", 1, lambda m: m.text.startswith("Preflight Fail")) is not None
    finally:
        assert s.close() == 0


def test_land_disarms_on_touchdown(sim):
    take_off(sim, 3)
    assert sim.command(3, mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, 4, 6) == ACCEPTED
    assert sim.heartbeat(3, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, sim_s=20) is not None


def test_int_parameters_are_encoded_bytewise(sim):
    m = sim.param(4, "MAV_SYS_ID")
    assert m.param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", m.param_value))[0] == 4
    raw = struct.unpack("<f", struct.pack("<i", 3))[0]
    sim.mav.param_set_send(4, 1, b"COM_OBL_RC_ACT", raw, mavlink.MAV_PARAM_TYPE_INT32)
    echo = sim.recv("PARAM_VALUE", 4, lambda m: m.param_id == "COM_OBL_RC_ACT")
    assert struct.unpack("<i", struct.pack("<f", echo.param_value))[0] == 3
    sim.mav.param_set_send(4, 1, b"COM_OBL_RC_ACT", 5.0, mavlink.MAV_PARAM_TYPE_REAL32)     # not its type: refused
    assert sim.recv("STATUSTEXT", 4, lambda m: m.text == "[pm] param types mismatch param: COM_OBL_RC_ACT")
    assert struct.unpack("<i", struct.pack("<f", sim.param(4, "COM_OBL_RC_ACT").param_value))[0] == 3
    assert sim.param(4, "COM_OF_LOSS_T").param_value == pytest.approx(1.0)


def test_armed_on_the_ground_disarms_after_com_disarm_prflt(sim):
    assert sim.arm(2) == ACCEPTED
    assert sim.heartbeat(2, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, sim_s=20) is not None
