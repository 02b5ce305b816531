"""Vehicle model (Eq. 1): unicycle, exact arc under constant turn rate, commands clipped to the airframe."""
import numpy as np
import pytest

from gcs.guidance import model, tracking
from gcs.guidance.model import Envelope, State

LIMITS = Envelope(speed_min_m_s=2.0, speed_max_m_s=12.0, turn_rate_max_rad_s=np.radians(60.0))


def one(x, y, heading, speed):
    return State(np.array([[x, y]], float), np.array([heading], float), np.array([speed], float))


def test_straight_flight_moves_v_dt_along_the_heading():
    s = model.step(one(1.0, 2.0, 0.7, 5.0), np.zeros(1), np.zeros(1), 0.5, LIMITS)
    np.testing.assert_allclose(s.position_m[0], [1.0 + 2.5 * np.cos(0.7), 2.0 + 2.5 * np.sin(0.7)], atol=1e-12)
    assert s.heading_rad[0] == 0.7 and s.speed_m_s[0] == 5.0


@pytest.mark.parametrize("omega", [0.5, -0.8])
def test_constant_turn_rate_flies_the_analytic_circle(omega):
    v, psi0, p0, dt = 6.0, 0.3, np.array([10.0, -4.0]), 0.1
    radius = v / omega
    centre = p0 + radius * np.array([-np.sin(psi0), np.cos(psi0)])
    s = one(*p0, psi0, v)
    for k in range(1, 301):
        s = model.step(s, np.array([omega]), np.zeros(1), dt, LIMITS)
        psi = psi0 + omega * k * dt
        np.testing.assert_allclose(s.position_m[0], centre + radius * np.array([np.sin(psi), -np.cos(psi)]),
                                   rtol=0, atol=1e-9)
        assert np.angle(np.exp(1j * (s.heading_rad[0] - psi))) == pytest.approx(0.0, abs=1e-9)


def test_one_long_step_is_the_same_exact_arc():
    s = model.step(one(0.0, 0.0, 0.0, 5.0), np.array([0.5]), np.zeros(1), 2.0, LIMITS)   # 1 rad of a 10 m circle
    np.testing.assert_allclose(s.position_m[0], [10 * np.sin(1.0), 10 - 10 * np.cos(1.0)], atol=1e-12)


@pytest.mark.parametrize("u_psi", [5.0, -5.0])
def test_turn_rate_is_clipped_to_the_limit(u_psi):
    s = model.step(one(0.0, 0.0, np.pi, 5.0), np.array([u_psi]), np.zeros(1), 0.5, LIMITS)
    assert s.heading_rad[0] == pytest.approx(np.pi + np.sign(u_psi) * np.radians(30.0), abs=1e-12)


@pytest.mark.parametrize("u_v, expected", [(100.0, 12.0), (-100.0, 2.0), (2.0, 6.0)])
def test_speed_is_clipped_to_the_speed_band(u_v, expected):
    s = model.step(one(0.0, 0.0, 0.0, 5.0), np.zeros(1), np.array([u_v]), 0.5, LIMITS)
    assert s.speed_m_s[0] == pytest.approx(expected)


def test_position_uses_the_mean_of_old_and_new_speed():
    s = model.step(one(0.0, 0.0, 0.0, 5.0), np.zeros(1), np.array([2.0]), 0.5, LIMITS)   # 5 → 6 m/s
    np.testing.assert_allclose(s.position_m[0], [2.75, 0.0], atol=1e-12)


@pytest.mark.parametrize("heading_deg, rate_deg, expected_deg", [(350, 20, 10), (10, -20, 350), (359, 1, 0)])
def test_heading_wraps_to_zero_two_pi(heading_deg, rate_deg, expected_deg):
    s = model.step(one(0.0, 0.0, np.radians(heading_deg), 5.0), np.array([np.radians(rate_deg)]), np.zeros(1), 1.0,
                   LIMITS)
    h = s.heading_rad[0]
    assert 0.0 <= h < 2 * np.pi
    assert np.angle(np.exp(1j * (h - np.radians(expected_deg)))) == pytest.approx(0.0, abs=1e-12)


def test_heading_just_below_zero_wraps_below_two_pi():
    s = model.step(one(0.0, 0.0, 0.0, 5.0), np.array([-1e-16]), np.zeros(1), 0.1, LIMITS)
    assert 0.0 <= s.heading_rad[0] < 2 * np.pi


def test_model_steps_a_batch_elementwise():
    rng = np.random.default_rng(9)
    state = State(rng.uniform(-50, 50, (3, 4, 2)), rng.uniform(0, 2 * np.pi, (3, 4)), rng.uniform(2, 12, (3, 4)))
    u_psi, u_v = rng.uniform(-2, 2, (2, 3, 4))
    batch = model.step(state, u_psi, u_v, 0.1, LIMITS)
    for idx in np.ndindex(3, 4):
        single = model.step(State(state.position_m[idx][None], state.heading_rad[idx][None],
                                  state.speed_m_s[idx][None]), u_psi[idx][None], u_v[idx][None], 0.1, LIMITS)
        for b, s in zip(batch, single):
            np.testing.assert_array_equal(b[idx], s[0])


