"""The bridge learns each vehicle's envelope from its own parameters and flies the tighter of it and the
scenario's: the per-flavour conversions, the parameter read (answered, partly answered, old names), and the
ArduPlane heading command asking for the turn the guidance plans (and vehicle_sim's firmware plane flying it)."""
import asyncio
import math
from dataclasses import replace

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs import scenario
from gcs.guidance import safety
from gcs.guidance.envelope import Envelope
from gcs.mavlink.autopilots import ArduCopter, ArduPlane, PX4
from gcs.mavlink.autopilots.arduplane import BANK_LAG_S, TURN_EFFICIENCY
from gcs.mavlink.clock import Clock
from gcs.mavlink.telemetry import LocalFrame, Telemetry, VehicleState

from bridge_harness import ROOT, SCENARIO1

G = 9.80665


def test_arducopter_envelope_is_wpnav_speed_and_accel_within_the_lean_limit():
    e = ArduCopter.envelope(1000, 250, 3000, 5.0, 2.0)          # the firmware's defaults (SITL read them back)
    assert (e.speed_min_m_s, e.speed_max_m_s) == (0.0, 10.0)
    assert e.lateral_accel_max_m_s2 == e.longitudinal_accel_max_m_s2 == pytest.approx(2.5 / math.sqrt(2))  # |a| ≤ 2.5
    assert e.response_lag_s == pytest.approx(2.5 / 5.0 + 1 / 2.0)            # slew to full accel + velocity loop
    assert math.degrees(e.turn_rate_at(10.0)) == pytest.approx(10.1, abs=0.1)   # not the paper's 60 °/s
    assert ArduCopter.envelope(1000, 250, 500, 5.0, 2.0).lateral_accel_max_m_s2 == pytest.approx(
        G * math.tan(math.radians(5)) / math.sqrt(2))


def test_px4_envelope_is_its_velocity_and_acceleration_limits():
    e = PX4.envelope(12.0, 3.0, 4.0, 1.8)
    assert (e.speed_min_m_s, e.speed_max_m_s) == (0.0, 12.0)
    assert e.lateral_accel_max_m_s2 == pytest.approx(3.0 / math.sqrt(2))
    assert e.response_lag_s == pytest.approx(3.0 / 4.0 + 1 / 1.8)


def test_arduplane_envelope_never_below_airspeed_min_and_reads_the_old_roll_limit():
    new, old = ArduPlane.envelope(10, 30, 65.0, 2.0, 0.5), ArduPlane.envelope(10, 30, 6500, 2.0, 0.5)   # LIM_ROLL_CD
    assert new == old
    assert (new.speed_min_m_s, new.speed_max_m_s) == (10, 30)
    assert new.lateral_accel_max_m_s2 == pytest.approx(TURN_EFFICIENCY * G * math.tan(math.radians(65)))
    assert new.longitudinal_accel_max_m_s2 == pytest.approx(0.5 * G * 2.0 / 30)
    assert new.response_lag_s == BANK_LAG_S                                  # not RLL2SRV_TCONST's 0.5 s
    assert ArduPlane.envelope(10, 30, 65.0, 2.0, 0.8).response_lag_s == 0.8  # unless it says longer


def test_arduplane_flies_ground_speeds_as_the_airspeeds_that_give_them():
    """A plane flies EAS2TAS times the airspeed it is asked and reports: measured in its climb from VFR_HUD
    (less the WIND), its speed band and every speed asked are turned into ground speeds and back."""
    state = VehicleState(1, position_m=np.zeros(2), velocity_ne_m_s=(0.0, 21.0), params={"AIRSPEED_MIN": 10})
    telemetry = Telemetry([1], LocalFrame(0.0, 0.0))
    telemetry.vehicles[1] = state
    plane = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def heard(msg, t):
        msg.pack(plane)
        telemetry.handle(msg, t)
    heard(plane.wind_encode(270.0, 1.0, 0.0), 0.0)                        # from the west: the air moves east
    for k in range(20):
        heard(plane.vfr_hud_encode(20.0 / 1.06, 21.0, 90, 50, 600.0, 0.0), 0.1 * k)
    assert state.eas2tas == pytest.approx(1.06, abs=0.005)                  # (21 − 1) m/s true at 18.87 EAS
    p = scenario.load(SCENARIO1).parameters.within(Envelope(10, 30, math.radians(60), 3.0, 0.3))

    async def send():
        ap = ArduPlane(1, state, None, _Fired(), Clock(1.0), p)
        flown = ap.flown(ArduPlane.envelope(10, 30, 65.0, 2.0, 0.25))
        ap.send_setpoint(0.0, 10.6, 50.0)
        return ap, flown
    ap, flown = asyncio.run(send())
    assert (flown.speed_min_m_s, flown.speed_max_m_s) == pytest.approx((10.6, 31.8), abs=0.1)
    speed = next(c for c in ap.commands.commands if c.command == mavlink.MAV_CMD_GUIDED_CHANGE_SPEED)
    assert speed.params[1] == pytest.approx(10.0, abs=0.05)              # 10.6 m/s over the ground: 10 EAS


