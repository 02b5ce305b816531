"""The plausibility gate (gcs.mavlink.plausibility): what a vehicle of the envelope can do passes, what it
cannot is refused with its reason."""

import numpy as np
from hypothesis import given, settings, strategies as st

from gcs.mavlink.plausibility import Fix, Limits, refusal

LIMITS = Limits(speed_max_m_s=12.0)
REACH_1S_M = 12.0 * 1.25 * 1.0 + 5.0           # V_max (1 + margin) Δt + noise

def fix(t, heard, east=0.0, north=0.0, alt=30.0, speed=0.0):
    return Fix(t, heard, east, north, alt, speed)

def test_the_first_fix_passes_and_a_reachable_one_follows():
    first = fix(100.0, 5.0)
    assert refusal(None, first, LIMITS) is None
    assert refusal(first, fix(101.0, 6.0, east=REACH_1S_M - 0.1), LIMITS) is None
    why = refusal(first, fix(101.0, 6.0, east=REACH_1S_M + 0.1), LIMITS)
    assert why is not None and "reach 20.0 m" in why

def test_a_jump_to_700_m_is_refused_however_the_clock_is_forged():
    last = fix(100.0, 5.0)
    for t_boot in (100.1, 100.5, 101.0, 105.0, 0.0, 5000.0):         # honest, ahead, restarted, far ahead
        assert refusal(last, fix(t_boot, 5.1, east=700.0), LIMITS) is not None, t_boot

def test_the_clock_must_advance_and_a_clock_ahead_of_ours_buys_no_reach():
    last = fix(100.0, 5.0)
    assert "does not advance" in refusal(last, fix(100.0, 5.1), LIMITS)          # duplicate
    assert "does not advance" in refusal(last, fix(99.0, 5.1), LIMITS)           # late
    assert refusal(last, fix(160.0, 5.1, east=19.0), LIMITS) is None             # 60 s ahead: reach of 0.1 + 1 s
    assert refusal(last, fix(160.0, 5.1, east=22.0), LIMITS) is not None


def test_a_vehicle_whose_last_fix_came_late_is_not_locked_out():
    late = fix(100.0, 8.5)                                                       # arrived 3.5 s late
    assert refusal(late, fix(100.1, 8.6, east=1.2), LIMITS) is None              # the next one on time

def test_a_rebooted_clock_is_judged_on_ours_alone():
    last = fix(300.0, 50.0, east=100.0)
    assert refusal(last, fix(2.0, 52.0, east=140.0), LIMITS) is None             # 2 s (+1) since: 50 m reach
    assert refusal(last, fix(2.0, 52.0, east=200.0), LIMITS) is not None

def test_a_replayed_old_fix_of_a_moving_vehicle_is_refused():
    now = fix(100.0, 55.0, east=300.0)                                           # flying east at 10 m/s
    assert "does not advance" in refusal(now, fix(95.0, 55.1, east=250.0), LIMITS)            # 5 s old
    assert "from the last accepted fix" in refusal(now, fix(70.0, 55.1, east=0.0), LIMITS)   # 30 s: a "reboot"


def test_climbing_faster_than_any_autopilot_and_reporting_an_impossible_speed_are_refused():
    last = fix(100.0, 5.0, alt=30.0)
    assert refusal(last, fix(101.0, 6.0, alt=44.0), LIMITS) is None              # 10 m/s + 5 m
    assert "altitude" in refusal(last, fix(101.0, 6.0, alt=46.0), LIMITS)
    assert "speed" in refusal(last, fix(101.0, 6.0, speed=17.0), LIMITS)         # beyond 15 + 1 m/s
    assert refusal(last, fix(101.0, 6.0, speed=15.9), LIMITS) is None

def test_without_a_speed_limit_only_the_clock_and_the_climb_are_checked():
    last = fix(100.0, 5.0)
    assert refusal(last, fix(100.1, 5.1, east=1e6, speed=1e3), Limits()) is None
    assert refusal(last, fix(99.9, 5.1), Limits()) is not None
    assert refusal(last, fix(100.1, 5.1, alt=1e4), Limits()) is not None

@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), period_s=st.sampled_from([0.05, 0.1, 0.2, 1.0]))
def test_a_vehicle_flying_within_the_envelope_is_never_refused(seed, period_s):
    """Any path at up to V_max (turning freely), GPS error up to half the noise margin, each fix delayed by
    its own latency within the clock slack: every fix passes."""
    rng = np.random.default_rng(seed)
    n = 200
    heading = np.cumsum(rng.normal(0.0, 0.5, n))
    speed = rng.uniform(0.0, LIMITS.speed_max_m_s, n)
    step = np.stack((np.cos(heading), np.sin(heading)), axis=1) * (speed * period_s)[:, None]
    truth = np.cumsum(step, axis=0)
    error = rng.normal(size=(n, 2))
    error *= (LIMITS.noise_m / 2 * rng.uniform(0, 1, n) / np.linalg.norm(error, axis=1))[:, None]
    position = truth + error
    t_boot = 1000.0 + period_s * np.arange(n)
    heard = 20.0 + period_s * np.arange(n) + rng.uniform(0.0, LIMITS.clock_slack_s * 0.99, n)
    climb = np.cumsum(rng.uniform(-LIMITS.climb_max_m_s, LIMITS.climb_max_m_s, n) * period_s)
    last = None
    for k in range(n):
        new = Fix(t_boot[k], heard[k], *position[k], 30.0 + climb[k], speed[k])
        assert refusal(last, new, LIMITS) is None, k
        last = new


def test_telemetry_refuses_a_jump_whole_and_the_vehicle_ages_where_it_really_was():
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from gcs.mavlink.telemetry import LocalFrame, Telemetry
    frame = LocalFrame(-35.363261, 149.165230)
    tel = Telemetry([1], frame, LIMITS)

    def gpi(t_ms, east_m, ve_cm=500):
        lat, lon = frame.latlon(east_m, 0.0)
        m = mavlink.MAVLink_global_position_int_message(t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), 614000,
                                                        30000, 0, ve_cm, 0, 9000)
        m._header = mavlink.MAVLink_header(m.id, srcSystem=1, srcComponent=1)
        return m
    v = tel.handle(gpi(10_000, 0.0), 1.0)
    for k in range(1, 31):                                  # 3 s of fixes 800 m away, at 10 Hz
        tel.handle(gpi(10_000 + 100 * k, 800.0 + k, ve_cm=1000), 1.0 + 0.1 * k)
    assert tel.implausible.counts == {1: 30}
    assert abs(v.position_m[0]) < 0.1 and v.speed_m_s == 5.0 and v.time_boot_s == 10.0
    assert v.age_s(4.0) == 3.0                              # stale as if silent: ghost circles, no setpoints
    tel.handle(gpi(13_100, 15.0), 4.1)                      # the real vehicle, 15 m on in 3.1 s
    assert abs(v.position_m[0] - 15.0) < 0.1 and v.age_s(4.1) == 0.0
    assert v.age_s(0.5) == 0.0                              # our clock held back since: no negative age
