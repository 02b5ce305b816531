"""guidance.step composing SAA → TFA → SCA → CAA: scheme semantics, symmetries of the scene, no NaN."""
import numpy as np
import pytest

from gcs.guidance import avoidance, tfa, neighbourhood
from gcs import guidance
from gcs.guidance.awareness import NONE
from gcs.guidance.control import Scheme
from gcs.guidance import Obstacles, Params
from gcs.guidance.model import State

NO_OBSTACLES = Obstacles(np.zeros((0, 2)), np.zeros(0))
TOL = 1e-9


def angle_diff(a, b):
    return np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))


def random_scene(seed, n=7):
    """Vehicles in a 160 m box (some pairs closer than d_safety + R̄), a far target, obstacles near vehicles."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-80, 80, (n, 2))
    state = State(p, rng.uniform(0, 2 * np.pi, n), rng.uniform(2, 12, n))
    a = rng.uniform(0, 2 * np.pi)
    target = 400.0 * np.array([np.cos(a), np.sin(a)])
    near = p[rng.choice(n, 3, replace=False)]
    centres = near + rng.uniform(-14, 14, (3, 2))
    radii = rng.uniform(3, 8, 3)
    keep = np.linalg.norm(centres[:, None] - p[None], axis=-1).min(axis=1) > radii + 0.5   # no one inside
    return state, target, Obstacles(centres[keep], radii[keep])


CASES = [(Scheme.FIXED_LEADER, False), (Scheme.FIXED_LEADER, True), (Scheme.FREE_LEADER, False),
         (Scheme.NO_LEADER, False)]
CASE_IDS = ["fixed", "fixed-two-neighbours", "free-leader", "no-leader"]
PARAMS = [Params(), Params(obstacles_all_around=True, obstacle_slowdown=True), Params(safety_filter=True)]


def run(state, target, obstacles, params, scheme, two_neighbours, topology=None):
    if scheme is Scheme.FIXED_LEADER and topology is None:
        topology = guidance.fixed_topology(state.position_m, two_neighbours)
    return guidance.step(state, target, obstacles, params, scheme, topology), topology


def assert_same(a, b):
    np.testing.assert_allclose(angle_diff(a.heading_rad, b.heading_rad), 0.0, atol=TOL)
    np.testing.assert_allclose(a.speed_m_s, b.speed_m_s, rtol=0, atol=TOL)
    np.testing.assert_array_equal(a.neighbors, b.neighbors)
    np.testing.assert_array_equal(a.leader, b.leader)


def rotate(xy, phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.asarray(xy) @ np.array([[c, s], [-s, c]])


# ---- the scenes exercise what the symmetries are meant to check -------------------------------------------------

def test_random_scenes_contain_vehicle_and_obstacle_threats():
    kinds = set()
    for seed in range(6):
        state, target, obstacles = random_scene(seed)
        p = state.position_m
        t = avoidance.nearest_threat(p, target - p, neighbourhood.all_pairs(p), *obstacles, np.full(len(p), 5.0), 10.0)
        kinds |= {("vehicle" if v else "obstacle") for a, v in zip(t.active, t.is_vehicle) if a}
    assert kinds == {"vehicle", "obstacle"}


# ---- invariances ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("params", PARAMS, ids=["as-written", "options-on", "safety-filter"])
@pytest.mark.parametrize("scheme, two", CASES, ids=CASE_IDS)
@pytest.mark.parametrize("seed", range(6))
def test_permuting_vehicle_ids_permutes_setpoints_and_neighbours(seed, scheme, two, params):
    state, target, obstacles = random_scene(seed)
    base, topology = run(state, target, obstacles, params, scheme, two)
    perm = np.random.default_rng(100 + seed).permutation(len(state.heading_rad))
    inverse = np.argsort(perm)
    relabel = lambda idx: np.where(idx == NONE, NONE, inverse[np.maximum(idx, 0)])   # old id → new id
    moved = State(state.position_m[perm], state.heading_rad[perm], state.speed_m_s[perm])
    new_topology = None if topology is None else relabel(topology[perm])
    got, _ = run(moved, target, obstacles, params, scheme, two, new_topology)
    expected = guidance.Setpoints(base.heading_rad[perm], base.speed_m_s[perm], relabel(base.neighbors[perm]),
                                  base.leader[perm])
    assert_same(got, expected)


@pytest.mark.parametrize("params", PARAMS, ids=["as-written", "options-on", "safety-filter"])
@pytest.mark.parametrize("scheme, two", CASES, ids=CASE_IDS)
@pytest.mark.parametrize("seed", range(6))
def test_translating_the_scene_leaves_setpoints_unchanged(seed, scheme, two, params):
    state, target, obstacles = random_scene(seed)
    base, topology = run(state, target, obstacles, params, scheme, two)
    shift = np.array([123.25, -56.5])
    moved = State(state.position_m + shift, state.heading_rad, state.speed_m_s)
    got, _ = run(moved, target + shift, Obstacles(obstacles.center_m + shift, obstacles.radius_m), params, scheme,
                 two, topology)
    assert_same(got, base)


@pytest.mark.parametrize("params", PARAMS, ids=["as-written", "options-on", "safety-filter"])
@pytest.mark.parametrize("scheme, two", CASES, ids=CASE_IDS)
@pytest.mark.parametrize("seed", range(6))
def test_rotating_the_scene_rotates_headings_and_keeps_speeds(seed, scheme, two, params):
    state, target, obstacles = random_scene(seed)
    base, topology = run(state, target, obstacles, params, scheme, two)
    phi = np.random.default_rng(200 + seed).uniform(0.2, 2 * np.pi - 0.2)
    moved = State(rotate(state.position_m, phi), np.mod(state.heading_rad + phi, 2 * np.pi), state.speed_m_s)
    got, _ = run(moved, rotate(target, phi), Obstacles(rotate(obstacles.center_m, phi), obstacles.radius_m),
                 params, scheme, two, topology)
    assert ((got.heading_rad >= 0) & (got.heading_rad < 2 * np.pi)).all()
    np.testing.assert_allclose(angle_diff(got.heading_rad, base.heading_rad + phi), 0.0, atol=TOL)
    np.testing.assert_allclose(got.speed_m_s, base.speed_m_s, rtol=0, atol=TOL)
    np.testing.assert_array_equal(got.neighbors, base.neighbors)


@pytest.mark.parametrize("scheme, two", CASES, ids=CASE_IDS)
def test_runs_side_by_side_equal_runs_one_at_a_time(scheme, two):
    scenes = [random_scene(seed) for seed in range(3)]
    state = State(*[np.stack([s[0][f] for s in scenes]) for f in range(3)])
    target = np.stack([s[1] for s in scenes])
    obstacles = Obstacles(np.array([[10.0, 20.0], [-30.0, 5.0]]), np.array([6.0, 4.0]))
    batch, _ = run(state, target, obstacles, Params(), scheme, two)
    for r, (s, t, _) in enumerate(scenes):
        one, _ = run(s, t, obstacles, Params(), scheme, two)
        assert_same(guidance.Setpoints(*[f[r] for f in batch[:4]]), one)


# ---- scheme semantics (Sec. 5) ----------------------------------------------------------------------------------

def test_fixed_topology_vehicle_one_leads_two_follows_one_others_two_nearest_earlier():
    p = np.array([[0.0, 0.0], [40.0, 0.0], [0.0, 45.0], [100.0, 0.0], [45.0, 44.0]])
    np.testing.assert_array_equal(guidance.fixed_topology(p), [[NONE, NONE], [0, NONE], [0, 1], [1, 0], [1, 2]])


def test_fixed_topology_two_neighbours_gives_vehicle_two_vehicle_one_and_its_nearest_other():
    p = np.array([[0.0, 0.0], [40.0, 0.0], [0.0, 45.0], [100.0, 0.0], [45.0, 20.0]])
    topo = guidance.fixed_topology(p, two_neighbours=True)
    np.testing.assert_array_equal(topo[:2], [[NONE, NONE], [0, 4]])


def test_fixed_scheme_needs_a_topology():
    state, target, obstacles = random_scene(0)
    with pytest.raises(ValueError):
        guidance.step(state, target, obstacles, Params(), Scheme.FIXED_LEADER)


def spread_state(p, heading):
    p = np.asarray(p, float)
    return State(p, np.full(len(p), heading), np.full(len(p), 5.0))


def bearing(a, b):
    return np.mod(np.arctan2(b[1] - a[1], b[0] - a[0]), 2 * np.pi)


def test_fixed_leader_flies_to_the_target_and_followers_to_their_tfa_point_only():
    state = spread_state([[0.0, 0.0], [-30.0, -20.0], [-45.0, 25.0]], 0.0)   # no one within d_safety + R̄
    target = np.array([500.0, 100.0])
    topology = np.array([[NONE, NONE], [0, NONE], [0, 1]])
    sp = guidance.step(state, target, NO_OBSTACLES, Params(), Scheme.FIXED_LEADER, topology)
    p = state.position_m
    assert sp.leader.tolist() == [True, False, False]
    assert sp.heading_rad[0] == pytest.approx(bearing(p[0], target), abs=1e-12) and sp.speed_m_s[0] == 5.0
    # vehicle 3: assigned {1, 2}, vehicle 2 is nearer so it is P_j; P̂ ahead → heading to P̂ alone (k_Target = 0)
    np.testing.assert_array_equal(sp.neighbors[2], [1, 0])
    desired = tfa.desired_position(p[2], p[1], p[0], 50.0)
    assert abs(angle_diff(bearing(p[2], desired), 0.0)) < np.pi / 2
    assert sp.heading_rad[2] == pytest.approx(bearing(p[2], desired), abs=1e-12)
    assert sp.speed_m_s[2] == 12.0                                       # |P̂ − P|/(2Δt) clipped
    # vehicle 2: one neighbour, fictitious second point; its P̂ is behind → target bearing at V_min (Eq. 8, 9)
    desired = tfa.desired_position(p[1], p[0], tfa.fictitious_point(p[1], p[0], 0.0), 50.0)
    assert abs(angle_diff(bearing(p[1], desired), 0.0)) > np.pi / 2
    assert sp.heading_rad[1] == pytest.approx(bearing(p[1], target), abs=1e-12) and sp.speed_m_s[1] == 2.0


def test_free_leader_vehicle_with_no_one_toward_the_target_leads():
    state = spread_state([[0.0, 0.0], [-40.0, -30.0], [-40.0, 30.0]], 0.0)
    sp = guidance.step(state, np.array([500.0, 0.0]), NO_OBSTACLES, Params(), Scheme.FREE_LEADER)
    assert sp.leader.tolist() == [True, False, False]
    np.testing.assert_array_equal(sp.neighbors[0], [NONE, NONE])
    np.testing.assert_array_equal(sp.neighbors[1], [0, 2])        # 2 is abeam of 1 w.r.t. the target: visible
    assert sp.heading_rad[0] == 0.0 and sp.speed_m_s[0] == 5.0


def test_no_leader_neighbours_include_vehicles_behind():
    state = spread_state([[0.0, 0.0], [-40.0, -30.0], [-40.0, 30.0]], 0.0)
    sp = guidance.step(state, np.array([500.0, 0.0]), NO_OBSTACLES, Params(), Scheme.NO_LEADER)
    assert not sp.leader.any()
    np.testing.assert_array_equal(sp.neighbors[0], [1, 2])


@pytest.mark.parametrize("scheme", list(Scheme))
def test_self_is_never_a_neighbour(scheme):
    for seed in range(4):
        state, target, obstacles = random_scene(seed, n=9)
        sp, _ = run(state, target, obstacles, Params(), scheme, False)
        assert not (sp.neighbors == np.arange(9)[:, None]).any()


def test_vehicle_radius_override_widens_the_keep_out_circle():
    state = spread_state([[0.0, 0.0], [20.0, -1.0]], np.pi / 2)       # vehicle 1 just behind: 0 leads north
    target = np.array([0.0, 500.0])
    plain = guidance.step(state, target, NO_OBSTACLES, Params(), Scheme.FREE_LEADER)
    wide = guidance.step(state, target, NO_OBSTACLES, Params(), Scheme.FREE_LEADER,
                         vehicle_radius_m=np.array([5.0, 15.0]))
    assert plain.leader[0] and plain.speed_m_s[0] == 5.0              # |P_0 − P_1| − 5 > d_safety: V_r
    assert wide.heading_rad[0] == pytest.approx(np.pi / 2) and wide.speed_m_s[0] == 12.0   # Eq. 13: V_max


def test_avoid_distance_replaces_d_safety_in_the_collision_test():
    state = spread_state([[0.0, 0.0]], np.pi / 2)
    obstacles = Obstacles(np.array([[20.0, 0.0]]), np.array([5.0]))        # clearance 15
    target = np.array([500.0, 10.0])
    assert guidance.step(state, target, obstacles, Params(), Scheme.FREE_LEADER).heading_rad[0] == \
        pytest.approx(np.arctan2(10.0, 500.0), abs=1e-12)
    sp = guidance.step(state, target, obstacles, Params(avoid_distance_m=20.0), Scheme.FREE_LEADER)
    assert sp.heading_rad[0] == pytest.approx(np.pi - 0.75 * np.pi / 2, abs=1e-12)   # α² of the wider test


# ---- no NaN ------------------------------------------------------------------------------------------------------

DEGENERATE = {
    "coincident-pair": [[0.0, 0.0], [0.0, 0.0], [30.0, 10.0], [-20.0, 35.0]],
    "all-coincident": [[5.0, 5.0]] * 4,
    "one-at-target": [[200.0, 100.0], [160.0, 100.0], [0.0, 0.0]],
    "all-at-target": [[200.0, 100.0]] * 3,
    "at-obstacle-centre": [[-50.0, 0.0], [0.0, 0.0], [30.0, 0.0]],
    "single": [[0.0, 0.0]],
    "pair": [[0.0, 0.0], [10.0, 0.0]],
    "pair-coincident-at-target": [[200.0, 100.0]] * 2,
}


@pytest.mark.parametrize("scheme", list(Scheme))
@pytest.mark.parametrize("name", DEGENERATE)
def test_degenerate_scenes_give_finite_setpoints(name, scheme):
    p = np.array(DEGENERATE[name])
    n = len(p)
    state = State(p, np.linspace(0.0, 3.0, n), np.full(n, 5.0))
    obstacles = Obstacles(np.array([[0.0, 0.0]]), np.array([4.0]))
    params = Params()
    topology = guidance.fixed_topology(p) if scheme is Scheme.FIXED_LEADER else None
    sp = guidance.step(state, np.array([200.0, 100.0]), obstacles, params, scheme, topology)
    assert np.isfinite(sp.heading_rad).all() and np.isfinite(sp.speed_m_s).all()
    assert ((sp.heading_rad >= 0) & (sp.heading_rad <= 2 * np.pi)).all()
    assert ((sp.speed_m_s >= params.speed_min_m_s) & (sp.speed_m_s <= params.speed_max_m_s)).all()
    assert sp.neighbors.shape == (n, 2)


def test_setpoint_heading_stays_below_two_pi_for_a_target_just_clockwise_of_east():
    state = spread_state([[0.0, 0.0]], 0.0)
    sp = guidance.step(state, np.array([100.0, -1e-15]), NO_OBSTACLES, Params(), Scheme.FREE_LEADER)
    assert 0.0 <= sp.heading_rad[0] < 2 * np.pi