def test_params_within_an_envelope_round_trip_and_tighten():
    p = scenario.load(SCENARIO1).parameters
    assert p.within(p.envelope) == p
    flown = p.within(p.envelope.tighter(ArduCopter.envelope(1000, 250, 3000, 5.0, 2.0)))
    assert (flown.speed_min_m_s, flown.speed_max_m_s) == (p.speed_min_m_s, 10.0)
    assert flown.lateral_accel_max_m_s2 == pytest.approx(2.5 / math.sqrt(2))
    assert flown.response_lag_s == pytest.approx(1.0)
    assert flown.turn_rate_max_deg_s == pytest.approx(p.turn_rate_max_deg_s)
    with pytest.raises(ValueError):
        Envelope(0, 8, 1).tighter(Envelope(10, 30, 1))          # no speed both allow


class _ParamLinks:
    """A vehicle that answers PARAM_REQUEST_READ for the parameters it has, as firmware does (nothing for others)."""

    def __init__(self, state, values):
        self.mav = mavlink.MAVLink(None, 254, 190)
        self.state, self.values, self.requests = state, values, []

    def send(self, sysid, msg):
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
        self.requests.append(name)
        if name in self.values:
            self.state.params[name] = float(self.values[name])
        return True


def _read(cls, values, deadline_s=3.0):
    state = VehicleState(1)
    links = _ParamLinks(state, values)
    ap = cls(1, state, links, None, Clock(100.0), scenario.load(SCENARIO1).parameters, retry_s=0.5)
    return asyncio.run(ap.read_envelope(deadline_s)), links.requests


def test_envelope_read_from_the_vehicle_with_old_names_as_fallback():
    (e, heard), _ = _read(ArduPlane, {"ARSPD_FBW_MIN": 12, "ARSPD_FBW_MAX": 25, "LIM_ROLL_CD": 4500,
                                      "TECS_SINK_MIN": 2.0, "RLL2SRV_TCONST": 0.5, "GUIDED_P": 4000})
    assert e == ArduPlane.envelope(12, 25, 4500, 2.0, 0.5)
    assert set(heard) == {"ARSPD_FBW_MIN", "ARSPD_FBW_MAX", "LIM_ROLL_CD", "TECS_SINK_MIN", "RLL2SRV_TCONST",
                          "GUIDED_P"}              # GUIDED_P: how the heading command is shaped (turn_command)


def test_a_vehicle_that_does_not_answer_every_parameter_gives_no_envelope_and_is_asked_again():
    (e, heard), requests = _read(ArduCopter, {"WPNAV_SPEED": 800, "WPNAV_ACCEL": 200})
    assert e is None and heard == {"WPNAV_SPEED": 800.0, "WPNAV_ACCEL": 200.0}
    assert requests.count("ANGLE_MAX") >= 2 and requests.count("WPNAV_SPEED") == 1


class _Fired:
    def __init__(self):
        self.commands = []

    def fire(self, command):
        self.commands.append(command)


