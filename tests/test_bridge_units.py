"""Unit tests of the bridge's pieces (no simulator): argument parsing, the formation tick with stale
vehicles, setpoint safety, ACK tracking registered before the send, telemetry ordering, bad frames on a
real loopback socket, and the preflight timeout naming the missing sysids (a real gcs-swarm process)."""
import argparse
import asyncio
import math
import os
import socket
import struct
import subprocess
import sys

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge_harness import ENV, ROOT, SCENARIO1, free_port
from gcs.study import formation
from gcs import guidance, scenario
from gcs.guidance.control import Scheme
from gcs.live.flyargs import sysid_list
from gcs.live.liveview import Row, cells
from gcs.live.regain import Regain
from gcs.live.ticks import HeldSetpoints, HeldStill
from gcs.mavlink.autopilots import ArduCopter, ArduPlane, PX4, from_heartbeat
from gcs.mavlink.autopilots.arduplane import compass_deg
from gcs.mavlink.autopilots.base import compass_rad
from gcs.mavlink.clock import Clock
from gcs.mavlink.commands import ACCEPTED, NO_ACK, SUPERSEDED, Command, Commands
from gcs.mavlink.links import Links
from gcs.mavlink.telemetry import LocalFrame, Telemetry, VehicleState
from gcs.guidance.model import State
from gcs.mavlink.traffic import Traffic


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


def _swarm():
    s = scenario.load(SCENARIO1)
    st = scenario.start_state(s, 5, 0)
    return s, st


def test_formation_tick_skips_stale_vehicles_and_avoids_them_where_last_seen():
    s, st = _swarm()
    fresh = np.array([True, True, False, True, True])
    tick = formation.step(s, Scheme.FREE_LEADER, st, fresh, np.array(s.target.position_m))
    assert np.isnan(tick.heading_rad[2]) and np.isfinite(tick.heading_rad[fresh]).all()
    assert not (tick.neighbors == 2).any()                                  # nobody forms on the stale one
    all_fresh = formation.step(s, Scheme.FREE_LEADER, st, np.ones(5, bool), np.array(s.target.position_m))
    assert np.isfinite(all_fresh.heading_rad).all()                        # it rejoins when heard again


def test_ghost_covers_the_silent_vehicles_path_over_the_plans_and_stops_growing_at_the_horizon():
    state = State(np.array([[0.0, 0.0], [100.0, 0.0]]), np.array([0.0, np.pi / 2]), np.array([10.0, 0.0]))
    g = formation.ghosts(state, np.array([1.0, np.inf]), radius_m=15.0, horizon_s=5.0, lookahead_s=1.0)
    np.testing.assert_allclose(g.center_m[0], [[2.5, 0.0], [7.5, 0.0], [12.5, 0.0], [17.5, 0.0]], atol=1e-9)
    np.testing.assert_allclose(g.radius_m[0], 15.0 + 2.5)     # d_safety + L/(2·4), L = 20 m in 1 s + 1 s ahead
    np.testing.assert_allclose(g.center_m[1], [[100.0, 0.0]] * 4, atol=1e-9)
    np.testing.assert_allclose(g.radius_m[1], 15.0)            # standing still: d_safety
    for flown_m in np.linspace(0.0, 20.0, 41):                # stopped at once … flew the whole time
        kept = np.linalg.norm(np.array([flown_m, 0.0]) - g.center_m[0], axis=-1) + 15.0
        assert kept.min() <= g.radius_m[0, 0] + 1e-9            # d_safety around it inside one circle
    late = formation.ghosts(state, np.array([60.0, 60.0]), radius_m=15.0, horizon_s=5.0)
    np.testing.assert_allclose(late.center_m[0, -1], [43.75, 0.0], atol=1e-9)
    assert late.radius_m[0, 0] == pytest.approx(15.0 + 6.25)
    # a plane never stops: its segment grows for as long as it is silent
    plane = formation.ghosts(state, np.array([60.0, 60.0]), radius_m=15.0, horizon_s=np.array([np.inf, 5.0]))
    np.testing.assert_allclose(plane.center_m[0, -1], [0.875 * 600.0, 0.0], atol=1e-9)
    # a neighbour that flew beside it, 25 m abeam at the same velocity, stays outside (one circle at the last
    # position of radius 15 m + |V|·age, 35 m, would have swallowed it: 32 m)
    beside = np.array([10.0 * 2.0, 25.0])
    assert (np.linalg.norm(beside - g.center_m[0], axis=-1) > g.radius_m[0]).all()


