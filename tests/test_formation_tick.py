"""One formation tick from telemetry (gcs/study/formation.py): stale vehicles left out and avoided where they
may be, the fixed graph remapped round a stale neighbour, each sample led by its age, a hovering multirotor
planned from the course it was told, and the setpoints an adapter sends finite and within the band."""
import math

import numpy as np
import pytest

from bridge_harness import SCENARIO1
from gcs.study import formation
from gcs import guidance, scenario
from gcs.guidance.control import Scheme
from gcs.mavlink.autopilots import ArduCopter
from gcs.mavlink.telemetry import VehicleState
from gcs.guidance.model import State


def _swarm():
    s = scenario.load(SCENARIO1)
    st = scenario.start_state(s, 5, 0)
    return s, st


def test_formation_tick_skips_stale_vehicles_and_avoids_them_where_last_seen():
    s, st = _swarm()
    fresh = np.array([True, True, False, True, True])
    tick = formation.step(s, Scheme.FREE_LEADER, st, fresh, np.array(s.target.position_m))
    assert np.isnan(tick.heading_rad[2]) and np.isfinite(tick.heading_rad[fresh]).all()
    assert not (tick.neighbors == 2).any()                                  # nobody forms on the stale one
    all_fresh = formation.step(s, Scheme.FREE_LEADER, st, np.ones(5, bool), np.array(s.target.position_m))
    assert np.isfinite(all_fresh.heading_rad).all()                        # it rejoins when heard again


def test_ghost_covers_the_silent_vehicles_path_over_the_plans_and_stops_growing_at_the_horizon():
    state = State(np.array([[0.0, 0.0], [100.0, 0.0]]), np.array([0.0, np.pi / 2]), np.array([10.0, 0.0]))
    g = formation.ghosts(state, np.array([1.0, np.inf]), radius_m=15.0, horizon_s=5.0, lookahead_s=1.0)
    np.testing.assert_allclose(g.center_m[0], [[2.5, 0.0], [7.5, 0.0], [12.5, 0.0], [17.5, 0.0]], atol=1e-9)
    np.testing.assert_allclose(g.radius_m[0], 15.0 + 2.5)     # d_safety + L/(2·4), L = 20 m in 1 s + 1 s ahead
    np.testing.assert_allclose(g.center_m[1], [[100.0, 0.0]] * 4, atol=1e-9)
    np.testing.assert_allclose(g.radius_m[1], 15.0)            # standing still: d_safety
    for flown_m in np.linspace(0.0, 20.0, 41):                # stopped at once … flew the whole time
        kept = np.linalg.norm(np.array([flown_m, 0.0]) - g.center_m[0], axis=-1) + 15.0
        assert kept.min() <= g.radius_m[0, 0] + 1e-9            # d_safety around it inside one circle
    late = formation.ghosts(state, np.array([60.0, 60.0]), radius_m=15.0, horizon_s=5.0)
    np.testing.assert_allclose(late.center_m[0, -1], [43.75, 0.0], atol=1e-9)
    assert late.radius_m[0, 0] == pytest.approx(15.0 + 6.25)
    # a plane never stops: its segment grows for as long as it is silent
    plane = formation.ghosts(state, np.array([60.0, 60.0]), radius_m=15.0, horizon_s=np.array([np.inf, 5.0]))
    np.testing.assert_allclose(plane.center_m[0, -1], [0.875 * 600.0, 0.0], atol=1e-9)
    # a neighbour that flew beside it, 25 m abeam at the same velocity, stays outside (one circle at the last
    # position of radius 15 m + |V|·age, 35 m, would have swallowed it: 32 m)
    beside = np.array([10.0 * 2.0, 25.0])
    assert (np.linalg.norm(beside - g.center_m[0], axis=-1) > g.radius_m[0]).all()


def test_formation_fixed_topology_remaps_around_a_stale_neighbour():
    s, st = _swarm()
    topo = formation.initial_topology(s, Scheme.FIXED_LEADER, st.position_m)
    fresh = np.array([False, True, True, True, True])                      # the leader went quiet
    tick = formation.step(s, Scheme.FIXED_LEADER, st, fresh, np.array(s.target.position_m), topo)
    assert not (tick.neighbors == 0).any() and np.isfinite(tick.speed_m_s[1:]).all()
    assert tick.leader[1] and not tick.leader[2:].any()                   # vehicle 2 took over
    # nobody is left with one neighbour (it would spiral round the fictitious point): vehicle 3 follows 2 and
    # its nearest other, as vehicle 2 follows 1 in the full graph
    assert (tick.neighbors[2:] >= 0).all() and set(tick.neighbors[2]) >= {1}
    full = formation.step(s, Scheme.FIXED_LEADER, st, np.ones(5, bool), np.array(s.target.position_m), topo)
    np.testing.assert_array_equal(np.sort(full.neighbors, axis=1),
                                  np.sort(guidance.fixed_topology(st.position_m, True), axis=1))  # as preassigned


def test_prediction_flies_each_vehicle_on_by_its_lead():
    st = State(np.array([[0.0, 0.0], [10.0, 0.0]]), np.array([0.0, np.pi / 2]), np.array([10.0, 4.0]))
    ahead = formation.predict(st, np.array([0.25, 0.5]))
    np.testing.assert_allclose(ahead.position_m, [[2.5, 0.0], [10.0, 2.0]], atol=1e-12)
    np.testing.assert_array_equal(ahead.heading_rad, st.heading_rad)


