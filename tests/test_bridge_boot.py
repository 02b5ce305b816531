"""From power-on: the bridge flies vehicles that boot as their firmware does (vehicle_sim's default boot: no
GPS fix, lat = lon = 0, an EKF not yet using GPS, arming refused with the firmware's texts, for 41.5 s on a
copter, 22.7 s on a plane, 12 s on PX4), started before them over TCP links that do not listen yet; a vehicle
that never gets a fix is left out after --wait with its reason; a sysid heard from two sources is not armed
and the rest fly; a scenario whose origin is wrong exits 2 before anything is armed. Judged from vehicle_sim's
ground truth on the short course (5 vehicles, 20x), as the launch tests are."""
import re
import socket
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge_harness import (ROOT, assert_safe_and_complete, fly_faulted, free_port, free_tcp_ports, read_tlog,
                            start_bridge, start_sim, wait_exit)

SHORT = ROOT / "configs" / "short.yaml"
SPEEDUP = 20
N = 5
PLANE = ["--param", "WP_LOITER_RAD=30", "--dynamics", "paper"]    # as test_bridge_launch: this course is small
NO_FIX = 4                       # seed 0 puts it at the back of the start: nobody flies over it on the ground
WAIT = ["--wait", "90", "--link-timeout", "10"]


def last_line(log: str) -> str:
    return [line for line in log.splitlines() if line.startswith("gcs-swarm: exit")][-1]


@pytest.mark.slow
@pytest.mark.parametrize("flavour", ["arducopter", "arduplane", "px4"])
def test_bridge_started_before_booting_vehicles_waits_and_flies(procs, tmp_path, flavour):
    """The bridge on N TCP links 10 s before the vehicles listen; the copters' vehicle 4 never gets a fix."""
    base = free_tcp_ports(N)
    copter = flavour == "arducopter"
    r = fly_faulted(procs, tmp_path, flavour=flavour, config=SHORT, vehicles=N, speedup=SPEEDUP, from_arming=False,
                    sim_link=["--listen", "tcp", "--base-port", base, "--port-step", 1],
                    sim_extra=(["--no-fix", NO_FIX] if copter else []) + (PLANE if flavour == "arduplane" else []),
                    bridge_urls=[f"tcp:127.0.0.1:{base + k}" for k in range(N)], bridge_first_s=10.0,
                    bridge_extra=WAIT + (["--setpoint-timeout", "3"] if flavour == "px4" else []),
                    arrival_ids=set(range(1, N + 1)) - ({NO_FIX} if copter else set()), timeout_s=150)
    log = r["log"]
    assert "nothing listens yet" in log and "Traceback" not in log, log[-3000:]
    waits = re.findall(r"vehicle (\d): waiting for (.*)", log)
    assert len(waits) == len(set(waits)), waits              # each said once, when it changes
    assert waits or flavour == "px4"           # PX4 sends no position before it has one: the stream wait covers it
    assert_safe_and_complete(r, min_setpoints=0, separation_until_arrival=flavour == "arduplane")
    left_out = r["bridge"]["bridge"]["left_out"]
    if copter:
        assert list(left_out) == [str(NO_FIX)] and "no GPS fix" in left_out[str(NO_FIX)], left_out
        assert "Arm: AHRS: waiting for home" in left_out[str(NO_FIX)]          # the autopilot's own reason
    else:
        assert left_out == {}, log[-3000:]
    line = last_line(log)
    assert line.startswith("gcs-swarm: exit 0: arrived at t = ") and "rules kept" in line, line


