"""CAA (Sec. 4.3, Eq. 10–13): which obstacle is acted on, the escape heading and the speed."""
import numpy as np
import pytest

from gcs.guidance import avoidance, neighbourhood
from gcs.guidance.avoidance import Threat

D_SAFETY, V_MIN, V_MAX = 10.0, 2.0, 12.0
R_BAR = 5.0


def threat_for(points, obstacles=(), radii=(), target=(100.0, 0.0), vehicle_radius=R_BAR, all_around=False,
               velocity=None, pair_gap=None):
    p = np.asarray(points, dtype=float)
    centres = np.asarray(obstacles, dtype=float).reshape(-1, 2)
    return avoidance.nearest_threat(p, np.asarray(target, float) - p, neighbourhood.all_pairs(p), centres,
                                    np.asarray(radii, dtype=float), np.broadcast_to(vehicle_radius, len(p)).astype(float),
                                    D_SAFETY, all_around=all_around,
                                    velocity_m_s=None if velocity is None else np.asarray(velocity, dtype=float),
                                    pair_gap_m=pair_gap)


# ---- Eq. 10: fixed obstacles ------------------------------------------------------------------------------------

def test_obstacle_ahead_within_safety_distance_is_a_threat():
    t = threat_for([(0.0, 0.0)], [(12.0, 0.0)], [5.0])
    assert t.active[0] and not t.is_vehicle[0]
    assert t.clearance_m[0] == pytest.approx(7.0)
    np.testing.assert_array_equal(t.center_m[0], [12.0, 0.0])


def test_obstacle_at_exactly_safety_distance_counts():
    assert threat_for([(0.0, 0.0)], [(15.0, 0.0)], [5.0]).active[0]


def test_obstacle_beyond_safety_distance_is_ignored():
    assert not threat_for([(0.0, 0.0)], [(15.5, 0.0)], [5.0]).active[0]


def test_obstacle_behind_is_ignored_unless_all_around():
    assert not threat_for([(0.0, 0.0)], [(-12.0, 3.0)], [5.0]).active[0]
    t = threat_for([(0.0, 0.0)], [(-12.0, 3.0)], [5.0], all_around=True)
    assert t.active[0] and not t.is_vehicle[0]


def test_half_plane_is_measured_toward_the_target_not_the_heading():
    # Target to the north, heading irrelevant: an obstacle slightly south of east is behind the
    # perpendicular to the target line, one slightly north of east is in T_i.
    assert not threat_for([(0.0, 0.0)], [(12.0, -1.0)], [5.0], target=(0.0, 100.0)).active[0]
    assert threat_for([(0.0, 0.0)], [(12.0, 1.0)], [5.0], target=(0.0, 100.0)).active[0]


# ---- Eq. 11: vehicles -------------------------------------------------------------------------------------------

def test_vehicles_collide_in_any_direction():
    t = threat_for([(0.0, 0.0), (-12.0, 0.0)])                    # vehicle 1 is behind vehicle 0
    assert t.active.all() and t.is_vehicle.all()
    np.testing.assert_allclose(t.clearance_m, [7.0, 7.0])
    np.testing.assert_array_equal(t.center_m, [[-12.0, 0.0], [0.0, 0.0]])


def test_far_vehicles_and_self_are_not_threats():
    t = threat_for([(0.0, 0.0), (40.0, 0.0)])
    assert not t.active.any()


def test_closing_only_ignores_a_vehicle_moving_apart_and_so_sees_the_one_closing_in():
    # Vehicle 0 at the origin; vehicle 1 is nearer but flying away, vehicle 2 farther but closing.
    points = [(0.0, 0.0), (-8.0, 0.0), (0.0, 13.0)]
    velocity = [(0.0, 0.0), (-5.0, 0.0), (0.0, -5.0)]
    assert threat_for(points)[2][0] == pytest.approx(8.0 - R_BAR)            # paper: the nearest acts
    t = threat_for(points, velocity=velocity)
    assert t.active[0] and t.clearance_m[0] == pytest.approx(13.0 - R_BAR)
    np.testing.assert_array_equal(t.center_m[0], [0.0, 13.0])


def test_closing_only_keeps_a_head_on_pair_and_drops_a_parallel_pair():
    head_on = threat_for([(0.0, 0.0), (12.0, 0.0)], velocity=[(5.0, 0.0), (-5.0, 0.0)])
    assert head_on.active.all()
    parallel = threat_for([(0.0, 0.0), (12.0, 0.0)], velocity=[(5.0, 0.0), (5.0, 0.0)])
    assert not parallel.active.any()


