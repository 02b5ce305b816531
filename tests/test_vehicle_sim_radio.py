"""The SiK-like radio (--radio): no more than its air rate carries, tail drops when overloaded, RADIO_STATUS from
sysid 51 / compid 68 with the ground radio's free buffer falling as it fills."""
import time

import pytest

from vehicle_sim.radio import GROUND, Radio, air_timing
from vehicle_sim_support import Sim, mavlink

RATE_BPS = 57600
FRAME_B = 40
UP, DOWN = GROUND, 1                     # the ground's radio, a vehicle's


def overload(radio, sides, seconds=20.0, factor=2.0):
    """Frames of FRAME_B pushed on each side at factor × the raw air rate; → ({side: [end s]}, [free % up])."""
    ends, free, t, every = {UP: [], DOWN: []}, [], 0.0, FRAME_B * 8 / (factor * RATE_BPS)
    while t < seconds:
        for side in sides:
            radio.push(side, t, None, FRAME_B)
        free.append(radio.free_percent(UP))
        for end, side, _ in radio.pop_due(t):
            ends[side].append(end)
        t += every
    return ends, free


def carried_b_s(ends, t0=5.0, t1=20.0):
    return sum(t0 <= e < t1 for e in ends) * FRAME_B / (t1 - t0)


def test_sik_timing_at_64_kbit_s():
    a = air_timing(64000)
    assert a.byte_s == pytest.approx(144e-6)                 # 9 ticks of 16 µs, not 8 / 64000 = 125 µs
    assert a.payload_max_b == 250 and a.window_s == pytest.approx(0.1142, abs=1e-4)
    assert air_timing(64000, ecc=True).byte_s == pytest.approx(2 * 144e-6)


@pytest.mark.parametrize("sides", [(DOWN,), (UP, DOWN)], ids=["one-way", "both-ways"])
def test_an_overloaded_radio_carries_its_capacity_and_drops_the_rest(sides):
    radio = Radio(RATE_BPS)
    ends, free = overload(radio, sides)
    both = len(sides) == 2
    capacity = radio.capacity_b_s(both_ways=both)
    carried = [carried_b_s(ends[side]) for side in sides]
    assert sum(carried) <= RATE_BPS / 8                      # never more than the air rate
    assert sum(carried) == pytest.approx(capacity, rel=0.03)
    assert 0.7 < capacity / (RATE_BPS / 8) < 0.8             # SiK's overhead at 57.6 kbit/s: ~25 %
    if both:                                                 # half duplex: the medium is shared fairly
        assert carried[0] == pytest.approx(carried[1], rel=0.05)
        assert free[0] == 100 and min(free[len(free) // 2:]) < 5     # the ground's buffer fills
    assert all(radio.dropped[side] > 0 for side in sides)


def test_a_radio_within_its_capacity_drops_nothing_and_keeps_the_order():
    radio = Radio(RATE_BPS)
    t, sent, got = 0.0, 0, []
    while t < 10.0:                                          # half the one-way capacity
        radio.push(DOWN, t, sent, FRAME_B)
        sent += 1
        got += [item for _, _, item in radio.pop_due(t)]
        t += FRAME_B / (0.5 * radio.capacity_b_s())
    got += [item for _, _, item in radio.pop_due(t + 1.0)]
    assert radio.dropped == [0, 0] and got == list(range(sent))


def test_vehicle_sim_through_the_radio():
    """10 copters streaming ~3 times what 57.6 kbit/s carries: the ground hears at most the radio's capacity,
    with frames missing; RADIO_STATUS from the ground radio says its buffer is free while the ground sends little,
    and falls as the ground floods it."""
    s = Sim("arducopter", 10, "--radio", RATE_BPS, speedup=2)
    capacity = Radio(RATE_BPS).capacity_b_s()
    try:
        for sysid in range(1, 11):
            for msg_id in (33, 32, 30, 74):                  # ~16 kB/s in all at 10 Hz
                assert s.stream(sysid, msg_id, 10) == mavlink.MAV_RESULT_ACCEPTED
        heard, seqs, statuses = {}, {}, []                   # boot s → bytes; sysid → seqs; (phase, txbuf)
        start = s.position(10, sim_s=10).time_boot_ms / 1000.0    # once every stream runs
        clock, phase, next_heartbeat = start, "quiet", 0.0
        deadline = time.monotonic() + 60
        while clock < start + 16.0 and time.monotonic() < deadline:
            if clock >= next_heartbeat:
                s.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_heartbeat = clock + 0.5
            if clock >= start + 10.0:                        # the ground floods its radio
                phase = "flood"
                for _ in range(10):
                    s.mav.set_position_target_local_ned_send(0, 99, 1, 1, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1)
            m = s.client.recv_match(blocking=True, timeout=0.05)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            if m.get_type() == "RADIO_STATUS":
                assert (m.get_srcSystem(), m.get_srcComponent()) == (51, 68)
                assert (m.rssi, m.remrssi, m.fixed) == (200, 200, 0)
                statuses.append((phase, m.txbuf))
                continue
            if hasattr(m, "time_boot_ms") and 1 <= m.get_srcSystem() <= 10:
                clock = max(clock, m.time_boot_ms / 1000.0)
            if start + 2.0 <= clock < start + 10.0:
                heard[clock] = heard.get(clock, 0) + len(m.get_msgbuf())
                seqs.setdefault(m.get_srcSystem(), []).append(m.get_seq())
        assert clock >= start + 16.0, "the flight did not get far enough"
    finally:
        s.close()
    span = max(heard) - min(heard)
    carried = sum(heard.values()) / span
    assert 0.7 * capacity < carried < 1.1 * capacity
    missing = sum((b - a - 1) % 256 for q in seqs.values() for a, b in zip(q, q[1:]))
    assert missing > sum(len(q) for q in seqs.values())          # most of what was streamed never got through
    quiet = [txbuf for phase, txbuf in statuses if phase == "quiet"]
    flood = [txbuf for phase, txbuf in statuses if phase == "flood"]
    assert quiet and min(quiet) >= 90
    assert flood and min(flood) < 40
