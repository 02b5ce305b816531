"""Telemetry (gcs/mavlink/telemetry.py, links.py): units converted once, reordered positions dropped, parameters
kept by name, TIMESYNC's delay and age, and garbage on a real loopback socket dropped and counted."""
import asyncio
import math
import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge_harness import free_port, sent_by
from gcs.mavlink.links import Links
from gcs.mavlink.telemetry import LocalFrame, Telemetry


def test_telemetry_converts_units_once_and_drops_reordered_positions():
    frame = LocalFrame(-35.363261, 149.165230)
    tel = Telemetry([1], frame)
    lat, lon = frame.latlon(100.0, 200.0)

    def gpi(t_ms, vn_cm=0, ve_cm=300, hdg=9000):
        m = mavlink.MAVLink_global_position_int_message(t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), 614000,
                                                        30000, vn_cm, ve_cm, 0, hdg)
        m._header = mavlink.MAVLink_header(m.id, srcSystem=1, srcComponent=1)
        return m
    v = tel.handle(gpi(2000), 1.0)
    assert np.allclose(v.position_m, (100.0, 200.0), atol=0.02) and math.isclose(v.alt_rel_m, 30.0)
    assert math.isclose(v.heading_rad, 0.0, abs_tol=1e-9) and math.isclose(v.speed_m_s, 3.0)   # moving east
    tel.handle(gpi(1900, ve_cm=0, hdg=0), 2.0)                               # late packet: refused
    assert tel.implausible.counts == {1: 1} and v.time_boot_s == 2.0
    tel.handle(gpi(2100, ve_cm=0, hdg=0), 3.0)                               # hovering: compass heading north
    assert math.isclose(v.heading_rad, 0.5 * math.pi)
    other = mavlink.MAVLink_heartbeat_message(2, 3, 0, 4, 3, 3)
    other._header = mavlink.MAVLink_header(other.id, srcSystem=9, srcComponent=1)
    assert tel.handle(other, 3.0) is None and tel.ignored == 1               # not an expected sysid


def test_parameter_values_are_kept_by_name_and_non_finite_ones_dropped():
    tel = Telemetry([1], LocalFrame(-35.363261, 149.165230))
    tel.handle(sent_by(mavlink.MAVLink_param_value_message(b"GUID_TIMEOUT", 1.0, mavlink.MAV_PARAM_TYPE_REAL32, 300, 7)),
               1.0)
    tel.handle(sent_by(mavlink.MAVLink_param_value_message(b"WPNAV_SPEED", math.nan, mavlink.MAV_PARAM_TYPE_REAL32, 300,
                                                         8)), 1.0)
    v = tel.vehicles[1]
    assert v.params == {"GUID_TIMEOUT": 1.0} and v.dropped == 1


def test_timesync_measures_the_link_delay_and_how_old_a_position_is():
    frame = LocalFrame(-35.363261, 149.165230)
    tel = Telemetry([1], frame)
    lat, lon = (int(round(x * 1e7)) for x in frame.latlon(0.0, 0.0))
    # the vehicle's clock reads 1000 s when ours reads 10 s; 0.1 s each way
    _, ts1 = tel.timesync_request(10.0)
    tel.handle(sent_by(mavlink.MAVLink_timesync_message(int(1000.1 * 1e9), ts1)), 10.2)
    v = tel.vehicles[1]
    assert v.delay_s == pytest.approx(0.1)
    tel.handle(sent_by(mavlink.MAVLink_global_position_int_message(1000_500, lat, lon, 614000, 30000, 0, 500, 0, 0)),
               10.6)                                                    # measured at our 10.5, arrived 10.6
    assert v.sample_age_s(10.7) == pytest.approx(0.2)
    assert v.age_s(10.7) == pytest.approx(0.1)
    # replies to requests we never sent, and requests to us, change nothing
    tel.handle(sent_by(mavlink.MAVLink_timesync_message(int(2000 * 1e9), ts1 + 1)), 11.0)
    tel.handle(sent_by(mavlink.MAVLink_timesync_message(0, ts1)), 11.0)
    assert len(v.timesync) == 1 and v.delay_s == pytest.approx(0.1)


def test_garbage_on_the_socket_is_dropped_and_counted():
    port = free_port()
    links = Links([f"udpin:127.0.0.1:{port}"])
    got = []

    async def run():
        links.attach(asyncio.get_running_loop(), lambda m, i: got.append(m))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(b"\xfd\x09garbage-not-mavlink" * 3, ("127.0.0.1", port))
            hb = mavlink.MAVLink(None, 1, 1).heartbeat_encode(2, 3, 0, 4, 3).pack(mavlink.MAVLink(None, 1, 1))
            for _ in range(50):
                s.sendto(hb, ("127.0.0.1", port))
                await asyncio.sleep(0.02)
                if got:
                    break
    try:
        asyncio.run(run())
    finally:
        links.close()
    assert got and {m.get_type() for m in got} == {"HEARTBEAT"} and links.bad_frames >= 1
