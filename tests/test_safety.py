"""The safety filter (gcs/guidance/safety.py) in closed loop with Eq. 14–15 and Eq. 1: its rules on small scenes.

Every scene flies the filter on every vehicle (as guidance.step does), with the paper's command replaced by a
blunt one (straight at each other, into the obstacle, out of the fence), and judges the whole flight.
"""
import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from gcs.guidance import Params, geofence, model, neighbourhood, safety
from gcs.guidance.envelope import Envelope
from gcs.guidance.model import State
from gcs.mavlink.autopilots.arducopter import ArduCopter
from gcs.study import formation
from vehicle_sim.inner_loops import VelocitySlew

PARAMS = {"table1": dict(d_safety_m=10.0),                            # V 2–12 m/s, 60 °/s, no acceleration limit
          "copter": dict(d_safety_m=10.0, speed_min_m_s=0.0, lateral_accel_max_m_s2=2.5,
                         longitudinal_accel_max_m_s2=2.5),
          "plane": dict(d_safety_m=10.0, speed_min_m_s=8.0, speed_ref_m_s=12.0, speed_max_m_s=18.0,
                        turn_rate_max_deg_s=25.0, lateral_accel_max_m_s2=4.0, longitudinal_accel_max_m_s2=2.0)}
ENVELOPES = {name: Params(**kw).safety_rules for name, kw in PARAMS.items()}
TABLE1, COPTER, PLANE = ENVELOPES["table1"], ENVELOPES["copter"], ENVELOPES["plane"]
NONE_M = (np.zeros((0, 2)), np.zeros(0))


def fly(state, command, rules, obstacles=NONE_M, fence=None, seconds=40.0):
    """Fly the filter on ``command(state) → (ψ, V)`` for every vehicle; → positions (T, N, 2), speeds (T, N),
    headings (T, N), reports."""
    p, v, h, reports = [state.position_m], [state.speed_m_s], [state.heading_rad], []
    for _ in range(int(seconds / rules.dt_s)):
        psi_c, v_c = command(state)
        near = neighbourhood.find(state.position_m, safety.sensing_radius_m(rules))
        psi, speed, report = safety.apply(state, psi_c, v_c, near, *obstacles, fence, rules)
        state = model.track(state, psi, speed, rules.dt_s, rules.envelope, rules.k_psi_1_s, rules.k_v_1_s)
        p.append(state.position_m), v.append(state.speed_m_s), h.append(state.heading_rad), reports.append(report)
    return np.array(p), np.array(v), np.array(h), reports


def closest_pair_m(p):
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    d[:, np.arange(p.shape[1]), np.arange(p.shape[1])] = np.inf
    return d.min()


def toward(points, speed_m_s=1e3):
    """A command: every vehicle straight at its own goal point (N, 2), at speed_m_s (default: V_max)."""
    def command(state):
        d = points - state.position_m
        return np.arctan2(d[:, 1], d[:, 0]) % (2 * np.pi), np.full(len(points), speed_m_s)
    return command


def ring(n, radius_m, speed_m_s):
    a = np.arange(n) * 2 * np.pi / n
    p = radius_m * np.column_stack((np.cos(a), np.sin(a)))
    return State(p, (a + np.pi) % (2 * np.pi), np.full(n, speed_m_s)), -p


def clip_speed(rules, command):
    def clipped(state):
        psi, v = command(state)
        return psi, np.clip(v, rules.envelope.speed_min_m_s, rules.envelope.speed_max_m_s)
    return clipped


@pytest.mark.parametrize("name", ENVELOPES)
def test_head_on_pair_keeps_d_safety(name):
    rules = ENVELOPES[name]
    v = rules.envelope.speed_max_m_s
    state = State(np.array([[-80.0, 0.0], [80.0, 0.0]]), np.array([0.0, np.pi]), np.full(2, v))
    p, _, _, reports = fly(state, clip_speed(rules, toward(np.array([[80.0, 0.0], [-80.0, 0.0]]))), rules, seconds=30)
    assert closest_pair_m(p) >= rules.d_safety_m
    assert any(r.changed.any() for r in reports)                    # it had to act: straight on collides
    assert not any(r.boxed_in.any() for r in reports)


