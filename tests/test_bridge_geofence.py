"""Geofence live: vehicle_sim and gcs-swarm as separate processes over loopback, 5 copters at 20×, flying
configs/geofence.yaml (a target 35 m inside the fence's corner); judged from the simulator's ground truth."""
import pytest

from bridge_harness import assert_safe_and_complete, fly_faulted, read_truth
from conftest import CONFIGS
from gcs.guidance import geofence


@pytest.mark.slow
def test_live_swarm_never_leaves_the_fence(procs, tmp_path):
    r = fly_faulted(procs, tmp_path, config=CONFIGS / "geofence.yaml")
    assert_safe_and_complete(r)
    _, position = read_truth(r["truth"])
    clearance = geofence.signed_distance_m(position, r["scenario"].fence.polygon_m).min()
    print("fence clearance (truth) %.1f m; as the bridge saw it %.1f m"
          % (clearance, r["bridge"]["min_fence_clearance_m"]))
    assert clearance > 0.0