COPTER = Envelope(0.0, 12.0, np.radians(60.0), lateral_accel_max_m_s2=2.5, longitudinal_accel_max_m_s2=1.5)


def test_lateral_acceleration_limits_the_turn_rate_at_speed():
    """ψ̇ ≤ a_lat/V: a multirotor at 10 m/s with 2.5 m/s² turns at 14.3 °/s, not 60; slowly at the full 60."""
    assert np.degrees(COPTER.turn_rate_at(10.0)) == pytest.approx(14.32, abs=0.01)
    assert np.degrees(COPTER.turn_rate_at(1.0)) == pytest.approx(60.0)
    s = model.step(one(0.0, 0.0, 0.0, 10.0), np.array([5.0]), np.zeros(1), 0.1, COPTER)
    assert s.heading_rad[0] == pytest.approx(0.025, abs=1e-12)              # 2.5 / 10 rad/s for 0.1 s


@pytest.mark.parametrize("u_v, expected", [(100.0, 5.15), (-100.0, 4.85), (1.0, 5.1)])
def test_longitudinal_acceleration_limits_the_speed_change(u_v, expected):
    s = model.step(one(0.0, 0.0, 0.0, 5.0), np.zeros(1), np.array([u_v]), 0.1, COPTER)
    assert s.speed_m_s[0] == pytest.approx(expected)


def test_a_vehicle_faster_than_its_band_slows_at_a_lon_not_at_once():
    """A plane out of its take-off climb at 16.8 m/s on a 12 m/s band: 1.5 m/s² slower each second, not 12 now."""
    s = one(0.0, 0.0, 0.0, 16.8)
    for _ in range(10):
        s = model.step(s, np.zeros(1), np.array([-100.0]), 0.1, COPTER)
    assert s.speed_m_s[0] == pytest.approx(15.3)
    assert s.position_m[0, 0] == pytest.approx(16.05)                   # at the mean speed of each step
    s = model.step(one(0.0, 0.0, 0.0, 16.8), np.zeros(1), np.array([100.0]), 0.1, COPTER)
    assert s.speed_m_s[0] == pytest.approx(16.8)                          # never faster


def test_default_envelope_flies_eq_1_bit_for_bit():
    """Infinite accelerations (the scenario files' default) change nothing: the same floats as Table 1 alone."""
    rng = np.random.default_rng(3)
    state = State(rng.normal(0, 100, (50, 2)), rng.uniform(0, 2 * np.pi, 50), rng.uniform(2, 12, 50))
    u_psi, u_v = rng.normal(0, 2, 50), rng.normal(0, 5, 50)
    new = model.step(state, u_psi, u_v, 0.1, LIMITS)
    turn = np.clip(u_psi, -LIMITS.turn_rate_max_rad_s, LIMITS.turn_rate_max_rad_s)
    assert np.array_equal(new.speed_m_s, np.clip(state.speed_m_s + u_v * 0.1, 2.0, 12.0))
    assert np.array_equal(new.heading_rad, np.mod(state.heading_rad + turn * 0.1, 2 * np.pi))


def test_tighter_envelope_is_what_both_allow():
    plane = Envelope(9.0, 22.0, np.radians(30.0), lateral_accel_max_m_s2=5.0)
    both = LIMITS.tighter(plane)
    assert (both.speed_min_m_s, both.speed_max_m_s) == (9.0, 12.0)
    assert both.turn_rate_max_rad_s == pytest.approx(np.radians(30.0))
    assert (both.lateral_accel_max_m_s2, both.longitudinal_accel_max_m_s2) == (5.0, np.inf)
    assert plane.tighter(LIMITS) == both
    with pytest.raises(ValueError):
        Envelope(0.0, 5.0, 1.0).tighter(Envelope(6.0, 9.0, 1.0))


def test_delay_flies_each_setpoint_lag_later_and_none_without_a_lag():
    s = one(0.0, 0.0, 0.0, 5.0)
    none = model.Delay(s, 0.0)
    none.give(0.0, np.array([1.0]), np.array([7.0]))
    assert none.in_effect(0.0) == (1.0, 7.0) and none.ahead(s, 0.0, LIMITS, 2.0, 1.0, 0.1) is s
    d = model.Delay(s, 0.5)
    for k in range(10):
        d.give(0.1 * k, np.array([0.1 * k]), np.array([5.0]))
        assert d.in_effect(0.1 * k)[0] == pytest.approx(max(0.0, 0.1 * k - 0.5))   # the start's heading before
    assert len(d.times) <= 7                                                       # the rest forgotten