def test_formation_fixed_topology_remaps_around_a_stale_neighbour():
    s, st = _swarm()
    topo = formation.initial_topology(s, Scheme.FIXED_LEADER, st.position_m)
    fresh = np.array([False, True, True, True, True])                      # the leader went quiet
    tick = formation.step(s, Scheme.FIXED_LEADER, st, fresh, np.array(s.target.position_m), topo)
    assert not (tick.neighbors == 0).any() and np.isfinite(tick.speed_m_s[1:]).all()
    assert tick.leader[1] and not tick.leader[2:].any()                   # vehicle 2 took over
    # nobody is left with one neighbour (it would spiral round the fictitious point): vehicle 3 follows 2 and
    # its nearest other, as vehicle 2 follows 1 in the full graph
    assert (tick.neighbors[2:] >= 0).all() and set(tick.neighbors[2]) >= {1}
    full = formation.step(s, Scheme.FIXED_LEADER, st, np.ones(5, bool), np.array(s.target.position_m), topo)
    np.testing.assert_array_equal(np.sort(full.neighbors, axis=1),
                                  np.sort(guidance.fixed_topology(st.position_m, True), axis=1))  # as preassigned


def test_setpoints_are_finite_and_within_the_speed_band():
    s, _ = _swarm()
    v = VehicleState(1, heading_rad=1.0)
    ap = ArduCopter(1, v, None, None, None, s.parameters)
    for h, speed in ((math.nan, 5.0), (math.inf, math.nan), (-7.0, 99.0), (1.0, -3.0)):
        h2, v2 = ap.safe(h, speed)
        assert math.isfinite(h2) and 0 <= h2 < 2 * math.pi
        assert s.parameters.speed_min_m_s <= v2 <= s.parameters.speed_max_m_s


class _AckingLinks:
    """Answers every command at once, inside send(): only a wait registered before the send sees it."""

    def __init__(self, result=ACCEPTED, answer=True):
        self.mav = mavlink.MAVLink(None, 254, 190)
        self.result, self.answer, self.commands, self.sent = result, answer, None, []

    def send(self, sysid, msg):
        self.sent.append(msg)
        if self.answer:
            ack = mavlink.MAVLink_command_ack_message(msg.command, self.result)
            ack._header = mavlink.MAVLink_header(ack.id, srcSystem=sysid, srcComponent=1)
            self.commands.on_ack(ack)
        return True


def _commands(links):
    async def run(coro_factory):
        c = Commands(links, Clock(100.0), timeout_s=0.5, retries=2)
        links.commands = c
        return await coro_factory(c)
    return run


def test_ack_arriving_during_the_send_is_not_missed():
    links = _AckingLinks()
    result = asyncio.run(_commands(links)(lambda c: c.send(Command(3, 400, (1,)))))
    assert result == ACCEPTED and len(links.sent) == 1 and links.sent[0].target_system == 3


def test_unanswered_command_is_retried_with_confirmation_then_gives_up():
    links = _AckingLinks(answer=False)
    result = asyncio.run(_commands(links)(lambda c: c.send(Command(2, 400, (1,)))))
    assert result == NO_ACK and [m.confirmation for m in links.sent] == [0, 1, 2]


class _FakeLoop:
    def __init__(self):
        self.t = 0.0

    def time(self):
        return self.t