class Duplicate:
    """A second aircraft claiming one sysid (the same SYSID_THISMAV), heard from the first packet: heartbeats at
    1 Hz and positions at 10 Hz (vehicle time), 300 m east of where the real one stands, from its own socket."""

    def __init__(self, bridge_port, sysid, lat_e7, lon_e7, speedup):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = mavlink.MAVLink(None, sysid, 1)
        self.to, self.speedup = ("127.0.0.1", bridge_port), speedup
        self.lat_e7, self.lon_e7 = lat_e7, lon_e7 + int(300 / (111_320 * np.cos(np.radians(lat_e7 * 1e-7))) * 1e7)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        start, k = time.monotonic(), 0
        while not self.stop.wait(0.1 / self.speedup):
            boot_ms = int((time.monotonic() - start) * self.speedup * 1000)
            msgs = [self.mav.global_position_int_encode(boot_ms, self.lat_e7, self.lon_e7, 584_000, 0, 0, 0, 0, 0)]
            if k % 10 == 0:
                msgs.append(self.mav.heartbeat_encode(2, 3, 81, 0, 3))
            for m in msgs:
                try:
                    self.sock.sendto(m.pack(self.mav), self.to)
                except OSError:
                    pass
            k += 1

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.sock.close()


@pytest.mark.slow
def test_a_sysid_claimed_by_two_sources_is_not_armed_and_the_others_fly(procs, tmp_path):
    from gcs import geodesy, scenario
    n, seed = 7, 0
    s = scenario.load(SHORT)
    start = scenario.start_state(s, n, seed).position_m
    dup = int(np.argmax(np.linalg.norm(start - np.asarray(s.target.position_m), axis=1))) + 1   # at the back
    lat, lon = geodesy.ardupilot_latlon_from_ne(s.origin.lat_deg, s.origin.lon_deg, start[dup - 1, 1],
                                                start[dup - 1, 0])
    port = free_port()
    duplicate = Duplicate(port, dup, int(float(lat) * 1e7), int(float(lon) * 1e7), SPEEDUP)
    try:
        r = fly_faulted(procs, tmp_path, config=SHORT, vehicles=n, seed=seed, speedup=SPEEDUP, from_arming=False,
                        sim_link=["--connect", f"udpout:127.0.0.1:{port}"], bridge_url=f"udpin:127.0.0.1:{port}",
                        bridge_extra=WAIT, arrival_ids=set(range(1, n + 1)) - {dup}, timeout_s=150)
    finally:
        duplicate.close()
    assert_safe_and_complete(r, min_setpoints=300)
    reason = r["bridge"]["bridge"]["left_out"].get(str(dup), "")
    assert list(r["bridge"]["bridge"]["left_out"]) == [str(dup)], r["log"][-3000:]
    assert f"sysid {dup} is claimed by two sources" in reason and "SYSID_THISMAV" in reason, reason
    assert len(re.findall(r"from 127\.0\.0\.1:\d+", reason)) == 2, reason     # both sources named
    assert f"left out: {dup}" in last_line(r["log"])


@pytest.mark.slow
def test_a_scenario_far_from_the_vehicles_exits_2_before_anything_is_armed(procs, tmp_path):
    """The scenario's origin on the other side of the Earth (lat and lon mirrored: ~16,000 km)."""
    far = tmp_path / "far.yaml"
    far.write_text(SHORT.read_text().replace("lat_deg: -35.363261, lon_deg: 149.165230",
                                             "lat_deg: 35.363261, lon_deg: -30.834770"))
    port = free_port()
    sim, _ = start_sim(procs, "arducopter", ["--connect", f"udpin:127.0.0.1:{port}"], SPEEDUP, tmp_path / "truth.csv",
                       vehicles=3, config=SHORT)
    bridge = start_bridge(procs, [f"udpout:127.0.0.1:{port}"], "free-leader", SPEEDUP, tmp_path / "run", vehicles=3,
                          config=far, extra=WAIT)
    code = wait_exit(bridge, 60)
    sim.terminate()
    wait_exit(sim, 20)
    log = bridge.log_path.read_text()
    line = last_line(log)
    assert code == 2, log[-3000:]
    assert re.search(r"vehicle \d is \d+ km outside the scenario", line) and "origin" in line, line
    heard = read_tlog(tmp_path / "run" / "flight.tlog", ["HEARTBEAT", "COMMAND_LONG"])
    beats = [m for _, m in heard if m.get_type() == "HEARTBEAT" and m.get_srcSystem() in (1, 2, 3)]
    arms = [m for _, m in heard if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert len(beats) >= 3 and not any(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED for m in beats)
    assert arms == []                                        # nothing was even asked to arm
