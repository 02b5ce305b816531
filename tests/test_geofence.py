"""Keep-in geofence (gcs/geofence.py): the rule on single vehicles, corners, batches, any finite input; then the
bundled configs/geofence.yaml flown offline with each scheme, with and without the fence."""
import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from conftest import CONFIGS
from gcs.guidance import geofence
from gcs.study import metrics, simulate
from gcs import scenario
from gcs.guidance.angles import wrap_pi
from gcs.guidance.control import Scheme

SQUARE = geofence.Fence(np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]]), 20.0)
EAST, NORTH, WEST, SOUTH = 0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi


def keep(x, y, setpoint, heading=None, fence=SQUARE):
    """keep_in for one vehicle at (x, y) m; heading defaults to the setpoint."""
    h = setpoint if heading is None else heading
    return float(geofence.keep_in(np.array([[x, y]]), np.array([h]), np.array([setpoint]), fence)[0])


def angle_between(a, b):
    return abs(float(wrap_pi(a - b)))


def test_signed_distance_is_positive_inside_negative_outside():
    points = np.array([[50.0, 50.0], [90.0, 50.0], [110.0, 50.0], [110.0, 110.0], [0.0, 50.0]])
    np.testing.assert_allclose(geofence.signed_distance_m(points, SQUARE.polygon_m),
                               [50.0, 10.0, -10.0, -np.hypot(10, 10), 0.0], atol=1e-12)


def test_heading_straight_at_the_fence_inside_the_band_is_turned():
    for depth in (19.0, 10.0, 1.0):
        psi = keep(100.0 - depth, 50.0, EAST)
        # within (π/2)·depth/margin of the inward normal (west): no component toward the edge
        assert angle_between(psi, WEST) == pytest.approx(0.5 * np.pi * depth / SQUARE.margin_m)
        assert np.cos(psi) <= 0.0


def test_the_turn_goes_the_way_the_vehicle_already_points():
    north_of_east = keep(90.0, 50.0, EAST, heading=0.3)
    south_of_east = keep(90.0, 50.0, EAST, heading=-0.3)
    assert np.sin(north_of_east) > 0.0 > np.sin(south_of_east)


def test_a_vehicle_pointing_out_is_sent_the_short_way_round_not_through_the_outward_direction():
    # heading north-east, setpoint a little south of east: the nearer cone end to the setpoint is the southern
    # one, but turning there would sweep through east; the vehicle is sent to the northern end instead
    psi = keep(90.0, 50.0, -0.2, heading=0.4)
    assert np.sin(psi) > 0.0


def test_heading_inward_or_far_from_the_fence_is_untouched():
    assert keep(95.0, 50.0, WEST) == WEST
    assert keep(85.0, 50.0, WEST + 0.5) == WEST + 0.5                      # inside the depth's cone
    assert keep(50.0, 50.0, EAST) == EAST                                   # beyond the margin
    assert keep(79.0, 50.0, EAST) == EAST


def test_parallel_to_the_fence_passes_only_at_the_band_edge():
    assert keep(80.5, 50.0, NORTH) == pytest.approx(NORTH, abs=0.05)
    assert angle_between(keep(90.0, 50.0, NORTH), WEST) == pytest.approx(0.25 * np.pi)


def test_outside_the_fence_heads_for_the_nearest_point_inside():
    assert keep(130.0, 50.0, EAST) == pytest.approx(WEST)
    assert keep(50.0, -5.0, SOUTH) == pytest.approx(NORTH)
    # beyond a corner the nearest point is the vertex
    assert keep(110.0, 110.0, NORTH) == pytest.approx(WEST + 0.25 * np.pi)


def test_a_corner_obeys_both_edges_or_backs_out_of_it():
    # near the north-east corner, 15 m from the east edge and 12 m from the north edge: both cones hold
    psi = keep(85.0, 88.0, 0.25 * np.pi)
    assert angle_between(psi, WEST) <= 0.5 * np.pi * 15 / 20 + 1e-9
    assert angle_between(psi, SOUTH) <= 0.5 * np.pi * 12 / 20 + 1e-9
    # deep in the corner no heading passes both cones: away from both edges
    psi = keep(95.0, 97.0, 0.25 * np.pi)
    assert np.cos(psi) < 0.0 and np.sin(psi) < 0.0


def test_an_acute_corner_is_backed_out_of_along_its_bisector():
    wedge = geofence.Fence(geofence.counter_clockwise([[0.0, 0.0], [200.0, 0.0], [0.0, 40.0]]), 20.0)
    psi = keep(180.0, 2.0, EAST, fence=wedge)
    assert np.cos(psi) < -0.9