def test_ground_clock_follows_a_slowed_simulator_but_runs_on_when_nothing_is_heard():
    loop = _FakeLoop()
    clock = Clock(20.0, loop, lead_s=0.5)
    boot = 100.0
    for _ in range(200):                       # 10 wall s in which the simulator manages 100 s, not 200
        loop.t += 0.05
        boot += 0.5
        clock.pace([(1, boot, clock.now()), (2, boot - 3.0, clock.now() - 5.0)])   # 2: silent, not pacing
    # paced from the first sample (ground 1.0, boot 100.5) on: the vehicle's 99.5 s since, plus the lead
    assert clock.now() == pytest.approx(1.0 + 99.5 + 0.5)
    assert clock.held_back_s == pytest.approx(200.0 - 101.0)
    before = clock.now()
    loop.t += 1.0                               # a lost link: nothing heard for 1 wall s = 20 vehicle s
    clock.pace([(1, boot, before)])
    assert clock.now() - before == pytest.approx(20.0)


def test_real_time_clock_is_never_paced():
    loop = _FakeLoop()
    clock = Clock(1.0, loop)
    loop.t = 10.0
    clock.pace([(1, 0.5, clock.now())])
    loop.t = 20.0
    clock.pace([(1, 0.6, clock.now())])
    assert clock.now() == 20.0


def test_newer_command_supersedes_the_pending_one_and_broadcast_is_refused():
    links = _AckingLinks(answer=False)

    async def both(c):
        first = asyncio.ensure_future(c.send(Command(2, 43002, (0, 10))))
        await asyncio.sleep(0)
        second = asyncio.ensure_future(c.send(Command(2, 43002, (0, 20))))
        await asyncio.sleep(0)
        with pytest.raises(ValueError):
            await c.send(Command(0, 400, (1,)))
        return await first, await second
    first, second = asyncio.run(_commands(links)(both))
    assert first == SUPERSEDED and second == NO_ACK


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


def _from(msg, sysid=1):
    msg._header = mavlink.MAVLink_header(msg.id, srcSystem=sysid, srcComponent=1)
    return msg


def test_parameter_values_are_kept_by_name_and_non_finite_ones_dropped():
    tel = Telemetry([1], LocalFrame(-35.363261, 149.165230))
    tel.handle(_from(mavlink.MAVLink_param_value_message(b"GUID_TIMEOUT", 1.0, mavlink.MAV_PARAM_TYPE_REAL32, 300, 7)),
               1.0)
    tel.handle(_from(mavlink.MAVLink_param_value_message(b"WPNAV_SPEED", math.nan, mavlink.MAV_PARAM_TYPE_REAL32, 300,
                                                         8)), 1.0)
    v = tel.vehicles[1]
    assert v.params == {"GUID_TIMEOUT": 1.0} and v.dropped == 1


def test_timesync_measures_the_link_delay_and_how_old_a_position_is():
    frame = LocalFrame(-35.363261, 149.165230)
    tel = Telemetry([1], frame)
    lat, lon = (int(round(x * 1e7)) for x in frame.latlon(0.0, 0.0))
    # the vehicle's clock reads 1000 s when ours reads 10 s; 0.1 s each way
    _, ts1 = tel.timesync_request(10.0)
    tel.handle(_from(mavlink.MAVLink_timesync_message(int(1000.1 * 1e9), ts1)), 10.2)
    v = tel.vehicles[1]
    assert v.delay_s == pytest.approx(0.1)
    tel.handle(_from(mavlink.MAVLink_global_position_int_message(1000_500, lat, lon, 614000, 30000, 0, 500, 0, 0)),
               10.6)                                                    # measured at our 10.5, arrived 10.6
    assert v.sample_age_s(10.7) == pytest.approx(0.2)
    assert v.age_s(10.7) == pytest.approx(0.1)
    # replies to requests we never sent, and requests to us, change nothing
    tel.handle(_from(mavlink.MAVLink_timesync_message(int(2000 * 1e9), ts1 + 1)), 11.0)
    tel.handle(_from(mavlink.MAVLink_timesync_message(0, ts1)), 11.0)
    assert len(v.timesync) == 1 and v.delay_s == pytest.approx(0.1)


