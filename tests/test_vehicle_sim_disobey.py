"""Vehicles that do not obey, over real UDP: one goes deaf (reports on, hears nothing), two are flown by a
pilot (a heading and speed of its own; the velocity it had) for a window, then obey again.

One flight of three copters: all told 4 m/s north until 12 s, then 4 m/s east; the faults span 12-20 s."""
import math

import pytest

from vehicle_sim_support import Sim, mavlink

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
GUIDED, VELOCITY_ONLY = 4, 3527
FAULT_S, BACK_S, END_S = 12.0, 20.0, 28.0
SPEED_M_S = 4.0


def velocity_at(trace, sysid, t0_s, t1_s):
    """[(vn, ve) m/s] vehicle sysid reported within [t0, t1) s of its boot."""
    return [(vn, ve) for t, vn, ve in trace[sysid] if t0_s <= t < t1_s]


@pytest.fixture(scope="module")
def flight():
    """{sysid: [(boot s, vn, ve)]} of GLOBAL_POSITION_INT, and the boot times of the COMMAND_ACKs the deaf one sent
    while it was asked for a message at every report in its window."""
    s = Sim("arducopter", 3, "--deaf", f"1@{FAULT_S:g}-{BACK_S:g}", "--pilot", f"2@{FAULT_S:g}-{BACK_S:g}:270,3",
            "--pilot", f"3@{FAULT_S:g}-{BACK_S:g}", boot_s=1)
    try:
        for sysid in (1, 2, 3):
            s.stream(sysid, 33, 5)
            assert s.until_accepted(sysid, mavlink.MAV_CMD_DO_SET_MODE, 1, GUIDED) == ACCEPTED
            assert s.arm(sysid) == ACCEPTED
            assert s.command(sysid, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == ACCEPTED
        trace, acks, t = {1: [], 2: [], 3: []}, [], 0.0
        while True:
            m = s.recv(["GLOBAL_POSITION_INT", "COMMAND_ACK"], sim_s=5)
            assert m is not None, "telemetry stopped"
            if m.get_type() == "COMMAND_ACK":
                acks += [t] if m.get_srcSystem() == 1 else []
                continue
            t = m.time_boot_ms / 1000.0
            trace[m.get_srcSystem()].append((t, m.vx / 100.0, m.vy / 100.0))
            if m.get_srcSystem() != 1:
                continue
            if t >= END_S:
                return trace, acks
            east = t >= FAULT_S
            if m.relative_alt > 4000:
                for sysid in (1, 2, 3):
                    s.mav.set_position_target_local_ned_send(0, sysid, 1, 1, VELOCITY_ONLY, 0, 0, 0,
                                                             0 if east else SPEED_M_S, SPEED_M_S if east else 0,
                                                             0, 0, 0, 0, 0, 0)
            if FAULT_S < t < BACK_S:
                s.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 2, 0, 0, 0, 0, 0, 0)
    finally:
        s.close()


def test_a_deaf_vehicle_reports_on_but_flies_nothing_it_is_told(flight):
    trace, acks = flight
    before = velocity_at(trace, 1, FAULT_S - 1, FAULT_S)
    assert all(vn == pytest.approx(SPEED_M_S, abs=0.2) for vn, _ in before)
    deaf = velocity_at(trace, 1, FAULT_S + 0.5, BACK_S)
    assert len(deaf) >= 5 * (BACK_S - FAULT_S - 0.5) - 3                   # it kept reporting at 5 Hz
    assert max(abs(ve) for _, ve in deaf) < 0.1                           # told east: never went east
    assert max(vn for vn, _ in deaf[-5:]) < 0.3                           # its GUID_TIMEOUT braked it
    assert not [t for t in acks if FAULT_S + 0.5 < t < BACK_S]            # and it answered nothing
    after = velocity_at(trace, 1, END_S - 2, END_S)
    assert all(ve == pytest.approx(SPEED_M_S, abs=0.2) and abs(vn) < 0.2 for vn, ve in after)


@pytest.mark.parametrize("sysid, own", [(2, (0.0, -3.0)), (3, (SPEED_M_S, 0.0))],
                         ids=["heading-and-speed-given", "keeps-its-velocity"])
def test_a_pilot_flies_its_own_command_in_the_window_then_the_vehicle_obeys_again(flight, sysid, own):
    trace, _ = flight
    piloted = velocity_at(trace, sysid, FAULT_S + 5, BACK_S)   # after the firmware copter's slew to it
    assert piloted and all(math.dist(v, own) < 0.2 for v in piloted)
    after = velocity_at(trace, sysid, END_S - 2, END_S)
    assert after and all(math.dist(v, (0.0, SPEED_M_S)) < 0.2 for v in after)
