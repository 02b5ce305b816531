"""When the formation tick runs and what it says (gcs/live/ticks.py): it follows the telemetry and falls back to
the timer, late ticks counted, a vehicle held still said once per hold."""
import asyncio
import os

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge_harness import SCENARIO1, sent_by
from gcs import scenario
from gcs.live.ticks import HeldSetpoints, HeldStill
from gcs.mavlink.clock import Clock
from gcs.mavlink.telemetry import LocalFrame, Telemetry
from gcs.mavlink.traffic import Traffic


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
                    m._on_message(sent_by(mavlink.MAVLink_global_position_int_message(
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
