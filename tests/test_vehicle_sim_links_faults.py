"""Links (one per vehicle over UDP and TCP), the ground-truth log on SIGTERM/SIGINT, and seeded faults."""
import csv
import signal

import numpy as np
import pytest

from gcs import scenario
from vehicle_sim_support import CONFIG, Sim, mavlink, mavutil, start_process, stop_process

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


def first_heartbeat(conn, timeout_s=10.0):
    return conn.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout_s)


@pytest.mark.parametrize("kind", ["udp", "tcp"])
def test_one_link_per_vehicle_like_sitl_instances(kind):
    proc, ready = start_process(["--flavour", "arducopter", "--vehicles", 3, "--listen", kind, "--base-port", 0,
                                 "--speedup", 10])
    try:
        assert [link[0] for link in ready["links"]] == [1, 2, 3]
        for sysid, (host, port) in ((link[0], link[-1]) for link in ready["links"]):
            url = f"tcp:{host}:{port}" if kind == "tcp" else f"udpout:{host}:{port}"
            conn = mavutil.mavlink_connection(url, source_system=255)
            try:
                conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                hb = first_heartbeat(conn)
                assert hb is not None and hb.get_srcSystem() == sysid
                seen = {conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5).get_srcSystem()
                        for _ in range(3)}
                assert seen == {sysid}
            finally:
                conn.close()
    finally:
        assert stop_process(proc) == 0


def test_base_port_and_step_give_sitl_style_ports():
    probe = __import__("socket").socket()
    probe.bind(("127.0.0.1", 0))
    base = probe.getsockname()[1]
    probe.close()
    proc, ready = start_process(["--vehicles", 2, "--listen", "tcp", "--base-port", base, "--port-step", 1])
    try:
        assert [link[-1][1] for link in ready["links"]] == [base, base + 1]
    finally:
        stop_process(proc)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_truth_log_has_trajectory_columns_and_is_complete_on_signal(tmp_path, sig):
    path = tmp_path / "truth.csv"
    s = Sim("arducopter", 3, "--log", path)
    try:
        for _ in range(3):
            assert s.heartbeat(1) is not None
    finally:
        s.proc.send_signal(sig)
        assert s.proc.wait(10) == 0
        s.close()
    text = path.read_text()
    assert text.splitlines()[0] == "t,id,x,y,psi,v,role,neighbors"
    rows = list(csv.DictReader(text.splitlines()))
    assert text.endswith("\n") and len(rows) % 3 == 0 and len(rows) >= 3 * 20
    start = scenario.start_state(scenario.load(CONFIG), 3, 0)
    first = rows[:3]
    assert [int(r["id"]) for r in first] == [1, 2, 3]
    assert np.allclose([[float(r["x"]), float(r["y"])] for r in first], start.position_m, atol=1e-3)
    assert np.allclose([float(r["psi"]) for r in first], start.heading_rad, atol=1e-4)
    assert all(r["role"] == "" and r["neighbors"] == "" for r in rows)
    assert np.allclose(np.diff(sorted({float(r["t"]) for r in rows})), 0.1, atol=1e-6)


def test_a_vehicle_falls_silent_at_the_given_time():
    s = Sim("arducopter", 2, "--silent", "2@3")
    try:
        s.command(1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 2, 2e5)
        s.command(2, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 2, 2e5)
        assert s.recv("SYSTEM_TIME", 1, lambda m: m.time_boot_ms > 5000) is not None
        s.drain()
        assert s.recv("SYSTEM_TIME", 1) is not None
        assert s.recv(["SYSTEM_TIME", "HEARTBEAT"], 2, sim_s=3) is None
        s.mav.command_long_send(2, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 2, 0, 0, 0, 0, 0, 0)
        assert s.recv("COMMAND_ACK", 2, sim_s=2) is None                        # hears nothing either
    finally:
        s.close()


def test_frozen_telemetry_repeats_old_values_while_the_vehicle_climbs():
    s = Sim("arducopter", 1, "--freeze", "1@8", boot_s=1)
    try:
        s.stream(1, 33, 10)
        assert s.until_accepted(1, mavlink.MAV_CMD_DO_SET_MODE, 1, 4) == ACCEPTED
        assert s.arm(1) == ACCEPTED
        assert s.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 40) == ACCEPTED
        frozen = s.recv("GLOBAL_POSITION_INT", 1, lambda m: m.time_boot_ms > 9000)
        later = s.recv("GLOBAL_POSITION_INT", 1, lambda m: m.time_boot_ms > 12000)
        assert later.relative_alt == frozen.relative_alt > 0 and later.lat == frozen.lat
        assert s.heartbeat(1) is not None
    finally:
        s.close()


def received_sequence(extra):
    """Sequence numbers of the first 40 packets vehicle 1 sent that got through."""
    s = Sim("arducopter", 1, *extra, speedup=40)
    try:
        seqs = []
        while True:
            m = s.client.recv_match(blocking=True, timeout=5)
            assert m is not None
            if m.get_srcSystem() == 1 and m.get_type() != "BAD_DATA":
                if m.get_seq() >= 40 or (seqs and m.get_seq() < seqs[-1]):
                    return seqs
                seqs.append(m.get_seq())
    finally:
        s.close()


def test_packet_loss_is_deterministic_from_the_seed():
    a = received_sequence(["--loss", "0.3"])
    b = received_sequence(["--loss", "0.3"])
    assert a == b and 15 <= len(a) <= 37


def test_latency_delays_each_direction():
    s = Sim("arducopter", 1, "--latency", "2", "--jitter", "0.5")
    try:
        s.drain()
        s.command(1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 1e5, sim_s=10)
        clock = s.recv("ATTITUDE", 1, sim_s=10)
        s.drain()
        clock = s.recv("ATTITUDE", 1, sim_s=10)
        s.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 2, 0, 0, 0, 0, 0, 0)
        reply = s.recv("SYSTEM_TIME", 1, sim_s=20)
        assert reply.time_boot_ms - clock.time_boot_ms >= 2 * 2000 - 200      # out and back
    finally:
        s.close()


def test_starved_clock_slows_down_instead_of_jumping_and_keeps_the_speedup_otherwise():
    from vehicle_sim.clock import SimClock
    wall = [100.0]
    clock = SimClock(20.0, max_step_s=0.1, wall=lambda: wall[0])
    wall[0] += 0.004
    assert clock.now_s() == pytest.approx(0.08)          # 4 ms of wall at 20×
    wall[0] += 0.5                                        # a 0.5 s stall: 10 s of vehicle time owed
    assert clock.now_s() == pytest.approx(0.18)           # no jump: one max step
    assert clock.lost_s == pytest.approx(9.9) and clock.largest_stall_s == pytest.approx(10.0)
    wall[0] += 0.001
    assert clock.now_s() == pytest.approx(0.20)           # and the speedup holds from there on
    assert clock.wall_s_until(0.30) == pytest.approx(0.005)