def test_arduplane_heading_command_asks_for_the_turn_the_guidance_plans():
    p = scenario.load(SCENARIO1).parameters.within(Envelope(10, 30, math.radians(60), 3.0, 0.3))

    async def send():
        ap = ArduPlane(1, VehicleState(1), None, _Fired(), Clock(1.0), p)
        ap.send_setpoint(0.0, 15.0, 50.0)
        return ap
    ap = asyncio.run(send())
    heading = next(c for c in ap.commands.commands if c.command == mavlink.MAV_CMD_GUIDED_CHANGE_HEADING)
    assert heading.params[2] == pytest.approx(3.0 / TURN_EFFICIENCY)    # flown: 3 m/s² = 11.5 °/s at 15 m/s


def test_a_swarm_that_hovers_brakes_to_a_stop_and_its_commands_keep_v_min():
    """Every vehicle a multirotor: the envelope flown goes down to 0 m/s, so the safety filter's backup is a stop
    (not a loiter at V_min, which a copter's velocity slew does not fly as Eq. 1 does); the paper's commands keep
    the scenario's V_min. One plane in the swarm and the band is its own."""
    p = scenario.load(SCENARIO1).parameters
    hovering = replace(p, hovers=True).envelope
    assert hovering.speed_min_m_s == 0.0 and p.envelope.speed_min_m_s == p.speed_min_m_s > 0
    copters = p.within(hovering.tighter(ArduCopter.envelope(1000, 250, 3000, 5.0, 2.0)))
    assert copters.hovers and copters.speed_min_m_s == p.speed_min_m_s
    assert copters.envelope.speed_min_m_s == 0.0 and safety.backup_setpoint(np.zeros(1), copters.safety_rules)[1] == 0
    with_plane = p.within(hovering.tighter(ArduPlane.envelope(10, 30, 65.0, 2.0, 0.5)))
    assert not with_plane.hovers and with_plane.speed_min_m_s == 10.0


def _a_tick_flown(sim, delay, ours, t, p, fly_model):
    """One tick Δt of vehicle_sim's physics and, if fly_model, of Eq. 14 and Eq. 1 on the setpoint in effect
    (the safety filter's model: the given setpoints delayed by the response lag) → the model's new state."""
    from gcs.guidance import model
    if fly_model:
        psi, v = delay.in_effect(t)
        ours = model.track(ours, psi, v, p.dt_s, p.envelope, p.k_psi_1_s, p.k_v_1_s)
    for _ in range(5):
        sim.step(p.dt_s / 5)
    return ours


def _plane_flies_the_bridge(setpoint, start_turn_deg, steer=True, seconds=12.0):
    """vehicle_sim's firmware plane (its physics, no sockets) flying one heading setpoint as the bridge asks
    for it every 0.1 s (ArduPlane.turn_command, or the setpoint itself with steer=False), beside Eq. 14 and
    Eq. 1 on the bridge's envelope delayed by its response lag (what the safety filter plans with), from 15 m/s
    level after 3 s of a turn at start_turn_deg (relative). → the largest gap between the two paths (m)."""
    from gcs.guidance import model, tracking
    from firmware_traces import plane_envelope, swarm_for
    p = scenario.load(ROOT / "configs" / "fixed-wing.yaml").parameters
    p = p.within(p.envelope.tighter(plane_envelope()))
    env, dt = p.envelope, p.dt_s
    sim = swarm_for("arduplane")
    sim.take_off(0, 50.0, 15.0)
    state = VehicleState(1, params={"GUIDED_P": 5000.0})          # ArduPlane's default: 50° of bank per rad
    ap = ArduPlane(1, state, None, _Fired(), Clock(1.0), p)
    ap.eas2tas = sim.loop.eas2tas                                # as measured in its climb (ArduPlane.flown)
    ours = model.State(np.zeros((1, 2)), np.zeros(1), np.full(1, 15.0))
    delay = model.Delay(ours, env.response_lag_s)

    def tick(t, psi_sp, fly_model):
        nonlocal ours
        state.heading_rad, state.speed_m_s = float(sim.heading_rad[0]), float(sim.speed_m_s[0])
        ahead = delay.ahead(model.State(sim.position_m.copy(), sim.heading_rad.copy(), sim.speed_m_s.copy()),
                            t, env, p.k_psi_1_s, p.k_v_1_s, dt)
        u, _ = tracking.commands(ahead.heading_rad, ahead.speed_m_s, psi_sp, 15.0, k_psi=p.k_psi_1_s, k_v=p.k_v_1_s,
                                 turn_rate_max_rad_s=env.turn_rate_max_rad_s)
        course, accel = ap.turn_command(psi_sp, 15.0, float(u[0])) if steer else ap.course_command(psi_sp, 15.0)
        sim.fly_velocity(0, course, 15.0 / ap.eas2tas, accel)      # the airspeed the bridge asks for
        delay.give(t, np.full(1, psi_sp), np.full(1, 15.0))
        ours = _a_tick_flown(sim, delay, ours, t, p, fly_model)

    t = 0.0
    for _ in range(30):
        tick(t, float(sim.heading_rad[0]) + math.radians(start_turn_deg), False)
        t += dt
    ours = model.State(sim.position_m.copy(), sim.heading_rad.copy(), sim.speed_m_s.copy())
    psi_sp, gap = float(sim.heading_rad[0]) + math.radians(setpoint), 0.0
    for _ in range(int(seconds / dt)):
        tick(t, psi_sp, True)
        t += dt
        gap = max(gap, float(np.linalg.norm(sim.position_m[0] - ours.position_m[0])))
    return gap