def test_vehicle_clearance_uses_the_other_vehicles_radius():
    t = threat_for([(0.0, 0.0), (15.0, 0.0)], vehicle_radius=np.array([1.0, 8.0]))
    assert t.active[0] and t.clearance_m[0] == pytest.approx(7.0)   # 15 − R̄_1
    assert not t.active[1]                                          # 15 − R̄_0 = 14 > d_safety


def test_nearest_by_clearance_picks_a_big_obstacle_over_a_closer_centred_vehicle():
    t = threat_for([(0.0, 0.0), (12.0, 0.0)], [(40.0, 0.0)], [38.0])   # obstacle clearance 2, vehicle 7
    assert not t.is_vehicle[0] and t.clearance_m[0] == pytest.approx(2.0)
    np.testing.assert_array_equal(t.center_m[0], [40.0, 0.0])


def test_nearest_by_clearance_picks_a_vehicle_over_a_farther_obstacle():
    t = threat_for([(0.0, 0.0), (0.0, 8.0)], [(17.0, 0.0)], [8.0])     # obstacle clearance 9, vehicle 3
    assert t.is_vehicle[0] and t.clearance_m[0] == pytest.approx(3.0)
    np.testing.assert_array_equal(t.center_m[0], [0.0, 8.0])


# ---- Eq. 12, 13: references -------------------------------------------------------------------------------------

def avoid(psi_ref, target_bearing, *, heading=0.0, center=(10.0, 0.0), clearance=5.0, is_vehicle=False,
          v_ref=7.0, active=True, slowdown=False, pairs=()):
    """Vehicle at the origin; threat centred at ``center``; pairs: (centre, clearance) of the fixed obstacles
    reported as too close to it to pass between. Returns (ψ^TTA, V^TTA) as floats."""
    pair_theta = [np.arctan2(-c[1], -c[0]) % (2 * np.pi) for c, _ in pairs]
    t = Threat(np.array([active]), np.array([center], float), np.array([clearance]), np.array([is_vehicle]),
               np.array([pair_theta]).reshape(1, -1), np.array([[c for _, c in pairs]]).reshape(1, -1))
    psi, v = avoidance.avoid(np.zeros((1, 2)), np.array([heading]), np.array([psi_ref]), np.array([v_ref]),
                             np.array([target_bearing]), t, d_safety_m=D_SAFETY, speed_min_m_s=V_MIN,
                             speed_max_m_s=V_MAX, obstacle_slowdown=slowdown)
    return float(psi[0]), float(v[0])


# Obstacle at +x: θ_j*i = π (away from it); clearance 5 of d_safety 10 → α¹ = 5π/4, α² = 3π/4.

def test_reference_pointing_away_from_the_obstacle_is_kept():
    psi, v = avoid(psi_ref=np.pi - 1.2, target_bearing=0.0)
    assert psi == np.pi - 1.2 and v == 7.0


def test_keep_test_wraps_across_zero():
    psi, _ = avoid(psi_ref=2 * np.pi - 0.3, target_bearing=np.pi, center=(-10.0, 0.0))   # θ_j*i = 0
    assert psi == 2 * np.pi - 0.3


def test_reference_exactly_ninety_degrees_from_away_is_replaced():
    psi, _ = avoid(psi_ref=np.pi / 2, target_bearing=np.pi)
    assert psi == pytest.approx(np.pi, abs=1e-12)


@pytest.mark.parametrize("target_bearing, winner", [
    (np.pi, np.pi),                        # θ_j*i closest to the target bearing
    (3 * np.pi / 2, 5 * np.pi / 4),        # α¹ = θ + (π/2)·clearance/d_safety
    (np.pi / 2, 3 * np.pi / 4),            # α²
    (0.1, 3 * np.pi / 4),                  # target through the obstacle, slightly north: α²
    (2 * np.pi - 0.1, 5 * np.pi / 4),      # slightly south, across 0/2π: α¹
])
def test_escape_heading_is_the_candidate_closest_to_the_target_bearing(target_bearing, winner):
    psi, _ = avoid(psi_ref=0.0, target_bearing=target_bearing)
    assert psi == pytest.approx(winner, abs=1e-12)


def test_escape_spread_scales_with_clearance():
    psi, _ = avoid(psi_ref=0.0, target_bearing=np.pi / 2, clearance=10.0)      # at d_safety: tangent, α² = π/2
    assert psi == pytest.approx(np.pi / 2, abs=1e-12)
    psi, _ = avoid(psi_ref=0.0, target_bearing=np.pi / 2, clearance=2.0)       # closer: pushed more outward
    assert psi == pytest.approx(np.pi - np.pi / 2 * 0.2, abs=1e-12)


