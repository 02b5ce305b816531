"""gcs/live/obedience.py: a vehicle whose motion leaves what it was told is found, one that flies it is not,
and a found one rejoins when it obeys again."""
from dataclasses import replace
from pathlib import Path

import numpy as np

import firmware_traces as ft
from gcs import scenario
from gcs.guidance import model
from gcs.guidance.envelope import Envelope
from gcs.live import obedience
from gcs.mavlink.autopilots.arducopter import ArduCopter
from vehicle_sim.flavours import FLAVOURS
from vehicle_sim.params import Params

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

ENV = Envelope(2.0, 10.0, np.radians(30.0), 3.0, 2.0, 0.5)
DT, K_PSI, K_V = 0.1, 1.0, 1.0


def fly(seconds: float, deaf_from_s=np.inf, hover_at_s=np.inf):
    """Two vehicles flying east told to turn north at 20 s; vehicle 1 flies it (the model), vehicle 2 too until
    deaf_from_s, then holds its velocity; from hover_at_s both are told to hover and do. → changes, the checks."""
    start = model.State(np.zeros((2, 2)), np.zeros(2), np.full(2, 6.0))
    pending, o = model.Delay(start, ENV.response_lag_s, history_s=5.0), obedience.Obedience(ENV, K_PSI, K_V, DT, np.ones(2, bool))
    truth, changes = start, []
    for k in range(int(seconds / DT)):
        t = k * DT
        psi = np.full(2, 0.5 * np.pi if t >= 20.0 else 0.0)
        v = np.full(2, 0.0 if t >= hover_at_s else 6.0)
        pending.give(t, psi, v)
        flown = pending.caught_up(truth, t + DT, np.full(2, DT), ENV, K_PSI, K_V, DT)
        deaf = np.array([False, t >= deaf_from_s])
        truth = model.State(flown.position_m, np.where(deaf, truth.heading_rad, flown.heading_rad),
                            np.where(t >= hover_at_s, 0.0, np.where(deaf, truth.speed_m_s, flown.speed_m_s)))
        changes += [(round(t, 1), *c) for c in o.check(t, truth, np.ones(2, bool), pending, np.full(2, t >= hover_at_s))]
    return changes, o


def test_a_vehicle_flying_its_setpoints_is_never_found():
    changes, o = fly(60.0, hover_at_s=40.0)
    assert changes == [] and (o.worst_m_s < 0.5 * o.tolerance_m_s).all()


def test_a_deaf_vehicle_is_found_within_a_few_seconds_of_its_first_ignored_turn_and_rejoins_when_it_obeys():
    changes, o = fly(60.0, deaf_from_s=15.0, hover_at_s=40.0)
    (t_found, k, uncontrolled, error, part, found), *rest = changes
    assert k == 1 and uncontrolled and found == 1 and 20.0 < t_found < 20.0 + 8.0, changes   # its turn at 20 s
    assert error > o.tolerance_m_s[1] and part is None                                       # off, not short
    assert [c[1:3] for c in rest] == [(1, False)] and rest[0][0] > 40.0, changes             # hovering as told