def test_prediction_flies_each_vehicle_on_by_its_lead():
    st = State(np.array([[0.0, 0.0], [10.0, 0.0]]), np.array([0.0, np.pi / 2]), np.array([10.0, 4.0]))
    ahead = formation.predict(st, np.array([0.25, 0.5]))
    np.testing.assert_allclose(ahead.position_m, [[2.5, 0.0], [10.0, 2.0]], atol=1e-12)
    np.testing.assert_array_equal(ahead.heading_rad, st.heading_rad)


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


def test_liveview_row_has_every_column():
    assert cells(Row(3, "arducopter", "GUIDED", True, "formation", "leader", "1;2", 5.04, 812.3, 0.12, 650.4, 311.0)) == (
        "3", "arducopter", "GUIDED", "yes", "formation", "leader", "1;2", "5.0", "812", "0.1", "650/311")
    assert cells(Row(3, "px4", "?", False, "wait", "", "", 0.0, 1.0, 0.1))[-1] == "-"    # nothing counted yet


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


def test_liveview_redraws_a_table_on_a_tty_and_prints_one_line_per_change_otherwise():
    import io
    from gcs.live.liveview import Formation, LiveView
    row = Row(1, "px4", "OFFBOARD", True, "formation", "follower", "2;3", 5.0, 100.0, 0.1)
    summary = Formation(19.5, 20.4, 20.0, 7.25, 312.0)
    tty = io.StringIO()
    view = LiveView(tty, tty=True, redraw_every_s=0.0)
    view.update([row], "title", summary=summary)
    view.note("vehicle 1: PreArm: Need Position Estimate")
    view.update([row], "title", summary=summary)
    view.close()
    text = tty.getvalue()
    assert "\x1b[" in text and "PreArm" in text and "OFFBOARD" in text
    assert "d_min 19.5 m" in text and "d_mean 20.4 m (d̄ 20)" in text and "clearance 7.2 m" in text
    plain = io.StringIO()
    view = LiveView(plain, tty=False, redraw_every_s=0.0)
    for r in (row, row, row._replace(speed_m_s=7.0), row._replace(mode="HOLD", phase="hold")):
        view.update([r], "title", summary=summary)
    lines = plain.getvalue().splitlines()
    assert "\x1b" not in plain.getvalue()
    assert sum("vehicle 1: formation follower | px4 OFFBOARD | armed" in x for x in lines) == 1, lines
    assert sum("vehicle 1: hold" in x for x in lines) == 1 and sum("to target 312 m" in x for x in lines) == 1, lines


def test_the_formation_summary_of_positions_links_obstacles_and_target():
    from gcs.live.liveview import formation
    s = scenario.load(SCENARIO1)
    o = s.obstacles[0]
    p = np.array([[o.center_m[0] + o.radius_m + 5.0, o.center_m[1]], [o.center_m[0] + o.radius_m + 25.0, o.center_m[1]],
                  [np.nan, np.nan]])
    f = formation(p, [[1, -1], [0, 2], [-1, -1]], s, p[:2].mean(axis=0) + [0.0, 30.0])
    assert f.d_min_m == 20.0 and f.d_mean_m == 20.0 and f.to_target_m == 30.0
    assert f.clearance_m <= 5.0 + 1e-9


class _QuietLinks:
    """Links for a pump without a network: heartbeats and TIMESYNC requests go nowhere."""

    conns = [None]
    mav = mavlink.MAVLink(None, 254, 190)
    traffic = Traffic()

    def broadcast(self, msg):
        pass