@pytest.mark.parametrize("name", ENVELOPES)
def test_ring_swap_crossing_at_the_centre_keeps_d_safety(name):
    """Eight vehicles on a circle, each sent straight through the centre to the opposite point; the circle wide
    enough (the sensing radius) that the start leaves room for every backup."""
    rules = ENVELOPES[name]
    radius = max(100.0, safety.sensing_radius_m(rules))
    state, goals = ring(8, radius, rules.envelope.speed_max_m_s)
    p, v, _, reports = fly(state, clip_speed(rules, toward(goals)), rules, seconds=2.5 * radius / 12.0)
    assert closest_pair_m(p) >= rules.d_safety_m
    assert (v >= rules.envelope.speed_min_m_s - 1e-9).all()
    assert not any(r.boxed_in.any() for r in reports)


def test_crossing_at_right_angles_keeps_d_safety():
    state = State(np.array([[-100.0, 0.0], [0.0, -100.0]]), np.array([0.0, np.pi / 2]), np.full(2, 12.0))
    p, _, _, _ = fly(state, toward(np.array([[300.0, 0.0], [0.0, 300.0]])), TABLE1, seconds=25)
    assert closest_pair_m(p) >= TABLE1.d_safety_m


def test_overtaking_a_slow_vehicle_keeps_d_safety():
    """A vehicle at V_max behind one at 3 m/s on the same line, both told to fly straight on."""
    state = State(np.array([[-60.0, 0.0], [0.0, 0.0]]), np.zeros(2), np.array([12.0, 3.0]))

    def command(s):
        return np.zeros(2), np.array([12.0, 3.0])
    p, _, _, reports = fly(state, command, TABLE1, seconds=30)
    assert closest_pair_m(p) >= TABLE1.d_safety_m
    assert any(r.changed[0] for r in reports) and not any(r.changed[1] for r in reports)


def test_far_apart_the_command_passes_unchanged():
    rng = np.random.default_rng(1)
    state = State(rng.uniform(-1, 1, (30, 2)) * 5 + np.arange(30)[:, None] * 200.0, rng.uniform(0, 6, 30),
                  rng.uniform(2, 12, 30))
    psi_c, v_c = rng.uniform(0, 2 * np.pi, 30), rng.uniform(2, 12, 30)
    near = neighbourhood.find(state.position_m, safety.sensing_radius_m(TABLE1))
    psi, v, report = safety.apply(state, psi_c, v_c, near, *NONE_M, None, TABLE1)
    np.testing.assert_array_equal(psi, psi_c), np.testing.assert_array_equal(v, v_c)
    assert not report.changed.any() and not report.heading_change_rad.any()


def test_copter_sent_into_an_obstacle_between_hovering_neighbours_goes_round_it():
    """A multirotor (V_min = 0, 2.5 m/s²) sent at V_max into an obstacle with hovering neighbours on both sides:
    it never enters, and it slides round the obstacle (counter-clockwise) rather than hold in front of it."""
    state = State(np.array([[0.0, 0.0], [0.0, 15.0], [0.0, -15.0]]), np.zeros(3), np.array([12.0, 0.0, 0.0]))
    obstacles = (np.array([[90.0, 0.0]]), np.array([40.0]))

    def command(s):
        return np.zeros(3), np.array([12.0, 0.0, 0.0])
    p, v, _, reports = fly(state, command, COPTER, obstacles, seconds=30)
    clearance = np.linalg.norm(p[:, 0] - obstacles[0][0], axis=-1) - 40.0
    assert clearance.min() > 0.0 and closest_pair_m(p) >= COPTER.d_safety_m
    assert p[-1, 0, 0] > 200.0 and p[-1, 0, 1] < -40.0                # past it, round its right-hand side
    assert not any(r.boxed_in.any() or r.held_still.any() for r in reports)


