"""Sec. 6 indices: Eq. 16-19 and the packing density of paper-notes."""
import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from gcs.study import metrics


@pytest.mark.parametrize("n", [3, 4, 7, 20])
def test_vectorised_hull_matches_qhull(n):
    p = np.random.default_rng(n).uniform(-500, 500, (300, n, 2))
    area, perimeter = metrics.hull_area_perimeter(p)
    hulls = [ConvexHull(q) for q in p]
    np.testing.assert_allclose(area, [h.volume for h in hulls], rtol=1e-12)
    np.testing.assert_allclose(perimeter, [h.area for h in hulls], rtol=1e-12)


def test_degenerate_hulls_are_segments_or_points():
    line = np.zeros((1, 5, 2))
    line[0, :, 0] = [3.0, 0.0, 4.0, 1.0, 2.0]
    assert metrics.hull_area_perimeter(line) == (pytest.approx([0.0]), pytest.approx([8.0]))
    assert metrics.hull_area_perimeter(np.zeros((1, 4, 2))) == (pytest.approx([0.0]), pytest.approx([0.0]))
    assert metrics.hull_area_perimeter(np.array([[[0.0, 0.0], [3.0, 4.0]]]))[1] == pytest.approx([10.0])


def test_packing_density_of_a_large_hexagonal_mesh_tends_to_pi_over_sqrt12():
    d = 50.0
    side = 40
    i, j = np.divmod(np.arange(side * side), side)
    mesh = np.column_stack((j * d + (i % 2) * d / 2, i * d * math.sqrt(3) / 2))[None]
    density = metrics.packing_density(mesh, d)[0]
    assert 0.85 < density < math.pi / math.sqrt(12)
    assert metrics.packing_density(mesh[:, :9], d)[0] < density          # edges weigh more when small


def test_d_mean_averages_the_neighbour_arcs_of_eq_16():
    p = np.array([[[0.0, 0.0], [30.0, 0.0], [0.0, 40.0]]])
    nb = np.array([[[1, 2], [0, -1], [-1, -1]]])                       # arcs 0-1, 0-2, 1-0
    assert metrics.d_mean(p, nb)[0] == pytest.approx((30 + 40 + 30) / 3)
    assert np.isnan(metrics.d_mean(p, np.full((1, 3, 2), -1))[0])


def test_pair_extremes_are_min_and_max_over_all_pairs():
    p = np.array([[[0.0, 0.0], [3.0, 4.0], [0.0, 100.0]]])
    d_min, d_max = metrics.pair_extremes(p)
    assert (d_min[0], d_max[0]) == (pytest.approx(5.0), pytest.approx(100.0))


def test_subswarms_counts_groups_farther_than_the_link():
    p = np.array([[0.0, 0.0], [60.0, 0.0], [500.0, 0.0], [560.0, 0.0], [2000.0, 0.0]])
    assert metrics.subswarms(p, 100.0) == 3


def test_pair_extremes_of_a_large_swarm_match_all_pairs():
    p = np.random.default_rng(3).uniform(0, 3000, (4, 300, 2))
    d = np.linalg.norm(p[:, None] - p[:, :, None], axis=-1) + np.eye(300) * 1e9
    d_min, d_max = metrics.pair_extremes(p)
    np.testing.assert_allclose(d_min, d.min(axis=(1, 2)))
    np.testing.assert_allclose(d_max, np.where(d < 1e8, d, 0).max(axis=(1, 2)))
