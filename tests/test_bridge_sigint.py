"""Ctrl-C mid-flight: SIGINT to gcs-swarm during the formation phase puts every vehicle in the hold mode
(LOITER) before the process exits, and the exit status is non-zero (130). The modes are read afterwards from
the simulator through a separate connection (the simulator never leaves GUIDED by itself: no GCS failsafe
is configured and GUID_TIMEOUT only brakes), so LOITER there was set by the bridge on its way out."""
import time

import numpy as np
import pytest

from bridge_harness import (free_port, read_truth, start_bridge, start_sim,
                            vehicle_modes, wait_exit, wait_for_formation)

LOITER, GUIDED = 5, 4


@pytest.mark.slow
def test_sigint_mid_flight_holds_every_vehicle_then_exits_nonzero(procs, tmp_path):
    port = free_port()
    sim, _ = start_sim(procs, "arducopter", ["--connect", f"udpin:127.0.0.1:{port}"], 10, tmp_path / "truth.csv")
    url = f"udpout:127.0.0.1:{port}"
    bridge = start_bridge(procs, [url], "free-leader", 10, tmp_path / "run")
    wait_for_formation(bridge)
    assert vehicle_modes(url, list(range(1, 8))) == {i: GUIDED for i in range(1, 8)}   # flying the formation
    time.sleep(1.0)                                            # ≈ 10 s of flight at 10×
    bridge.send_signal(2)
    code = wait_exit(bridge, 60)
    log = bridge.log_path.read_text()
    assert code == 130, log[-3000:]
    assert "interrupted" in log
    assert vehicle_modes(url, list(range(1, 8))) == {i: LOITER for i in range(1, 8)}
    sim.terminate()
    wait_exit(sim, 20)
    t, pos = read_truth(tmp_path / "truth.csv")
    moved = np.linalg.norm(pos[-1] - pos[0], axis=-1)
    assert moved.min() > 10.0                                  # it was interrupted in flight, not on the ground