def fly_firmware(flavour: str, config: str, plan, deaf_from_s=np.inf, late_held_s=None):
    """vehicle_sim's firmware-like vehicle (its inner loop as the autopilot's) told plan's setpoints [(until s,
    course °, speed m/s)] every 0.1 s and checked on the envelope the bridge flies it with (the scenario's,
    tighter with the vehicle's); from deaf_from_s it hears nothing: it flies its last setpoint for GUID_TIMEOUT
    (3 s), then a copter brakes to a hover; late_held_s: every second a late tick held the setpoints that long
    (the vehicle flies on: no brake in so short a hold matters). → changes, the checks."""
    copter = flavour == "arducopter"
    p = replace(scenario.load(CONFIGS / config).parameters, hovers=copter)
    d = Params(FLAVOURS[flavour].make_param_specs())
    envelope = p.envelope.tighter(ArduCopter.envelope(*(d[k] for k in ArduCopter.envelope_params)) if copter
                                  else ft.plane_envelope())
    s = ft.swarm_for(flavour, heading_rad=0.0)
    s.take_off(0, 30.0, 0.0 if copter else 15.0)
    s.alt_m[0] = 30.0

    def seen():
        v = s.ground_velocity_m_s()[0]
        return model.State(s.position_m.copy(), np.array([np.arctan2(v[1], v[0])]), np.array([np.hypot(*v)]))

    pending = model.Delay(seen(), envelope.response_lag_s, history_s=5.0)
    o = obedience.Obedience(envelope, p.k_psi_1_s, p.k_v_1_s, p.dt_s, [copter], [copter])
    t, changes = 0.0, []
    for until_s, course_deg, speed_m_s in plan:
        while t < until_s - 1e-9:
            pending.give(t, np.radians([course_deg]), np.array([float(speed_m_s)]))
            if t < deaf_from_s:
                s.fly_velocity(0, np.radians(course_deg), speed_m_s, np.nan if copter else ft.PLANE_TURN_ACCEL_M_S2)
            elif t >= deaf_from_s + 3.0:
                s.stop(0)
            for _ in range(round(0.1 / ft.DT_S)):
                s.step(ft.DT_S)
            t += 0.1
            if late_held_s is not None and round(t, 1) % 1.0 == 0.0:
                o.forget(t, late_held_s)
            changes += [(round(t, 1), *c) for c in o.check(t, seen(), [True], pending, [False])]
    return changes, o


# hover, slow starts and stops, go-stop pulses, a reversal at 8 m/s, full speed turns (course °, ENU)
COPTER_PLAN = [(5, 0, 0), (13, 0, 1.5), (17, 0, 0), (23, 90, 2.5), (31, 0, 8), (39, 180, 8), (45, 180, 1.0),
               *[(45 + k + 1, 90, 3.0 * (1 - k % 2)) for k in range(16)], (66, 270, 3.0), (71, 300, 10.0),
               (76, 60, 10.0), (82, 0, 0)]


def test_an_obeying_firmware_like_copter_is_never_found():
    changes, o = fly_firmware("arducopter", "scenario1.yaml", COPTER_PLAN)
    assert changes == [], changes


def test_a_deaf_copter_hovering_while_told_to_fly_slower_than_the_tolerance_is_found():
    """Told 2.5 m/s, it hovers after its GUID_TIMEOUT: its velocity is off by less than the tolerance, but it
    flies none of what it is told."""
    changes, o = fly_firmware("arducopter", "scenario1.yaml", [(5, 0, 0), (40, 90, 2.5)], deaf_from_s=15.0)
    (t_found, k, uncontrolled, error, part, found), *rest = changes
    assert uncontrolled and rest == [] and error < o.tolerance_m_s[0] and part < 0.05, changes
    assert 18.0 < t_found < 18.0 + 7.0, changes     # brakes at 18 s: within its stop, a window and four checks


def test_late_ticks_that_held_setpoints_briefly_leave_the_shortfall_check_and_longer_ones_stop_both():
    """A busy host late every second: across holds of 0.3 s (a copter brakes at GUID_TIMEOUT for 0.05 s) the
    velocity check stops but the shortfall check goes on, and the deaf copter is found as on time while an
    obeying one is not; holds of 0.6 s start every window again: no 3 s window is ever complete."""
    plan = [(5, 0, 0), (40, 90, 2.5)]
    brief, _ = fly_firmware("arducopter", "scenario1.yaml", plan, deaf_from_s=15.0, late_held_s=0.3)
    assert [c[1:3] for c in brief] == [(0, True)] and brief[0][0] < 18.0 + 7.0, brief
    assert fly_firmware("arducopter", "scenario1.yaml", COPTER_PLAN, late_held_s=0.3)[0] == []
    assert fly_firmware("arducopter", "scenario1.yaml", plan, deaf_from_s=15.0, late_held_s=0.6)[0] == []


def test_an_obeying_firmware_like_plane_is_never_found():
    """ArduPlane's bank-limited turns and slow airspeed changes: no check falls short (its speed band keeps it
    above half of the model's), none found."""
    plan = [(10, 0, 15.0), (25, 90, 15.0), (45, 270, 20.0), (60, 270, 12.0), (75, 180, 20.0), (90, 0, 12.0)]
    changes, o = fly_firmware("arduplane", "fixed-wing.yaml", plan)
    assert changes == [] and (o.least_part > obedience.SHORT).all(), (changes, o.least_part)