def test_setpoints_are_finite_and_within_the_speed_band():
    s, _ = _swarm()
    v = VehicleState(1, heading_rad=1.0)
    ap = ArduCopter(1, v, None, None, None, s.parameters)
    for h, speed in ((math.nan, 5.0), (math.inf, math.nan), (-7.0, 99.0), (1.0, -3.0)):
        h2, v2 = ap.safe(h, speed)
        assert math.isfinite(h2) and 0 <= h2 < 2 * math.pi
        assert s.parameters.speed_min_m_s <= v2 <= s.parameters.speed_max_m_s


def test_a_still_multirotor_is_planned_from_the_course_it_was_told_not_its_nose():
    """Below safety.STILL_M_S a multirotor's heading is its nose, which says nothing of where it flies off to: the
    course it was last told stands in for it. A moving one, one never told (NaN) and a plane keep their own."""
    from gcs.guidance.envelope import Envelope
    state = State(np.zeros((3, 2)), np.array([0.5, 0.5, 0.5]), np.array([0.0, 0.4, 3.0]))
    told = np.array([2.0, np.nan, 2.0])
    copter = Envelope(0.0, 10.0, 1.0)
    np.testing.assert_array_equal(formation.hover_course(state, copter, told).heading_rad, [2.0, 0.5, 0.5])
    np.testing.assert_array_equal(formation.hover_course(state, Envelope(8.0, 20.0, 0.5), told).heading_rad,
                                  state.heading_rad)


def test_a_multirotor_is_told_the_plans_velocity_a_step_on_and_never_a_non_finite_one():
    """The tick carries Eq. 1's heading and speed one step Δt into each setpoint's plan: between the vehicle's
    own and the setpoint's, within a step of turn and of acceleration. ArduCopter is told that velocity (as
    SET_POSITION_TARGET_LOCAL_NED), the setpoint where the tick has no plan or a non-finite one."""
    from types import SimpleNamespace
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
    from gcs.mavlink.autopilots.base import velocity_yaw
    s, st = _swarm()
    p = s.parameters
    moving = st._replace(speed_m_s=np.full(5, 5.0))
    tick = formation.step(s, Scheme.FREE_LEADER, moving, np.ones(5, bool), np.array(s.target.position_m))
    turned = np.remainder(tick.plan_heading_rad - moving.heading_rad + np.pi, 2 * np.pi) - np.pi
    wanted = np.remainder(tick.heading_rad - moving.heading_rad + np.pi, 2 * np.pi) - np.pi
    assert (np.abs(turned) <= np.abs(wanted) + 1e-12).all() and (turned * wanted >= 0).all()
    assert (np.abs(turned) <= p.turn_rate_max_rad_s * p.dt_s + 1e-12).all() and np.abs(turned).max() > 0
    assert (np.abs(tick.plan_speed_m_s - 5.0) <= np.abs(tick.speed_m_s - 5.0) + 1e-12).all()

    sent = []
    links = SimpleNamespace(mav=mavlink.MAVLink(None), send=lambda sysid, msg: sent.append(msg))
    ap = ArduCopter(1, VehicleState(1, heading_rad=1.0), links, None, SimpleNamespace(now=lambda: 0.0), p)
    for plan, course in (((0.5, 4.0), 0.5), (None, 2.0), ((math.nan, 4.0), 2.0)):
        ap.send_setpoint(2.0, 4.0, 0.0, 0.0, plan)
        assert (sent[-1].vx, sent[-1].vy, sent[-1].yaw) == pytest.approx(velocity_yaw(course, 4.0), rel=1e-6)


def test_a_silent_plane_is_avoided_along_the_turn_and_speed_it_was_last_told():
    """vehicle_sim's firmware plane (its physics) in a 15 m/s turn falls silent just after it was told a course
    40° on at 20 m/s: it flies that on, and every place it is 5-60 s later lies d_safety inside the circles it is
    avoided as (``flown_on``, on the fixed-wing scenario's envelope: 13-81 m to spare; 0.4-3.4 m without the
    spread); along its last velocity it was outside them from 20 s on (by 130-575 m: the 13 m miss of a
    field-fault flight)."""
    from firmware_traces import plane_envelope, swarm_for
    p = scenario.load(SCENARIO1.parent / "fixed-wing.yaml").parameters
    p = p.within(p.envelope.tighter(plane_envelope()))
    sim = swarm_for("arduplane")
    sim.take_off(0, 50.0, 15.0)
    for _ in range(300):                                        # 30 s: level at 15 m/s, then turning left
        sim.fly_velocity(0, float(sim.heading_rad[0]) + (0.3 if _ >= 270 else 0.0), 15.0 / sim.loop.eas2tas)
        sim.step(0.1)
    last = State(sim.position_m.copy(), sim.heading_rad.copy(), sim.speed_m_s.copy())
    told = (last.heading_rad + math.radians(40.0), np.full(1, 20.0))
    sim.fly_velocity(0, float(told[0][0]), 20.0 / sim.loop.eas2tas)
    t, d_safety = 0.0, p.d_safety_m
    for age in (5.0, 10.0, 20.0, 40.0, 60.0):
        while t < age - 1e-9:
            sim.step(0.1)
            t += 0.1
        g = formation.flown_on(last, told, np.array([age]), np.array([d_safety]), 3.0, p)
        kept = (np.linalg.norm(sim.position_m[0] - g.center_m[0], axis=-1) + d_safety - g.radius_m[0]).min()
        assert kept <= 0.0, (age, kept)
        straight = formation.ghosts(last, np.array([age]), d_safety, np.inf, 3.0)
        missed = (np.linalg.norm(sim.position_m[0] - straight.center_m[0], axis=-1) - straight.radius_m[0]).min()
        assert age < 20.0 or missed > -d_safety, (age, missed)        # not d_safety inside: its velocity's line