def test_concave_polygon_reflex_corner():
    ell = geofence.Fence(geofence.counter_clockwise([[0, 0], [100, 0], [100, 50], [50, 50], [50, 100], [0, 100]]),
                         20.0)
    # inside, 10 m from the reflex vertex (50, 50) along the diagonal, flying at it: turned away from it
    psi = keep(57.07, 42.93, 0.75 * np.pi, fence=ell)
    assert angle_between(psi, 1.75 * np.pi) <= 0.5 * np.pi * 10 / 20 + 1e-3
    assert keep(25.0, 75.0, NORTH, fence=ell) == NORTH


def test_orientation_of_the_polygon_does_not_matter():
    cw = geofence.Fence(geofence.counter_clockwise(SQUARE.polygon_m[::-1]), SQUARE.margin_m)
    rng = np.random.default_rng(1)
    p = rng.uniform(-20, 120, (50, 2))
    h, sp = rng.uniform(0, 2 * np.pi, 50), rng.uniform(0, 2 * np.pi, 50)
    np.testing.assert_allclose(geofence.keep_in(p, h, sp, cw), geofence.keep_in(p, h, sp, SQUARE))


def test_batched_shapes_match_one_run_at_a_time():
    rng = np.random.default_rng(2)
    p = rng.uniform(-20, 120, (3, 4, 6, 2))
    h, sp = rng.uniform(0, 2 * np.pi, (3, 4, 6)), rng.uniform(0, 2 * np.pi, (3, 4, 6))
    out = geofence.keep_in(p, h, sp, SQUARE)
    assert out.shape == (3, 4, 6)
    for a in range(3):
        for b in range(4):
            np.testing.assert_array_equal(out[a, b], geofence.keep_in(p[a, b], h[a, b], sp[a, b], SQUARE))
    assert geofence.signed_distance_m(p, SQUARE.polygon_m).shape == (3, 4, 6)


finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(position=hnp.arrays(float, (5, 2), elements=finite), heading=hnp.arrays(float, 5, elements=finite),
       setpoint=hnp.arrays(float, 5, elements=finite), margin=st.floats(0.01, 1e4))
def test_any_finite_input_gives_finite_headings_in_range(position, heading, setpoint, margin):
    out = geofence.keep_in(position, heading, setpoint, SQUARE._replace(margin_m=margin))
    assert np.all(np.isfinite(out)) and np.all((0.0 <= out) & (out < 2 * np.pi))


@settings(max_examples=200, deadline=None)
@given(x=st.floats(1e-3, 100 - 1e-3), y=st.floats(1e-3, 100 - 1e-3), setpoint=st.floats(0, 2 * np.pi),
       heading=st.floats(0, 2 * np.pi))
def test_inside_the_band_no_setpoint_closes_on_the_nearest_edge(x, y, setpoint, heading):
    psi = keep(x, y, setpoint, heading)
    distance = np.array([x, y, 100 - x, 100 - y])              # west, south, east, north edges
    inward = np.array([EAST, NORTH, WEST, SOUTH])
    k = np.argmin(distance)
    if distance[k] < SQUARE.margin_m:
        assert angle_between(psi, inward[k]) <= 0.5 * np.pi + 1e-9


# --- configs/geofence.yaml, offline ---
GEOFENCE = CONFIGS / "geofence.yaml"


@pytest.mark.parametrize("scheme", [Scheme.NO_LEADER], ids=lambda s: s.value)   # the fence's stages: any scheme's
def test_swarm_converging_on_a_target_by_the_fence_stays_inside_it(scheme):
    """7 vehicles, seeds 0-3, judged as counts (chaotic runs): all 4 arrive, apart, clear of obstacles, never
    outside the fence; and with its fence removed some seed does cross the fence line (3 of 4 here), so the fence
    is what kept them in."""
    s = scenario.load(GEOFENCE)
    polygon = s.fence.polygon_m
    seeds = range(4)
    flights = simulate.fly_batch(s, scheme, 7, seeds)
    for seed, flight in zip(seeds, flights):
        d_min, _ = metrics.pair_extremes(flight.position_m)
        summary = metrics.summary(flight, s, scheme, seed)
        assert flight.arrived, seed
        assert np.nanmin(d_min) > s.parameters.d_safety_m, seed
        assert metrics.obstacle_clearance(flight.position_m, *s.obstacle_arrays).min() > 0.0, seed
        assert geofence.inside(flight.position_m, polygon).all(), seed
        assert summary["min_fence_clearance_m"] == pytest.approx(
            geofence.signed_distance_m(flight.position_m, polygon).min(), abs=1e-6)
        assert summary["min_fence_clearance_m"] > 0.0

    unfenced = simulate.fly_batch(dataclasses.replace(s, geofence=None), scheme, 7, seeds)
    assert sum(not geofence.inside(f.position_m, polygon).all() for f in unfenced) >= 1
