"""vehicle_sim answers setpoints as the firmware does: the recorded ArduCopter and ArduPlane SITL traces
replayed against its physics (turn and stop times within 20 %, speeds within 1 m/s), PX4 against the
times its documented defaults imply, and over real MAVLink: --params / --param / PARAM_SET change it."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import firmware_traces as ft
from vehicle_sim.inner_loops import GRAVITY_M_S2
from vehicle_sim import cli
from vehicle_sim.inner_loops import PaperLoop
from vehicle_sim.simulator import Options, Simulator
from vehicle_sim_support import CONFIG, Sim, mavlink, speed_m_s
from test_vehicle_sim_arducopter import fly, send_velocity

TIME_BAND, SPEED_BAND_M_S = 0.2, 1.0


def assert_like(ours, theirs, times, speeds):
    for key in times:
        assert ours[key] == pytest.approx(theirs[key], rel=TIME_BAND), key
    for key in speeds:
        assert ours[key] == pytest.approx(theirs[key], abs=SPEED_BAND_M_S), key


def test_arducopter_answers_the_recorded_velocity_steps_as_sitl_did():
    sitl = ft.copter_figures(ft.load(ft.COPTER_TRACE))
    ours = ft.copter_figures(ft.replay_copter("arducopter"))
    assert_like(ours, sitl, ("turn_s", "reversal_s", "stop_s"), ("dip_m_s", "cap_m_s", "speed10_m_s", "speed5_m_s"))
    assert sitl["dip_m_s"] < 7.5 and ours["dip_m_s"] < 7.5           # the velocity slews: no turn at constant speed


def test_arduplane_answers_the_recorded_heading_and_speed_steps_as_sitl_did():
    sitl = ft.plane_figures(ft.load(ft.PLANE_TRACE))
    ours = ft.plane_figures(ft.replay_plane())
    assert_like(ours, sitl, ("head0_s", "head90_s", "head270_s", "speed20_s"), ("cruise15_m_s", "speed12_end_m_s"))
    assert ours["airspeed_min_m_s"] >= 10.0 - 1e-9 and sitl["airspeed_min_m_s"] >= 10.0    # AIRSPEED_MIN


def test_px4_answers_as_its_documented_defaults_imply():
    """MPC_XY_VEL_MAX 12, MPC_ACC_HOR 3, MPC_JERK_AUTO 4: a velocity change Δv takes Δv/a + a/j (a jerk-limited
    ramp), along the straight line from the old to the new velocity (lowest speed V/√2 in a 90° turn)."""
    a, j = 3.0, 4.0
    ours = ft.copter_figures(ft.replay_copter("px4"))
    assert ours["cap_m_s"] == pytest.approx(12.0, abs=SPEED_BAND_M_S)
    assert ours["stop_s"] == pytest.approx((12.0 - 1.0) / a + a / j, rel=TIME_BAND)
    assert ours["dip_m_s"] == pytest.approx(10.0 / math.sqrt(2.0), abs=SPEED_BAND_M_S)
    within_10_deg = 10.0 * math.sqrt(2.0) / (1.0 + math.tan(math.radians(10.0)))   # Δv until 10° from north
    assert ours["turn_s"] == pytest.approx(within_10_deg / a + a / j, rel=TIME_BAND)


def test_parameters_shape_the_response():
    slow = ft.copter_figures(ft.replay_copter("arducopter", {"WPNAV_ACCEL": 125, "WPNAV_SPEED": 600}))
    assert slow["cap_m_s"] == pytest.approx(6.0, abs=0.05) and slow["stop_s"] > 1.5 * (6.0 / 2.5)
    steep = ft.plane_figures(ft.replay_plane({"ROLL_LIMIT_DEG": 10}))    # 10° of bank: slower than 5 m/s² allows
    turn_rate_deg_s = math.degrees(0.7 * GRAVITY_M_S2 * math.tan(math.radians(10)) / 15.0)
    assert steep["head90_s"] > 80.0 / turn_rate_deg_s


def test_a_copter_going_to_a_point_brakes_into_it():
    s = ft.swarm_for("arducopter")
    s.take_off(0, 10.0)
    s.go_to(0, (200.0, 0.0), 10.0, 0.5 * 2.5)               # as Multirotor.go_to: half of WPNAV_ACCEL
    east = []
    for _ in range(800):
        s.step(ft.DT_S)
        east.append(float(s.position_m[0, 0]))
    assert max(east) < 201.0 and abs(east[-1] - 200.0) < 0.5 and s.speed_m_s[0] < 0.3
    assert max(np.diff(east)) / ft.DT_S == pytest.approx(10.0, abs=0.05)   # at WPNAV_SPEED on the way


def test_dynamics_paper_flies_the_scenarios_agile_vehicle():
    sim = Simulator(Options(CONFIG, 1, connect="udpout:127.0.0.1:9", dynamics="paper"))
    try:
        s = sim.swarm
        assert isinstance(s.loop, PaperLoop)
        s.take_off(0, 10.0, 5.0)
        s.fly_velocity(0, 0.0, 5.0)
        for _ in range(40):
            s.step(ft.DT_S)
        s.fly_velocity(0, math.pi, 5.0)                  # reversal: a 60 °/s turn at 5 m/s, no slew through 0
        speeds = []
        for _ in range(80):
            s.step(ft.DT_S)
            speeds.append(float(s.speed_m_s[0]))
        assert min(speeds) > 4.0 and abs(math.remainder(float(s.heading_rad[0]) - math.pi, 2 * math.pi)) < 0.05
    finally:
        for link in sim.links:
            link.close()


@settings(max_examples=20, deadline=None)
@given(accel=st.floats(0.5, 5.0), jerk=st.floats(1.0, 20.0), speed=st.floats(0.2, 20.0), lag=st.floats(0.1, 10.0),
       commands=st.lists(st.tuples(st.floats(-10.0, 10.0), st.floats(0.0, 25.0)), min_size=1, max_size=4))
def test_a_copter_never_exceeds_its_acceleration_or_speed_limit(accel, jerk, speed, lag, commands):
    """Whatever the parameters and setpoints (reversals through a hover included): |Δv| ≤ a_max·dt per step
    and |v| ≤ the cap, all finite (Eq. 1 with the VelocitySlew inner loop)."""
    s = ft.swarm_for("arducopter", {"WPNAV_ACCEL": accel * 100, "PSC_JERK_XY": jerk, "WPNAV_SPEED": speed * 100,
                                    "PSC_VELXY_P": 1.0 / lag})
    s.take_off(0, 10.0)
    v = s.ground_velocity_m_s()[0]
    for course, command in commands:
        s.fly_velocity(0, course, command)
        for _ in range(60):
            s.step(ft.DT_S)
            new = s.ground_velocity_m_s()[0]
            assert np.all(np.isfinite(new)) and np.hypot(*new) <= speed + 1e-9
            assert np.hypot(*(new - v)) <= accel * ft.DT_S * (1 + 1e-9) + 1e-12
            v = new


def stop_time_s(sim, sysid, ve_m_s):
    """Fly east at ve for 10 s, then ask for a stop: (speed flown, simulated s until below 1 m/s)."""
    for _ in range(100):
        send_velocity(sim, sysid, 0.0, ve_m_s)
        m = sim.recv("GLOBAL_POSITION_INT", sysid)
    flown = speed_m_s(m)
    send_velocity(sim, sysid, 0.0, 0.0)
    t0 = sim.recv("GLOBAL_POSITION_INT", sysid).time_boot_ms
    for _ in range(150):
        send_velocity(sim, sysid, 0.0, 0.0)
        m = sim.recv("GLOBAL_POSITION_INT", sysid)
        if speed_m_s(m) < 1.0:
            return flown, (m.time_boot_ms - t0) / 1000.0
    raise AssertionError("did not stop")


def test_parm_file_param_and_param_set_change_how_a_copter_answers(tmp_path):
    parm = tmp_path / "slow.parm"
    parm.write_text("# boot values, ArduPilot .parm format\nSYSID_THISMAV 7\nWPNAV_SPEED 600\nWPNAV_ACCEL,100\n")
    sim = Sim("arducopter", 2, "--dynamics", "firmware", "--params", parm, "--param", "PSC_JERK_XY=8")
    try:
        assert sim.param(1, "WPNAV_SPEED").param_value == 600 and sim.param(2, "PSC_JERK_XY").param_value == 8
        assert sim.param(2, "SYSID_THISMAV").param_value == 2                 # a .parm's sysid: not for all
        sim.mav.param_set_send(2, 1, b"WPNAV_ACCEL", 500, mavlink.MAV_PARAM_TYPE_REAL32)
        assert sim.recv("PARAM_VALUE", 2, lambda m: m.param_id == "WPNAV_ACCEL").param_value == 500
        sim.stream(1, 33, 10)
        assert sim.recv("GLOBAL_POSITION_INT", 1, lambda m: m.time_boot_ms > 5500, sim_s=10)   # position ready
        results = {}
        for sysid in (1, 2):
            fly(sim, sysid)
            results[sysid] = stop_time_s(sim, sysid, 8.0)
        (flown_1, stop_1), (flown_2, stop_2) = results[1], results[2]
        assert flown_1 == pytest.approx(6.0, abs=0.2) and flown_2 == pytest.approx(6.0, abs=0.2)   # WPNAV_SPEED
        assert stop_1 == pytest.approx(5.0 / 1.0 + 1.0 / 8 + 0.5, rel=TIME_BAND)       # Δv/a + a/j + 1/PSC_VELXY_P
        assert stop_2 < 0.6 * stop_1
    finally:
        assert sim.close() == 0


def test_a_bad_parm_file_or_param_exits_2_naming_it(tmp_path, capsys):
    parm = tmp_path / "bad.parm"
    parm.write_text("WPNAV_SPEED 600\nWPNAV_ACCEL\n")
    base = ["--config", CONFIG, "--connect", "udpout:127.0.0.1:9"]
    assert cli.main([*base, "--params", str(parm)]) == 2 and f"{parm}:2" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        cli.main([*base, "--param", "WPNAV_SPEED=nan"])
    assert e.value.code == 2 and "WPNAV_SPEED=nan" in capsys.readouterr().err


@pytest.mark.parametrize("flavour", ["arducopter", "arduplane", "px4"])
def test_the_firmware_like_vehicle_answers_every_parameter_the_bridge_reads_at_preflight(flavour):
    """With --dynamics firmware every envelope, flight and setpoint-timeout parameter the bridge's adapter asks
    for (its current name, not the pre-4.5 ArduPlane ones the firmware no longer has) is answered, at the
    firmware's default."""
    from gcs.mavlink.autopilots import FLAVOURS as ADAPTERS
    from vehicle_sim.flavours import FLAVOURS

    adapter = ADAPTERS[flavour]
    names = [n if isinstance(n, str) else n[0] for n in adapter.envelope_params]
    names += [*adapter.flight_params, *([adapter.setpoint_timeout_param] if adapter.setpoint_timeout_param else [])]
    defaults = {spec.name: spec.default for spec in FLAVOURS[flavour].make_param_specs()}
    s = Sim(flavour, 1, "--dynamics", "firmware")
    try:
        for name in names:
            m = s.param(1, name)
            assert m is not None and m.param_value == pytest.approx(defaults[name]), name   # all REAL32 or ArduPilot
    finally:
        s.close()
