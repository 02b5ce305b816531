"""TFA (Sec. 3, Alg. 1, Eq. 2–3) and the fictitious second point of a one-neighbour vehicle."""
import numpy as np
import pytest

from gcs.guidance import tfa

D_BAR = 50.0


def cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def side_of_base(p_k, p_j, p):
    """> 0 when p lies to the left of the directed base P_k → P_j."""
    return np.sign(cross(p_j - p_k, p - p_k))


@pytest.mark.parametrize("p_i, apex", [((3.0, 30.0), (0.0, np.sqrt(50.0**2 - 20.0**2))),     # left of k→j
                                       ((3.0, -30.0), (0.0, -np.sqrt(50.0**2 - 20.0**2)))])  # right of k→j
def test_apex_is_on_the_side_of_the_base_where_the_vehicle_is(p_i, apex):
    p_k, p_j = np.array([-20.0, 0.0]), np.array([20.0, 0.0])
    got = tfa.desired_position(np.array(p_i), p_j, p_k, D_BAR)
    np.testing.assert_allclose(got, apex, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_random_apexes_have_legs_d_bar_and_lie_on_the_vehicle_side(seed):
    rng = np.random.default_rng(seed)
    n = 200
    p_j = rng.uniform(-30, 30, (n, 2))
    base = rng.uniform(5, 2 * D_BAR - 1, n)
    ang = rng.uniform(0, 2 * np.pi, n)
    p_k = p_j + base[:, None] * np.stack((np.cos(ang), np.sin(ang)), -1)
    # P_i off the base line on a random side, all edges ≤ 2d̄
    m = 0.5 * (p_j + p_k)
    normal = np.stack((-np.sin(ang), np.cos(ang)), -1) * rng.choice([-1.0, 1.0], n)[:, None]
    p_i = m + normal * rng.uniform(1, 20, n)[:, None] + (p_k - p_j) * rng.uniform(-0.3, 0.3, n)[:, None]
    edges = np.stack([np.linalg.norm(a - b, axis=-1) for a, b in ((p_i, p_j), (p_i, p_k), (p_j, p_k))])
    assert (edges <= 2 * D_BAR).all()
    got = tfa.desired_position(p_i, p_j, p_k, D_BAR)
    np.testing.assert_allclose(np.linalg.norm(got - p_j, axis=-1), D_BAR, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(got - p_k, axis=-1), D_BAR, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(side_of_base(p_k, p_j, got), side_of_base(p_k, p_j, p_i))


def test_base_exactly_two_d_bar_is_still_a_triangle_with_apex_at_the_midpoint():
    p_i, p_j, p_k = np.array([0.0, 10.0]), np.array([50.0, 0.0]), np.array([-50.0, 0.0])
    np.testing.assert_allclose(tfa.desired_position(p_i, p_j, p_k, D_BAR), [0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("edge, p_i, p_j, p_k", [
    ("jk", (0.0, 10.0), (50.5, 0.0), (-50.6, 0.0)),
    ("ik", (0.0, 0.0), (50.0, 10.0), (100.5, 0.0)),
    ("ij", (0.0, 0.0), (100.5, 0.0), (50.0, 10.0)),
])
def test_centroid_when_one_edge_exceeds_two_d_bar(edge, p_i, p_j, p_k):
    p_i, p_j, p_k = map(np.array, (p_i, p_j, p_k))
    lengths = {"ij": np.linalg.norm(p_i - p_j), "ik": np.linalg.norm(p_i - p_k), "jk": np.linalg.norm(p_j - p_k)}
    assert [name for name, length in lengths.items() if length > 2 * D_BAR] == [edge]
    np.testing.assert_allclose(tfa.desired_position(p_i, p_j, p_k, D_BAR), (p_i + p_j + p_k) / 3, atol=1e-12)


@pytest.mark.parametrize("psi, expected", [(0.0, (0.0, 5.0)), (np.pi / 2, (-5.0, 0.0)),
                                           (np.pi, (0.0, -5.0)), (3 * np.pi / 2, (5.0, 0.0))])
def test_fictitious_point_is_neighbour_distance_to_the_left_of_heading(psi, expected):
    got = tfa.fictitious_point(np.array([0.0, 0.0]), np.array([3.0, 4.0]), np.float64(psi))
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_random_fictitious_points_are_left_perpendicular_at_neighbour_distance():
    rng = np.random.default_rng(7)
    p_i, p_j = rng.uniform(-100, 100, (2, 300, 2))
    psi = rng.uniform(0, 2 * np.pi, 300)
    got = tfa.fictitious_point(p_i, p_j, psi)
    heading = np.stack((np.cos(psi), np.sin(psi)), -1)
    offset = got - p_i
    np.testing.assert_allclose(np.linalg.norm(offset, axis=-1), np.linalg.norm(p_i - p_j, axis=-1), atol=1e-9)
    np.testing.assert_allclose((offset * heading).sum(-1), 0.0, atol=1e-9)
    assert (cross(heading, offset) > 0).all()


def test_batched_calls_equal_one_at_a_time():
    rng = np.random.default_rng(3)
    p_i, p_j, p_k = rng.uniform(-90, 90, (3, 4, 6, 2))      # leading batch (4, 6); some edges > 2d̄
    psi = rng.uniform(0, 2 * np.pi, (4, 6))
    batch_desired = tfa.desired_position(p_i, p_j, p_k, D_BAR)
    batch_fict = tfa.fictitious_point(p_i, p_j, psi)
    centroid = np.isclose(batch_desired, (p_i + p_j + p_k) / 3).all(-1)
    assert centroid.any() and not centroid.all()             # both branches exercised
    for idx in np.ndindex(4, 6):
        np.testing.assert_array_equal(batch_desired[idx], tfa.desired_position(p_i[idx], p_j[idx], p_k[idx], D_BAR))
        np.testing.assert_array_equal(batch_fict[idx], tfa.fictitious_point(p_i[idx], p_j[idx], psi[idx]))


def test_one_far_neighbour_abeam_is_gathered_with_only_under_the_named_departure():
    """A follower 1,000 m from its one neighbour, which lies abeam on its right: the fictitious point (as far to
    its left) makes Eq. 3's centroid the follower itself, so it flies round the neighbour at that range (a plane
    cannot stop); with single_neighbour_midpoint it heads for the midpoint of the two."""
    p_i, p_j, psi = np.array([0.0, 0.0]), np.array([0.0, -1000.0]), 0.0          # heading east, neighbour south
    p_k = tfa.fictitious_point(p_i, p_j, psi)
    np.testing.assert_allclose(tfa.desired_position(p_i, p_j, p_k, D_BAR), p_i, atol=1e-9)      # as written
    np.testing.assert_allclose(tfa.desired_position(p_i, p_j, p_k, D_BAR, fictitious=True), (0.0, -500.0))
    near = np.array([60.0, 0.0])                          # ahead, within 2 d̄ of the fictitious point: the apex
    p_k = tfa.fictitious_point(p_i, near, psi)
    np.testing.assert_array_equal(tfa.desired_position(p_i, near, p_k, D_BAR, fictitious=True),
                                  tfa.desired_position(p_i, near, p_k, D_BAR))