def test_copter_in_a_pocket_is_held_still_and_reported_so():
    """A multirotor at rest in the middle of a ring of touching obstacles, sent out through one: no step of any
    setpoint leaves it room to brake, so the filter holds it still, and says so every step."""
    n, clear_m = 8, COPTER.margin_m + 0.2
    radius = clear_m * np.sin(np.pi / n) / (1.0 - np.sin(np.pi / n))          # touching, clear_m from the middle
    a = np.arange(n) * 2 * np.pi / n
    obstacles = ((radius + clear_m) * np.column_stack((np.cos(a), np.sin(a))), np.full(n, radius))
    state = State(np.zeros((1, 2)), np.zeros(1), np.zeros(1))
    p, v, _, reports = fly(state, lambda s: (np.zeros(1), np.full(1, 5.0)), COPTER, obstacles, seconds=10)
    assert (np.linalg.norm(p[:, 0, None] - obstacles[0], axis=-1) - radius).min() > COPTER.margin_m
    assert (v < safety.STILL_M_S).all() and all(r.held_still[0] for r in reports)


def firmware_copter():
    """The safety rules of a swarm of firmware-like copters (ArduCopter's defaults: 10 m/s, 2.5 m/s² as 1.77 each
    way, 60 °/s from Table 1) that hovers, without the lag, and the lag (1.5 s)."""
    p = Params(d_safety_m=10.0, hovers=True)
    envelope = p.envelope.tighter(ArduCopter.envelope(1000, 250, 3000, 5, 1))
    return p.within(dataclasses.replace(envelope, response_lag_s=0.0)).safety_rules, envelope.response_lag_s


@pytest.mark.parametrize("incidence_deg", [0, 15, 30, 45])
def test_copter_head_on_to_an_obstacle_goes_round_and_arrives(incidence_deg):
    """A firmware-like copter told straight at a goal behind an obstacle (r 40 m; its line meets the surface at
    the incidence angle, 0: through the centre), as by a guidance that does not see it (a keep-out round a
    silent vehicle): the filter takes it round, never into it, and it arrives (measured 59-66 s; a stop
    backup's copter used to hold in front of it for good, up to 45°)."""
    rules, lag_s = firmware_copter()
    centre = np.array([[150.0, 40.0 * np.sin(np.radians(incidence_deg))]])
    goal = np.array([[300.0, 0.0]])
    p = fly_lagging(State(np.zeros((1, 2)), np.zeros(1), np.full(1, 5.0)), toward(goal, 5.0), rules, lag_s,
                    seconds=90, obstacles=(centre, np.array([40.0])))
    assert (np.linalg.norm(p[:, 0] - centre, axis=-1) - 40.0).min() > 0.0
    assert np.linalg.norm(p[:, 0] - goal, axis=-1).min() < 5.0


@pytest.mark.parametrize("incidence_deg", [0, 45])
def test_firmware_copter_held_at_an_obstacle_leaves_by_the_course_it_is_told(incidence_deg):
    """A firmware-like copter at rest 3 m from an obstacle (inside the margin), its nose at the centre, told
    straight through it (incidence of its line as above): a copter's nose turns to no course in a hover, so
    planned from the nose every move of a step leads deeper and it is held still for good; planned from the
    course it was last told (the filter tells a held vehicle the tangent), it slides round and arrives (measured
    1.9-2.3 m clear at the least, never inside)."""
    rules, lag_s = firmware_copter()
    a = np.radians(180.0 + incidence_deg)
    start = 43.0 * np.array([[np.cos(a), np.sin(a)]])
    state = State(start, np.array([a + np.pi]) % (2 * np.pi), np.zeros(1))
    goal, obstacle = np.array([[150.0, 0.0]]), (np.zeros((1, 2)), np.array([40.0]))
    held = fly_lagging(state, toward(goal, 5.0), rules, lag_s, seconds=20, obstacles=obstacle, firmware=True,
                       course=False)
    assert np.linalg.norm(held[-1, 0] - start[0]) < 0.5
    p = fly_lagging(state, toward(goal, 5.0), rules, lag_s, seconds=90, obstacles=obstacle, firmware=True)
    assert (np.linalg.norm(p[:, 0], axis=-1) - 40.0).min() > 0.0
    assert np.linalg.norm(p[:, 0] - goal, axis=-1).min() < 5.0


