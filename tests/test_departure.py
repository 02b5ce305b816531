"""gcs.guidance.departure: when a plane may take off (docs/bridge.md, "Launch"); and the mission's rule on it."""
import os

import numpy as np
import pytest

from bridge_harness import ROOT
from gcs import scenario
from gcs.guidance import departure
from gcs.live.mission import Mission, Options
from gcs.mavlink.autopilots import ArduPlane
from gcs.mavlink.telemetry import LocalFrame, Telemetry


def seg(*points):
    return np.array(points, dtype=float).reshape(2, 2)


@pytest.mark.parametrize("a,b,expected", [
    (seg(0, 0, 10, 0), seg(0, 5, 10, 5), 5.0),             # parallel
    (seg(0, 0, 10, 0), seg(5, -5, 5, 5), 0.0),             # crossing
    (seg(0, 0, 10, 0), seg(13, 4, 20, 4), 5.0),            # end to end (3-4-5)
    (seg(0, 0, 10, 0), seg(4, 3, 4, 3), 3.0),              # a point beside
    (seg(2, 2, 2, 2), seg(5, 6, 5, 6), 5.0),               # two points
    (seg(0, 0, 10, 0), seg(10, 0, 10, 8), 0.0),            # touching ends
])
def test_segment_distance(a, b, expected):
    assert departure.segment_distance_m(a, b) == pytest.approx(expected)
    assert departure.segment_distance_m(b, a) == pytest.approx(expected)
    assert departure.segment_distance_m(a[None], np.stack((b, b)))[1] == pytest.approx(expected)   # broadcast


def layout(position_m, heading_deg, speed_m_s, nose):
    """Departure segments at 5 m/s for 5 s (25 m) along the nose where ``nose``."""
    return departure.paths(np.array(position_m, float), np.radians(heading_deg), np.array(speed_m_s, float),
                           np.array(nose), 5.0, 5.0)


def test_a_parked_vehicle_beside_the_take_off_path_blocks_it_and_one_behind_does_not():
    # plane 0 heads east from the origin; 1 is parked 20 m ahead and 5 m to the side; 2 parked 20 m behind
    seg_ = layout([[0, 0], [20, 5], [-20, 0]], [0, 0, 0], [0, 0, 0], [True, False, False])
    assert departure.blockers(0, seg_, [True] * 3, 10.0).tolist() == [1]
    assert departure.blockers(1, layout([[0, 0], [20, 5], [-20, 0]], [0, 0, 0], [0, 0, 0], [False, True, False]),
                              [True] * 3, 10.0).tolist() == []            # 1 goes first: nothing ahead of it


def test_a_plane_cleared_before_blocks_a_converging_one_but_not_a_diverging_one():
    # as in a lossy-link run: two planes 22 m apart, tracks converging at 40 degrees, both let go together
    position, heading = [[171.2, 137.9], [193.3, 136.1]], [28.6, 68.8]
    both = layout(position, heading, [0, 0], [True, True])
    assert departure.blockers(1, both, [True, True], 10.0).tolist() == [0]
    apart = layout(position, [68.8, 28.6], [0, 0], [True, True])          # swapped: they diverge
    assert departure.blockers(1, apart, [True, True], 10.0).tolist() == []


def test_moving_vehicles_are_checked_along_their_velocity_and_steered_ones_not_at_all():
    # a vehicle 30 m ahead flying across the path at 10 m/s: its next 5 s sweep over it
    seg_ = layout([[0, 0], [30, -20]], [0, 90], [0, 10], [True, False])
    assert departure.blockers(0, seg_, [True, True], 10.0).tolist() == [1]
    assert departure.blockers(0, seg_, [True, False], 10.0).tolist() == []   # steered: it avoids the path


def test_two_planes_on_parallel_paths_wait_for_each_other_when_their_take_off_loiters_overlap():
    # as in a field-fault flight: launched 250 m apart on tracks that never meet, TAKEOFF circles points
    # 200 m ahead (96 m flown) 105 m apart: they came to 13.7 m there
    seg_ = layout([[0, 0], [250, 0]], [90, 90], [0, 0], [True, True])
    loiters = (np.array([[0.0, 200.0], [105.0, 200.0]]), np.array([96.0, 96.0]))
    assert departure.blockers(1, seg_, [True, True], 60.0).tolist() == []           # the paths alone
    assert departure.blockers(1, seg_, [True, True], 60.0, loiters).tolist() == [0]
    apart = (np.array([[0.0, 200.0], [320.0, 200.0]]), loiters[1])
    assert departure.blockers(1, seg_, [True, True], 60.0, apart).tolist() == []
    none = (np.array([[np.nan, np.nan], [105.0, 200.0]]), np.array([np.nan, 96.0]))   # 0 parked: its point
    assert departure.blockers(1, seg_, [True, True], 60.0, none).tolist() == []


def test_a_vehicle_with_no_position_does_not_block():
    seg_ = layout([[0, 0], [np.nan, np.nan]], [0, 0], [0, 0], [True, False])
    assert departure.blockers(0, seg_, [True, True], 10.0).tolist() == []


def test_the_bridge_holds_a_plane_whose_departure_path_a_parked_or_departing_plane_blocks():
    """The mission's rule (gcs.live.launch): plane 1 parked behind plane 2 (20 m ahead, 3 m aside, both facing
    east) waits; 2 goes; 1 still waits while 2 rolls ahead on a path 3 m from its own; once 2 is 60 m on, 1
    goes once 2 is in GUIDED (steered: it keeps out of 1's path), not before, for TAKEOFF circles 2 at a point 200 m
    ahead that 1's would overlap. A plane held on the ground is avoided where it stands, one cleared to go along
    its nose."""
    sysids = (1, 2, 3)
    m = Mission(Options(connect=("none",), sysids=sysids, scenario=scenario.load(ROOT / "configs" / "short.yaml")),
                stream=open(os.devnull, "w"))
    m.telemetry = Telemetry(sysids, LocalFrame(-35.363261, 149.165230))
    for s, xy in zip(sysids, ([0.0, 0.0], [20.0, 3.0], [0.0, 60.0])):
        v = m.telemetry.vehicles[s]
        v.position_m, v.heading_rad, v.speed_m_s = np.array(xy), 0.0, 0.0
        m.autopilots[s] = ArduPlane(s, v, None, None, None, m.s.parameters)
        m.phase[s] = "departure"
    assert not m._clear_to_depart(1) and m._grounded(1) and m._grounded(2)
    assert m._clear_to_depart(2) and not m._grounded(2)
    assert not m._clear_to_depart(1)                      # 2's own path, parallel 3 m away
    v2 = m.telemetry.vehicles[2]
    v2.position_m, v2.speed_m_s = np.array([60.0, 3.0]), 5.0
    assert not m._clear_to_depart(1)                      # 2's TAKEOFF loiter, 3 m from 1's
    m.phase[2], v2.custom_mode = "ready", ArduPlane.modes["GUIDED"]
    assert m._clear_to_depart(1)
    assert not m._clear_to_depart(3)          # 60 m to the side of both paths, but its loiter 60 m from 1's