def test_formation_tick_follows_the_telemetry_and_falls_back_to_the_timer():
    """Vehicles 1, 2 report 40 ms into each period of the pump's own timer, vehicle 3 at 65 ms (its own
    phase), then vehicle 3 falls silent: each tick starts at the last awaited arrival, not on a free-running
    timer (which would leave every position waiting 35–60 ms), never closer than the floor, and the silent
    vehicle stops no tick."""
    from gcs.live.mission import Mission, Options
    from gcs.live.ticks import TickSchedule
    dt, sysids = 0.1, (1, 2, 3)
    m = Mission(Options(connect=("none",), sysids=sysids, scenario=scenario.load(SCENARIO1), rate_hz=1 / dt),
                stream=open(os.devnull, "w"))
    frame = LocalFrame(-35.363261, 149.165230)
    lat, lon = (int(round(x * 1e7)) for x in frame.latlon(0.0, 0.0))
    ticks, arrivals = [], {s: [] for s in sysids}

    async def run():
        m.clock, m.links = Clock(1.0), _QuietLinks()
        m.ticks = TickSchedule(m.clock, m.sysids, 1 / dt)
        m.telemetry = Telemetry(sysids, frame)
        m._tick = lambda now: ticks.append(now)
        pump = asyncio.get_running_loop().create_task(m._pump())
        t0 = m.clock.now()
        for k in range(16):
            for offset, senders in ((0.04, (1, 2)), (0.065, (3,) if k < 8 else ())):
                await m.clock.sleep_until(t0 + k * dt + offset)
                for s in senders:
                    m._on_message(_from(mavlink.MAVLink_global_position_int_message(
                        100 * k + 1, lat, lon, 614000, 30000, 0, 0, 0, 0), s), 0)
                    arrivals[s].append(m.clock.now())
        await m.clock.sleep(0.02)
        pump.cancel()
        return t0
    t0 = asyncio.run(run())
    ticks = np.array(ticks) - t0

    def waits(s, t_from, t_to):            # how long each tick in [t_from, t_to) came after s's newest position
        a = np.array(arrivals[s]) - t0
        sel = ticks[(ticks >= t_from) & (ticks < t_to)]
        return sel - a[np.searchsorted(a, sel, side="right") - 1]

    heard = waits(3, 0.2, 0.8)                      # all three in rhythm: the tick follows vehicle 3, the last
    assert len(heard) >= 5 and np.median(heard) < 0.2 * dt, heard
    silent = waits(1, 1.2, 1.6)                     # vehicle 3 silent: resynchronised to vehicles 1 and 2
    assert len(silent) >= 3 and np.median(silent) < 0.2 * dt, silent
    assert np.diff(ticks).min() >= 0.45 * dt, np.diff(ticks)              # the floor: no double tick
    assert np.count_nonzero((ticks > 0.8) & (ticks < 1.2)) >= 2, ticks    # the silence stalled nothing


def test_held_setpoints_counts_ticks_two_periods_apart_and_says_the_first():
    held = HeldSetpoints(rate_hz=10.0, hold_steps=2)
    said = [held.tick(t) for t in (0.0, 0.1, 0.225, 0.5, 0.6, 1.0, 1.1)]
    assert said == [None, None, None, pytest.approx(0.275), None, None, None]   # 0.4 s late too, not said again
    assert held.late == 2 and held.longest_s == pytest.approx(0.4) and held.gap_s == pytest.approx(0.1)


def test_a_vehicle_held_still_longer_than_a_few_seconds_is_said_once_per_hold():
    """HeldStill (the bridge's "vehicle k held still for X s by the safety filter"): vehicle 2 held from t = 1 s
    is said once past 3 s, not again while the hold lasts; it moves at 6 s, and a new hold is said anew."""
    still = HeldStill(note_s=3.0)
    said = {}
    for k in range(120):
        t = 0.1 * k
        held = [False, 1.0 <= t < 6.0 or t >= 7.0, False]
        for s, held_s in still.tick(t, [1, 2, 3], held):
            said.setdefault(s, []).append((round(t, 1), round(held_s, 1)))
    assert said == {2: [(4.1, 3.1), (10.1, 3.1)]}
    assert still.longest_s == {2: pytest.approx(4.9)}