@pytest.mark.parametrize("setpoint_deg,start_turn_deg", [(20.0, 0.0), (-20.0, 60.0), (175.0, -60.0), (90.0, 0.0)],
                         ids=["small-turn", "small-turn-out-of-a-turn", "reversal-out-of-a-turn", "quarter-turn"])
def test_arduplane_flies_the_turn_the_safety_filter_plans(setpoint_deg, start_turn_deg):
    """A plane's GUIDED heading loop banks 50° per radian of course error: short of its bank limit it turns
    slower than Eq. 14 plans, and a course nearly behind it may be turned the other way from where it is than
    from where the plan has it a response lag later. Asked for Eq. 14's turn (``turn_command``), vehicle_sim's
    firmware plane keeps within 1.5 m of the plan over 12 s (0.03-0.83 m when measured); sent the course
    itself, it strays 3.4-249 m."""
    assert _plane_flies_the_bridge(setpoint_deg, start_turn_deg) < 1.5
    assert _plane_flies_the_bridge(setpoint_deg, start_turn_deg, steer=False) > 3.0


def _copter_flies_the_bridge(setpoint_deg, told_plan=True, seconds=12.0, speed_m_s=8.0):
    """vehicle_sim's firmware copter (its physics, no sockets) flying one course setpoint at 8 m/s as the bridge
    tells it every 0.1 s (the plan's velocity a step on, ``formation.step``'s: Eq. 14 and Eq. 1 from the state
    predicted through the response lag; or the setpoint itself with told_plan=False), beside Eq. 14 and Eq. 1 on
    the bridge's envelope delayed by its response lag (what the safety filter plans with), from 8 m/s east after
    10 s told so. → the largest gap between the two paths (m)."""
    from gcs.guidance import model
    from firmware_traces import swarm_for
    p = scenario.load(SCENARIO1).parameters
    p = p.within(p.envelope.tighter(ArduCopter.envelope(1000, 250, 3000, 5.0, 2.0)))
    env, dt = p.envelope, p.dt_s
    sim = swarm_for("arducopter")
    sim.take_off(0, 50.0)
    ours = model.State(np.zeros((1, 2)), np.zeros(1), np.zeros(1))
    delay = model.Delay(ours, env.response_lag_s)

    def tick(t, psi_sp, fly_model):
        nonlocal ours
        sp = (np.full(1, psi_sp), np.full(1, speed_m_s))
        ahead = delay.ahead(model.State(sim.position_m.copy(), sim.heading_rad.copy(), sim.speed_m_s.copy()),
                            t, env, p.k_psi_1_s, p.k_v_1_s, dt)
        plan = model.track(ahead, *sp, dt, env, p.k_psi_1_s, p.k_v_1_s)
        told = (plan.heading_rad[0], plan.speed_m_s[0]) if told_plan else (psi_sp, speed_m_s)
        sim.fly_velocity(0, float(told[0]), float(told[1]))
        delay.give(t, *sp)
        ours = _a_tick_flown(sim, delay, ours, t, p, fly_model)

    t = 0.0
    for _ in range(100):
        tick(t, 0.0, False)
        t += dt
    ours = model.State(sim.position_m.copy(), sim.heading_rad.copy(), sim.speed_m_s.copy())
    gap = 0.0
    for _ in range(int(seconds / dt)):
        tick(t, math.radians(setpoint_deg), True)
        t += dt
        gap = max(gap, float(np.linalg.norm(sim.position_m[0] - ours.position_m[0])))
    return gap


