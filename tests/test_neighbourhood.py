"""Large swarms look at their nearest neighbours only (k-d tree); the setpoints must not change."""
import numpy as np
import pytest

from gcs import guidance
from gcs.guidance import neighbourhood
from gcs.guidance.control import Scheme
from gcs.guidance import Obstacles, Params
from gcs.guidance.model import State


def swarm(n, seed, spread_m):
    rng = np.random.default_rng(seed)
    return State(rng.uniform(0, spread_m, (n, 2)), rng.uniform(0, 2 * np.pi, n), rng.uniform(2, 12, n))


def test_find_keeps_every_vehicle_within_the_radius_even_in_a_dense_cluster():
    rng = np.random.default_rng(1)
    p = np.vstack((rng.uniform(0, 2000, (300, 2)), rng.uniform(0, 40, (40, 2))))  # 40 packed in 40 m
    near = neighbourhood.find(p, radius_m=45.0)
    assert not near.complete and near.index.shape[1] < len(p) - 1
    assert_rows_hold_everything_within(p, near, 45.0)


def assert_rows_hold_everything_within(p, near, radius_m):
    full = neighbourhood.all_pairs(p)
    for i in range(len(p)):
        within = set(np.nonzero(full.distance_m[i] <= radius_m)[0])
        assert within <= set(near.index[i][np.isfinite(near.distance_m[i])])
        assert np.isinf(near.distance_m[i][near.index[i] == i]).all()


def dense_cluster(n=1000, packed=40, seed=11):
    """n vehicles over 3 km, the last ``packed`` of them within 20 m of each other (as around an obstacle)."""
    state = swarm(n, seed, 3000.0)
    rng = np.random.default_rng(seed + 1)
    angle, r = rng.uniform(0, 2 * np.pi, packed), 10.0 * np.sqrt(rng.uniform(0, 1, packed))
    state.position_m[-packed:] = [1500.0, 1500.0] + r[:, None] * np.column_stack((np.cos(angle), np.sin(angle)))
    return state


CASES = {  # state, target, obstacles, the options beyond avoid_distance_m and vehicle_radius_m
    "spread": (lambda: swarm(150, 7, 900.0), [1500.0, 1200.0], ([[400.0, 400.0], [700.0, 200.0]], [60.0, 30.0]),
               {}),
    "dense cluster": (dense_cluster, [4000.0, 3500.0], ([[1500.0, 1540.0], [700.0, 200.0]], [25.0, 30.0]),
                      dict(obstacle_slowdown=True)),
}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("scheme", list(Scheme))
def test_k_nearest_setpoints_equal_all_pairs_setpoints(monkeypatch, scheme, case):
    make, target, (centres, radii), options = CASES[case]
    state, target, obstacles = make(), np.array(target), Obstacles(np.array(centres), np.array(radii))
    params = Params(avoid_distance_m=30.0, vehicle_radius_m=15.0, vehicles_closing_only=True,
                    obstacles_all_around=True, **options)
    topology = guidance.fixed_topology(state.position_m, True)
    fast = guidance.step(state, target, obstacles, params, scheme, topology)
    monkeypatch.setattr(neighbourhood, "ALL_PAIRS_MAX", 10 ** 9)
    exact = guidance.step(state, target, obstacles, params, scheme, topology)
    for got, want in zip(fast, exact):
        np.testing.assert_array_equal(got, want)


def test_a_dense_cluster_widens_only_its_own_rows():
    p = dense_cluster().position_m
    near = neighbourhood.find(p, radius_m=45.0)
    padded = near.index == neighbourhood.NONE
    assert near.index.shape[1] > 40 and padded[:-40].sum(axis=1).min() >= near.index.shape[1] - 13
    assert np.isinf(near.distance_m[padded]).all() and (near.offset_m[padded] == 0.0).all()
    assert_rows_hold_everything_within(p, near, 45.0)


def test_runs_side_by_side_get_a_tree_each_and_the_all_pairs_setpoints(monkeypatch):
    runs = [swarm(300, 7, 1300.0), dense_cluster(300, 30, 5), swarm(300, 8, 200.0)]
    state = State(*(np.stack(a) for a in zip(*runs)))
    target = np.array([[1500.0, 1200.0], [4000.0, 3500.0], [100.0, 900.0]])
    obstacles = Obstacles(np.array([[400.0, 400.0], [1500.0, 1540.0]]), np.array([60.0, 25.0]))
    params = Params(avoid_distance_m=30.0, vehicle_radius_m=15.0, vehicles_closing_only=True,
                    obstacles_all_around=True)
    fast = guidance.step(state, target, obstacles, params, Scheme.FREE_LEADER)
    assert not neighbourhood.find(state.position_m, 45.0).complete
    alone = [guidance.step(State(*(a[r] for a in state)), target[r], obstacles, params, Scheme.FREE_LEADER)
             for r in range(3)]
    monkeypatch.setattr(neighbourhood, "ALL_PAIRS_MAX", 10 ** 9)
    exact = guidance.step(state, target, obstacles, params, Scheme.FREE_LEADER)
    for field, got, want in zip(range(4), fast, exact):
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(got, np.stack([a[field] for a in alone]))


def test_coincident_vehicles_see_each_other_and_never_themselves():
    p = swarm(100, 3, 800.0).position_m
    p[5] = p[6]
    near = neighbourhood.find(p, radius_m=45.0)
    for i, twin in ((5, 6), (6, 5)):
        assert near.distance_m[i][near.index[i] == twin] == 0.0
        assert np.isinf(near.distance_m[i][near.index[i] == i]).all()


def test_front_vehicle_finds_visible_neighbours_beyond_its_nearest_few():
    # A row of 100 vehicles behind one leader-candidate; the target is ahead of the row, and the only
    # vehicles ahead of vehicle 0 are two far ones: not among its 12 nearest, still its N_i.
    row = np.column_stack((np.zeros(100) - np.arange(100) * 3.0 - 50.0, np.arange(100) % 7 * 3.0))
    p = np.vstack(([[0.0, 0.0]], row, [[400.0, 0.0], [420.0, 30.0]]))
    state = State(p, np.zeros(len(p)), np.full(len(p), 5.0))
    nb = guidance.neighbours_used(Scheme.FREE_LEADER, p, np.array([1000.0, 0.0]) - p,
                                  neighbourhood.find(p, 45.0), None)
    np.testing.assert_array_equal(nb[0], [101, 102])
    assert guidance.step(state, np.array([1000.0, 0.0]), Obstacles(np.zeros((0, 2)), np.zeros(0)), Params(),
                         Scheme.FREE_LEADER).leader.sum() == 1          # only vehicle 102 leads
