"""vehicle_sim boots as the firmware does: the milestones a ground station waits for (telemetry, a position
that is not lat = lon = 0, the GPS fix, home, the EKF using GPS, arming accepted) in the firmware's order and
within 25 % of its times, as ArduCopter and ArduPlane SITL booted from power-on (tests/data/ardupilot-sitl/
*_boot.tlog), arming refused meanwhile with texts the firmware used; a vehicle without a fix stays there.

Both are asked the same, as the recorder of the tlogs did: from 3 s on, once a second, GUIDED and arm. Times
are the vehicle's own (time_boot_ms, time_usec; the tlog's from its first heartbeat); a milestone of a message
without a timestamp takes the newest heard before it."""
import math
from pathlib import Path

import pytest
from pymavlink import mavutil

from vehicle_sim_support import Sim, mavlink

DATA = Path(__file__).resolve().parent / "data" / "ardupilot-sitl"
GUIDED = {"arducopter": 4, "arduplane": 15}
POS_HORIZ_ABS, CONST_POS_MODE = 16, 128
RESOLUTION_S = {"armed": 1.0}             # the recorder asked once a second; the rest stream at ≥ 5 Hz
DEFAULT_RESOLUTION_S = 0.2


class Milestones:
    """The first time each milestone is seen in a stream of (t, message); the arming refusals' texts."""

    def __init__(self):
        self.at, self.refusals, self.last_refusal = {}, set(), None

    def see(self, t, m):
        kind = m.get_type()
        seen = {"HEARTBEAT": "heartbeat", "HOME_POSITION": "home"}.get(kind)
        if kind == "GLOBAL_POSITION_INT":
            seen = "position" if m.lat != 0 else "telemetry"
            self.at.setdefault("telemetry", t)
        elif kind == "GPS_RAW_INT" and m.fix_type >= 3:
            seen = "fix"
        elif kind == "EKF_STATUS_REPORT" and m.flags & POS_HORIZ_ABS and not m.flags & CONST_POS_MODE:
            seen = "ekf_gps"
        elif kind == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and m.result == 0:
            seen = "armed"
        elif kind == "STATUSTEXT" and m.text.startswith("Arm: ") and "armed" not in self.at:
            self.refusals.add(m.text)
            self.last_refusal = m.text
        if seen is not None:
            self.at.setdefault(seen, t)


def firmware(flavour) -> Milestones:
    log, found, t0 = mavutil.mavlink_connection(str(DATA / f"{flavour}_boot.tlog"), dialect="ardupilotmega"), \
        Milestones(), None
    try:
        while (m := log.recv_match()) is not None:
            if m.get_type() == "BAD_DATA":
                continue
            t0 = m._timestamp if t0 is None else t0
            found.see(m._timestamp - t0, m)
    finally:
        log.close()
    return found


def stamp(m, now):
    """The vehicle's own time of a message, s (the newest heard when it has none)."""
    if hasattr(m, "time_boot_ms"):
        return m.time_boot_ms * 1e-3
    if getattr(m, "time_usec", 0):
        return m.time_usec * 1e-6
    return now


def boot(flavour, sim_s, *extra) -> Milestones:
    """Boot one vehicle_sim vehicle at the firmware's pace (its default) and record it as the tlogs were."""
    s = Sim(flavour, 1, *extra, boot_s=None)
    found, now, next_ask = Milestones(), 0.0, 3.0
    found.see(0.0, s.heartbeat(1))
    try:
        for msg_id, hz in ((mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10), (mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, 5),
                           (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 5)):
            assert s.stream(1, msg_id, hz) == mavlink.MAV_RESULT_ACCEPTED
        while now < sim_s and "armed" not in found.at:
            m = s.client.recv_match(blocking=True, timeout=s.wall_s(1.0))
            assert m is not None, "vehicle_sim stopped talking"
            if m.get_srcSystem() != 1 or m.get_type() == "BAD_DATA":
                continue
            now = max(now, stamp(m, now))
            found.see(now, m)
            if now >= next_ask:
                s.set_mode(1, GUIDED[flavour])
                s.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
                next_ask = now + 1.0
    finally:
        assert s.close() == 0
    return found


@pytest.mark.parametrize("flavour", ["arducopter", "arduplane"])
def test_vehicle_sim_boots_in_the_firmwares_order_and_time(flavour):
    real, sim = firmware(flavour), boot(flavour, 120.0)
    print({k: (round(real.at[k], 2), round(sim.at.get(k, math.nan), 2)) for k in real.at})
    assert set(sim.at) == set(real.at) == {"heartbeat", "telemetry", "position", "fix", "home", "ekf_gps", "armed"}
    for k, t in real.at.items():
        assert abs(sim.at[k] - t) <= 0.25 * t + RESOLUTION_S.get(k, DEFAULT_RESOLUTION_S), (k, t, sim.at[k])
    for a in real.at:                          # the same order, where the firmware's times are apart
        for b in real.at:
            if real.at[a] + 0.5 < real.at[b]:
                assert sim.at[a] <= sim.at[b], (a, b)
    assert sim.refusals and sim.refusals <= real.refusals, (sim.refusals, real.refusals)


def test_a_vehicle_without_gps_never_gets_a_position_or_arms():
    sim = boot("arducopter", 90.0, "--no-fix", 1)
    assert "telemetry" in sim.at and not {"position", "fix", "home", "ekf_gps", "armed"} & set(sim.at)
    assert sim.last_refusal == "Arm: AHRS: waiting for home"    # where the firmware is before its fix
