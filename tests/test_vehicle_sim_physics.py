"""vehicle_sim.physics and telemetry.Streams, in-process: the inner loop over Eq. 1, limits, wind, rates."""
import math

import numpy as np
import pytest

from gcs import scenario
from vehicle_sim import physics
from vehicle_sim.telemetry import Streams
from vehicle_sim_support import CONFIG

P = scenario.load(CONFIG).parameters


def airframe(speed_min_m_s, wind_drifts=False):
    return physics.Airframe(speed_min_m_s, P.speed_max_m_s, P.turn_rate_max_rad_s, 2.5, 1.5, P.k_psi_1_s,
                            P.k_v_1_s, wind_drifts)


def fly(swarm, seconds, dt=0.05):
    for _ in range(int(round(seconds / dt))):
        swarm.step(dt)


def test_a_copter_hovers_and_a_plane_never_goes_below_its_minimum_speed():
    copter = physics.Swarm(airframe(0.0), [[0, 0]], [0.0])
    plane = physics.Swarm(airframe(P.speed_min_m_s, True), [[0, 0]], [0.0])
    for s in (copter, plane):
        s.take_off(0, 20.0, 5.0)
        s.fly_velocity(0, 0.0, 0.0)
        fly(s, 20)
    assert copter.speed_m_s[0] == pytest.approx(0.0, abs=1e-3) and copter.alt_m[0] == pytest.approx(20, abs=0.1)
    assert plane.speed_m_s[0] == pytest.approx(P.speed_min_m_s)


def test_turn_rate_is_limited_to_the_scenarios_maximum():
    s = physics.Swarm(airframe(0.0), [[0, 0]], [0.0])
    s.take_off(0, 10.0, 5.0)
    s.fly_velocity(0, math.pi, 5.0)
    headings = []
    for _ in range(20):
        s.step(0.05)
        headings.append(s.heading_rad[0])
    assert np.max(np.abs(np.diff(np.unwrap(headings)))) <= P.turn_rate_max_rad_s * 0.05 + 1e-9


def test_vectorised_vehicles_do_not_interact():
    one = physics.Swarm(airframe(0.0), [[0, 0]], [0.3])
    many = physics.Swarm(airframe(0.0), [[50, 50], [0, 0], [-30, 10]], [1.0, 0.3, 2.0])
    one.take_off(0, 15, 4.0)
    one.fly_velocity(0, 1.2, 6.0)
    many.take_off(1, 15, 4.0)
    many.fly_velocity(1, 1.2, 6.0)
    many.take_off(2, 30, 1.0)
    many.go_to(2, (100.0, -50.0), 8.0)
    fly(one, 10)
    fly(many, 10)
    assert np.allclose(one.position_m[0], many.position_m[1]) and many.alt_m[0] == 0


def test_wind_drifts_a_plane_but_not_a_copter():
    for drifts, expected in ((True, 30.0), (False, 0.0)):
        s = physics.Swarm(airframe(0.0, drifts), [[0, 0]], [0.0], wind_m_s=(0.0, 3.0))
        s.take_off(0, 10.0, 0.0)
        s.fly_velocity(0, 0.0, 0.0)
        fly(s, 10)
        assert s.position_m[0, 1] == pytest.approx(expected, abs=0.2)


def test_go_to_arrives_and_stops_and_orbit_holds_its_radius():
    s = physics.Swarm(airframe(0.0), [[0, 0]], [0.0])
    s.take_off(0, 10.0)
    s.go_to(0, (40.0, 30.0), 5.0)
    fly(s, 60)
    assert np.allclose(s.position_m[0], (40, 30), atol=1.0) and s.speed_m_s[0] < 0.3
    p = physics.Swarm(airframe(P.speed_min_m_s, True), [[0, 0]], [0.0])
    p.take_off(0, 10.0, 5.0)
    p.orbit(0, (200.0, 0.0), 60.0, 5.0)
    fly(p, 200)
    radii = []
    for _ in range(400):
        p.step(0.05)
        radii.append(math.dist(p.position_m[0], (200.0, 0.0)))
    assert max(radii) == pytest.approx(60, abs=3) and min(radii) == pytest.approx(60, abs=3)


def test_landing_touches_down_and_stays():
    s = physics.Swarm(airframe(0.0), [[0, 0]], [0.0])
    s.take_off(0, 5.0)
    fly(s, 10)
    s.climb_at(0, -1.0)
    fly(s, 10)
    assert not s.airborne[0] and s.alt_m[0] == 0 and s.speed_m_s[0] == 0


def test_streams_group_rates_overrides_and_stop():
    st = Streams({}, {6: (33, 32), 10: (30,)})
    assert st.due(0.0) == []
    st.set_group(6, 2.0, 0.0)
    due = [m for t in np.arange(0, 5.0, 0.05) for m in st.due(t)]
    assert due.count(33) == 10 and due.count(32) == 10 and 30 not in due
    st.set_interval(33, -1, 5.0)
    st.set_interval(30, 1e5, 5.0)
    due = [m for t in np.arange(5.0, 6.0, 0.05) for m in st.due(t)]
    assert 33 not in due and due.count(30) >= 9
    st.set_interval(33, 0, 6.0)                  # back to the group rate
    assert st.interval_s(33) == pytest.approx(0.5)


def test_gps_noise_is_seeded_and_has_the_requested_spread():
    from gcs import geodesy
    from vehicle_sim.sensors import Sensors
    sc = scenario.load(CONFIG)
    north = []
    for seed in (3, 3):
        s = physics.Swarm(airframe(0.0), np.zeros((200, 2)), np.zeros(200))
        sensors = Sensors(s, sc.origin, "ardupilot", 2.0, np.random.default_rng(seed), np.zeros((200, 2)))
        sensors._refresh()
        n, _ = geodesy.ardupilot_ne_from_latlon(sensors.lat, sensors.lon, sc.origin.lat_deg, sc.origin.lon_deg)
        north.append(n)
    assert np.array_equal(north[0], north[1]) and np.std(north[0]) == pytest.approx(2.0, rel=0.2)