def test_delay_ahead_is_the_model_flying_the_pending_setpoints():
    d, s, dt = model.Delay(one(0.0, 0.0, 0.0, 5.0), 0.3), one(0.0, 0.0, 0.0, 5.0), 0.1
    pending = [(0.5, 6.0), (1.0, 7.0), (1.5, 8.0)]
    for k, (psi, v) in enumerate(pending):
        d.give(dt * k, np.array([psi]), np.array([v]))
    expect, t = s, dt * 2
    for k in range(3):                         # t .. t + 0.3: the setpoints given at t − 0.2, t − 0.1 and t
        psi, v = d.in_effect(t + dt * k)
        u_psi, u_v = tracking.commands(expect.heading_rad, expect.speed_m_s, psi, v, k_psi=2.0, k_v=1.0,
                                       turn_rate_max_rad_s=LIMITS.turn_rate_max_rad_s)
        expect = model.step(expect, u_psi, u_v, dt, LIMITS)
    got = d.ahead(s, t, LIMITS, 2.0, 1.0, dt)
    np.testing.assert_allclose(got.position_m, expect.position_m, atol=1e-9)
    np.testing.assert_allclose(got.speed_m_s, expect.speed_m_s, atol=1e-12)


def test_delay_catches_a_late_sample_up_through_the_setpoints_given_since():
    """A sample 0.4 s old (its age plus the uplink delay), no response lag: the vehicle has flown the four
    setpoints given since (a turn to 1.5 rad), not straight on; a vehicle with no lead is left as it is."""
    dt, turn = 0.1, [(0.5, 5.0), (1.0, 5.0), (1.5, 5.0), (1.5, 5.0)]
    s = model.State(np.zeros((2, 2)), np.zeros(2), np.full(2, 5.0))
    d = model.Delay(s, 0.0, history_s=1.0)
    for k, (psi, v) in enumerate(turn):
        d.give(1.0 + dt * k, np.full(2, psi), np.full(2, v))
    expect = one(0.0, 0.0, 0.0, 5.0)
    for psi, v in turn:                        # 1.0 .. 1.4: each flown for its period
        u_psi, u_v = tracking.commands(expect.heading_rad, expect.speed_m_s, psi, v, k_psi=2.0, k_v=1.0,
                                       turn_rate_max_rad_s=LIMITS.turn_rate_max_rad_s)
        expect = model.step(expect, u_psi, u_v, dt, LIMITS)
    got = d.caught_up(s, 1.4, np.array([0.4, 0.0]), LIMITS, 2.0, 1.0, dt)
    np.testing.assert_allclose(got.position_m[0], expect.position_m[0], atol=1e-9)
    assert got.heading_rad[0] == pytest.approx(float(expect.heading_rad[0])) and got.heading_rad[0] > 0.3
    np.testing.assert_array_equal(got.position_m[1], s.position_m[1])
    assert got.heading_rad[1] == 0.0
    straight = s.position_m[0] + [5.0 * 0.4, 0.0]
    assert np.linalg.norm(got.position_m[0] - straight) > 0.3             # what flying on straight gets wrong


def test_delay_slowest_is_the_lowest_speed_in_effect_and_before_its_history_the_oldest_kept():
    """Speeds 5, 1, 3 given at 0, 1, 2 s, lag 0.5 s, kept 1 s: over 1.2–2.2 s the 5 and the 1 were in effect;
    asked from long before what is kept (an obedience window older than the history), the oldest kept."""
    s = model.State(np.zeros((1, 2)), np.zeros(1), np.full(1, 5.0))
    d = model.Delay(s, 0.5, history_s=1.0)
    for t, v in ((0.0, 5.0), (1.0, 1.0), (2.0, 3.0)):
        d.give(t, np.zeros(1), np.full(1, v))
    assert d.slowest(1.2, 2.2)[0] == 1.0 and d.slowest(2.6, 3.0)[0] == 3.0
    assert d.in_effect(-100.0)[1][0] == 5.0 and d.slowest(-100.0, -50.0)[0] == 5.0


def test_the_tighter_envelope_answers_as_late_as_the_slower_and_round_trips_its_lag():
    a, b = Envelope(0.0, 10.0, np.radians(60.0), 2.5, 2.5, 1.0), Envelope(2.0, 12.0, 1.0, response_lag_s=0.3)
    assert a.tighter(b).response_lag_s == b.tighter(a).response_lag_s == 1.0
    assert Envelope.from_dict(a.as_dict()) == a
    assert Envelope.from_dict({**b.as_dict(), "response_lag_s": None}).response_lag_s == 0.0   # older metrics.json
    with pytest.raises(ValueError):
        Envelope(0.0, 10.0, 1.0, response_lag_s=-0.1)