def test_px4_int_parameters_are_read_bytewise():
    tel = Telemetry([1], LocalFrame(-35.363261, 149.165230))
    tel.vehicles[1].autopilot = mavlink.MAV_AUTOPILOT_PX4
    raw = struct.unpack("<f", struct.pack("<i", 5))[0]
    tel.handle(_from(mavlink.MAVLink_param_value_message(b"COM_OBL_RC_ACT", raw, mavlink.MAV_PARAM_TYPE_INT32, 9, 2)),
               1.0)
    assert tel.vehicles[1].params == {"COM_OBL_RC_ACT": 5.0}


def test_offboard_lost_for_hold_after_a_gap_in_the_setpoints_is_the_grounds_doing_and_put_back():
    """Regain.lost: a PX4 in AUTO.LOITER whose setpoints had a 0.4 s gap (COM_OF_LOSS_T 0.2 s) within the last
    2 s is put back and counted, and counts for the arrival for 5 s (a deaf one is not waited for); one whose
    setpoints came every 0.1 s (a pilot's Hold), or one in POSCTL after a gap, is not."""
    hold, posctl = PX4.modes["AUTO.LOITER"], PX4.modes["POSCTL"]
    regained = Regain(timeout_s=0.2, retry_s=1.0)

    def px4(sysid, mode, sent_at):
        ap = PX4(sysid, VehicleState(sysid), None, None, None, None)
        ap.state.custom_mode = mode
        ap.setpoints_at.extend(sent_at)
        return ap

    steady = [round(0.1 * k, 1) for k in range(50)]
    late = [t for t in steady if not 3.0 < t < 3.4]
    assert regained.lost(px4(1, hold, late), 4.9) == ("vehicle 1: offboard lost after 0.4 s without a setpoint: "
                                                       "holding, back to OFFBOARD")
    assert regained.lost(px4(2, hold, steady), 4.9) is None
    assert regained.lost(px4(3, posctl, late), 4.9) is None
    later = late + [round(5.0 + 0.1 * k, 1) for k in range(6)]
    assert regained.lost(px4(4, hold, later), 5.6) is None                # that gap ended 2.2 s before: not it
    assert regained.count == {1: 1} and regained.since == {1: (4.9, 5.9)} # asked for OFFBOARD after 1 s of stops
    assert regained.returning(1, 9.8) and not regained.returning(1, 10.0) and not regained.returning(2, 5.0)
    assert regained.back(1) and not regained.back(1)


def test_every_px4_of_the_formation_in_hold_gets_the_stop_setpoint_and_only_the_grounds_drops_a_mode_request():
    """Regain.tick: the stop setpoint to each unguided PX4 in AUTO.LOITER (one the link's losses put there flies
    OFFBOARD again by itself at the first; a pilot's Hold ignores it), none to one in POSCTL; OFFBOARD asked
    only of the one the ground's lateness put out, once its proof of life is streamed, then every retry_s."""
    hold, posctl = PX4.modes["AUTO.LOITER"], PX4.modes["POSCTL"]
    regained, stops, asked = Regain(timeout_s=0.2, retry_s=1.0), [], []
    aps = {}
    for sysid, mode in ((1, hold), (2, hold), (3, posctl)):
        ap = aps[sysid] = PX4(sysid, VehicleState(sysid), None, None, None, None)
        ap.state.custom_mode = mode
        ap.send_wait = lambda alt_m, sysid=sysid: stops.append(sysid)
    regained.since[1] = (4.9, 5.9)
    for now in (5.0, 6.0, 6.5, 7.0):
        regained.tick(now, aps, {1, 2, 3}, 10.0, lambda ap: asked.append((now, ap.sysid)))
    assert sorted(set(stops)) == [1, 2] and len(stops) == 8
    assert asked == [(6.0, 1), (7.0, 1)]