def test_copters_head_on_pass_each_other_the_same_way_round():
    """Two firmware-like copters told straight at each other's start: each leaves round the other (counter-
    clockwise round the pair) instead of both holding face to face for good, and both get past."""
    rules, lag_s = firmware_copter()
    state = State(np.array([[-80.0, 0.0], [80.0, 0.0]]), np.array([0.0, np.pi]), np.full(2, 5.0))
    goals = np.array([[80.0, 0.0], [-80.0, 0.0]])
    p = fly_lagging(state, toward(goals, 5.0), rules, lag_s, seconds=50)
    assert closest_pair_m(p) >= rules.d_safety_m
    assert (np.linalg.norm(p - goals, axis=-1).min(axis=0) < 5.0).all()
    assert p[len(p) // 4:, 0, 1].min() < -2.0 and p[len(p) // 4:, 1, 1].max() > 2.0     # each to its right


def test_boxed_in_plane_loiters_out():
    """A fixed wing (V_min = 8 m/s, 25 °/s, 4 m/s²) between two others, all three sent straight into a wall of
    obstacles: none may stop, so each turns away in time and loiters clear, never below V_min. (Spaced wider than
    the loiter circle at 12 m/s, 2·V²/a_lat = 72 m: closer, the start itself leaves no room for every backup.)"""
    state = State(np.array([[0.0, 0.0], [0.0, 80.0], [0.0, -80.0]]), np.zeros(3), np.full(3, 12.0))
    centres = np.column_stack((np.full(9, 260.0), np.linspace(-400, 400, 9)))
    obstacles = (centres, np.full(9, 60.0))

    def command(s):
        return np.zeros(3), np.full(3, 12.0)
    p, v, h, reports = fly(state, command, PLANE, obstacles, seconds=120)
    clearance = np.linalg.norm(p[:, :, None] - centres, axis=-1) - 60.0
    assert clearance.min() > 0.0 and closest_pair_m(p) >= PLANE.d_safety_m
    assert (v >= 8.0 - 1e-9).all()
    turned = np.abs(np.diff(np.unwrap(h, axis=0), axis=0)).sum(axis=0)
    assert (turned > np.pi).all()                                   # each turned round, at least
    assert not any(r.boxed_in.any() for r in reports)


def test_obstacle_tangent_is_held_not_crossed():
    """A course tangent to an obstacle (its line just grazes the surface): the vehicle passes outside it, and a
    course wide of it by more than the plan's reach is left alone."""
    obstacles = (np.array([[150.0, 30.0]]), np.array([30.0]))
    for offset, acts in ((0.0, True), (60.0, False)):
        state = State(np.array([[0.0, -offset]]), np.zeros(1), np.full(1, 12.0))
        p, _, _, reports = fly(state, lambda s: (np.zeros(1), np.full(1, 12.0)), TABLE1, obstacles, seconds=30)
        assert (np.linalg.norm(p[:, 0] - obstacles[0][0], axis=-1) - 30.0).min() > 0.0
        assert any(r.changed.any() for r in reports) == acts


def test_fence_holds_a_vehicle_sent_out_of_it():
    fence = geofence.Fence(np.array([[-100.0, -100.0], [100.0, -100.0], [100.0, 100.0], [-100.0, 100.0]]), 10.0)
    state = State(np.array([[0.0, 0.0], [30.0, 30.0]]), np.array([0.3, 2.0]), np.full(2, 12.0))
    p, _, _, _ = fly(state, lambda s: (np.array([0.3, 2.0]), np.full(2, 12.0)), TABLE1, fence=fence, seconds=40)
    assert geofence.signed_distance_m(p, fence.polygon_m).min() > 0.0
    assert closest_pair_m(p) >= TABLE1.d_safety_m


def scene(seed, n=12):
    rng = np.random.default_rng(seed)
    state = State(rng.uniform(-40, 40, (n, 2)), rng.uniform(0, 2 * np.pi, n), rng.uniform(2, 12, n))
    obstacles = (rng.uniform(-60, 60, (2, 2)), rng.uniform(3, 10, 2))
    return state, rng.uniform(0, 2 * np.pi, n), rng.uniform(2, 12, n), obstacles


def filtered(state, psi_c, v_c, obstacles):
    near = neighbourhood.find(state.position_m, safety.sensing_radius_m(TABLE1))
    return safety.apply(state, psi_c, v_c, near, *obstacles, None, TABLE1)


@pytest.mark.parametrize("seed", range(6))
def test_invariant_under_rotation_translation_and_reordering(seed):
    state, psi_c, v_c, (centre, radius) = scene(seed)
    psi, v, report = filtered(state, psi_c, v_c, (centre, radius))
    assert report.changed.any()                                      # the scenes are crowded enough to act
    phi, shift = 0.7 + seed, np.array([123.0, -45.0])
    rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    moved = State(state.position_m @ rot.T + shift, state.heading_rad + phi, state.speed_m_s)
    psi2, v2, _ = filtered(moved, psi_c + phi, v_c, (centre @ rot.T + shift, radius))
    np.testing.assert_allclose(np.angle(np.exp(1j * (psi2 - psi - phi))), 0.0, atol=1e-6)
    np.testing.assert_allclose(v2, v, atol=1e-9)
    order = np.random.default_rng(seed).permutation(len(psi))
    psi3, v3, _ = filtered(State(*(a[order] for a in state)), psi_c[order], v_c[order], (centre, radius))
    np.testing.assert_allclose(np.angle(np.exp(1j * (psi3 - psi[order]))), 0.0, atol=1e-9)
    np.testing.assert_allclose(v3, v[order], atol=1e-9)


def test_runs_side_by_side_match_one_run_at_a_time():
    scenes = [scene(s) for s in range(3)]
    state = State(*(np.stack(a) for a in zip(*(sc[0] for sc in scenes))))
    centre, radius = np.stack([sc[3][0] for sc in scenes]), np.stack([sc[3][1] for sc in scenes])
    psi_c, v_c = np.stack([sc[1] for sc in scenes]), np.stack([sc[2] for sc in scenes])
    near = neighbourhood.find(state.position_m, safety.sensing_radius_m(TABLE1))
    psi, v, report = safety.apply(state, psi_c, v_c, near, centre, radius, None, TABLE1)
    for r, sc in enumerate(scenes):
        one_psi, one_v, one = filtered(*sc)
        np.testing.assert_allclose(psi[r], one_psi, atol=1e-12), np.testing.assert_allclose(v[r], one_v, atol=1e-12)
        np.testing.assert_array_equal(report.changed[r], one.changed)


@pytest.mark.parametrize("name", ENVELOPES)
def test_backup_in_closed_form_is_the_model_flying_its_setpoint(name):
    """``safety.backup`` equals Eq. 14–15 and Eq. 1 stepped on ``backup_setpoint``, with the closing disc holding
    the rest of the flight; also from faster than V_max (a plane out of its take-off climb), slowing at a_lon."""
    rules = ENVELOPES[name]
    rng = np.random.default_rng(4)
    env = rules.envelope
    state = State(rng.uniform(-50, 50, (9, 2)), rng.uniform(0, 2 * np.pi, 9),
                  np.concatenate((rng.uniform(env.speed_min_m_s, env.speed_max_m_s, 6),
                                  env.speed_max_m_s * np.array([1.1, 1.4, 1.9]))))
    path = safety.backup(state, rules, rules.steps)
    s, points = state, [state.position_m]
    for _ in range(rules.steps + 600):
        psi, v = safety.backup_setpoint(s.heading_rad, rules)
        s = model.track(s, psi, v, rules.dt_s, env, rules.k_psi_1_s, rules.k_v_1_s)
        points.append(s.position_m)
    points = np.array(points)
    z = points[..., 0] + 1j * points[..., 1]
    np.testing.assert_allclose(path.points, z[:rules.steps + 1].T, atol=1e-6)
    assert (np.abs(z[rules.steps:] - path.centre) <= path.radius_m + 1e-6).all()


def test_margin_covers_one_step_of_any_command():
    """The default margin is the divergence δ of Table 1's envelope: a few metres, below d_safety."""
    assert TABLE1.margin_m == pytest.approx(safety.divergence_m(TABLE1._replace(margin_m=0.0)))
    assert 1.0 < TABLE1.margin_m < 5.0


def test_metrics_say_how_often_and_how_much_the_filter_changed():
    from gcs.study import metrics
    changed = np.array([[True, False], [False, False], [True, True]])
    report = safety.Report(changed, np.radians([[30.0, 5.0], [0.0, 0.0], [10.0, 20.0]]),
                           np.array([[-2.0, 0.0], [0.0, 0.0], [1.0, 0.0]]), np.zeros((3, 2), bool),
                           np.zeros((3, 2), bool))
    got = metrics.filter_summary(report)
    assert got["changed_vehicle_steps"] == 3 and got["changed_fraction"] == pytest.approx(0.5)
    assert got["heading_change_deg_mean"] == pytest.approx(20.0) and got["heading_change_deg_max"] == pytest.approx(30.0)
    assert got["speed_change_m_s_mean"] == pytest.approx(1.0) and got["speed_change_m_s_max"] == pytest.approx(2.0)
    assert got["boxed_in_vehicle_steps"] == 0
    assert metrics.filter_summary(None) is None


def fly_lagging(state, command, rules, lag_s, predict=True, seconds=40.0, obstacles=NONE_M, firmware=False,
                course=True):
    """``fly`` with vehicles that answer τ = lag_s late (``model.Delay``): the filter is given the state at
    which its command takes effect (``Delay.ahead``) or, with predict False, the state now. With firmware, the
    vehicles are vehicle_sim's firmware-like copters (ArduCopter's jerk-limited velocity slew, 2.5 m/s², 5 m/s³,
    a 1 s velocity loop), whose heading in a hover is their nose, which stays put: the filter is then given
    the course each was last told (``formation.hover_course``), or the nose if not course. → positions."""
    env = Envelope(*(getattr(rules.envelope, f) for f in ("speed_min_m_s", "speed_max_m_s", "turn_rate_max_rad_s",
                                                          "lateral_accel_max_m_s2", "longitudinal_accel_max_m_s2")),
                   lag_s)
    rules = rules._replace(envelope=env, margin_m=rules.margin_m + safety.lag_margin_m(env))
    delay, p = model.Delay(state, lag_s), [state.position_m]
    slew = VelocitySlew(len(state.speed_m_s), 10.0, 2.5, 5.0, 1.0) if firmware else None
    for k in range(int(seconds / rules.dt_s)):
        t = k * rules.dt_s
        seen = formation.hover_course(state, env, delay.given()[0]) if firmware and course else state
        seen = delay.ahead(seen, t, env, rules.k_psi_1_s, rules.k_v_1_s, rules.dt_s) if predict else seen
        psi_c, v_c = command(seen)
        near = neighbourhood.find(seen.position_m, safety.sensing_radius_m(rules))
        psi, speed, _ = safety.apply(seen, psi_c, v_c, near, *obstacles, None, rules)
        delay.give(t, psi, speed)
        if firmware:
            plant = SimpleNamespace(heading_rad=state.heading_rad, speed_m_s=state.speed_m_s, n=len(psi),
                                    airborne=np.ones(len(psi), dtype=bool))
            u_psi, u_v, limits = slew.commands(plant, psi, speed, rules.dt_s)
            state = model.step(state, u_psi, u_v, rules.dt_s, limits)
        else:
            psi, speed = delay.in_effect(t)
            state = model.track(state, psi, speed, rules.dt_s, env, rules.k_psi_1_s, rules.k_v_1_s)
        p.append(state.position_m)
    return np.array(p)


@pytest.mark.parametrize("seed", range(3))
def test_a_lagging_vehicle_keeps_d_safety_when_the_filter_plans_from_where_its_command_acts(seed):
    """Eight copters on a ring cross it toward jittered far points, answering 1 s late: planned from the state
    their commands act at, they keep d_safety; planned from the state now, the lag eats it (measured 0.9-5.7 m)."""
    rules, n, rng = COPTER, 8, np.random.default_rng(seed)
    a = np.arange(n) * 2 * np.pi / n + rng.uniform(-0.1, 0.1, n)
    b = a + np.pi + rng.uniform(-0.4, 0.4, n)
    state = State(80.0 * np.column_stack((np.cos(a), np.sin(a))), (a + np.pi) % (2 * np.pi), np.full(n, 10.0))
    command = clip_speed(rules, toward(80.0 * np.column_stack((np.cos(b), np.sin(b)))))
    assert closest_pair_m(fly_lagging(state, command, rules, 1.0, seconds=30)) >= rules.d_safety_m
    assert closest_pair_m(fly_lagging(state, command, rules, 1.0, predict=False, seconds=30)) < rules.d_safety_m


def test_live_formation_tick_is_filtered_and_says_so():
    """gcs/study/formation.py (the live tick) goes through the same guidance.step: two fresh vehicles head-on 14 m apart are
    filtered, and the tick's report covers every vehicle (the stale row: no change)."""
    from gcs import scenario
    from gcs.guidance.control import Scheme
    from gcs.study import formation
    s = scenario.load("configs/scenario1.yaml")
    assert s.parameters.safety_filter
    st = State(np.array([[0.0, 0.0], [14.0, 0.0], [200.0, 200.0]]), np.array([0.0, np.pi, 0.0]), np.full(3, 12.0))
    tick = formation.step(s, Scheme.NO_LEADER, st, np.array([True, True, False]), np.array([14.0, 0.0]))
    assert tick.filtered is not None and tick.filtered.changed.shape == (3,)
    assert tick.filtered.changed[:2].any() and not tick.filtered.changed[2]
    assert np.isfinite(tick.heading_rad[:2]).all() and np.isnan(tick.heading_rad[2])


@pytest.mark.parametrize("name", ENVELOPES)
def test_vehicle_found_inside_an_obstacle_leaves_it_and_never_goes_deeper(name):
    """A vehicle the filter did not guide (flown in by its pilot, or blind while the ground station restarted)
    found 40 m inside an obstacle and sent at its centre (the guidance's way to a target beyond): no step takes
    it deeper than it was found, and it leaves by the way out within 8 s, as it does sent outwards (before,
    sent at the centre, a copter slid round inside, 31 m deep after 10 s, and was out only after 15 s)."""
    rules = ENVELOPES[name]
    obstacles = (np.array([[0.0, 100.0]]), np.array([90.0]))
    state = State(np.array([[0.0, 50.0]]), np.zeros(1), np.full(1, rules.envelope.speed_min_m_s))

    def depth(p):
        return 90.0 - np.linalg.norm(p[:, 0] - obstacles[0][0], axis=-1)
    for heading_rad in (0.5 * np.pi, 1.5 * np.pi):
        p, _, _, _ = fly(state, lambda s: (np.full(1, heading_rad), np.full(1, 1e3)), rules, obstacles, seconds=8)
        assert depth(p).max() <= 40.0 + 1e-6
        assert depth(p)[-1] < -rules.margin_m, (heading_rad, depth(p)[-1])


def test_vehicle_found_outside_the_fence_comes_back_in():
    """Found 20 m outside the fence and sent on away from it, a vehicle comes back in (as out of an obstacle): a
    copter from where it was found, a plane after its turn (at V_min, a radius of 18 m)."""
    fence = geofence.Fence(np.array([[-100.0, -100.0], [100.0, -100.0], [100.0, 100.0], [-100.0, 100.0]]), 10.0)
    for rules, turn_m in ((COPTER, 0.0), (PLANE, 40.0)):
        state = State(np.array([[120.0, 0.0]]), np.zeros(1), np.full(1, rules.envelope.speed_min_m_s))
        p, _, _, _ = fly(state, lambda s: (np.zeros(1), np.full(1, 1e3)), rules, fence=fence, seconds=30)
        inside = geofence.signed_distance_m(p[:, 0], fence.polygon_m)
        assert inside.min() >= -20.0 - turn_m - 1e-6 and inside[-1] > rules.margin_m, (inside.min(), inside[-1])


def fly_late(state, command, rules, rng, seconds=30.0):
    """``fly`` from a loop that falls behind: each setpoint is held one or two steps (at random), as by a
    ground station whose ticks come up to two periods apart. → positions (T, N, 2)."""
    p, psi, speed, due = [state.position_m], None, None, 0
    for k in range(int(seconds / rules.dt_s)):
        if k >= due:
            psi_c, v_c = command(state)
            near = neighbourhood.find(state.position_m, safety.sensing_radius_m(rules))
            psi, speed, _ = safety.apply(state, psi_c, v_c, near, *NONE_M, None, rules)
            due = k + rng.integers(1, 3)
        state = model.track(state, psi, speed, rules.dt_s, rules.envelope, rules.k_psi_1_s, rules.k_v_1_s)
        p.append(state.position_m)
    return np.array(p)


def test_setpoints_held_up_to_hold_steps_keep_d_safety():
    """Twelve vehicles (Table 1) on a ring cross it toward jittered far points, their setpoints each held one or
    two steps at random: checked for holds up to 2 steps (``safety_hold_steps``, the live bridge's), every seed
    keeps d_safety (measured ≥ 12.5 m); checked for one step, the held setpoints eat the margin (4 of 12 seeds
    below d_safety, down to 9.1 m)."""
    one, two = TABLE1, Params(**PARAMS["table1"], safety_hold_steps=2).safety_rules
    assert two.hold_steps == 2 and two.margin_m > one.margin_m
    closest, n = {}, 12
    for rules in (one, two):
        closest[rules.hold_steps] = []
        for seed in range(12):
            rng = np.random.default_rng(seed)
            a = np.arange(n) * 2 * np.pi / n + rng.uniform(-0.1, 0.1, n)
            b = a + np.pi + rng.uniform(-0.4, 0.4, n)
            v0 = rules.envelope.speed_max_m_s
            state = State(80.0 * np.column_stack((np.cos(a), np.sin(a))), (a + np.pi) % (2 * np.pi), np.full(n, v0))
            command = clip_speed(rules, toward(80.0 * np.column_stack((np.cos(b), np.sin(b)))))
            closest[rules.hold_steps].append(closest_pair_m(fly_late(state, command, rules, rng)))
    assert min(closest[2]) >= two.d_safety_m, closest
    assert sum(d < one.d_safety_m for d in closest[1]) >= 1, closest


def chase_backup_gaps(rules, runs=20, n=12, seconds=60.0, spacing_m=60.0):
    """``runs`` seeded runs side by side of n vehicles (a jittered grid spacing_m apart: room for every backup), each
    told at V_max straight at its nearest neighbour. → the smallest gap of every pair's backups (``_pair_gaps`` of
    the backups from each state, against d_safety + margin, as the filter checks a backup) after the start, and
    the smallest separation (m)."""
    rng, env = np.random.default_rng(0), rules.envelope
    grid = np.stack(np.divmod(np.arange(n), int(np.ceil(np.sqrt(n)))), axis=-1) * spacing_m
    state = State(grid + rng.uniform(-3.0, 3.0, (runs, n, 2)), rng.uniform(0, 2 * np.pi, (runs, n)),
                  np.full((runs, n), env.speed_min_m_s))
    i, j = np.triu_indices(n, 1)
    row_i, row_j = (np.arange(runs)[:, None] * n + i).ravel(), (np.arange(runs)[:, None] * n + j).ravel()
    need, step = rules.d_safety_m + rules.margin_m, 2 * safety.STRIDE * env.speed_max_m_s * rules.dt_s
    gaps, apart, sensing = [], [], safety.sensing_radius_m(rules)
    for k in range(int(seconds / rules.dt_s)):
        d = np.linalg.norm(state.position_m[:, :, None] - state.position_m[:, None], axis=-1)
        d[:, np.arange(n), np.arange(n)] = np.inf
        apart.append(d.min())
        close = d[:, i, j].ravel() < sensing
        if k and close.any():
            flat = State(state.position_m.reshape(-1, 2), state.heading_rad.ravel(), state.speed_m_s.ravel())
            backups = safety.backup_now(flat, rules, safety.STRIDE)
            gaps.append(safety._pair_gaps(backups.take(row_i[close]), backups.take(row_j[close]), need, step).min())
        nearest = np.take_along_axis(state.position_m, d.argmin(axis=-1)[..., None], axis=1) - state.position_m
        near = neighbourhood.find(state.position_m, sensing)
        psi, speed, _ = safety.apply(state, np.arctan2(nearest[..., 1], nearest[..., 0]) % (2 * np.pi),
                                     np.full((runs, n), env.speed_max_m_s), near, *NONE_M, None, rules)
        state = model.track(state, psi, speed, rules.dt_s, env, rules.k_psi_1_s, rules.k_v_1_s)
    return min(gaps), min(apart)


def test_chasing_keeps_the_backups_within_one_divergence():
    """Twelve vehicles (Table 1) each chasing its nearest neighbour, 20 runs of 60 s: the pairs' backups (what the
    filter falls back on) come no closer than d_safety + margin − δ (δ: ``divergence_m``, 2.38 m) and separation
    holds. Measured, not proven (safety.py's docstring, "the gap"): the backups' gap −1.62 m, separation 10.77 m."""
    rules = TABLE1
    gap, apart = chase_backup_gaps(rules)
    assert gap >= -safety.divergence_m(rules) and apart >= rules.d_safety_m
