"""The bridge's command line and its pieces without a simulator: sysid lists, flavours from HEARTBEAT, compass
conversions, the preflight timeout naming the missing sysids and a bad config's exit 2 (a real gcs-swarm
process), the embedded demo scenario."""
import argparse
import math
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge_harness import ENV, ROOT, SCENARIO1, free_port
from gcs.live.flyargs import sysid_list
from gcs.mavlink.autopilots import ArduCopter, ArduPlane, PX4, from_heartbeat
from gcs.mavlink.autopilots.arduplane import compass_deg
from gcs.mavlink.autopilots.base import compass_rad


def test_sysid_list_ranges_and_limits():
    assert sysid_list("1,3,5-7") == [1, 3, 5, 6, 7]
    for bad in ("0", "3-1", "x", "251", ""):
        with pytest.raises(argparse.ArgumentTypeError):
            sysid_list(bad)


def test_flavour_from_heartbeat():
    assert from_heartbeat(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA) is ArduCopter
    assert from_heartbeat(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA) is ArduPlane
    assert from_heartbeat(mavlink.MAV_TYPE_HEXAROTOR, mavlink.MAV_AUTOPILOT_PX4) is PX4
    assert from_heartbeat(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID) is None


def test_compass_conversions():
    assert math.isclose(compass_rad(0.5 * math.pi), 0.0, abs_tol=1e-12)            # north
    assert math.isclose(compass_rad(0.0), 0.5 * math.pi)                           # east
    assert compass_deg(0.5 * math.pi + 1e-17) < 360.0 and compass_deg(math.pi) == 270.0


def _gcs(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "gcs", *map(str, args)], cwd=ROOT, env=ENV, capture_output=True,
                          text=True, timeout=timeout)


def test_preflight_timeout_names_the_missing_vehicles():
    r = _gcs("--connect", f"udpin:127.0.0.1:{free_port()}", "--config", SCENARIO1, "--sysids", "2,5-6",
             "--wait", "1", "--plain")
    assert r.returncode == 1
    assert "2, 5, 6" in r.stdout + r.stderr


def test_bad_config_exits_2_naming_the_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(SCENARIO1.read_text().replace("radius_m: 60.0", "radius_m: -1"))
    r = _gcs("--connect", f"udpin:127.0.0.1:{free_port()}", "--config", bad)
    assert r.returncode == 2 and "obstacles[0].radius_m" in r.stderr


def test_embedded_demo_scenario_is_scenario1():
    assert (ROOT / "gcs" / "scenarios" / "scenario1.yaml").read_text() == SCENARIO1.read_text()