def test_without_a_threat_references_pass_through():
    psi, v = avoid(psi_ref=0.0, target_bearing=np.pi, active=False, is_vehicle=True)
    assert psi == 0.0 and v == 7.0


def test_fixed_obstacle_keeps_the_sca_speed_even_when_turning_back():
    psi, v = avoid(psi_ref=0.0, target_bearing=np.pi, heading=0.0)             # turns to π
    assert psi == pytest.approx(np.pi) and v == 7.0


def test_vehicle_threat_and_turning_back_more_than_ninety_degrees_gives_v_min():
    _, v = avoid(psi_ref=0.0, target_bearing=np.pi, heading=0.0, is_vehicle=True)
    assert v == V_MIN


def test_vehicle_threat_and_small_turn_gives_v_max():
    _, v = avoid(psi_ref=np.pi - 0.2, target_bearing=0.0, heading=np.pi, is_vehicle=True)
    assert v == V_MAX


def test_vehicle_threat_turn_exactly_ninety_degrees_gives_v_max():
    _, v = avoid(psi_ref=np.pi, target_bearing=0.0, heading=np.pi / 2, is_vehicle=True)
    assert v == V_MAX


@pytest.mark.parametrize("heading, expected", [(0.0, V_MIN), (np.pi - 0.5, 7.0)])
def test_obstacle_slowdown_gives_v_min_only_when_turning_back_from_a_fixed_obstacle(heading, expected):
    _, v = avoid(psi_ref=0.0, target_bearing=np.pi, heading=heading, slowdown=True)
    assert v == expected


def no_pairs(rng, shape):
    return np.zeros(shape + (0,)), np.zeros(shape + (0,))


def some_pairs(rng, shape, m=3):
    theta = np.where(rng.random(shape + (m,)) < 0.4, rng.uniform(0, 2 * np.pi, shape + (m,)), np.nan)
    return theta, rng.uniform(0, 10, shape + (m,))


@pytest.mark.parametrize("pairs", [no_pairs, some_pairs])
def test_avoid_over_a_batch_equals_one_at_a_time(pairs):
    rng = np.random.default_rng(2)
    shape = (3, 5)
    p = rng.uniform(-20, 20, shape + (2,))
    t = Threat(rng.random(shape) < 0.7, rng.uniform(-20, 20, shape + (2,)), rng.uniform(-2, 10, shape),
               rng.random(shape) < 0.5, *pairs(rng, shape))
    args = [rng.uniform(0, 2 * np.pi, shape) for _ in range(2)] + [rng.uniform(2, 12, shape),
                                                                   rng.uniform(0, 2 * np.pi, shape)]
    kw = dict(d_safety_m=D_SAFETY, speed_min_m_s=V_MIN, speed_max_m_s=V_MAX)
    psi, v = avoidance.avoid(p, *args, t, **kw)
    for idx in np.ndindex(shape):
        one = avoidance.avoid(p[idx][None], *[a[idx][None] for a in args], Threat(*[f[idx][None] for f in t]), **kw)
        assert (psi[idx], v[idx]) == (one[0][0], one[1][0])


# ---- option obstacle_pairs: Eq. 12 on the two nearest colliding fixed obstacles -----------------------------------

def paired(t):
    """The reported pairs of vehicle 0: {obstacle index: (θ, clearance)}."""
    return {int(k): (float(t.pair_theta_rad[0, k]), float(t.pair_clearance_m[0, k]))
            for k in np.flatnonzero(np.isfinite(t.pair_theta_rad[0]))}


def test_obstacles_too_close_to_the_nearest_to_pass_between_are_reported_with_it():
    t = threat_for([[0.0, 0.0]], obstacles=[[12.0, 0.0], [0.0, 14.0], [-3.0, 14.0], [0.0, 90.0]],
                   radii=[5.0, 5.0, 5.0, 5.0], all_around=True, pair_gap=20.0)   # edges 8.4 and 10.5 m from A
    assert t.center_m[0].tolist() == [12.0, 0.0]
    assert paired(t).keys() == {1, 2}
    assert paired(t)[1] == pytest.approx((1.5 * np.pi, 9.0))                     # θ from C_b to P_i, |P − C_b| − R_b


