"""SAA (Sec. 4.1, Eq. 4–5): the visible half-plane toward the target, and the two nearest of it."""
import numpy as np
import pytest

from gcs.guidance import awareness, neighbourhood
from gcs.guidance.angles import wrap_2pi, wrap_pi

NONE = awareness.NONE


def scene(points, target):
    p = np.asarray(points, dtype=float)
    near = neighbourhood.all_pairs(p)                        # a vehicle's own entry: distance +inf
    return p, near.offset_m, np.asarray(target, dtype=float) - p, near.distance_m


@pytest.mark.parametrize("other, seen", [
    ((1.0, 5.0), True),      # just ahead of the perpendicular toward the target
    ((-1.0, 5.0), False),    # just behind it
    ((0.0, 5.0), True),      # exactly +90°: |Δθ| ≤ π/2 counts
    ((0.0, -5.0), True),     # exactly −90°
    ((-5.0, 0.0), False),    # straight behind
])
def test_visible_is_the_closed_half_plane_toward_the_target(other, seen):
    _, offsets, to_target, _ = scene([(0.0, 0.0), other], (100.0, 0.0))
    assert awareness.visible(offsets, to_target)[0, 1] == seen


def test_visible_agrees_with_the_angle_test_of_eq_4():
    rng = np.random.default_rng(11)
    p, offsets, to_target, _ = scene(rng.uniform(-100, 100, (40, 2)), rng.uniform(-300, 300, 2))
    theta_if = wrap_2pi(np.arctan2(to_target[:, 1], to_target[:, 0]))
    theta_ij = wrap_2pi(np.arctan2(offsets[..., 1], offsets[..., 0]))
    delta = np.abs(wrap_pi(theta_if[:, None] - theta_ij))
    clear = (np.abs(delta - np.pi / 2) > 1e-6) & ~np.eye(40, dtype=bool)   # off the boundary, other vehicles
    expected = delta <= np.pi / 2
    got = awareness.visible(offsets, to_target)
    assert clear.sum() > 1500 and 0 < expected.sum() < expected.size
    np.testing.assert_array_equal(got[clear], expected[clear])


def test_self_is_never_chosen_even_when_another_vehicle_coincides():
    p, offsets, to_target, distance = scene([(0.0, 0.0), (0.0, 0.0), (200.0, 0.0)], (100.0, 0.0))
    seen = awareness.visible(offsets, to_target)
    nb = awareness.two_nearest(distance, seen)
    np.testing.assert_array_equal(nb[0], [1, 2])
    np.testing.assert_array_equal(nb[1], [0, 2])


def test_two_nearest_puts_the_nearer_first():
    distance = np.array([[0.0, 5.0, 3.0, 9.0, 4.0]] * 5)
    allowed = ~np.eye(5, dtype=bool)
    nb = awareness.two_nearest(distance, allowed)
    np.testing.assert_array_equal(nb[0], [2, 4])


def test_two_nearest_skips_disallowed_vehicles():
    distance = np.array([[0.0, 5.0, 3.0, 9.0, 4.0]] * 5)
    allowed = np.zeros((5, 5), dtype=bool)
    allowed[0, [1, 3]] = True
    np.testing.assert_array_equal(awareness.two_nearest(distance, allowed)[0], [1, 3])


def test_fewer_than_two_candidates_leave_empty_slots():
    distance = np.array([[0.0, 7.0, 2.0], [7.0, 0.0, 1.0], [2.0, 1.0, 0.0]])
    allowed = np.zeros((3, 3), dtype=bool)
    allowed[0, 1] = True                                   # one candidate
    allowed[2, 0] = True                                   # one candidate, vehicle 1 (row 1) has none
    nb = awareness.two_nearest(distance, allowed)
    np.testing.assert_array_equal(nb, [[1, NONE], [NONE, NONE], [0, NONE]])


def test_a_single_vehicle_has_no_neighbours():
    np.testing.assert_array_equal(awareness.two_nearest(np.zeros((1, 1)), np.zeros((1, 1), bool)), [[NONE, NONE]])


def test_two_nearest_over_a_batch_equals_one_run_at_a_time():
    rng = np.random.default_rng(5)
    p = rng.uniform(-100, 100, (3, 8, 2))
    near = neighbourhood.all_pairs(p)
    offsets, distance = near.offset_m, near.distance_m
    to_target = rng.uniform(-200, 200, (3, 1, 2)) - p
    seen = awareness.visible(offsets, to_target)
    batch = awareness.two_nearest(distance, seen)
    for r in range(3):
        np.testing.assert_array_equal(batch[r], awareness.two_nearest(distance[r], awareness.visible(offsets[r],
                                                                                                     to_target[r])))
        for i in range(8):                                 # brute force: sorted visible distances
            order = [j for j in np.argsort(distance[r, i]) if seen[r, i, j] and j != i][:2]
            np.testing.assert_array_equal(batch[r, i], order + [NONE] * (2 - len(order)))