@pytest.mark.parametrize("setpoint_deg,plan_m,setpoint_m", [(90.0, 7.0, 15.0), (-120.0, 11.0, 25.0),
                                                           (175.0, 14.0, 50.0)],
                         ids=["quarter-turn", "turn-right", "reversal"])
def test_arducopter_told_the_plan_flies_the_arc_the_safety_filter_plans(setpoint_deg, plan_m, setpoint_m):
    """A copter's velocity controller slews straight toward the velocity it is told: told a course 90° or more
    off its own, it cuts a chord (or brakes through a hover) where Eq. 1 turns round an arc. Told the plan's
    velocity a step on, vehicle_sim's firmware copter keeps within 5.2-10.5 m of the plan over 12 s of the turn
    (the lag's transients, as measured); told the course itself, 21-87 m."""
    assert _copter_flies_the_bridge(setpoint_deg) < plan_m
    assert _copter_flies_the_bridge(setpoint_deg, told_plan=False) > setpoint_m


def test_arduplane_that_reports_no_guided_p_gets_the_course_itself():
    """vehicle_sim's paper plane has no GUIDED heading loop (it flies Eq. 14 toward the course) and reports no
    GUIDED_P: it gets the guidance's course. One that reports it gets the turn: the course led from its own on
    the turn's side (a course 170° to the left, the turn to the right: led to the right)."""
    p = scenario.load(SCENARIO1).parameters.within(Envelope(10, 30, math.radians(60), 3.0, 0.3))
    paper = ArduPlane(1, VehicleState(1, heading_rad=0.0, speed_m_s=15.0), None, _Fired(), Clock(1.0), p)
    assert paper.turn_command(math.radians(170), 15.0, -0.1)[0] == pytest.approx(math.radians(170))
    firmware = ArduPlane(1, VehicleState(1, heading_rad=0.0, speed_m_s=15.0, params={"GUIDED_P": 5000.0}), None,
                         _Fired(), Clock(1.0), p)
    course, accel = firmware.turn_command(math.radians(170), 15.0, -0.1)
    assert accel == pytest.approx(15.0 * 0.1 / TURN_EFFICIENCY)
    assert -math.pi / 2 <= math.remainder(course, 2 * math.pi) < 0.0


def test_a_swarm_with_a_vehicle_that_has_no_setpoint_timeout_is_checked_holding_one_period_longer():
    """ArduCopter and PX4 brake at the timeout the bridge sets (two periods, ``safety.LIVE_HOLD_STEPS``); ArduPlane
    has none and flies a late tick's setpoint on, so a swarm with a plane is checked holding each setpoint three."""
    from gcs.study import formation
    assert formation.hold_periods([ArduCopter, PX4]) == safety.LIVE_HOLD_STEPS == 2
    assert formation.hold_periods([ArduCopter, ArduPlane]) == safety.UNTIMED_HOLD_STEPS == 3
    s = scenario.load(ROOT / "configs" / "fixed-wing.yaml")
    assert formation.live(s, formation.hold_periods([ArduPlane])).parameters.safety_rules.hold_steps == 3


def test_a_slower_loop_is_checked_holding_each_setpoint_for_as_many_filter_steps():
    """The filter counts a hold in steps of Δt (0.1 s): two periods of a 10 Hz loop are 2, of a 4 Hz loop 5
    (0.5 s), and a loop faster than 1/Δt still 2."""
    from gcs.study import formation
    s = scenario.load(SCENARIO1)
    assert [formation.live(s, rate_hz=r).parameters.safety_hold_steps for r in (10.0, 4.0, 20.0)] == [2, 5, 2]
    assert formation.live(s, 3, rate_hz=4.0).parameters.safety_hold_steps == 8
