"""Large swarms look at their nearest neighbours only (k-d tree); the setpoints must not change."""
import numpy as np
import pytest

from gcs import guidance, neighbourhood
from gcs.control import Scheme
from gcs.guidance import Obstacles, Params
from gcs.model import State


def swarm(n, seed, spread_m):
    rng = np.random.default_rng(seed)
    return State(rng.uniform(0, spread_m, (n, 2)), rng.uniform(0, 2 * np.pi, n), rng.uniform(2, 12, n))


def test_find_keeps_every_vehicle_within_the_radius_even_in_a_dense_cluster():
    rng = np.random.default_rng(1)
    p = np.vstack((rng.uniform(0, 2000, (300, 2)), rng.uniform(0, 40, (40, 2))))  # 40 packed in 40 m
    near = neighbourhood.find(p, radius_m=45.0)
    assert not near.complete and near.index.shape[1] < len(p) - 1
    full = neighbourhood.all_pairs(p)
    for i in range(len(p)):
        within = set(np.nonzero(full.distance_m[i] <= 45.0)[0])
        assert within <= set(near.index[i][np.isfinite(near.distance_m[i])])
        assert np.isinf(near.distance_m[i][near.index[i] == i]).all()


@pytest.mark.parametrize("scheme", list(Scheme))
def test_k_nearest_setpoints_equal_all_pairs_setpoints(monkeypatch, scheme):
    state = swarm(150, 7, 900.0)
    target = np.array([1500.0, 1200.0])
    obstacles = Obstacles(np.array([[400.0, 400.0], [700.0, 200.0]]), np.array([60.0, 30.0]))
    params = Params(avoid_distance_m=30.0, vehicle_radius_m=15.0, vehicles_closing_only=True,
                    obstacles_all_around=True)
    topology = guidance.fixed_topology(state.position_m, True)
    fast = guidance.step(state, target, obstacles, params, scheme, topology)
    monkeypatch.setattr(neighbourhood, "ALL_PAIRS_MAX", 10 ** 9)
    exact = guidance.step(state, target, obstacles, params, scheme, topology)
    for got, want in zip(fast, exact):
        np.testing.assert_array_equal(got, want)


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