def test_pairing_is_by_the_gap_between_the_obstacles_edges():
    args = dict(obstacles=[[12.0, 0.0], [-14.0, 0.0]], radii=[5.0, 5.0], all_around=True)   # edges 16 m apart
    assert paired(threat_for([[0.0, 0.0]], pair_gap=20.0, **args)).keys() == {1}
    t = threat_for([[0.0, 0.0]], pair_gap=15.0, **args)
    assert t.active[0] and paired(t) == {}


def test_a_paired_obstacle_is_reported_before_it_collides_and_never_without_a_threat():
    wall = dict(obstacles=[[12.0, 0.0], [12.0, 25.0]], radii=[5.0, 15.0], all_around=True, pair_gap=20.0)
    t = threat_for([[0.0, 0.0]], **wall)            # the second's edge is 17.7 m away, beyond d_safety
    assert paired(t).keys() == {1} and paired(t)[1][1] == pytest.approx(np.hypot(12, 25) - 15)
    assert paired(threat_for([[-30.0, 0.0]], **wall)) == {}          # nothing within d_safety


def test_pairs_are_off_unless_asked_and_never_around_a_vehicle_threat():
    t = threat_for([[0.0, 0.0]], obstacles=[[12.0, 0.0], [0.0, 14.0]], radii=[5.0, 5.0], all_around=True)
    assert t.pair_theta_rad.shape == (1, 0)
    t = threat_for([[0.0, 0.0], [0.0, 8.0]], obstacles=[[14.0, 0.0], [14.0, 12.0]], radii=[5.0, 5.0],
                   vehicle_radius=1.0, pair_gap=20.0)
    assert t.is_vehicle[0] and paired(t) == {}


# Pocket: obstacle A at +x (θ_A = π), obstacle B at +y (θ_B = 3π/2), target just north of east, into the pocket.
POCKET = dict(center=(10.0, 0.0), clearance=5.0)
B = ((0.0, 10.0), 6.0)


def test_without_pairs_the_escape_from_the_nearest_heads_into_the_other():
    psi, _ = avoid(psi_ref=0.1, target_bearing=0.1, **POCKET)
    assert psi == pytest.approx(3 * np.pi / 4)                 # NW: toward B


def test_with_touching_obstacles_the_escape_heads_away_from_both():
    psi, _ = avoid(psi_ref=0.1, target_bearing=0.1, pairs=[B], **POCKET)
    assert psi == pytest.approx(5 * np.pi / 4)                 # SW: out of the pocket


def test_with_touching_obstacles_a_reference_away_from_the_nearest_but_into_the_other_is_replaced():
    psi, _ = avoid(psi_ref=0.6 * np.pi, target_bearing=0.1, pairs=[B], **POCKET)    # NNW, away from A only
    assert np.pi < psi < 1.5 * np.pi
    psi, _ = avoid(psi_ref=1.4 * np.pi, target_bearing=0.1, pairs=[B], **POCKET)    # away from both: kept
    assert psi == pytest.approx(1.4 * np.pi)


def test_a_paired_obstacle_far_beyond_d_safety_offers_its_tangents_not_wrapped_angles():
    # B due north, 41.27 m clear: unclamped, its α would be θ_B ± (2π + 0.2), wrapping to almost θ_B and
    # admissible (258.5°, nearer the target than A's 225°); clamped they are the tangents 0 and π
    psi, _ = avoid(psi_ref=0.1, target_bearing=0.1, pairs=[((0.0, 10.0), 41.27)], **POCKET)
    assert psi == pytest.approx(5 * np.pi / 4)


def test_with_touching_obstacles_obstacles_facing_each_other_keep_the_papers_escape():
    corridor = dict(center=(10.0, 0.0), clearance=5.0)
    assert avoid(psi_ref=0.0, target_bearing=0.3, pairs=[((-10.0, 0.0), 5.0)], **corridor) == avoid(
        psi_ref=0.0, target_bearing=0.3, **corridor)


def test_with_three_touching_obstacles_the_escape_heads_away_from_all():
    # a third obstacle to the north-west narrows the way out A and B leave (SW) to between 231° and 270°
    psi, _ = avoid(psi_ref=0.1, target_bearing=0.1, pairs=[B, ((-10.0, 8.0), 7.0)], **POCKET)
    assert np.degrees(psi) == pytest.approx(321.34 - 63.0, abs=0.1)         # C's α²
    for c in [(10.0, 0.0), (0.0, 10.0), (-10.0, 8.0)]:
        assert abs((psi - np.arctan2(-c[1], -c[0]) + np.pi) % (2 * np.pi) - np.pi) < np.pi / 2
